"""The spatial hash (csrc/hash.c, harness/surfpart/spatial_hash.py, glsl/hash.glsl)
against exact integer references of thesis 3.6.2-3.6.3."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from surfpart_study.reference import hash as hr
from surfpart import atoms
from surfpart import errors
from surfpart import spatial_hash as hg
from surfpart.spatial_hash import SpatialHash

ROOT = Path(__file__).resolve().parents[2]
P = np.array([hg.P1, hg.P2, hg.P3], dtype=np.int64)
TWO24 = 1 << 24
HASH_SIZES = [1, 2, 689, 1019, 6067, 99817, 1 << 20, 12345677]


def in_contract(cells, h):
    return hr.exact_range_margin(cells, h) <= TWO24


def points_in_cells(cells, cell, offset, rng):
    """Points strictly inside the given cells, away from every face (a
    fraction 0.05-0.95 of the cell), as float32."""
    u = rng.uniform(0.05, 0.95, size=cells.shape)
    p = ((cells + u) * np.float64(np.float32(cell)) - np.float64(np.float32(offset)))
    return p.astype(np.float32)


# ---------------------------------------------------------------- Eq 52-53


@pytest.mark.parametrize("h", HASH_SIZES)
@pytest.mark.parametrize("cell,offset", [(1.5, 0.0), (0.75, 0.3), (6.0, -2.5), (0.1, 7.0)])
def test_float_hash_equals_exact_in_range(h, cell, offset):
    """Eq 52-53 in float (sp_hash_indices) equal the exact integer
    computation (Python-int / int64 sum and mathematical mod, floor in
    float64) for every cell inside the contract |Bx| p1 + |By| p2 + |Bz| p3
    + h <= 2^24, with negative coordinates, points near the origin and
    points at the edge of the range."""
    rng = np.random.default_rng(h % 1000 + int(cell * 10))
    lim = (TWO24 - h) // int(P.sum())  # |B| per axis that always stays in range
    cells = np.concatenate([
        rng.integers(-lim, lim + 1, size=(20000, 3)),
        rng.integers(-3, 4, size=(2000, 3)),
        rng.integers(-1600, 1600, size=(40000, 3)),   # partly beyond the range
    ])
    cells = cells[in_contract(cells, h)]
    pts = points_in_cells(cells, cell, offset, rng)
    assert np.array_equal(hr.cells_exact(pts, cell, offset), cells)
    got = hg.hash_indices(pts, cell, offset, h)
    want = hr.hash_indices_exact(pts, cell, offset, h)
    assert len(cells) > 10000
    assert np.array_equal(got.astype(np.int64), want)


@pytest.mark.parametrize("cell,offset", [(1.5, 0.0), (0.75, 0.25), (2.0, -3.5), (6.0, 1.0)])
def test_cell_boundaries_exact(cell, offset):
    """Points exactly on cell faces (x + c = k s, exactly representable for
    these dyadic s and c) belong to the cell above the face: floor((x + c) /
    s) = k (Eq 52), in float as in the exact reference; the hash matches."""
    k = np.arange(-700, 700, 7, dtype=np.int64)
    kk = np.stack(np.meshgrid(k, k[::3], k[::5], indexing="ij"), -1).reshape(-1, 3)
    pts64 = kk * cell - offset
    pts = pts64.astype(np.float32)
    assert np.array_equal(pts.astype(np.float64), pts64)  # exactly representable
    assert np.array_equal(hr.cells_exact(pts, cell, offset), kk)
    for h in (689, 6067, 99817):
        ok = in_contract(kk, h)
        got = hg.hash_indices(pts[ok], cell, offset, h).astype(np.int64)
        assert np.array_equal(got, hr.hash_indices_exact(pts[ok], cell, offset, h))


def test_float_pipeline_matches_numpy_float32_everywhere():
    """The C hash performs exactly the float32 operations of the contract in
    order (no fused multiply-add, no excess precision): it equals a NumPy
    float32 re-computation bit for bit everywhere, including one ulp beside
    cell faces (where Eq 52 in float may round into the next cell) and far
    beyond the exact range. glsl/hash.glsl is written as the same sequence."""
    rng = np.random.default_rng(21)
    cell, off = np.float32(1.5), np.float32(0.3)
    faces = (rng.integers(-5000, 5000, size=(20000, 3)) * np.float64(cell) - off).astype(np.float32)
    near = np.concatenate([np.nextafter(faces, np.float32(-np.inf)), faces,
                           np.nextafter(faces, np.float32(np.inf))])
    wide = (rng.normal(size=(20000, 3)) * 10.0 ** rng.uniform(0, 30, size=(20000, 1))).astype(np.float32)
    for pts in (near, wide):
        for h in (689, 6067, 16777215):
            got = hg.hash_indices(pts, cell, off, h)
            want = hr.hash_indices_float32(pts, cell, off, h)
            assert np.array_equal(got, want)


@pytest.mark.parametrize("h", HASH_SIZES + [16777215])
def test_hash_always_in_range(h):
    """Beyond the exact range (cells up to 1e30 away, negative, huge sums,
    products that overflow) H is still an integer in [0, h)."""
    rng = np.random.default_rng(h % 997)
    pts = (rng.normal(size=(30000, 3)) * 10.0 ** rng.uniform(-3, 37, size=(30000, 1))).astype(np.float32)
    pts = pts[np.isfinite(pts).all(1)]
    got = hg.hash_indices(pts, 1.5, 0.0, h)
    assert np.all(got >= 0) and np.all(got < h)
    assert np.array_equal(got, np.floor(got))


def test_contract_needs_the_partial_sums():
    """Why the contract bounds |Bx| p1 + |By| p2 + |Bz| p3 + h and not just
    |Bx p1 + By p2 + Bz p3| < 2^24: here the sum is below 2^24 in magnitude
    but the rounding of h floor(S / h) beyond 2^24 moves the result."""
    b = np.array([[-1001, -169, -256]])
    s = int((b @ P)[0])
    assert abs(s) < TWO24
    assert hr.exact_range_margin(b, 99817)[0] > TWO24
    f = hr.hash_cells_float32(b, 99817)
    assert int(f[0]) != s % 99817


# ---------------------------------------------------------------- layout


def _stats_reference(x, method, h, s, c, r):
    """An independent insertion in Python: per atom the cells of Eq 52 for
    its box (float32 arithmetic as Eq 52 is specified), culled with the
    closest-point test for A_culled; buckets by exact integer Eq 53."""
    f = np.float32
    elements = []
    for i, a in enumerate(x.astype(np.float32)):
        if method == "B":
            lo = hi = np.floor((a + f(c)) / f(s))
        else:
            lo = np.floor(((a - f(r)) + f(c)) / f(s))
            hi = np.floor(((a + f(r)) + f(c)) / f(s))
        rngs = [np.arange(lo[k], hi[k] + 1) for k in range(3)]
        for bz in rngs[2]:
            for by in rngs[1]:
                for bx in rngs[0]:
                    b = np.array([bx, by, bz])
                    if method == "A_culled":
                        lo_b, hi_b = b * s - c, (b + 1) * s - c
                        e = np.maximum(np.maximum(lo_b - a, a - hi_b), 0)
                        if (e ** 2).sum() > (r * (1 + 1e-6)) ** 2:
                            continue
                    elements.append((i, int(bx), int(by), int(bz)))
    el = np.array(elements, dtype=np.int64)
    buckets = hr.hash_from_cells_exact(el[:, 1:], h)
    unique = len({tuple(e[1:]) for e in el})
    nonempty = len(set(buckets.tolist()))
    return el, buckets, unique, nonempty


@pytest.mark.parametrize("method,h,s", [("A", 6067, 1.5), ("A", 631, 6.0), ("A_culled", 6067, 1.5),
                                        ("A_culled", 1523, 3.0), ("B", 2029, 6.0),
                                        # a few buckets holding many cells each: the distinct-cell
                                        # count past its short list (a sort), and A_culled at 0.75 h
                                        ("A", 7, 1.5), ("A_culled", 11, 2.25)])
def test_tables_and_stats_match_reference(method, h, s):
    """Figure 18 layout and the Table 1-4 statistics: the table holds
    (offset, count) per bucket in bucket order, each bucket's pool entries
    are contiguous and hold exactly the (atom, cell) elements an independent
    insertion puts there; positions (x, y, z, atom index), velocities (vx,
    vy, vz, cell key); added elements, unique cells, nonempty buckets,
    collision_pct = 100 (1 - nonempty / unique) and the averages agree."""
    x = atoms.default_rest_atoms(0)[:40]
    vel = np.random.default_rng(4).normal(size=x.shape).astype(np.float32)
    el, buckets, unique, nonempty = _stats_reference(x, method, h, s, 0.0, 3.0)
    with SpatialHash(method=method, hash_size=h, cell_size=s, texture_width=64) as sh:
        st = sh.build(x, vel)
        tex = sh.textures()
    assert st["added_elements"] == len(el)
    assert st["unique_grid_cells"] == unique
    assert st["nonempty_buckets"] == nonempty
    assert st["collision_pct"] == pytest.approx(100 * (1 - nonempty / unique))
    assert st["avg_elts_nonempty_grid"] == pytest.approx(len(el) / unique)
    assert st["avg_elts_nonempty_hash"] == pytest.approx(len(el) / nonempty)
    W = 64
    assert tex["table"].shape == (math.ceil(h / W), W, 4)
    assert tex["position_pool"].shape == (max(1, math.ceil(len(el) / W)), W, 4)
    assert st["bytes"] == 16 * (tex["table"].shape[0] * W + 2 * tex["position_pool"].shape[0] * W)
    table = tex["table"].reshape(-1, 4)[:h]
    pool = tex["position_pool"].reshape(-1, 4)
    vpool = tex["velocity_pool"].reshape(-1, 4)
    off, cnt = table[:, 0].astype(np.int64), table[:, 1].astype(np.int64)
    assert np.array_equal(off, np.concatenate([[0], np.cumsum(cnt)[:-1]]))
    assert cnt.sum() == len(el)
    for b in np.nonzero(cnt)[0]:
        entries = pool[off[b]:off[b] + cnt[b]]
        ids = entries[:, 3].astype(np.int64)
        assert np.array_equal(entries[:, :3], x[ids])
        assert np.array_equal(vpool[off[b]:off[b] + cnt[b], :3], vel[ids])
        keys = vpool[off[b]:off[b] + cnt[b], 3].astype(np.int64)
        sel = el[buckets == b]
        assert sorted(ids.tolist()) == sorted(sel[:, 0].tolist())
        assert sorted(zip(ids.tolist(), keys.tolist())) == sorted(
            zip(sel[:, 0].tolist(), (sel[:, 1:] @ P).tolist()))
    assert np.all(pool[len(el):] == 0)


def test_added_elements_formula():
    """Table 2's formula: unculled method A adds atoms * (2r/s + 1)^3
    elements when 2r/s is a whole number and no bounding-box face lies on a
    cell face. Atoms are placed at a fraction 0.37 of a cell (c = 0) so the
    faces a +- 3 sit at fractions 0.37 + 3/s (never whole for these s)."""
    rng = np.random.default_rng(13)
    for s in (6.0, 3.0, 2.0, 1.5, 1.0, 0.75):
        cells = rng.integers(-40, 40, size=(100, 3))
        x = ((cells + 0.37) * s).astype(np.float32)
        with SpatialHash(method="A", hash_size=6067, cell_size=s) as sh:
            st = sh.build(x)
        assert st["added_elements"] == 100 * round(2 * 3.0 / s + 1) ** 3
    # and with 2r/s not whole (s = 4: 2 or 3 cells per axis)
    with SpatialHash(method="A", hash_size=6067, cell_size=4.0) as sh:
        st = sh.build(atoms.default_rest_atoms(0))
    assert 8 * 100 <= st["added_elements"] <= 27 * 100


# ---------------------------------------------------------------- queries


@pytest.mark.parametrize("method,s", [("A", 1.5), ("A", 6.0), ("A", 0.75), ("A_culled", 1.5),
                                      ("A_culled", 3.0), ("A_culled", 0.75), ("B", 6.0), ("B", 9.0)])
def test_query_superset_of_brute_force(method, s):
    """For random query points near the atoms, the atoms a particle reads
    (A: its bucket; A_culled: its bucket after sphere-box culling; B: the 8
    corner buckets) include every atom within the radius (float64 brute
    force): culling never drops an influencing atom."""
    x = atoms.default_rest_atoms(0)
    rng = np.random.default_rng(17)
    pts = (x[rng.integers(0, len(x), 3000)] + rng.uniform(-3.5, 3.5, (3000, 3))).astype(np.float32)
    # points exactly at distance r from an atom, on the box faces, at an atom
    pts = np.concatenate([pts, x + np.float32([3, 0, 0]), x - np.float32([0, 0, 3]), x])
    x64 = x.astype(np.float64)
    with SpatialHash(method=method, hash_size=6067, cell_size=s, radius=3.0) as sh:
        sh.build(x)
        total = 0
        for p in pts:
            d = np.sqrt(((x64 - p.astype(np.float64)) ** 2).sum(1))
            need = set(np.nonzero(d <= 3.0)[0].tolist())
            got = sh.query(p)
            total += len(need)
            assert need <= set(got.tolist()), (p, need - set(got.tolist()))
    assert total > 1000


def test_culled_is_subset_of_unculled():
    """Culling (Table 3) only removes elements: each culled bucket's atoms
    are among the unculled bucket's, and fewer elements are added."""
    x = atoms.default_rest_atoms(0)
    rng = np.random.default_rng(19)
    with SpatialHash(method="A", cell_size=1.5) as a, \
            SpatialHash(method="A_culled", cell_size=1.5) as c:
        sa, sc = a.build(x), c.build(x)
        assert sc["added_elements"] < sa["added_elements"]
        for p in (x[rng.integers(0, 100, 300)] + rng.normal(0, 2, (300, 3))).astype(np.float32):
            assert set(c.query(p).tolist()) <= set(a.query(p).tolist())


