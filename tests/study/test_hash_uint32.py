"""The uint32 option of Eq 53 (sp_hash_function UINT32, DEVIATIONS
N-HASH-UINT): a modern alternative beside the thesis' float-only hash, for
measuring what the Shader Model 3.0 arithmetic costs (bench accuracy).

Held against independent references:
- C (sp_hash_buckets) against NumPy int64 arithmetic reduced mod 2^32
  (hash_grid.hash_from_cells_uint32), over the whole range of cells the
  build accepts (|B| < 2^24) and beyond it (clamped);
- the GPU (glsl/hash.glsl compiled with SP_HASH_FUNCTION 1) against C,
  bit for bit, cells and points;
- the built table against a brute force over the atoms' cells: a query
  returns exactly the (atom, cell) elements whose cell hashes to the
  queried bucket;
- the default stays the float hash: no integer operation is compiled into
  the constraint shader unless asked for.
The surface step with the uint32 hash is held to the float64 reference in
tests/study/test_surface.py (test_one_step_matches_float64_reference).
"""
import numpy as np
import pytest

from surfpart_study.reference import hash as hr
from surfpart import errors
from surfpart import spatial_hash as hg
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
from test_hash_gpu import _run

LIM = 1 << 24
HASH_SIZES = [1, 689, 6067, 99817, 16777213]


def _f32_cells(points, cell, offset):
    """Eq 52 in IEEE float32, one rounding per operation (as csrc/hash.c)."""
    p = np.asarray(points, np.float32)
    return np.floor((p + np.float32(offset)) / np.float32(cell))


def _random_cells(rng, n, top=LIM - 1):
    """Integer cells of both signs over [-top, top], log-uniform magnitudes
    (small cells and the extremes both drawn), plus the corners."""
    mag = np.floor(np.exp(rng.uniform(0, np.log(top + 1), (n, 3)))) - 1
    c = mag * rng.choice([-1.0, 1.0], (n, 3))
    corners = np.array([[sx * top, sy * top, sz * top] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)], np.float64)
    return np.concatenate([c, corners, np.zeros((1, 3))]).astype(np.float32)


@pytest.mark.parametrize("h", HASH_SIZES)
def test_cells_equal_the_int64_reference(h):
    """sp_hash_buckets with UINT32 on integer cells (cell size 1, offset 0:
    Eq 52 returns the cell itself) equals the int64 reference everywhere
    the build accepts cells, both signs."""
    rng = np.random.default_rng(h)
    cells = _random_cells(rng, 50000)
    got = hg.hash_buckets(cells, 1.0, 0.0, h, "uint32")
    ref = hr.hash_from_cells_uint32(cells, h)
    assert np.array_equal(got.astype(np.int64), ref)
    assert got.min() >= 0 and got.max() <= h - 1


def test_cells_beyond_the_build_range_are_clamped():
    """Cells beyond +-2^24 (a query far outside the atoms; the build refuses
    such atoms) hash as the clamped cell: defined, in range, equal to the
    reference. (Infinite points are refused by name.)"""
    big = np.array([[1e30, -1e30, 3.0], [3e38, -3e38, 0.0], [2.0 ** 25, 5.0, -2.0 ** 25],
                    [LIM, -LIM, LIM]], np.float32)
    with pytest.raises(errors.InvalidArgumentError, match=r"points\[0\] = \(inf"):
        hg.hash_buckets(np.array([[np.inf, 0, 0]], np.float32), 1.0, 0.0, 689, "uint32")
    clamped = np.clip(big.astype(np.float64), -LIM, LIM)
    for h in HASH_SIZES:
        got = hg.hash_buckets(big, 1.0, 0.0, h, "uint32")
        assert np.array_equal(got.astype(np.int64), hr.hash_from_cells_uint32(clamped, h))
        assert np.array_equal(got, hg.hash_buckets(clamped.astype(np.float32), 1.0, 0.0, h, "uint32"))


