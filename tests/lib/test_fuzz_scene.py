"""Property tests (Hypothesis) of the two parsers in Python: scene files
(surfpart.scene.parse_scene) and atom files (surfpart.io.read_points).

Property: whatever the input, the only exceptions are SceneError and
AtomFileError (both ValueError subclasses) with a non-empty message; an
accepted scene is JSON-ready (to_dict) and an accepted atom file gives
finite float32 (N, 3) arrays.

Inputs: random text; TOML built from the schema (every section and key of
surfpart.scene.SCHEMA / EFFECTS, values of the right type, the wrong type,
NaN / inf, out of range, wrong array lengths, unknown keys); the shipped
scenes with random edits; random overrides; random bytes under every atom
file suffix; PLY / VTK / NPY / NPZ / BGEO / VTU files with random headers, counts, types
and truncated or overlong bodies; atom sets at the edges (coordinates
1e30, -1e30, 3e38, just beyond the hash's 2^24 cells, spacing 1e-30, NaN /
Inf, all coincident, one atom, collinear, empty) through the Python passes
before the library (hash sizing, the sizes' area, camera framing, seeding),
via load_scene + Pipeline and via the command line: exit code 2 and the
parameter named, never a traceback.

There is no parser in C (the library takes numbers and arrays only), so no
libFuzzer target: docs/HARD_CASES.md.

Normal suite: a few derandomized examples per test. SURFPART_FUZZ_SECONDS:
run each test again and again for its share of the seconds; counts are
printed (pytest -s) and written to $SURFPART_FUZZ_REPORT/test_fuzz_scene.json.
"""
import gzip
import io
import json
import math
import os
import struct
import tomllib
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import given, note, strategies as st

from fuzzing import counts_reporter, fuzz_decorator, hypothesis_settings
from surfpart import cli, sizing
from surfpart import scene as sc
from surfpart.io import AtomFileError, SUFFIXES, read_points
from surfpart.pipeline import Pipeline
from surfpart.scene import SceneError, build_atoms, parse_scene
from surfpart.scene import lattice as lattice_module

ROOT = Path(__file__).resolve().parents[2]
N_FUZZ_TESTS = 7
COUNTS = Counter()
# Under make test-asan every malloc goes through ASan, which aborts the
# process on a request as large as the 11 TiB np.load would make for an .npz
# member whose header claims shape (10^12, 3) (read_points checks a plain
# .npy's header against the file size first): such headers are left out there.
SANITIZED = "libasan" in os.environ.get("LD_PRELOAD", "")

_SETTINGS = hypothesis_settings(300, 25)


fuzz = fuzz_decorator(_SETTINGS, COUNTS, N_FUZZ_TESTS)
_report_counts = counts_reporter("test_fuzz_scene", COUNTS)


# ---------------------------------------------------------------- scenes

def lattice_too_costly(raw):
    """Lattices of more than 60 points a side: rejected fast since
    SLOW-LATTICE was fixed, but an accepted one up to 2^24 - 1 points is
    still built (seconds, GBs); the fuzzer leaves such inputs out to keep
    its examples fast."""
    a = raw.get("atoms") if isinstance(raw, dict) else None
    if not isinstance(a, dict):
        return False
    size, spacing = a.get("size", 20.0), a.get("spacing", 4.8)
    if isinstance(size, bool) or isinstance(spacing, bool):
        return False
    if not isinstance(size, (int, float)) or not isinstance(spacing, (int, float)):
        return False
    try:
        ratio = float(size) / float(spacing)
    except (ZeroDivisionError, OverflowError):
        return False
    return math.isfinite(ratio) and ratio > 60


def costly(text, overrides=None):
    try:
        raw = tomllib.loads(text)
    except Exception:
        return False
    for k, v in (overrides or {}).items():
        if k in ("atoms.size", "atoms.spacing"):
            raw.setdefault("atoms", {})
            if isinstance(raw["atoms"], dict):
                raw["atoms"][k.split(".")[1]] = v
    a = raw.get("atoms")
    if isinstance(a, dict) and a.get("shape") == "rest_blob":
        return False
    return lattice_too_costly(raw)


