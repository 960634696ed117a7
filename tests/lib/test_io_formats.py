"""The atom formats SPH tools write: BGEO, VTU, splashsurf's XYZ,
ids, and files written by other tools, read by ours and checked against
independent readers: splashsurf's own (its `convert` command, run in a child
process because splashsurf sets up its logger once per process), meshio, and
the BGEO reader inside pysplashsurf (from the Blender sequence loader)."""
import gzip
import json
import struct
import sys
import warnings
from pathlib import Path

import meshio
import numpy as np
import pytest

import pysplashsurf.bgeo  # noqa: F401  (registers meshio's "bgeo" format)
from surfpart.io import AtomFileError, SUFFIXES, WRITABLE, read_points, write_bgeo, write_points, write_xyz

from subproc import run

OTHER = Path(__file__).resolve().parents[1] / "data" / "splashsurf"


def _error(path):
    with pytest.raises(AtomFileError) as ei:
        read_points(path)
    assert str(ei.value).startswith(str(path)), ei.value
    return str(ei.value)


def splashsurf_convert(src, dst):
    """splashsurf's reader and writer: `splashsurf convert`."""
    code = ("import sys, pysplashsurf; pysplashsurf.run_splashsurf(['splashsurf', 'convert', '--particles', "
            "sys.argv[1], '-o', sys.argv[2], '--overwrite', '-q'])")
    r = run([sys.executable, "-c", code, str(src), str(dst)], timeout=120)
    assert r.returncode == 0, r.stderr
    return dst


def splashsurf_positions(src, tmp_path):
    out = splashsurf_convert(src, tmp_path / (Path(src).stem + "_ss.json"))
    return np.array(json.loads(out.read_text()), np.float32).reshape(-1, 3)


def _cloud(n=57, seed=3):
    rng = np.random.default_rng(seed)
    return ((rng.normal(size=(n, 3)) * 4).astype(np.float32), rng.normal(size=(n, 3)).astype(np.float32),
            rng.permutation(10 * n)[:n])


# ---------------------------------------------------------------- other tools' files

def test_bgeo_from_splishsplash_matches_splashsurf_and_pysplashsurf(tmp_path):
    f = OTHER / "ParticleData_Fluid_50.bgeo"
    d = read_points(f)
    assert d["positions"].shape == (4732, 3)
    np.testing.assert_array_equal(d["positions"], splashsurf_positions(f, tmp_path))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = meshio.read(f, file_format="bgeo")           # pysplashsurf's reader
    np.testing.assert_array_equal(d["positions"], m.points.astype(np.float32))
    np.testing.assert_array_equal(d["velocities"], m.point_data["velocity"].astype(np.float32))
    np.testing.assert_array_equal(d["ids"], m.point_data["id"].astype(np.int64))


def test_vtk_from_splishsplash_matches_meshio_and_splashsurf(tmp_path):
    f = OTHER / "ParticleData_Fluid_5.vtk"
    d = read_points(f)
    m = meshio.vtk.read(f)
    np.testing.assert_array_equal(d["positions"], m.points.astype(np.float32))
    np.testing.assert_array_equal(d["velocities"], m.point_data["velocity"].astype(np.float32))
    np.testing.assert_array_equal(d["ids"], m.point_data["id"].ravel().astype(np.int64))
    np.testing.assert_array_equal(d["positions"], splashsurf_positions(f, tmp_path))


def test_two_frames_of_one_simulation_share_ids():
    """Frames 5 (VTK) and 50 (BGEO) of the same SPlisHSPlasH run: the same
    4732 ids, and the atoms have moved."""
    a, b = read_points(OTHER / "ParticleData_Fluid_5.vtk"), read_points(OTHER / "ParticleData_Fluid_50.bgeo")
    assert sorted(a["ids"]) == sorted(b["ids"]) == list(range(4732))
    ia, ib = np.argsort(a["ids"]), np.argsort(b["ids"])
    moved = np.linalg.norm(a["positions"][ia] - b["positions"][ib], axis=1)
    assert np.median(moved) > 0.01


def test_vtk51_with_blank_lines_that_meshio_cannot_read(tmp_path):
    """ParaView's VTK 5.1 layout (blank lines between sections): ours reads
    it as splashsurf does; meshio 5.3.5 fails on it (why vtk_legacy keeps
    its own parser)."""
    f = OTHER / "cube_8_particles.vtk"
    d = read_points(f)
    np.testing.assert_array_equal(d["positions"], splashsurf_positions(f, tmp_path))
    with pytest.raises(AssertionError):
        meshio.vtk.read(f)


def test_vtu_matches_splashsurf(tmp_path):
    """The base64 VTU as splashsurf reads it; the raw-appended, zlib-compressed
    VTU of the same 250 particles (which splashsurf cannot read) the same."""
    enc, raw = OTHER / "fluid_encoded_250_particles.vtu", OTHER / "fluid_250_particles.vtu"
    d = read_points(enc)
    assert d["positions"].shape == (250, 3) and d["velocities"].shape == (250, 3)
    assert sorted(d["ids"]) == list(range(1, 251))                 # its "index" array
    np.testing.assert_array_equal(d["positions"], splashsurf_positions(enc, tmp_path))
    r = read_points(raw)
    for k in ("positions", "velocities", "ids"):
        np.testing.assert_array_equal(r[k], d[k])


