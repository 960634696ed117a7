"""surfpart.io: the atom-file readers and writers (no GL)."""
import os
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from surfpart.io import AtomFileError, read_points, write_ply, write_vtk

DATA = Path(__file__).resolve().parents[1] / "data"
X5 = np.load(DATA / "expected_positions.npy")
V5 = np.load(DATA / "expected_velocities.npy")

WRITERS = [
    pytest.param(write_ply, True, ".ply", id="ply-binary"),
    pytest.param(write_ply, False, ".ply", id="ply-ascii"),
    pytest.param(write_vtk, True, ".vtk", id="vtk-binary"),
    pytest.param(write_vtk, False, ".vtk", id="vtk-ascii"),
]


def _points(n=37, seed=0):
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=(n, 3)) * 50).astype(np.float32)
    v = rng.normal(size=(n, 3)).astype(np.float32)
    return x, v


def _error(path):
    with pytest.raises(AtomFileError) as ei:
        read_points(path)
    msg = str(ei.value)
    assert msg.startswith(str(path)), msg
    return msg


# ---------------------------------------------------------------- round trips

@pytest.mark.parametrize("writer, binary, ext", WRITERS)
@pytest.mark.parametrize("with_v", [False, True])
def test_round_trip(tmp_path, writer, binary, ext, with_v):
    x, v = _points()
    p = tmp_path / f"a{ext}"
    writer(p, x, v if with_v else None, binary=binary)
    d = read_points(p)
    assert d["positions"].dtype == np.float32 and d["positions"].shape == x.shape
    np.testing.assert_array_equal(d["positions"], x)
    if with_v:
        np.testing.assert_array_equal(d["velocities"], v)
        assert d["velocities"].dtype == np.float32
    else:
        assert d["velocities"] is None


def test_ply_default_is_binary_vtk_default_is_ascii(tmp_path):
    x, _ = _points(4)
    write_ply(tmp_path / "a.ply", x)
    write_vtk(tmp_path / "a.vtk", x)
    assert b"format binary_little_endian 1.0" in (tmp_path / "a.ply").read_bytes()[:200]
    assert (tmp_path / "a.vtk").read_bytes().split(b"\n")[2] == b"ASCII"


def test_vtk_binary_is_big_endian(tmp_path):
    x = np.array([[1.0, 2.0, 3.0]], np.float32)
    write_vtk(tmp_path / "a.vtk", x, binary=True)
    data = (tmp_path / "a.vtk").read_bytes()
    i = data.index(b"POINTS 1 float\n") + len(b"POINTS 1 float\n")
    assert struct.unpack(">3f", data[i:i + 12]) == (1.0, 2.0, 3.0)


def test_npy(tmp_path):
    x, _ = _points()
    np.save(tmp_path / "a.npy", x)
    np.testing.assert_array_equal(read_points(tmp_path / "a.npy")["positions"], x)
    # (N, >= 3): the first three columns; float64 converted
    wide = np.hstack([x.astype(np.float64), np.ones((len(x), 4))])
    np.save(tmp_path / "b.npy", wide)
    d = read_points(tmp_path / "b.npy")
    np.testing.assert_array_equal(d["positions"], x)
    assert d["velocities"] is None


@pytest.mark.parametrize("pkey, vkey", [("positions", "velocities"), ("x", "v"), ("pos", "vel")])
def test_npz_named(tmp_path, pkey, vkey):
    x, v = _points()
    np.savez(tmp_path / "a.npz", **{"other": np.zeros((2, 3)), pkey: x, vkey: v})
    d = read_points(tmp_path / "a.npz")
    np.testing.assert_array_equal(d["positions"], x)
    np.testing.assert_array_equal(d["velocities"], v)


def test_npz_first_n3_array(tmp_path):
    x, _ = _points()
    np.savez(tmp_path / "a.npz", meta=np.arange(4), stuff=x, more=x + 1)
    d = read_points(tmp_path / "a.npz")
    np.testing.assert_array_equal(d["positions"], x)
    assert d["velocities"] is None


