"""glsl/hash.glsl on the GPU against csrc/hash.c, bit for bit (DEVIATIONS
N-HASH-GPU), through glsl/test_hash.frag.

The contract of the hash (csrc/hash.c, N-HASH-1): for a cell B, H(B) is the
exact (Bx p1 + By p2 + Bz p3) mod h whenever

    |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24,

and lies in [0, h) everywhere. GLSL 3.30 has no `precise` (a compiler may
fuse a*b + c into one rounding where C rounds twice) and allows 2.5 ulp
for `/`, so the GPU side is held to:

- Eq 53 (cell -> bucket, sp_hash_cell) and the cell key: bit for bit equal
  to C inside the contract (there every product and partial sum is an
  integer below 2^24, so neither fusing nor the division's error can
  matter: a floor(S / h) off by one is undone by the fix-ups);
- Eq 52 + 53 (point -> bucket, sp_hash) and the cell (sp_cell): bit for bit
  equal to C for points whose cell is inside the contract and whose
  quotient (x + c) / s lies more than FACE_ULPS float steps from an integer
  (a cell face) and outside the denormal zone |x + c|, |q| < 2^-126;
- everywhere, including cells far beyond the contract (up to 1e30) and
  overflowing products: an integer in [0, h).

Where the two part (near faces, outside the contract) is MEASURED and
printed (`pytest -s`), not asserted, except that every disagreement near a
face must be Eq 52 choosing the adjacent cell (off by one on an axis near
a face) with Eq 53 of that cell still equal to C's.

Measured on llvmpipe (Mesa 22.3.6, LLVM 15.0.6, 256 bits), EGL and OSMesa
alike (identical counts), for the inputs below:
- division t / s correctly rounded in all 3145728 quotients tested (16
  divisors, t over 13 decades): 0 ulp off, where GLSL allows 2.5;
- random points in the contract: all off-face ones equal (asserted), and
  the 0-24 per set within 4 float steps of a face equal too;
- no fused multiply-add seen: beyond the contract 0 of 157602 cells (up to
  1e30 per axis, products overflowing to inf included) differ from C in
  bucket or key, and 0 of 102379 points (up to 1e30) in bucket or cell;
- faces: 42 of 141750 points on faces and 1-2 float steps beside them
  differ, all at the face x + c = 0 one or two steps below it (x + c =
  -1.4e-45, -2.8e-45: 3 axes x 7 cell sizes x 2 steps). llvmpipe flushes
  denormals to zero, so where C's IEEE floor gives cell -1 the GPU gives
  -0 (cell 0). No face other than 0 parts, at any cell size or offset;
- the denormal zone around 0 (|x + c| or |q| < 2^-126): 3-5 of 16 points
  per cell size differ, every one inside the zone;
- NaN from overflowing products: 0 on both sides (GLSL leaves clamp(NaN)
  undefined; llvmpipe's min/max return the number).
A renderer with an approximate `/` (reciprocal and multiply) would also
part within about 2.5 float steps of every face, and one that fuses
multiply-adds beyond the contract; the tests then still pass (those
points are measured, not asserted) and print the counts.
"""
import numpy as np
import pytest

from surfpart import paths
from surfpart_study.reference import hash as hr
from surfpart import spatial_hash as hg

P = np.array([hg.P1, hg.P2, hg.P3], dtype=np.int64)
LIM = 1 << 24
HASH_SIZES = [1, 689, 6067, 99817, 16777213]  # 16777213 = 2^24 - 3, prime
CELLS = [1.5, 0.75, 1.0, 2.0, 3.0, 6.0, 0.3]
OFFSETS = [0.0, 0.37, -1234.5]
FACE_ULPS = 4            # GLSL's 2.5 ulp for `/` plus margin
FLT_MIN = np.float32(2.0 ** -126)
W = 256                  # texture width of the inputs