@pytest.mark.parametrize("cell,offset", [(1.5, 0.0), (0.3, 0.37), (6.0, -1234.5)])
def test_points_equal_the_reference(cell, offset):
    """Points: Eq 52 in float32 (the same as the float hash), then the
    uint32 Eq 53 of the reference."""
    rng = np.random.default_rng(7)
    p = rng.uniform(-5000, 5000, (40000, 3)).astype(np.float32)
    for h in (689, 6067):
        got = hg.hash_buckets(p, cell, offset, h, "uint32")
        ref = hr.hash_from_cells_uint32(_f32_cells(p, cell, offset), h)
        assert np.array_equal(got.astype(np.int64), ref)


def test_float_function_is_hash_indices():
    """sp_hash_buckets with FLOAT is sp_hash_indices (one code path), and
    the two functions are different hashes: most buckets differ."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-300, 300, (20000, 3)).astype(np.float32)
    f = hg.hash_buckets(p, 1.5, 0.2, 6067, "float")
    assert np.array_equal(f, hg.hash_indices(p, 1.5, 0.2, 6067))
    u = hg.hash_buckets(p, 1.5, 0.2, 6067, "uint32")
    assert np.mean(f != u) > 0.5


def test_bad_hash_function_is_named():
    with pytest.raises(errors.InvalidArgumentError, match="hash_function = 'int64'"):
        SpatialHash(hash_function="int64")
    with pytest.raises(errors.InvalidArgumentError, match="hash_function = 'int64'"):
        hg.hash_buckets(np.zeros((1, 3)), 1.5, 0.0, 6067, "int64")
    # the C bound, below the Python names
    import ctypes as C
    from surfpart import _lib
    d = _lib.HashDesc()
    d.hash_function = 7
    h = C.c_void_p()
    with pytest.raises(errors.InvalidArgumentError, match=r"hash_function = 7: must be 0 \(FLOAT\) or 1"):
        _lib.call("sp_hash_create", C.byref(d), C.byref(h))
    out = np.zeros(1, np.float32)
    with pytest.raises(errors.InvalidArgumentError, match="hash_function = 7"):
        _lib.call("sp_hash_buckets", C.byref(d), _lib.fptr(np.zeros((1, 3), np.float32)), 1,
                  _lib.fptr(out))


@pytest.mark.parametrize("method,cell", [("A", 1.5), ("A_culled", 1.0), ("B", 6.0)])
def test_query_is_the_brute_force_bucket(method, cell):
    """The table built with UINT32: a query returns, as a multiset, the
    atoms of the elements (atom, cell it was added for) whose cell hashes to
    the queried buckets. Elements are enumerated by brute force (every cell
    of every atom's box, culled by the exact sphere-box distance for
    A_culled), hashed by the int64 reference."""
    rng = np.random.default_rng(11)
    atoms = rng.uniform(-20, 20, (150, 3)).astype(np.float32)
    r, h = 3.0, 97          # a small table: many collisions
    elems = []              # (atom, bucket)
    for i, a in enumerate(atoms):
        if method == "B":
            cs = [_f32_cells(a[None], cell, 0.0)[0]]
        else:
            lo = _f32_cells((a - np.float32(r))[None], cell, 0.0)[0]
            hi = _f32_cells((a + np.float32(r))[None], cell, 0.0)[0]
            cs = [np.array([x, y, z], np.float32) for z in np.arange(lo[2], hi[2] + 1)
                  for y in np.arange(lo[1], hi[1] + 1) for x in np.arange(lo[0], hi[0] + 1)]
            if method == "A_culled":
                def touches(b):
                    lo_b, hi_b = b * cell, (b + 1) * cell
                    e = np.maximum(np.maximum(lo_b - a, a - hi_b), 0.0)
                    return np.dot(e, e) <= r * r
                cs = [b for b in cs if touches(b.astype(np.float64))]
        for b in cs:
            elems.append((i, int(hr.hash_from_cells_uint32(np.array([b]), h)[0])))
    elems = np.array(elems)
    with SpatialHash(method=method, hash_size=h, cell_size=cell, radius=r,
                     hash_function="uint32") as sh:
        st = sh.build(atoms)
        if method != "A_culled":      # culling keeps cells within a tolerance beyond r
            assert st["added_elements"] == len(elems)
        for p in rng.uniform(-22, 22, (60, 3)).astype(np.float32):
            if method == "B":
                qs = [p + np.float32(r) * np.array([sx, sy, sz], np.float32)
                      for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
            else:
                qs = [p]
            buckets = hr.hash_from_cells_uint32(_f32_cells(np.array(qs), cell, 0.0), h)
            want = np.concatenate([elems[elems[:, 1] == b, 0] for b in buckets])
            got = sh.query(p)
            if method == "A_culled":  # the brute force's tolerance is tighter: a subset
                assert set(want) <= set(got.tolist())
            else:
                assert sorted(got.tolist()) == sorted(want.tolist())


# ---------------------------------------------------------------- GPU


def _gpu(ctx, data, mode, cell=1.0, offset=0.0, h=6067):
    """glsl/test_hash.frag compiled with SP_HASH_FUNCTION 1."""
    return _run(ctx, data, mode, cell, offset, h, defines={"SP_HASH_FUNCTION": 1})


@pytest.mark.parametrize("h", HASH_SIZES)
def test_gpu_cells_bit_exact(ctx, h):
    """glsl/hash.glsl's uint32 Eq 53 equals C on every integer cell of the
    build's range and on clamped ones beyond (no contract: integer
    arithmetic is exact)."""
    rng = np.random.default_rng(100 + h)
    cells = np.concatenate([_random_cells(rng, 30000),
                            np.array([[1e30, -1e30, 3.0], [2.0 ** 25, 5.0, -2.0 ** 25]], np.float32)])
    g = _gpu(ctx, cells, 1, h=h)
    c = hg.hash_buckets(cells, 1.0, 0.0, h, "uint32")
    assert np.array_equal(g[:, 0], c), f"{np.count_nonzero(g[:, 0] != c)} cells differ"


@pytest.mark.parametrize("cell,offset", [(1.5, 0.0), (0.75, 0.37), (6.0, -1234.5)])
def test_gpu_points_match_off_faces(ctx, cell, offset):
    """Points: equal to C wherever the GPU's Eq 52 found the same cell (it
    is the float Eq 52 of N-HASH-GPU; the parts near faces are that
    module's measurement), which is all but a few near faces."""
    rng = np.random.default_rng(5)
    p = rng.uniform(-3000, 3000, (30000, 3)).astype(np.float32)
    g = _gpu(ctx, p, 0, cell, offset, 6067)
    same_cell = (g[:, 1:4] == _f32_cells(p, cell, offset)).all(1)
    assert same_cell.mean() > 0.999
    c = hg.hash_buckets(p, cell, offset, 6067, "uint32")
    assert np.array_equal(g[same_cell, 0], c[same_cell])


def test_default_shader_has_no_integer_hash(ctx):
    """Legacy-faithful by default: the float Eq 53 is what the constraint
    shader computes unless the surface asks for UINT32 (the defines name the
    function), and a hash of the other function is refused by name."""
    atoms = np.array([[0, 0, 0], [1.0, 0, 0]], np.float32)
    with SpatialHash(hash_function="uint32") as hu, SpatialHash() as hf:
        hu.build(atoms)
        hf.build(atoms)
        s = Surface(ctx, particle_count=16)
        assert s.desc["hash_function"] == 0
        with pytest.raises(errors.InvalidArgumentError,
                           match="hash hash_function = 1, but the surface was created for hash_function = 0"):
            s.set_hash(hu)
        s.set_hash(hf)
        su = Surface(ctx, particle_count=16, hash_function="uint32")
        with pytest.raises(errors.InvalidArgumentError, match="hash_function = 0, but .* hash_function = 1"):
            su.set_hash(hf)
        su.set_hash(hu)
        s.release()
        su.release()