def test_empty_point_set_round_trips(tmp_path):
    x = np.zeros((0, 3), np.float32)
    for w, b, ext in [(write_ply, True, ".ply"), (write_ply, False, ".ply"),
                      (write_vtk, True, ".vtk"), (write_vtk, False, ".vtk")]:
        p = tmp_path / f"e{int(b)}{ext}"
        w(p, x, binary=b)
        assert read_points(p)["positions"].shape == (0, 3)


finite32 = hnp.arrays(np.float32, st.tuples(st.integers(1, 40), st.just(3)),
                      elements=st.floats(width=32, allow_nan=False, allow_infinity=False))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=finite32, data=st.data())
def test_hypothesis_round_trip_exact(tmp_path, x, data):
    v = data.draw(st.none() | hnp.arrays(np.float32, x.shape, elements=st.floats(
        width=32, allow_nan=False, allow_infinity=False)))
    for i, (writer, binary, ext) in enumerate([(write_ply, True, ".ply"), (write_ply, False, ".ply"),
                                               (write_vtk, True, ".vtk"), (write_vtk, False, ".vtk")]):
        p = tmp_path / f"h{i}{ext}"
        writer(p, x, v, binary=binary)
        d = read_points(p)
        # bit-exact, signed zeros included
        assert d["positions"].tobytes() == x.tobytes(), (writer.__name__, binary)
        if v is None:
            assert d["velocities"] is None
        else:
            assert d["velocities"].tobytes() == v.tobytes()
    np.save(tmp_path / "h.npy", x)
    assert read_points(tmp_path / "h.npy")["positions"].tobytes() == x.tobytes()
    np.savez(tmp_path / "h.npz", positions=x, **({} if v is None else {"velocities": v}))
    assert read_points(tmp_path / "h.npz")["positions"].tobytes() == x.tobytes()


# ---------------------------------------------------------------- other writers' files

def assert_five_points(d):
    """The five points (and velocities) every file in tests/data holds."""
    np.testing.assert_array_equal(d["positions"], X5)
    np.testing.assert_array_equal(d["velocities"], V5)


def test_ply_ascii_with_extra_properties_and_faces():
    assert_five_points(read_points(DATA / "mesh_ascii.ply"))


def test_ply_binary_big_endian_list_element_before_vertices():
    # a 'camera' element with a list property precedes the vertices (skipped
    # record by record), x y z are doubles, velocity_x.. names, faces after
    assert_five_points(read_points(DATA / "mesh_binary_be.ply"))


def test_ply_any_scalar_type(tmp_path):
    for ty, code in [("char", "b"), ("uchar", "B"), ("short", "h"), ("ushort", "H"), ("int", "i"),
                     ("uint", "I"), ("float", "f"), ("double", "d"), ("int16", "h"), ("float64", "d")]:
        hdr = (f"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty {ty} x\n"
               f"property {ty} y\nproperty {ty} z\nend_header\n").encode()
        p = tmp_path / f"{ty}.ply"
        p.write_bytes(hdr + struct.pack("<6" + code, 1, 2, 3, 4, 5, 6))
        np.testing.assert_array_equal(read_points(p)["positions"], [[1, 2, 3], [4, 5, 6]])


def test_vtk_splishsplash_field_data_binary():
    assert_five_points(read_points(DATA / "splishsplash_field.vtk"))


def test_vtk_polydata_ascii_double_scalars_normals_vectors():
    assert_five_points(read_points(DATA / "polydata_ascii.vtk"))     # VECTORS named "v", not the NORMALS


def test_vtk_51_offsets_connectivity():
    d = read_points(DATA / "vtk51_ascii.vtk")
    np.testing.assert_array_equal(d["positions"], X5)
    assert d["velocities"] is None


def test_crlf_files(tmp_path):
    x, v = _points(6)
    for w, ext in [(write_ply, ".ply"), (write_vtk, ".vtk")]:
        p = tmp_path / f"a{ext}"
        w(p, x, v, binary=False)
        q = tmp_path / f"crlf{ext}"
        q.write_bytes(p.read_bytes().replace(b"\n", b"\r\n"))
        d = read_points(q)
        np.testing.assert_array_equal(d["positions"], x)
        np.testing.assert_array_equal(d["velocities"], v)