def test_method_b_reads_eight_buckets():
    """Method B adds each atom once and a query reads 8 buckets with
    duplicates kept: with cell 6 = 2r, a point in the middle of a cell has
    all 8 corners in 2 cells per axis (no repeats only when the box straddles
    faces on every axis)."""
    x = atoms.default_rest_atoms(0)
    with SpatialHash(method="B", hash_size=2029) as sh:
        st = sh.build(x)
        assert sh.desc["cell_size"] == 6.0
        assert st["added_elements"] == 100
        # a point whose box [p - 3, p + 3] lies in one cell per axis exactly
        # (p at a cell centre: faces at p +- 3 are the cell faces): all 8
        # corners fall in 2 cells per axis, every atom counted once per cell
        p = np.float32([3.0, 3.0, 3.0])
        got = sh.query(p)
        want = []
        for dz in (-3, 3):
            for dy in (-3, 3):
                for dx in (-3, 3):
                    b = hg.hash_indices(p + np.float32([dx, dy, dz]), 6.0, 0.0, 2029)[0]
                    cells_of_atoms = hg.hash_indices(x, 6.0, 0.0, 2029)
                    want += np.nonzero(cells_of_atoms == b)[0].tolist()
        assert sorted(got.tolist()) == sorted(want)


# ---------------------------------------------------------------- bad input