def check_scene(text, overrides=None, base_dir=None, tag="scene"):
    """parse_scene must return a Scene or raise SceneError."""
    if costly(text, overrides):
        COUNTS[f"{tag}.skipped_costly_lattice"] += 1
        return None
    try:
        s = parse_scene(text, path="<fuzz>", overrides=overrides, base_dir=base_dir)
    except SceneError as exc:
        assert str(exc), "SceneError without a message"
        COUNTS[f"{tag}.rejected"] += 1
        return None
    COUNTS[f"{tag}.accepted"] += 1
    json.dumps(s.to_dict(), default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    return s


ODD_FLOATS = [float("nan"), float("inf"), -float("inf"), -1.0, 0.0, -0.0, 1e-300, 1e300, 1e30, 1e6,
              16777216.0, 0.5, 2.0]
any_scalar = st.one_of(st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), st.sampled_from(ODD_FLOATS),
                       st.floats(), st.text(max_size=12), st.sampled_from(["A", "B", "file", "{frame}.npy"]))
any_value = st.recursive(any_scalar, lambda c: st.one_of(st.lists(c, max_size=4),
                                                        st.dictionaries(st.text(max_size=6), c, max_size=3)),
                         max_leaves=8)


def spec_value(spec):
    """Values of the right type for a schema Spec, in and out of range, and
    wrong types now and then."""
    S = sc
    if isinstance(spec, S.Choice):
        right = st.sampled_from(list(spec.options) + ["", "X"])
    elif isinstance(spec, S.Bool):
        right = st.booleans()
    elif isinstance(spec, S.Int):
        lo = spec.lo if spec.lo is not None else -10
        hi = spec.hi if spec.hi is not None else lo + 1000
        right = st.one_of(st.integers(lo, min(hi, lo + 200)), st.sampled_from([lo - 1, hi + 1, lo, hi, 0]))
    elif isinstance(spec, S.Float):
        lo = spec.lo if spec.lo is not None else -100.0
        hi = spec.hi if spec.hi is not None else lo + 100.0
        right = st.one_of(st.floats(min_value=float(lo), max_value=float(min(hi, lo + 100.0))),
                          st.sampled_from(ODD_FLOATS + [float(lo), float(hi)]))
    elif isinstance(spec, S.Vec3):
        comp = st.one_of(st.floats(-50, 50), st.sampled_from(ODD_FLOATS))
        right = st.one_of(st.lists(comp, min_size=3, max_size=3), st.lists(comp, max_size=5))
    elif isinstance(spec, S.Points):
        p3 = st.lists(st.floats(-20, 20), min_size=3, max_size=3)
        right = st.one_of(st.lists(p3, min_size=1, max_size=6),
                          st.lists(st.lists(st.sampled_from(ODD_FLOATS), max_size=4), max_size=3))
    elif isinstance(spec, S.Tables):
        right = st.lists(st.fixed_dictionaries({}, optional={k: spec_value(v) for k, v in spec.schema.items()}),
                         max_size=3)
    elif isinstance(spec, S.Str):
        right = st.one_of(st.text(max_size=20), st.sampled_from(["atoms.npy", "bad.ply", "frame_{frame}.npy",
                                                                 "missing.vtk", "../x.npy", ""]))
    else:
        right = any_value
    return st.one_of(right, right, right, any_value)


def table_strategy(schema):
    opt = {k: spec_value(v) for k, v in schema.items()}
    return st.fixed_dictionaries({}, optional=opt).flatmap(
        lambda d: st.dictionaries(st.text(min_size=1, max_size=8), any_scalar, max_size=1).map(
            lambda extra: {**d, **extra}) if d else st.just(d))


@st.composite
def scene_doc(draw):
    doc = {}
    for sec, schema in sc.SCHEMA.items():
        if sec == "atoms" or draw(st.booleans()):
            doc[sec] = draw(table_strategy(schema))
    if draw(st.integers(0, 9)) == 0:
        doc.pop("atoms", None)
    effects = {}
    for name in draw(st.lists(st.sampled_from(sorted(sc.EFFECTS)), max_size=5, unique=True)):
        effects[name] = draw(st.one_of(table_strategy(sc.EFFECTS[name]), st.booleans()))
    if effects:
        doc["effects"] = effects
    if draw(st.integers(0, 15)) == 0:
        doc[draw(st.text(min_size=1, max_size=8))] = draw(st.one_of(any_scalar, st.just({})))
    return doc