# ---------------------------------------------------------------- malformed files

def test_ply_truncated_binary(tmp_path):
    x, _ = _points(10)
    p = tmp_path / "a.ply"
    write_ply(p, x)
    q = tmp_path / "t.ply"
    q.write_bytes(p.read_bytes()[:-3 * 12])        # 3 of 10 vertices cut off
    msg = _error(q)
    assert "truncated" in msg and "header says 10 vertices, file holds 7" in msg


def _edited(tmp_path, write, x, edit, name, **kw):
    """A file `write` makes of the points x, with edit(bytes) applied, as
    tmp_path / name."""
    p = tmp_path / ("orig" + Path(name).suffix)
    write(p, x, **kw)
    q = tmp_path / name
    q.write_bytes(edit(p.read_bytes()))
    return q


def test_ply_truncated_mid_record(tmp_path):
    x, _ = _points(10)
    q = _edited(tmp_path, write_ply, x, lambda b: b[:-5], "t.ply")
    assert "header says 10 vertices, file holds 9 and 7 bytes of a partial one" in _error(q)


@pytest.mark.parametrize("binary", [False, True])
def test_ply_count_mismatch(tmp_path, binary):
    x, _ = _points(57)
    big = _edited(tmp_path, write_ply, x, lambda b: b.replace(b"element vertex 57", b"element vertex 100"),
                  "big.ply", binary=binary)
    assert "header says 100 vertices, file holds 57" in _error(big)
    small = _edited(tmp_path, write_ply, x, lambda b: b.replace(b"element vertex 57", b"element vertex 40"),
                    "small.ply", binary=binary)
    msg = _error(small)
    assert "count mismatch" in msg and "header says 40 vertices, file holds 57" in msg


@pytest.mark.parametrize("text, expected", [
    (b"plx\nformat ascii 1.0\nend_header\n", "does not start with 'ply'"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no 'end_header'"),
    (b"ply\nformat text 1.0\nelement vertex 0\nend_header\n", "format 'text 1.0'"),
    (b"ply\nelement vertex 0\nend_header\n", "no 'format' line"),
    (b"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no 'vertex' element"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
     "no property 'z'"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n", "unknown property type"),
    (b"ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", "not a non-negative integer"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
     b"property float vx\nend_header\n1 2 3 4\n", "not all of"),
    (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
     b"end_header\n1 2 3\n4 five 6\n", "'five', which is not a number"),
    (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
     b"end_header\n1 2 3\n4 nan 6\n", "position 1 = [4.0, nan, 6.0] is not finite"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\n"
     b"end_header\n1 2 1e300\n", "is not finite"),
])
def test_ply_malformed(tmp_path, text, expected):
    p = tmp_path / "bad.ply"
    p.write_bytes(text)
    assert expected in _error(p)


def test_vtk_bad_header(tmp_path):
    p = tmp_path / "bad.vtk"
    p.write_text("# vtk DataFile Versoin 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n")
    assert "not a legacy VTK file" in _error(p)
    p.write_text("# vtk DataFile Version 3.0\nx\nUTF8\nDATASET POLYDATA\nPOINTS 0 float\n")
    assert "expected ASCII or BINARY" in _error(p)
    p.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\n")
    assert "only UNSTRUCTURED_GRID and POLYDATA" in _error(p)
    p.write_text("# vtk DataFile Version 3.0\nx\n")
    assert "fewer than 4 lines" in _error(p)
    p.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\n")
    assert "no POINTS" in _error(p)


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_short_points(tmp_path, binary):
    x, v = _points(7)
    def points(n, rest=True):
        """POINTS n in the header; rest False: the points and nothing after."""
        def edit(b):
            b = b.replace(b"POINTS 7 float", b"POINTS %d float" % n)
            return b if rest else b.split(b"CELLS")[0]
        return edit

    q = _edited(tmp_path, write_vtk, x, points(10, rest=False), "short.vtk", binary=binary)
    assert "truncated: POINTS 10 float: header says 10 points, file holds 7" in _error(q)
    # a count larger than the data, with more sections after it
    msg = _error(_edited(tmp_path, write_vtk, x, points(10), "more.vtk", binary=binary))
    assert "POINTS 10 float" in msg and ("truncated" in msg or "count mismatch" in msg)
    # a count smaller than the data
    s = _edited(tmp_path, write_vtk, x, points(5), "less.vtk", binary=binary)
    assert "count mismatch: POINTS 5 float" in _error(s)


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_point_data_mismatch(tmp_path, binary):
    x, v = _points(7)
    p = tmp_path / "a.vtk"
    write_vtk(p, x, v, binary=binary)
    p.write_bytes(p.read_bytes().replace(b"POINT_DATA 7", b"POINT_DATA 6"))
    assert "count mismatch: POINT_DATA 6, POINTS 7" in _error(p)


def test_vtk_nan(tmp_path):
    p = tmp_path / "nan.vtk"
    p.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n"
                 "0 0 0\n1 nan 2\n")
    assert "position 1 = [1.0, nan, 2.0] is not finite" in _error(p)
    p.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 0\n"
                 "POINT_DATA 1\nVECTORS velocity float\ninf 0 0\n")
    assert "velocity 0 = [inf, 0.0, 0.0] is not finite" in _error(p)