def test_bad_input_errors():
    """Each bad argument raises its specific class from surfpart.errors, the
    message naming the parameter and its bound."""
    pts = np.zeros((4, 3), np.float32)
    with pytest.raises(errors.OutOfRangeError, match=r"hash_size = 0: must be in \[1, 16777215\]"):
        hg.hash_indices(pts, 1.5, 0.0, 0)
    with pytest.raises(errors.OutOfRangeError, match="hash_size = 0"):
        SpatialHash(hash_size=0)
    with pytest.raises(errors.OutOfRangeError, match="hash_size = -5"):
        SpatialHash(hash_size=-5)
    with pytest.raises(errors.OutOfRangeError, match="hash_size = 16777216"):
        SpatialHash(hash_size=1 << 24)
    with pytest.raises(errors.OutOfRangeError, match="cell_size = -1: must be > 0"):
        SpatialHash(cell_size=-1)
    with pytest.raises(errors.OutOfRangeError, match="cell_size = -1"):
        hg.hash_indices(pts, -1.0, 0.0, 6067)
    with pytest.raises(errors.InvalidArgumentError, match="cell_size = nan"):
        hg.hash_indices(pts, float("nan"), 0.0, 6067)
    with pytest.raises(errors.OutOfRangeError, match=r"cell_size = 1\.5: method B needs cell_size >= 2 radius = 6"):
        SpatialHash(method="B", cell_size=1.5)
    bad = pts.copy()
    bad[2, 0] = np.nan
    with pytest.raises(errors.InvalidArgumentError, match=r"points\[2\]"):
        hg.hash_indices(bad, 1.5, 0.0, 6067)
    with SpatialHash() as sh:
        with pytest.raises(errors.InvalidArgumentError, match=r"positions\[2\]"):
            sh.build(bad)
        with pytest.raises(errors.StateError):
            sh.query((0, 0, 0))
    # pool too large for max_texture_size: 12500 elements in 8-wide rows
    with SpatialHash(hash_size=61, texture_width=8, max_texture_size=8) as sh:
        with pytest.raises(errors.LimitError, match=r"attribute pool of 12500 added elements.*max_texture_size = 8"):
            sh.build(atoms.default_rest_atoms(0))
    with pytest.raises(errors.LimitError, match="hash cell table of 6067 buckets.*max_texture_size = 8"):
        SpatialHash(hash_size=6067, texture_width=8, max_texture_size=8)
    with pytest.raises(errors.LimitError, match="texture_width = 32: must be <= max_texture_size = 16"):
        SpatialHash(texture_width=32, max_texture_size=16)
    # a cell size so small that the elements would exceed 2^24
    with SpatialHash(cell_size=0.01, max_texture_size=1 << 20) as sh:
        with pytest.raises(errors.LimitError, match="added elements"):
            sh.build(atoms.default_rest_atoms(0))