def test_our_bgeo_read_by_splashsurf_and_pysplashsurf(tmp_path):
    x, v, ids = _cloud()
    p = tmp_path / "ours.bgeo"
    write_bgeo(p, x, v, ids)
    np.testing.assert_array_equal(splashsurf_positions(p, tmp_path), x)
    m = meshio.read(p, file_format="bgeo")
    np.testing.assert_array_equal(m.points, x)
    np.testing.assert_array_equal(m.point_data["v"], v)
    np.testing.assert_array_equal(m.point_data["id"], ids)
    # and splashsurf's own BGEO writer, read back by ours
    q = splashsurf_convert(p, tmp_path / "theirs.bgeo")
    np.testing.assert_array_equal(read_points(q)["positions"], x)


def test_our_xyz_read_by_splashsurf(tmp_path):
    x, _, _ = _cloud()
    p = tmp_path / "a.xyz"
    write_xyz(p, x)
    np.testing.assert_array_equal(splashsurf_positions(p, tmp_path), x)
    np.testing.assert_array_equal(read_points(p)["positions"], x)


# ---------------------------------------------------------------- round trips with ids

@pytest.mark.parametrize("ext", WRITABLE)
@pytest.mark.parametrize("binary", [True, False])
def test_round_trip_with_ids(tmp_path, ext, binary):
    x, v, ids = _cloud()
    p = tmp_path / f"a{ext}"
    write_points(p, x, v, ids, binary=binary)
    d = read_points(p)
    assert d["positions"].tobytes() == x.tobytes()
    if ext == ".xyz":
        assert d["velocities"] is None and d["ids"] is None
    else:
        assert d["velocities"].tobytes() == v.tobytes()
        np.testing.assert_array_equal(d["ids"], ids)
        assert d["ids"].dtype == np.int64


def test_every_suffix_is_read():
    assert set(WRITABLE) <= set(SUFFIXES) and {".vtu", ".bgeo", ".xyz"} <= set(SUFFIXES)


def test_uncompressed_bgeo(tmp_path):
    x, v, ids = _cloud(5)
    p = tmp_path / "a.bgeo"
    write_bgeo(p, x, v, ids, compress=False)
    assert p.read_bytes()[:5] == b"BgeoV"
    np.testing.assert_array_equal(read_points(p)["positions"], x)


# ---------------------------------------------------------------- malformed

def _bgeo_bytes(x, v=None, ids=None):
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "a.bgeo"
        write_bgeo(p, x, v, ids, compress=False)
        return p.read_bytes()


def test_bgeo_malformed(tmp_path):
    x, v, ids = _cloud(10)
    good = _bgeo_bytes(x, v, ids)
    p = tmp_path / "bad.bgeo"
    cases = {
        b"Bgeo" + b"V" + struct.pack(">i", 4) + good[9:]: "BGEO version 4",
        b"\x7fNSJ" + good[4:]: "new-style (JSON) BGEO",
        b"PLY1" + good[4:]: "not a BGEO file",
        good[:40]: "truncated",
        good[:-60]: "header says 10 points, file holds 8",
        good[:-2] + good[-34:-2] + b"\x00\xff": "count mismatch: header says 10 points, file holds 11",
        good[:-2]: "does not end with 0x00 0xff",
        gzip.compress(good)[:-30]: "gzip",
    }
    for data, expected in cases.items():
        p.write_bytes(data)
        assert expected in _error(p), expected
    # an attribute of an unknown type
    bad = bytearray(good)
    i = good.index(b"\x00\x01v") + 3 + 2          # after the name: u16 size, then the i32 type
    bad[i:i + 4] = struct.pack(">i", 9)
    p.write_bytes(bytes(bad))
    assert "has type 9" in _error(p)
    # a non-finite position
    nan = x.copy()
    nan[3, 1] = np.nan
    p.write_bytes(_bgeo_bytes(nan))
    assert "position 3" in _error(p) and "not finite" in _error(p)


def test_xyz_partial_triplet(tmp_path):
    p = tmp_path / "a.xyz"
    p.write_bytes(np.zeros(7, "<f4").tobytes())
    assert "2 points and 4 bytes of a partial one" in _error(p)


@pytest.mark.parametrize("ids, expected", [
    (np.array([0, 1, 2, 1, 4]), "atoms 1 and 3 both have id 1"),
    (np.array([0.0, 1.5, 2, 3, 4]), "id 1 = 1.5"),
    (np.array([0, -1, 2, 3, 4]), "id 1 = -1"),
    (np.arange(4), "ids have shape (4,), expected (5,)"),
])
def test_bad_ids(tmp_path, ids, expected):
    p = tmp_path / "a.npz"
    np.savez(p, positions=np.zeros((5, 3), np.float32), ids=ids)
    assert expected in _error(p)


def test_vtu_malformed(tmp_path):
    good = (OTHER / "fluid_encoded_250_particles.vtu").read_bytes()
    p = tmp_path / "bad.vtu"
    for data in (good[:len(good) // 2], b"<VTKFile>", good.replace(b"NumberOfPoints=\"250\"", b"NumberOfPoints=\"9\""),
                 b""):
        p.write_bytes(data)
        assert "VTU" in _error(p)