def test_vtk_velocity_field_wrong_components(tmp_path):
    p = tmp_path / "f.vtk"
    p.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 1 float\n0 0 0\n"
                 "POINT_DATA 1\nFIELD FieldData 1\nvelocity 2 1 float\n1 2\n")
    assert "velocity has 2 components" in _error(p)


def test_npy_malformed(tmp_path):
    p = tmp_path / "a.npy"
    np.save(p, np.zeros((4, 2)))
    assert "shape (4, 2)" in _error(p)
    np.save(p, np.zeros(6))
    assert "shape (6,)" in _error(p)
    np.save(p, np.array([[0, 0, 0], [1, np.inf, 0]], np.float64))
    assert "position 1" in _error(p) and "not finite" in _error(p)
    np.save(p, np.zeros((2, 3), np.complex64))
    assert "real number type" in _error(p)
    np.save(p, np.array([[None, 1, 2]], dtype=object), allow_pickle=True)
    assert "not a readable .npy" in _error(p)
    good = tmp_path / "g.npy"
    np.save(good, np.zeros((100, 3)))
    t = tmp_path / "t.npy"
    t.write_bytes(good.read_bytes()[:-40])
    _error(t)


def test_npz_malformed(tmp_path):
    p = tmp_path / "a.npz"
    np.savez(p, a=np.zeros(4), b=np.zeros((3, 2)))
    assert "no positions" in _error(p)
    np.savez(p, positions=np.zeros((3, 3)), velocities=np.zeros((2, 3)))
    assert "shape (2, 3)" in _error(p)
    np.savez(p, positions=np.zeros((3, 4)))
    assert "shape (3, 4)" in _error(p)
    p.write_bytes(b"PK\x03\x04garbage")
    _error(p)


def test_missing_file_and_unknown_extension(tmp_path):
    assert "no such file" in _error(tmp_path / "nope.ply")
    p = tmp_path / "a.txt"
    p.write_text("0 0 0\n")
    assert "unknown extension '.txt'" in _error(p)


def test_atom_file_error_is_value_error():
    assert issubclass(AtomFileError, ValueError)
    e = AtomFileError("f.ply", "bad")
    assert str(e) == "f.ply: bad" and e.path == "f.ply" and e.problem == "bad"


def test_writers_reject_wrong_shapes(tmp_path):
    with pytest.raises(ValueError):
        write_ply(tmp_path / "a.ply", np.zeros((3, 2)))
    with pytest.raises(ValueError):
        write_vtk(tmp_path / "a.vtk", np.zeros((3, 3)), np.zeros((2, 3)))
    assert not os.path.exists(tmp_path / "a.ply")