@pytest.fixture(scope="module")
def atom_dir(tmp_path_factory):
    """A folder of atom files the structured scenes may name."""
    d = tmp_path_factory.mktemp("atoms")
    x = np.random.default_rng(0).normal(size=(20, 3)).astype(np.float32)
    np.save(d / "atoms.npy", x)
    for i in range(3):
        np.save(d / f"frame_{i}.npy", x + i)
    (d / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    return d


@fuzz
@given(text=st.one_of(st.text(), st.text(alphabet="[]=.\"' \n#abcdefxyz0123456789-+e_{}", max_size=400)))
def test_parse_scene_random_text(text):
    """Random text: a Scene or a SceneError naming the problem."""
    check_scene(text, tag="text")


@fuzz
@given(doc=scene_doc(), overrides=st.one_of(
    st.none(),
    st.dictionaries(st.one_of(st.sampled_from(sc.ALL_KEYS), st.text(max_size=12),
                              st.sampled_from(["scene", "effects.sph", "effects", ".", "a..b",
                                               "atoms.count.x"])),
                    any_value, max_size=3)))
def test_parse_scene_structured(atom_dir, doc, overrides):
    """TOML built from the schema with right and wrong types, NaN / inf,
    values in and out of range, unknown keys, and random overrides."""
    text = tomli_w.dumps(doc)
    note(text)
    check_scene(text, overrides=overrides, base_dir=str(atom_dir), tag="structured")


SHIPPED = sorted((ROOT / "scenes").glob("*.toml"))


@fuzz
@given(which=st.integers(0, max(0, len(SHIPPED) - 1)),
       edits=st.lists(st.tuples(st.sampled_from(["delete", "duplicate", "replace", "insert", "swap"]),
                                st.integers(0, 10 ** 6), st.one_of(st.sampled_from(
                                    ["nan", "inf", "-1", "0", "1e300", "\"x\"", "[1, 2]", "true", "{}",
                                     "[[atoms]]", "=", "\"", "[effects]", "1e-300", "16777216"]),
                                    st.text(max_size=8))),
                      min_size=1, max_size=4))
def test_parse_scene_mutated_shipped(which, edits):
    """The shipped scenes with lines deleted, duplicated, swapped, values
    replaced and junk inserted."""
    lines = SHIPPED[which].read_text().splitlines()
    for kind, pos, tok in edits:
        if not lines:
            break
        i = pos % len(lines)
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = (pos // 7) % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "replace" and "=" in lines[i]:
            lines[i] = lines[i].split("=", 1)[0] + "= " + tok
        else:
            lines.insert(i, tok)
    check_scene("\n".join(lines) + "\n", base_dir=str(ROOT / "scenes"), tag="mutated")


@fuzz
@given(items=st.lists(st.one_of(st.text(max_size=30), st.sampled_from(
    ["scene.frames=2", "scene.frames=", "=3", "a.b.c=[1,", "surface.radius=nan", "x", "effects.sph=true",
     "effects.sph.enabled=false", "camera.eye=[0, 0, 90]"])), max_size=4))
def test_parse_overrides(items):
    """surfpart.scene.parse_overrides on command-line strings, then a scene
    with them: only SceneError."""
    try:
        ov = sc.parse_overrides(items)
    except SceneError as exc:
        assert str(exc)
        COUNTS["overrides.rejected"] += 1
        return
    COUNTS["overrides.parsed"] += 1
    check_scene('[atoms]\nshape = "inline"\npositions = [[0, 0, 0], [1, 0, 0]]\n', overrides=ov,
                tag="overrides")


# ---------------------------------------------------------------- atom files

def check_points(path):
    try:
        d = read_points(path)
    except AtomFileError as exc:
        assert str(exc).startswith(str(path)), exc
        COUNTS[f"points{Path(path).suffix}.rejected"] += 1
        return None
    COUNTS[f"points{Path(path).suffix}.accepted"] += 1
    x, v = d["positions"], d["velocities"]
    assert x.dtype == np.float32 and x.ndim == 2 and x.shape[1] == 3 and np.isfinite(x).all()
    if v is not None:
        assert v.dtype == np.float32 and v.shape == x.shape and np.isfinite(v).all()
    if d["ids"] is not None:
        assert d["ids"].dtype == np.int64 and d["ids"].shape == (len(x),)
        assert len(np.unique(d["ids"])) == len(x)
    return d


@fuzz
@given(data=st.binary(max_size=600), suffix=st.sampled_from(list(SUFFIXES) + [".PLY", ".txt", ""]),
       prefix=st.sampled_from([b"", b"ply\n", b"ply\nformat ascii 1.0\n", b"# vtk DataFile Version 3.0\n",
                               b"\x93NUMPY\x01\x00", b"PK\x03\x04"]))
def test_read_points_random_bytes(tmp_path_factory, data, suffix, prefix):
    """Random bytes (with a plausible magic prefix now and then) under every
    suffix: points or AtomFileError."""
    d = tmp_path_factory.getbasetemp() / "fuzzbytes"
    d.mkdir(exist_ok=True)
    p = d / f"f{suffix}"
    p.write_bytes(prefix + data)
    check_points(p)


PLY_TYPES = ["char", "uchar", "short", "ushort", "int", "uint", "float", "double", "int8", "float32",
             "float64", "bogus"]


@st.composite
def ply_file(draw):
    fmt = draw(st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian", "binary_middle"]))
    n = draw(st.sampled_from([0, 1, 3, 7, -1, 2 ** 31, 10 ** 12]))
    props = draw(st.lists(st.tuples(st.sampled_from(["x", "y", "z", "vx", "vy", "vz", "nx", "w", "x"]),
                                    st.sampled_from(PLY_TYPES)), max_size=8))
    if draw(st.booleans()):
        props = [("x", "float"), ("y", "float"), ("z", "float")] + props
    lst = draw(st.booleans())
    head = [b"ply", f"format {fmt} 1.0".encode(), b"comment fuzz", f"element vertex {n}".encode()]
    head += [f"property {t} {name}".encode() for name, t in props]
    if lst:
        head.append(b"property list uchar int vertex_indices")
    if draw(st.booleans()):
        head += [b"element face 2", b"property list uchar int vertex_index"]
    head.append(b"end_header")
    text = b"\n".join(head) + b"\n"
    if fmt == "ascii":
        rows = draw(st.integers(0, 8))
        toks = st.one_of(st.floats(-1e3, 1e3).map(repr), st.sampled_from(["nan", "inf", "1e39", "x", "-", "3"]))
        body = "\n".join(" ".join(draw(st.lists(toks, min_size=0, max_size=len(props) + 2)))
                         for _ in range(rows)).encode()
    else:
        body = draw(st.binary(max_size=200))
        if draw(st.booleans()) and 0 < n < 100:
            vals = np.random.default_rng(n).normal(size=n * max(1, len(props))).astype(
                "<f4" if fmt == "binary_little_endian" else ">f4")
            body = vals.tobytes() + body[:draw(st.integers(0, 8))]
    return text + body


@st.composite
def vtk_file(draw):
    binary = draw(st.booleans())
    n = draw(st.sampled_from([0, 1, 3, 5, -2, 10 ** 12]))
    vtype = draw(st.sampled_from(["float", "double", "int", "char", "bogus", "unsigned_int"]))
    ds = draw(st.sampled_from(["UNSTRUCTURED_GRID", "POLYDATA", "STRUCTURED_POINTS", ""]))
    lines = [b"# vtk DataFile Version 3.0", b"fuzz", b"BINARY" if binary else b"ASCII",
             f"DATASET {ds}".encode(), f"POINTS {n} {vtype}".encode()]
    if binary and 0 < n < 100:
        dt = {"float": ">f4", "double": ">f8", "int": ">i4"}.get(vtype, ">f4")
        body = np.random.default_rng(n).normal(size=3 * n).astype(dt).tobytes()
        body = body[:draw(st.integers(0, len(body) + 4))]
    else:
        toks = st.one_of(st.floats(-1e3, 1e3).map(repr), st.sampled_from(["nan", "inf", "x", "1e400"]))
        body = " ".join(draw(st.lists(toks, max_size=3 * max(0, min(n, 6)) + 3))).encode()
    tail = draw(st.sampled_from([b"", b"\nPOINT_DATA 3\nVECTORS velocity float\n0 0 0 1 1 1 2 2 2\n",
                                 b"\nPOINT_DATA 5\nSCALARS v float 3\nLOOKUP_TABLE default\n1 2 3\n",
                                 b"\nPOINT_DATA 1\nFIELD FieldData 1\nvel 3 1 float\n1 2 3\n",
                                 b"\nCELLS 1 2\n1 0\n"]))
    return b"\n".join(lines) + b"\n" + body + tail


@st.composite
def npy_bytes(draw):
    kind = draw(st.sampled_from(["ok", "dtype", "shape", "header", "object", "truncate"]))
    n = draw(st.integers(0, 6))
    cols = draw(st.sampled_from([3, 3, 4, 2, 1]))
    a = np.random.default_rng(n).normal(size=(n, cols))
    if kind == "dtype":
        a = a.astype(draw(st.sampled_from(["f2", "f4", "f8", "i1", "u8", "c8", "?", ">f4", "U3", "V8", "M8[s]"])))
    if kind == "shape":
        a = np.zeros(draw(st.sampled_from([(), (3,), (2, 3, 3), (0, 3), (1, 0)])))
    buf = io.BytesIO()
    if kind == "object":
        np.save(buf, np.array([[1, None, "x"]], dtype=object), allow_pickle=True)
    else:
        try:
            np.save(buf, a)
        except Exception:
            np.save(buf, np.zeros((1, 3)))
    b = buf.getvalue()
    if kind == "header":
        # a header that claims a huge or odd shape for a small body
        shapes = ["(-1, 3)", "(3,)", "(2, 3", "'x'", "(2, 3)", "(0, 3)"]
        if not SANITIZED:
            shapes += ["(1000000000000, 3)", "(2**62, 3)"]
        shape = draw(st.sampled_from(shapes))
        descr = draw(st.sampled_from(["'<f4'", "'<f8'", "'|O'", "'<q'", "'bogus'"]))
        header = f"{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}".encode()
        header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
        b = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + b[-draw(st.integers(0, 48)):]
    if kind == "truncate":
        b = b[:draw(st.integers(0, len(b)))]
    return b


@st.composite
def npz_bytes(draw):
    buf = io.BytesIO()
    names = draw(st.lists(st.sampled_from(["positions", "x", "pos", "velocities", "v", "vel", "other"]),
                          min_size=0, max_size=3, unique=True))
    arrays = {}
    for k in names:
        shp = draw(st.sampled_from([(4, 3), (4, 3), (3, 3), (4, 2), (4,), (0, 3)]))
        arrays[k] = np.random.default_rng(len(k)).normal(size=shp).astype(
            draw(st.sampled_from(["f4", "f8", "i4", "c8", "?"])))
        if draw(st.integers(0, 4)) == 0 and arrays[k].size:
            arrays[k].flat[0] = np.nan if arrays[k].dtype.kind in "fc" else 0
    if draw(st.booleans()):
        np.savez_compressed(buf, **arrays)
    else:
        np.savez(buf, **arrays)
    b = buf.getvalue()
    cut = draw(st.sampled_from([None, None, 10, 30, len(b) // 2, len(b) - 5]))
    if cut is not None:
        b = b[:max(0, cut)]
    if draw(st.integers(0, 5)) == 0:
        zb = io.BytesIO()
        with zipfile.ZipFile(zb, "w") as z:
            z.writestr("positions.npy", draw(npy_bytes()))
        b = zb.getvalue()
    return b


@st.composite
def bgeo_file(draw):
    """Classic BGEO: random header counts (negative, 2^31 - 1), attribute
    definitions of every type code, bodies short, exact or long, gzip or
    plain, the end marker present or not."""
    n = draw(st.sampled_from([0, 1, 3, 5, -1, 2 ** 31 - 1]))
    attrs = draw(st.lists(st.tuples(st.sampled_from(["v", "id", "velocity", "density", ""]),
                                    st.sampled_from([0, 1, 2, 3, 4, 5, 9]), st.sampled_from([0, 1, 3, 4])),
                          max_size=3))
    counts = [n, draw(st.sampled_from([0, 0, 1])), 0, 0, len(attrs) + draw(st.sampled_from([0, 0, 1, -1])),
              0, 0, draw(st.sampled_from([0, 0, 2]))]
    head = b"Bgeo" + b"V" + struct.pack(">i", draw(st.sampled_from([5, 5, 5, 4]))) + struct.pack(">8i", *counts)
    for name, kind, size in attrs:
        b = name.encode()
        head += struct.pack(">H", len(b)) + b + struct.pack(">Hi", size, kind)
        head += b"\0" * (4 * size) if kind != 4 else struct.pack(">i", draw(st.sampled_from([0, 1, -1]))) + b"\0\1a"
    words = 4 + sum(s for _, _, s in attrs)
    rows = max(0, min(n, 6)) + draw(st.sampled_from([0, 0, 1, -1]))
    body = np.random.default_rng(max(n, 0) % 97).normal(size=max(rows, 0) * words).astype(">f4").tobytes()
    data = head + body + draw(st.sampled_from([b"\x00\xff", b"", b"\x00", b"\x00\xff\x00"]))
    data = data[:draw(st.integers(0, len(data) + 2))]
    return gzip.compress(data) if draw(st.booleans()) else data


VTU_SEED = (ROOT / "tests" / "data" / "splashsurf" / "fluid_encoded_250_particles.vtu").read_bytes()


@st.composite
def vtu_file(draw):
    """The base64 VTU of splashsurf's test data with random bytes changed,
    cut short, or numbers in its XML attributes replaced."""
    data = bytearray(VTU_SEED)
    for _ in range(draw(st.integers(0, 4))):
        i = draw(st.integers(0, len(data) - 1))
        data[i] = draw(st.integers(0, 255))
    data = bytes(data)
    if draw(st.booleans()):
        data = data.replace(b'NumberOfPoints="250"', f'NumberOfPoints="{draw(st.sampled_from([0, 9, -1, 10 ** 12]))}"'.encode())
    if draw(st.booleans()):
        data = data.replace(b'NumberOfComponents="3"', f'NumberOfComponents="{draw(st.sampled_from([0, 2, 4]))}"'.encode(), 1)
    return data[:draw(st.integers(0, len(data)))] if draw(st.booleans()) else data


@fuzz
@given(kind=st.sampled_from(["ply", "vtk", "npy", "npz", "bgeo", "vtu"]), data=st.data())
def test_read_points_structured(tmp_path_factory, kind, data):
    """PLY / VTK / NPY / NPZ / BGEO / VTU with random headers, counts (0,
    negative, 10^12), property types, lists, trailing elements, truncated or
    overlong bodies, NaN / inf, wrong dtypes and shapes, pickled object
    arrays, damaged compression."""
    gen = {"ply": ply_file, "vtk": vtk_file, "npy": npy_bytes, "npz": npz_bytes, "bgeo": bgeo_file,
           "vtu": vtu_file}[kind]
    b = data.draw(gen())
    d = tmp_path_factory.getbasetemp() / "fuzzstruct"
    d.mkdir(exist_ok=True)
    p = d / f"f.{kind}"
    p.write_bytes(b)
    check_points(p)


# ---------------------------------------------------------------- findings

# Fixed (SLOW-LATTICE): the lattice is counted from its axes before anything is built.
@pytest.mark.parametrize("shape,size", [("cube", 260.0), ("sphere", 330.0), ("sphere", 500.0)])
def test_huge_lattice_is_rejected_without_building_it(shape, size, monkeypatch):
    """1.8e7 (cube 260), 1.9e7 and 6.5e7 (balls of 330, 500) points: over
    2^24 - 1, rejected without the lattice being built (building the cube
    took 10 s and 1.3 GB before): scene.lattice.lattice is made to fail if called."""
    def no_build(*a, **k):
        raise AssertionError("the lattice was built before it was counted")
    monkeypatch.setattr(lattice_module, "lattice", no_build)
    monkeypatch.setattr(build_atoms, "lattice", no_build)
    with pytest.raises(SceneError, match="at most 16777215"):
        parse_scene(f'[atoms]\nshape = "{shape}"\nsize = {size}\nspacing = 1.0\n')


def test_lattice_count_equals_the_built_lattice():
    """The count made without building (scene.lattice.lattice_size) is the
    length of the lattice `lattice` builds, for random sizes and spacings,
    exact multiples (points on the ball's surface) included."""
    _lattice, _lattice_size = lattice_module.lattice, lattice_module.lattice_size
    rng = np.random.default_rng(0)
    for i in range(200):
        size = float(rng.uniform(0.1, 40.0))
        spacing = size / int(rng.integers(1, 30)) if i % 3 == 0 else float(rng.uniform(0.3, 5.0))
        for shape in ("cube", "sphere"):
            assert _lattice_size(shape, size, spacing) == len(_lattice(shape, size, spacing)), \
                (shape, size, spacing)


def _npy_header(text):
    header = text.encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header


DAMAGED_NPY = {
    "zip-signature": b"PK\x03\x04" + b"\x00" * 20,
    "huge-shape": _npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000000, 3), }")
    + b"\x00" * 48,
    "unbalanced-header": _npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, }")
    + b"\x00" * 24,
}


@pytest.mark.parametrize("case", sorted(DAMAGED_NPY))
# Fixed (BUG-IO-NPY): the header is read and checked against the file size first.
def test_damaged_npy_raises_atomfileerror(tmp_path, case):
    p = tmp_path / "atoms.npy"
    p.write_bytes(DAMAGED_NPY[case])
    with pytest.raises(AtomFileError, match="atoms.npy"):
        read_points(p)


# Fixed: a member that is not an array is an AtomFileError.
def test_npz_member_that_is_not_an_array_raises_atomfileerror(tmp_path):
    p = tmp_path / "atoms.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("positions.npy", b"")
    with pytest.raises(AtomFileError, match="atoms.npz"):
        read_points(p)


# ---------------------------------------------------------------- atom sets at the edges, through the pre-passes

# kinds the library refuses: the key the error names, and a word of the bound
REFUSED = {"far": ("atoms.file", "2^24"), "one_far": ("atoms.file", "2^24"), "nan": ("atoms.file", "not finite"),
           "inf": ("atoms.file", "not finite"), "empty": ("atoms.file", "no atoms")}
ACCEPTED = ("tiny_spacing", "coincident", "one", "collinear", "cloud")
FAR = (1e30, -1e30, 3e38, -3.4e38, 2.6e7, 1.7e10)


def edge_atoms(kind, far=1e30, n=40, seed=0):
    """float32 (n, 3) atoms of one edge kind."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3)) * 2.0
    if kind == "far":
        x = x + far
    elif kind == "one_far":
        x[n // 2, seed % 3] = far
    elif kind in ("nan", "inf"):
        x[n // 3, 1] = np.nan if kind == "nan" else -np.inf
    elif kind == "empty":
        x = x[:0]
    elif kind == "tiny_spacing":
        x = x * 1e-30
    elif kind == "coincident":
        x = np.broadcast_to(x[0], x.shape)
    elif kind == "one":
        x = x[:1]
    elif kind == "collinear":
        x = np.outer(np.linspace(-5.0, 5.0, n), [1.0, 2.0, -0.5])
    return np.ascontiguousarray(x, np.float32)


EDGE_SCENE = ('[scene]\nframes = 1\nsettle_steps = 2\n[atoms]\nshape = "file"\nfile = "atoms.npy"\n{extra}'
              '[surface]\nparticle_count = 64\n[camera]\nwidth = 32\nheight = 32\n'
              '[effects.constraint]\n[effects.repulsion]\n')


def _edge_files(d, x, extra=""):
    d.mkdir(parents=True, exist_ok=True)
    np.save(d / "atoms.npy", x)
    (d / "edge.toml").write_text(EDGE_SCENE.format(extra=extra))
    return d / "edge.toml"


def _through_pipeline(ctx, path):
    """load_scene + Pipeline + one frame: the state (finite) or SceneError."""
    scene = sc.load_scene(path)
    with Pipeline(ctx, scene) as pipe:
        pipe.settle()
        pipe.frame(render=True)
        st = pipe.state()
    assert all(np.isfinite(st[k]).all() for k in ("position", "atom_positions")), "NaN leaked into a buffer"
    return st


def _through_cli(capsys, path, out):
    rc = cli.main(["run", str(path), "--out", str(out), "--quiet", "--frames", "1"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


@pytest.mark.parametrize("kind,far", [("far", 1e30), ("far", -1e30), ("far", 3e38), ("far", 2.6e7),
                                      ("one_far", -1e30), ("one_far", 1.7e10), ("nan", 0), ("inf", 0),
                                      ("empty", 0)])
def test_refused_atom_sets_name_the_file_and_the_bound(ctx, capsys, tmp_path, kind, far):
    """Atoms the library's hash refuses (cells beyond +-2^24: 2.6e7 at cell
    1.5 is just beyond), non-finite or none: SceneError naming atoms.file,
    the file and the bound before any Python pass reads them (was: a
    ValueError traceback from sizing.field_grid, exit 1, for 1e30); on the
    command line exit code 2 and the same message."""
    path = _edge_files(tmp_path, edge_atoms(kind, far))
    key, bound = REFUSED[kind]
    with pytest.raises(SceneError) as exc:
        _through_pipeline(ctx, path)
    assert exc.value.key == key and bound in str(exc.value) and "atoms.npy" in str(exc.value), exc.value
    if kind in ("far", "one_far"):
        assert f"{np.float32(far):g}" in str(exc.value)
    rc, err = _through_cli(capsys, path, tmp_path / "out")
    assert rc == 2 and key in err and bound in err, err
    assert not (tmp_path / "out" / "stats.json").exists()


@pytest.mark.parametrize("kind", ACCEPTED)
@pytest.mark.parametrize("particle_radius", [None, 0.5])
def test_degenerate_atom_sets_run(ctx, capsys, tmp_path, kind, particle_radius):
    """Degenerate but valid atom sets (all coincident, one atom, collinear,
    spacing 1e-30), with the thesis' sizes or at a particle radius (hash
    sizing and surface seeding from the atoms): the pipeline runs, nothing
    NaN; the command line exits 0."""
    extra = "" if particle_radius is None else f"particle_radius = {particle_radius}\n"
    path = _edge_files(tmp_path, edge_atoms(kind), extra)
    _through_pipeline(ctx, path)
    rc, err = _through_cli(capsys, path, tmp_path / "out")
    assert rc == 0, err


@pytest.mark.parametrize("extra,key,bound", [
    ("particle_radius = 1e-30\n", "atoms.particle_radius", "must be in [0.001, 10000]"),
    ("particle_radius = 1e30\n", "atoms.particle_radius", "must be in [0.001, 10000]"),
    ("[hash]\ncell_size = 0.001\n", "atoms.file", "must be < 16777216"),
])
def test_sizes_beyond_the_library_bounds_are_refused_at_load(capsys, tmp_path, extra, key, bound):
    """A particle radius whose derived sizes leave the library's bounds, and
    a cell so small that the hash would add more than 2^24 elements (what
    sp_hash_build refuses; the hash sizing pass would have allocated them
    first): SceneError at load naming the key and the bound; exit code 2."""
    path = _edge_files(tmp_path, edge_atoms("cloud"), extra if extra.startswith("p") else "")
    if not extra.startswith("p"):
        path.write_text(path.read_text() + extra)
    with pytest.raises(SceneError) as exc:
        sc.load_scene(path)
    assert exc.value.key == key and bound in str(exc.value), exc.value
    rc, err = _through_cli(capsys, path, tmp_path / "out")
    assert rc == 2 and key in err, err


@fuzz
@given(kind=st.sampled_from(sorted(REFUSED) + list(ACCEPTED)), far=st.sampled_from(FAR),
       n=st.integers(2, 60), seed=st.integers(0, 2 ** 16), scale=st.sampled_from([1.0, 1e-30, 1e-3, 1e3]),
       particle_radius=st.sampled_from([None, 0.5, 1e-30, 1e30]), cell=st.sampled_from([None, 1e-3, 0.5, 1e6]))
def test_edge_atom_sets_through_the_pre_passes(ctx, tmp_path_factory, kind, far, n, seed, scale,
                                               particle_radius, cell):
    """Random edge atom sets, scaled, with a particle radius and a cell size
    drawn from the ends of their ranges, through load_scene and a Pipeline
    frame: a finite state or a SceneError naming a scene key and a bound,
    never another exception (a stray atom far from the others once made the
    auto resolution reach GL_MAX_TEXTURE_SIZE and the driver refuse the
    image, GL_OUT_OF_MEMORY: found by this test; the rule now stops at
    sizing.AUTO_MAX_RESOLUTION with a warning)."""
    x = edge_atoms(kind, far, n, seed)
    with np.errstate(over="ignore", invalid="ignore"):
        x = (x.astype(np.float64) * scale).astype(np.float32)
    d = tmp_path_factory.getbasetemp() / "edge_atoms"
    extra = "" if particle_radius is None else f"particle_radius = {particle_radius!r}\n"
    path = _edge_files(d, x, extra)
    if cell is not None:
        path.write_text(path.read_text() + f"[hash]\ncell_size = {cell!r}\n")
    note(path.read_text())
    try:
        _through_pipeline(ctx, path)
    except SceneError as exc:
        assert exc.key and exc.key.split(".")[0] in ("atoms", "hash", "surface", "camera", "effects"), exc
        assert any(w in str(exc) for w in ("must", "no atoms", "not finite", "coincide")), exc
        COUNTS[f"edge.{kind}.rejected"] += 1
        return
    assert kind not in ("nan", "inf", "empty"), kind      # refused whatever the scale and the cell
    COUNTS[f"edge.{kind}.ran"] += 1


def test_a_stray_atom_clamps_the_auto_resolution_with_a_warning(ctx, capsys, tmp_path):
    """One atom 2.6e4 from a small cloud: 2.5 pixels per d across the
    bounding sphere would ask for a GL_MAX_TEXTURE_SIZE position image
    (16384^2 RGBA32F, refused by llvmpipe); the rule stops at
    sizing.AUTO_MAX_RESOLUTION, the run says so naming the key, and the
    command line exits 0."""
    x = edge_atoms("cloud")
    x[len(x) // 2] = (2.6e4, 0.0, 0.0)
    path = _edge_files(tmp_path, x)
    scene = sc.load_scene(path)
    with Pipeline(ctx, scene) as pipe:
        assert pipe.sizes.resolution_clamped and pipe.sizes.resolution == sizing.AUTO_MAX_RESOLUTION
        assert any("effects.repulsion.resolution is clamped" in w for w in pipe.warnings), pipe.warnings
        pipe.settle()
        pipe.frame(render=True)
        assert np.isfinite(pipe.state()["position"]).all()
    rc, err = _through_cli(capsys, path, tmp_path / "out")
    assert rc == 0, err