def test_release_idempotent():
    sh = SpatialHash()
    sh.release()
    sh.release()


def test_defaults_and_width():
    """Zero fields take the defaults: hash 6067, cell 1.5 (B: 2 r), radius 3,
    width 4096 (or max_texture_size if smaller); textures are W wide and
    ceil(n / W) high."""
    with SpatialHash() as sh:
        assert sh.desc["hash_size"] == 6067 and sh.desc["cell_size"] == 1.5
        assert sh.desc["texture_width"] == 4096 and sh.desc["max_texture_size"] == 16384
        st = sh.build(atoms.default_rest_atoms(0))
        assert (st["table_width"], st["table_height"]) == (4096, 2)
        assert (st["pool_width"], st["pool_height"]) == (4096, math.ceil(12500 / 4096))
    with SpatialHash(max_texture_size=1024) as sh:
        assert sh.desc["texture_width"] == 1024


# ---------------------------------------------------------------- GLSL


def _texel_uv_f32(index, width, inv_size, div_error_ulp=0):
    """glsl/addressing.glsl sp_texel_uv in NumPy float32; div_error_ulp
    perturbs the quotient by that many ulp (GLSL allows 2.5 for `/`)."""
    f = np.float32
    w = f(width)
    q = index / w
    for _ in range(abs(div_error_ulp)):
        q = np.nextafter(q, f(np.inf) if div_error_ulp > 0 else f(-np.inf))
    row = np.floor(q)
    col = index - row * w
    row = np.where(col < f(0), row - f(1), row)
    col = np.where(col < f(0), col + w, col)
    row = np.where(col >= w, row + f(1), row)
    col = np.where(col >= w, col - w, col)
    return (col + f(0.5)) * inv_size[0], (row + f(0.5)) * inv_size[1]