def _run(ctx, data, mode, cell=1.0, offset=0.0, h=6067, defines=None):
    """glsl/test_hash.frag on the (N, 3) float32 inputs: (N, 4) float32.
    defines: compile-time switches of glsl/hash.glsl (SP_HASH_FUNCTION)."""
    data = np.ascontiguousarray(data, dtype=np.float32)
    n = len(data)
    rows = max(1, -(-n // W))
    buf = np.zeros((rows * W, 4), np.float32)
    buf[:n, :3] = data
    prog = ctx.program("fullscreen.vert", "test_hash.frag", defines=defines)
    src = ctx.texture(W, rows, data=buf.reshape(rows, W, 4))
    dst = ctx.texture(W, rows)
    try:
        prog["points"] = src
        prog["mode"] = int(mode)
        prog["cell_size"] = float(cell)
        prog["offset"] = float(offset)
        prog["hash_size"] = float(h)
        ctx.draw(prog, dst)
        return dst.read().reshape(-1, 4)[:n].copy()
    finally:
        for o in (prog, src, dst):
            o.release()


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def _c_cells(points, cell, offset):
    """Eq 52 as csrc/hash.c computes it (IEEE float32, one rounding per
    operation): floor((x + c) / s)."""
    p = np.asarray(points, dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.floor((p + np.float32(offset)) / np.float32(cell))


def _c_cell_hash(cells, h):
    """C's Eq 53 of cells (sp_hash_indices with s = 1, c = 0: floor(B / 1) =
    B for integer-valued B, so the point pipeline reduces to sp_hash_cell)."""
    return hg.hash_indices(np.asarray(cells, np.float32), 1.0, 0.0, h)


def _c_key(cells):
    """The cell key Bx p1 + By p2 + Bz p3 left to right in float32, one
    rounding per operation: what csrc/hash.c sp__cell_key computes (built
    with -ffp-contract=off; C does not export the key for arbitrary cells)."""
    b = np.asarray(cells, dtype=np.float32)
    f = np.float32
    with np.errstate(over="ignore", invalid="ignore"):
        return (b[:, 0] * f(hg.P1) + b[:, 1] * f(hg.P2)) + b[:, 2] * f(hg.P3)


def _in_contract(cells, h):
    b = np.asarray(cells, dtype=np.float64)
    ok = np.isfinite(b).all(1) & (np.abs(b) < LIM).all(1)
    m = np.full(len(b), np.inf)
    m[ok] = hr.exact_range_margin(b[ok].astype(np.int64), h)
    return m <= LIM


def _contract_cells(rng, n, h):
    """n random integer cells with |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24,
    both signs, the budget spent in a random axis order, plus the extreme
    cells of the contract (all budget on one axis, or split)."""
    budget = LIM - h
    out = np.zeros((n, 3), np.int64)
    for i in range(n):
        left = budget
        for k in rng.permutation(3):
            top = left // int(P[k])
            v = int(rng.integers(-top, top + 1)) if top > 0 else 0
            out[i, k] = v
            left -= abs(v) * int(P[k])
    ext = []
    for k in range(3):
        top = budget // int(P[k])
        for sgn in (1, -1):
            e = np.zeros(3, np.int64)
            e[k] = sgn * top
            ext.append(e)
    d = budget // int(P.sum())
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                ext.append(np.array([sx * d, sy * d, sz * d], np.int64))
    out = np.concatenate([out, np.array(ext)])
    assert (hr.exact_range_margin(out, h) <= LIM).all()
    return out


def _face_info(points, cell, offset):
    """Per point: near a face (the quotient within FACE_ULPS float steps of
    an integer on some axis, or in the denormal zone where a flush to zero
    moves it onto the face 0), and the per-axis near mask."""
    p = np.asarray(points, dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        t = p + np.float32(offset)
        q = t.astype(np.float64) / np.float64(np.float32(cell))
    n = np.round(q)
    mag = np.minimum(np.abs(q), np.abs(n)).astype(np.float32)
    ulp = np.spacing(mag).astype(np.float64)
    near = (n != 0) & (np.abs(q - n) <= FACE_ULPS * ulp)
    near |= (np.abs(t) < FLT_MIN) | (np.abs(q) < FLT_MIN)
    return near.any(1), near


def _report(key, value):
    print(f"[hash gpu] {key}: {value}")


# ---------------------------------------------------------------- Eq 53 (cells)


@pytest.mark.parametrize("h", HASH_SIZES)
def test_cells_in_contract_bit_exact(ctx, h):
    """Inside the contract sp_hash_cell and sp_cell_key on the GPU equal C
    and the exact integers bit for bit: random cells of both signs spending
    the whole budget, and the contract's extreme cells."""
    rng = np.random.default_rng(h)
    cells = _contract_cells(rng, 20000, h)
    b = cells.astype(np.float32)
    g = _run(ctx, b, 1, h=h)
    c = _c_cell_hash(b, h)
    exact = hr.hash_from_cells_exact(cells, h).astype(np.float32)
    assert np.array_equal(_bits(c), _bits(exact))
    assert np.array_equal(_bits(g[:, 0]), _bits(c))
    key = (cells @ P).astype(np.float32)  # exact: |key| < 2^24
    assert np.array_equal(_bits(g[:, 1]), _bits(key))
    assert np.array_equal(_bits(g[:, 1]), _bits(_c_key(b)))


@pytest.mark.parametrize("h", HASH_SIZES)
def test_cells_beyond_contract_stay_in_range(ctx, h):
    """Beyond the contract (cells up to +-2^24, the range sp_hash_build
    accepts, then up to 1e30, and overflowing products) the GPU's bucket is
    an integer in [0, h). How many differ from C there is measured and
    printed (llvmpipe: 0, no fused multiply-add)."""
    rng = np.random.default_rng(1000 + h)
    parts = []
    for mag in (1e3, 1e4, 1e5, 1e6, float(LIM), 1e9, 1e15, 1e30):
        parts.append(np.round((rng.random((4096, 3)) * 2 - 1) * mag))
    b = np.concatenate(parts).astype(np.float32)
    b = b[~_in_contract(b, h)]
    over = np.float32([[3e38, 3e38, 3e38], [-3e38, 3e38, 0], [1e35, 0, 0], [0, -1e36, 0]])
    b = np.concatenate([b, over])
    g = _run(ctx, b, 1, h=h)
    m = g[:, 0]
    assert np.all(np.isfinite(m)) and np.all(m >= 0) and np.all(m < h)
    assert np.array_equal(m, np.floor(m))
    c = _c_cell_hash(b, h)
    differ = int((_bits(m) != _bits(c)).sum())
    key_differ = int((_bits(g[:, 1]) != _bits(_c_key(b))).sum())
    _report(f"cells beyond contract, h {h}: bucket differs from C", f"{differ} of {len(b)}")
    _report(f"cells beyond contract, h {h}: key differs from C", f"{key_differ} of {len(b)}")
    # points whose cells lie beyond the contract (Eq 52 on large coordinates)
    pts = []
    for mag in (1e4, 1e6, 1e9, 1e15, 1e30):
        pts.append((rng.random((4096, 3)) * 2 - 1) * mag)
    x = np.concatenate(pts).astype(np.float32)
    x = x[~_in_contract(_c_cells(x, 1.5, 0.37), h)]
    g = _run(ctx, x, 0, 1.5, 0.37, h)
    m = g[:, 0]
    assert np.all(np.isfinite(m)) and np.all(m >= 0) and np.all(m < h)
    assert np.array_equal(m, np.floor(m))
    differ = int(((_bits(m) != _bits(hg.hash_indices(x, 1.5, 0.37, h))) |
                  (_bits(g[:, 1:]) != _bits(_c_cells(x, 1.5, 0.37))).any(1)).sum())
    _report(f"points beyond contract, h {h}: bucket or cell differs from C",
            f"{differ} of {len(x)}")


# ---------------------------------------------------------------- Eq 52 + 53 (points)


def _contract_points(rng, n, h, cell, offset):
    """Random points whose C cell is inside the contract: (B + u) s - c."""
    cells = _contract_cells(rng, n, h)
    u = rng.random(cells.shape)
    x = ((cells + u) * cell - offset).astype(np.float32)
    # spread over the whole range, also cells the float point rounds into
    keep = _in_contract(_c_cells(x, cell, offset), h)
    return x[keep]


@pytest.mark.parametrize("h", HASH_SIZES)
@pytest.mark.parametrize("cell,offset", [(1.5, 0.0), (0.75, 0.37), (0.3, -1234.5), (2.0, 1e4),
                                         (6.0, -0.5)])
def test_points_in_contract_off_faces_bit_exact(ctx, h, cell, offset):
    """Points whose cell is inside the contract and whose quotient lies more
    than FACE_ULPS float steps from every cell face: sp_hash and sp_cell on
    the GPU equal C bit for bit. Random points over the whole exact range,
    negative coordinates included. The near-face ones among them are
    counted (the face tests measure those)."""
    rng = np.random.default_rng(int(h + 1000 * cell))
    x = _contract_points(rng, 8000, h, cell, offset)
    g = _run(ctx, x, 0, cell, offset, h)
    near, _ = _face_info(x, cell, offset)
    far = ~near
    assert far.sum() > 0.9 * len(x)
    c = hg.hash_indices(x, cell, offset, h)
    cb = _c_cells(x, cell, offset)
    assert np.array_equal(_bits(g[far, 0]), _bits(c[far]))
    assert np.array_equal(_bits(g[far, 1:]), _bits(cb[far]))
    exact = hr.hash_from_cells_exact(cb[far].astype(np.int64), h).astype(np.float32)
    assert np.array_equal(g[far, 0], exact)
    assert np.all((g[:, 0] >= 0) & (g[:, 0] < h))
    nd = int(((_bits(g[near, 0]) != _bits(c[near])) |
              (_bits(g[near, 1:]) != _bits(cb[near])).any(1)).sum())
    _report(f"random points in contract, h {h}, cell {cell:g}, offset {offset:g}",
            f"{int(far.sum())} off faces all equal; near faces {nd} of {int(near.sum())} differ")


def _face_coords(cell, offset, k):
    """The face coordinates x = k s - c, as close as float32 gets (exactly
    on the face where k s - c is representable)."""
    f = np.float32
    return (k.astype(np.float64) * np.float64(f(cell)) - np.float64(f(offset))).astype(np.float32)


def _steps(x, n):
    """x moved n float steps (n < 0: down)."""
    y = x.copy()
    for _ in range(abs(n)):
        y = np.nextafter(y, np.float32(np.inf if n > 0 else -np.inf)).astype(np.float32)
    return y


def _on_axes(coord, cell, offset):
    """Points with `coord` on each axis in turn, the other two mid-cell."""
    f = np.float32
    mid = f(f(0.5) * f(cell) - f(offset))
    pts = []
    for ax in range(3):
        p = np.full((len(coord), 3), mid, np.float32)
        p[:, ax] = coord
        pts.append(p)
    return np.concatenate(pts)


@pytest.mark.parametrize("offset", OFFSETS)
def test_points_on_and_beside_faces(ctx, offset):
    """Points on cell faces (as close as float32 gets) and 1 and 2 float
    steps either side, on each axis, for every cell size in CELLS: faces
    from the origin out to the contract's edge along an axis (h = 6067:
    |B| <= 1509), including the face at 0 (x + c = 0). Measured and
    printed: how many GPU buckets or cells differ from C. Asserted: buckets
    in [0, h); every disagreement is near a face, is the adjacent cell (off
    by one, only on axes near a face), and Eq 53 of the GPU's cell equals
    C's Eq 53 of that cell (only Eq 52's floor parted)."""
    h = 6067
    rng = np.random.default_rng(7)
    total_pts, total_diff, where = 0, 0, []
    for cell in CELLS:
        k = np.unique(np.concatenate([np.arange(-40, 41), rng.integers(-1500, 1501, 400),
                                      [-1509, 1509, -1508, 1508]]))
        face = _face_coords(cell, offset, k)
        for n in (-2, -1, 0, 1, 2):
            x = _on_axes(_steps(face, n), cell, offset)
            g = _run(ctx, x, 0, cell, offset, h)
            c = hg.hash_indices(x, cell, offset, h)
            cb = _c_cells(x, cell, offset)
            assert np.all((g[:, 0] >= 0) & (g[:, 0] < h))
            diff = (_bits(g[:, 1:]) != _bits(cb)).any(1) | (_bits(g[:, 0]) != _bits(c))
            total_pts += len(x)
            total_diff += int(diff.sum())
            if diff.any():
                near, near_ax = _face_info(x[diff], cell, offset)
                assert near.all(), x[diff][~near]
                gb, cbd = g[diff, 1:], cb[diff]
                off = np.abs(gb.astype(np.float64) - cbd)
                assert np.all(off <= 1.0)
                assert np.all((off == 0) | near_ax)
                assert np.array_equal(_bits(g[diff, 0]), _bits(_c_cell_hash(gb, h)))
                t = (x[diff] + np.float32(offset))[near_ax]
                where.append(f"cell {cell:g} step {n:+d}: {int(diff.sum())} "
                             f"(x + c = {', '.join(f'{v:.3g}' for v in t[:3])})")
    _report(f"faces, offset {offset:g}: points differing from C",
            f"{total_diff} of {total_pts}" + ("; " + "; ".join(where) if where else ""))


def test_face_at_zero_denormals(ctx):
    """The face x + c = 0 with denormal and tiny normal distances: C keeps
    IEEE denormals (floor(-1e-45 / 1.5) = -1), a renderer that flushes
    denormals to zero gets cell 0 there. Measured and printed; asserted: in
    [0, h), and only points with |x + c| or |q| below 2^-126 may differ."""
    h = 6067
    f32 = np.float32
    v = np.array([0.0, -0.0, 1.4e-45, -1.4e-45, 1e-40, -1e-40, 1.1754942e-38, -1.1754942e-38,
                  1.1754944e-38, -1.1754944e-38, 1.2e-38, -1.2e-38, 2e-38, -2e-38, 1e-37, -1e-37],
                 f32)
    x = np.stack([v, np.full_like(v, 0.7), np.full_like(v, 0.7)], 1)
    lines = []
    for cell in (1.5, 0.75, 1.0, 3.0):
        g = _run(ctx, x, 0, cell, 0.0, h)
        c = hg.hash_indices(x, cell, 0.0, h)
        cb = _c_cells(x, cell, 0.0)
        assert np.all((g[:, 0] >= 0) & (g[:, 0] < h))
        diff = (_bits(g[:, 0]) != _bits(c)) | (g[:, 1:] != cb).any(1)
        q = v.astype(np.float64) / cell
        zone = (np.abs(v) < FLT_MIN) | (np.abs(q) < FLT_MIN)
        assert not (diff & ~zone).any(), v[diff & ~zone]
        lines.append(f"cell {cell:g}: {int(diff.sum())} of {len(v)} "
                     f"(x = {', '.join(f'{t:.3g}' for t in v[diff])})")
    _report("face at 0 (denormal zone)", "; ".join(lines))


def test_division_measured(ctx):
    """Eq 52's t / s on the GPU against IEEE float32 division: the ulp error
    is printed and must stay within GLSL's 2.5 ulp (normal results). t and
    s random over many binades, s also the cell sizes of Tables 1-4."""
    rng = np.random.default_rng(11)
    n = 65536
    t = (rng.choice([-1, 1], (n, 3)) * 10.0 ** rng.uniform(-6, 7, (n, 3))).astype(np.float32)
    worst, counts = 0, {}
    for cell in CELLS + [float(np.float32(10.0 ** e)) for e in rng.uniform(-4, 4, 9)]:
        g = _run(ctx, t, 2, cell, 0.0, 6067)
        assert np.array_equal(_bits(g[:, 0]), _bits(t[:, 0]))  # t + 0 exact
        ref = t / np.float32(cell)
        ok = np.abs(ref) >= FLT_MIN
        err = np.abs(g[:, 1:].astype(np.float64) - ref) / np.spacing(np.abs(ref)).astype(np.float64)
        err = err[ok]
        worst = max(worst, float(err.max()))
        for e in np.unique(np.round(err * 2) / 2):
            counts[float(e)] = counts.get(float(e), 0) + int((np.round(err * 2) / 2 == e).sum())
        assert err.max() <= 2.5
    _report("division t / s: ulp error histogram", dict(sorted(counts.items())))
    _report("division t / s: worst ulp error", worst)


def test_exact_range_documented():
    """The contract tested here is the one csrc/hash.c states, with its
    extents for h = 6067 (445 cells per axis along a diagonal, 1509 along x
    alone), and the extreme cells of _contract_cells are tight: one cell
    further along their axis leaves the contract."""
    src = paths.ROOT / "csrc" / "hash.c"
    with open(src) as f:
        text = " ".join(line.strip().lstrip("*").strip() for line in f)
    assert "|Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24" in text
    budget = LIM - 6067
    assert budget // int(P.sum()) == 445 and budget // hg.P1 == 1509
    assert "|B| <= 445 cells per axis along a diagonal, 1509 along x alone" in text
    for h in HASH_SIZES:
        for k in range(3):
            top = (LIM - h) // int(P[k])
            e = np.zeros((1, 3), np.int64)
            e[0, k] = top
            assert hr.exact_range_margin(e, h)[0] <= LIM
            e[0, k] = top + 1
            assert hr.exact_range_margin(e, h)[0] > LIM