@pytest.mark.parametrize("w,h", [(4096, 4096), (4096, 3), (61, 999), (1, 7), (3000, 5592)])
def test_texel_uv_addresses_the_right_texel(w, h):
    """sp_texel_uv (3.6.3: 1D index to 2D texture coordinate in float only)
    puts every index i < W H at the centre of texel (i mod W, i div W): with
    nearest filtering, floor(uv * size) gives that texel (checked in float32
    up to 2^24 elements, also with the quotient off by 3 ulp either way)."""
    n = w * h
    idx = np.unique(np.concatenate([np.arange(min(n, 200000)), np.linspace(0, n - 1, 200000).astype(np.int64),
                                    [n - 1]]))
    inv = (np.float32(1.0) / np.float32(w), np.float32(1.0) / np.float32(h))
    for err in (0, 3, -3):
        u, v = _texel_uv_f32(idx.astype(np.float32), w, inv, err)
        col = np.floor(u.astype(np.float64) * w).astype(np.int64)
        row = np.floor(v.astype(np.float64) * h).astype(np.int64)
        assert np.array_equal(col, idx % w)
        assert np.array_equal(row, idx // w)


def test_glsl_files_define_the_contract():
    """glsl/hash.glsl defines sp_cell and sp_hash with the documented
    signatures, in float only (no int, %, bit operators), with the same
    operation sequence as csrc/hash.c; glsl/addressing.glsl defines
    sp_texel_uv. The uint32 option (N-HASH-UINT) is the one block under
    `#if SP_HASH_FUNCTION == 1`, and SP_HASH_FUNCTION defaults to 0: what
    compiles by default is float only."""
    full = (ROOT / "glsl" / "hash.glsl").read_text()
    assert "#ifndef SP_HASH_FUNCTION\n#define SP_HASH_FUNCTION 0\n#endif" in full
    assert full.count("#if SP_HASH_FUNCTION == 1") == 1 and full.count("#if SP_HASH_FUNCTION") == 1
    head, rest = full.split("#if SP_HASH_FUNCTION == 1")
    option, tail = rest.split("#else", 1)
    assert "uint" in option and "#if" not in option
    hs = head + tail
    ad = (ROOT / "glsl" / "addressing.glsl").read_text()
    assert "float sp_hash(vec3 x, float cell, float offset, float hash_size)" in hs
    assert "vec3 sp_cell(vec3 x, float cell, float offset)" in hs
    assert "vec2 sp_texel_uv(float index, float width, vec2 inv_size)" in ad
    for src in (hs, ad):
        code = "\n".join(l.split("//")[0] for l in src.splitlines() if not l.startswith("#"))
        assert not re.search(r"\bu?int\b|\bivec|%|<<|>>|&|\||\^", code)
    c = (ROOT / "csrc" / "hash.c").read_text()

    def ops(text, fn):
        body = text[text.index(fn):]
        body = body[body.index("{"):body.index("\n}")]
        body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
        return re.findall(r"floor|[-+*/]|>=|<\s", body)

    glsl_ops = ops(hs, "float sp_hash_cell(") + ops(hs, "float sp_cell_key(")
    c_ops = ops(c, "static inline float sp__hash_cell(") + ops(c, "static inline float sp__cell_key(")
    assert [o.strip() for o in glsl_ops if o.strip() not in ("-",)] == \
        [o.strip() for o in c_ops if o.strip() not in ("-",)]


@pytest.mark.parametrize("method,s,r", [("A", 1.5, 3.0), ("A_culled", 2.25, 3.0), ("B", 6.0, 3.0),
                                        # past 2^22 scanned cells: A_culled counts before it stores
                                        ("A_culled", 0.2, 1.0)])
def test_threads_build_the_same_hash(method, s, r):
    """sp_hash_build splits its phases over threads (csrc/parallel.c): the
    table, both pools and the statistics are the same bit for bit at 1, 2,
    3 and 8 threads (the single-threaded build is the one
    test_tables_and_stats_match_reference holds to the independent
    insertion), on enough atoms that the threads run."""
    rng = np.random.default_rng(11)
    x = (rng.uniform(-12.0, 12.0, size=(4000, 3))).astype(np.float32)
    v = rng.normal(size=x.shape).astype(np.float32)
    want = None
    for threads in (1, 2, 3, 8):
        with SpatialHash(method=method, hash_size=6067, cell_size=s, radius=r, threads=threads) as sh:
            assert sh.desc["threads"] == threads
            st = sh.build(x, v)
            got = (st, sh.textures())
        if want is None:
            want = got
            assert st["added_elements"] >= 4000
            if s == 0.2:     # the unculled boxes' cells
                span = np.floor((x + r) / np.float32(s)) - np.floor((x - r) / np.float32(s)) + 1
                assert np.prod(span.astype(np.float64), axis=1).sum() > 1 << 22
            continue
        st0, tex0 = want
        assert {k: v for k, v in st.items() if k != "build_ms"} == {k: v for k, v in st0.items() if k != "build_ms"}
        for k in tex0:
            assert np.array_equal(got[1][k], tex0[k]), (threads, k)


def test_threads_bound():
    with pytest.raises(errors.OutOfRangeError, match="threads"):
        SpatialHash(threads=65)
    with pytest.raises(errors.OutOfRangeError, match="threads"):
        SpatialHash(threads=-1)
