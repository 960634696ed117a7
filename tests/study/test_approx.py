"""The approximations of thesis 3.8: the Adaptive Monopole
Approximation (3.8.4) and the multipole moments of Appendix A, against the
float64 references of surfpart_study.reference.approx.

- the lens geometry (Eq 54 corrected, E-5) against Monte Carlo, and the
  shader's lens against it;
- Legendre, Y_s^t and Eq 74 in real form against the complex form;
- the per-cell records of csrc/approx.c against their float64 rebuild;
- the shader's truncated expansion against the float64 truncated expansion
  (relative 1e-4), and the truncation error falling with the order for a
  point well separated from the cell (Eq 63, |v| < 1);
- the shader's AMA against the float64 AMA, the texel counts against the
  CPU's, no NaN / Inf at cell centres, cell faces and expansion centres;
- the exact path unchanged, the errors, the scene option, the bench.
"""
import math

import numpy as np
import pytest

from conftest import random_scene
from surfpart import approx as approx_gpu
from surfpart_study.reference import approx as A
from surfpart import errors
from surfpart_study import reference as ref
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface

CELL, R, H = 6.0, 3.0, 2029


def scene(seed=0, m=60, n=600, spread=7.0, speed=1.0):
    """Random atoms around the origin with velocities, particles near them."""
    return random_scene(seed, m, n, spread, speed, near=(0.2, 4.5), jitter=0.3)


def make_hash(atoms, vel=None, hash_size=H, merge=False, cells=True, sphere=None):
    h = SpatialHash(method="B", hash_size=hash_size, cell_size=CELL, radius=R)
    if cells:
        approx_gpu.enable_cells(h, merge=merge, sphere_radius=sphere)
    h.build(atoms, vel)
    return h


def gpu_surface(ctx, n, mode, h, **kw):
    s = Surface(ctx, particle_count=n, hash_method="B")
    if mode != "exact" or kw:
        approx_gpu.set_approx(s, mode, **kw)
    s.set_hash(h)
    return s


def params_of(surf):
    d = surf.params()
    return ref.SurfaceParams(h=d["radius"], c=d["scale"], T=d["threshold"], phi=d["feedback"],
                             dt=d["dt"], max_step=d["max_step"], eps_grad=d["eps_grad"])


# ---------------------------------------------------------------- lens (Eq 54, 55)

@pytest.mark.parametrize("Rs", [R, A.equal_volume_radius(CELL), 2.0])
def test_lens_volume_monte_carlo(Rs):
    """The lens volume used equals the volume of the intersection of the two
    spheres over the distances a neighbour cell's centre can have (the lens is
    empty beyond r + R), by Monte Carlo (within 4 standard errors); so do its
    centroid and, for R = r, Eq 54 corrected. Eq 54 as printed is off by pi^2."""
    ds = np.linspace(0.05, R + Rs - 0.05, 12)
    V = A.lens_volume(ds, R, Rs)
    t = A.lens(ds, R, Rs)["t"]
    for i, d in enumerate(ds):
        mc, se = A.lens_volume_mc(d, R, Rs, n=300000, seed=i)
        assert abs(V[i] - mc) <= 4 * se + 1e-12, (d, V[i], mc, se)
        if V[i] > 0.5:
            tc = A.lens_centroid_mc(d, R, Rs, n=300000, seed=100 + i)
            assert abs(t[i] - tc) < 0.02 * R, (d, t[i], tc)
    if Rs == R:
        assert np.allclose(V, A.lens_volume_eq54(ds, R), rtol=1e-12)
        assert np.allclose(A.lens_volume_eq54_printed(ds, R) * math.pi ** 2, V, rtol=1e-12)
        assert np.allclose(t, ds / 2)                   # the midpoint of 3.8.4


def test_lens_derivatives_and_kernel_integral():
    """dV/dd = -pi ac^2 and dt/dd against central differences; the lens-averaged
    kernel (N-AMA-3) against Monte Carlo and its derivative against differences."""
    rng = np.random.default_rng(1)
    for Rs in (R, A.equal_volume_radius(CELL)):
        ds = np.linspace(0.4, R + Rs - 0.2, 9)
        L = A.lens(ds, R, Rs)
        e = 1e-6
        dV = (A.lens_volume(ds + e, R, Rs) - A.lens_volume(ds - e, R, Rs)) / (2 * e)
        dt = (A.lens(ds + e, R, Rs)["t"] - A.lens(ds - e, R, Rs)["t"]) / (2 * e)
        assert np.allclose(L["dV"], dV, rtol=1e-6, atol=1e-8)
        assert np.allclose(L["dt"], dt, rtol=1e-5, atol=1e-8)
        I, dI = A.lens_integral(ds, R, Rs, R)
        Ip, _ = A.lens_integral(ds + e, R, Rs, R)
        Im, _ = A.lens_integral(ds - e, R, Rs, R)
        assert np.allclose(dI, (Ip - Im) / (2 * e), rtol=1e-5, atol=1e-9)
        for d, i_ in zip(ds[::3], I[::3]):
            pts = rng.uniform(-R, R, (300000, 3))
            inside = (np.sum(pts ** 2, 1) < R * R) & (np.sum((pts - [d, 0, 0]) ** 2, 1) < Rs * Rs)
            w = np.where(inside, ref.W_poly6(np.linalg.norm(pts, axis=1), R), 0.0) * (2 * R) ** 3
            assert abs(w.mean() - i_) <= 4 * w.std() / math.sqrt(len(w)) + 1e-9


def _run_lens_shader(ctx, d, Rs, mode):
    n = len(d)
    buf = np.zeros((1, n, 4), np.float32)
    buf[0, :, 0] = d
    prog = ctx.program("fullscreen.vert", "test_approx.frag")
    src = ctx.texture(n, 1, data=buf)
    dst = ctx.texture(n, 1)
    try:
        prog["points"] = src
        prog["mode"] = int(mode)
        prog["u_radius"] = float(R)
        prog["u_sphere_radius"] = float(Rs)
        ctx.draw(prog, dst)
        return dst.read().reshape(-1, 4).astype(np.float64)
    finally:
        for o in (prog, src, dst):
            o.release()


@pytest.mark.parametrize("Rs", [R, A.equal_volume_radius(CELL)])
def test_shader_lens_equals_analytic(ctx, Rs):
    """glsl/ama.glsl's lens (volume, centroid, derivatives) and lens-averaged
    kernel equal the float64 analytic ones (checked above by Monte Carlo) over
    the distances used, within float rounding."""
    d = np.linspace(0.02, R + Rs + 0.5, 64).astype(np.float32)
    g = _run_lens_shader(ctx, d, Rs, 0)
    L = A.lens(d.astype(np.float64), R, float(np.float32(Rs)))
    scale = 4 / 3 * math.pi * R ** 3
    assert np.allclose(g[:, 0], L["V"], rtol=1e-5, atol=1e-6 * scale)
    assert np.allclose(g[:, 1], L["t"], rtol=1e-5, atol=1e-5)
    assert np.allclose(g[:, 2], L["dV"], rtol=1e-4, atol=1e-5 * scale / R)
    assert np.allclose(g[:, 3], L["dt"], rtol=1e-4, atol=1e-4)
    g = _run_lens_shader(ctx, d, Rs, 1)
    I, dI = A.lens_integral(d.astype(np.float64), R, float(np.float32(Rs)), R)
    assert np.allclose(g[:, 0], I, rtol=1e-5, atol=1e-6 * I.max())
    assert np.allclose(g[:, 1], dI, rtol=1e-4, atol=1e-5 * np.abs(dI).max())
    assert np.all(np.isfinite(g))


# ---------------------------------------------------------------- Appendix A

def test_legendre_and_spherical_harmonics():
    """E-6: the recurrence and Rodrigues' formula in one index agree; Eq 69 holds
    with Greengard's normalisation and is off by (2s + 1) / (4 pi) with Eq 70's
    (N-MP-2); the 9 real moments evaluate as Eq 74's complex sum."""
    rng = np.random.default_rng(2)
    u = rng.uniform(-1, 1, 50)
    for s in range(6):
        assert np.allclose(A.legendre(s, u), A.legendre_rodrigues(s, u), atol=1e-12)
    a, x = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    cg = np.sum(a * x, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(x, axis=1)
    for s in range(4):
        gre = sum(A.Y(s, -t, a) * A.Y(s, t, x) for t in range(-s, s + 1))
        e70 = sum(A.Y(s, -t, a, "eq70") * A.Y(s, t, x, "eq70") for t in range(-s, s + 1))
        assert np.allclose(gre, A.legendre(s, cg), atol=1e-12)
        assert np.allclose(e70, (2 * s + 1) / (4 * math.pi) * A.legendre(s, cg), atol=1e-12)
    atoms = rng.uniform(-1, 1, (15, 3))
    o = np.array([0.1, -0.2, 0.05])
    xs = o + rng.normal(size=(30, 3)) * 8
    Mc = A.moments_complex(atoms, o)
    for order in range(3):
        f, _ = A.expansion(xs, o, A.moments(atoms, o), order)
        fc = A.expansion_complex(xs, o, Mc, order)
        assert np.allclose(f, fc.real, rtol=1e-12) and np.allclose(fc.imag, 0, atol=1e-12)


def test_truncation_error_falls_with_order_float64():
    """Eq 63 converges for |v| < 1: for points well separated from the cell the
    error of the truncated expansion falls with the order, within the tail bound
    sum_j v_j^(s+1) / (1 - v_j) / |x - o| of the Legendre series (|P_s| <= 1)."""
    rng = np.random.default_rng(3)
    a = rng.uniform(-1, 1, (12, 3))
    o, rho = A.expansion_centre(a)
    o = o.astype(np.float64)
    for v in (0.5, 0.3, 0.1):
        d = rng.normal(size=(200, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        xs = o + d * rho / v
        ex, _ = A.inverse_sum(xs, a)
        errs = []
        for order in range(3):
            f, _ = A.expansion(xs, o, A.moments(a, o), order)
            err = np.abs(f - ex)
            vj = np.linalg.norm(a - o, axis=1)[None, :] / np.linalg.norm(xs - o, axis=1)[:, None]
            bound = np.sum(vj ** (order + 1) / (1 - vj), 1) / np.linalg.norm(xs - o, axis=1)
            assert np.all(err <= bound * (1 + 1e-9)), (v, order)
            errs.append(np.max(err / ex))
        assert errs[0] > errs[1] > errs[2], (v, errs)


# ---------------------------------------------------------------- records

@pytest.mark.parametrize("merge,hash_size", [(False, H), (False, 13), (True, 13)])
def test_records_match_float64(merge, hash_size):
    """csrc/approx.c's records equal their float64 rebuild: key, count, centre,
    average velocity, expansion centre (bit for bit), rho (never below the true
    one), moments (float rounding); the cell table points at each bucket's."""
    atoms, vel, _, _ = scene(4, m=200)
    with make_hash(atoms, vel, hash_size, merge) as h:
        st = approx_gpu.cell_stats(h)
        table, rec = approx_gpu.cell_textures(h)
    cells = A.build_cells(atoms, vel, CELL, 0.0, hash_size, R, merge=merge)
    assert st["records"] == len(cells.records) == len(rec)
    assert st["sphere_radius"] == np.float32(CELL / 2)
    if merge:
        assert st["colliding_buckets"] > 0
    t = table.reshape(-1, 4)
    for i, r in enumerate(cells.records):
        c = rec[i]
        assert c[0, 3] == np.float32(r.key) and c[1, 3] == r.count
        assert np.array_equal(c[0, :3], r.centre.astype(np.float32))
        assert np.array_equal(c[2, :3], r.o.astype(np.float32))
        assert c[2, 3] >= r.rho and c[2, 3] <= r.rho * (1 + 1e-6) + 1e-30
        assert np.allclose(c[1, :3], r.velocity, rtol=1e-6, atol=1e-6)
        m = np.r_[c[3], c[4], c[5, :1]]
        assert np.allclose(m, r.moments, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(r.moments).max()))
        assert c[5, 2] == r.cells_merged
        assert t[r.bucket, 0] <= i < t[r.bucket, 0] + t[r.bucket, 1]


def test_cells_leave_the_hash_unchanged(ctx):
    """Building the records changes nothing of the hash (table, pools, stats), and
    the exact path (no approximation, or set_approx to "exact") gives the same
    velocities bit for bit as a surface that never heard of the records."""
    atoms, vel, p, prep = scene(5)
    with make_hash(atoms, vel, cells=False) as h0, make_hash(atoms, vel) as h1:
        t0, t1 = h0.textures(), h1.textures()
        for k in t0:
            assert np.array_equal(t0[k], t1[k]), k
        a = gpu_surface(ctx, len(p), "exact", h0)
        b = Surface(ctx, particle_count=len(p), hash_method="B")
        approx_gpu.set_approx(b, "ama")
        approx_gpu.set_approx(b, "exact")
        b.set_hash(h1)
        for s in (a, b):
            s.write(p, prep)
            s.step(2)
        ra, rb = a.read(), b.read()
        for k in ra:
            assert np.array_equal(ra[k], rb[k]), k
        a.release()
        b.release()


# ---------------------------------------------------------------- the shader against float64

def _check_terms(st, p, prep, cells, prm, ap, rel=1e-4, skip=None):
    t = A.approx_terms(p, cells, prm, ap)
    ok = np.ones(len(p), bool) if skip is None else ~skip
    scaleF = np.maximum(np.abs(t["F"]), 1e-6 * prm.T)
    eF = np.abs(st["F"] - t["F"]) / scaleF
    assert np.all(eF[ok] <= rel), (np.max(eF[ok]), int(np.argmax(np.where(ok, eF, 0))))
    G = -st["normal"].astype(np.float64) * st["grad_norm"].astype(np.float64)[:, None]
    gn = np.linalg.norm(t["Fx"], axis=1)
    good = ok & (gn > 1e-3 * np.median(gn))
    with np.errstate(divide="ignore", invalid="ignore"):
        eG = np.linalg.norm(G - t["Fx"], axis=1) / gn
    assert np.all(eG[good] <= rel), np.max(eG[good])
    # the velocity of Eq 36 from these terms, as test_surface checks the exact path
    _, v_ref, status = A.step_from_terms(p, prep, t, prm)
    num = np.abs(np.einsum("nd,nd->n", t["Fx"], t["P_env"] + prep) + t["Fq_qdot"] + prm.phi * (t["F"] - prm.T))
    lam = num / np.maximum(gn ** 2, 1e-30)
    near_clip = np.abs(lam * gn * prm.dt - prm.max_step) < 1e-3 * prm.max_step
    sc = (np.linalg.norm(v_ref, axis=1) + np.linalg.norm(t["P_env"] + prep, axis=1)
          + prm.phi * np.maximum(t["F"], prm.T) / np.maximum(gn, 1e-12))
    ev = np.linalg.norm(st["velocity"] - v_ref, axis=1)
    okv = ok & ~near_clip & (status == st["status"])
    assert np.all(ev[okv] <= rel * sc[okv]), np.max(ev[okv] / sc[okv])
    return t


@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("fallback", [True, False])
def test_shader_expansion_matches_float64(ctx, order, fallback):
    """The shader's truncated expansion (own cell exact, neighbour cells by Eq 74)
    equals the float64 truncated expansion within a relative 1e-4, in F, F^x and
    the velocity of Eq 36, with and without the fallback of Figure 40's
    condition (points within 1e-4 of a cell's rho skipped: float rounding may
    decide the condition either way there)."""
    atoms, vel, p, prep = scene(6)
    cells = A.build_cells(atoms, vel, CELL, 0.0, H, R)
    with make_hash(atoms, vel) as h:
        s = gpu_surface(ctx, len(p), "multipole", h, order=order, fallback=fallback)
        s.write(p, prep)
        s.step(1)
        st = s.read()
        prm = params_of(s)
        s.release()
    # how close is each particle to some neighbour record's rho
    margin = np.full(len(p), np.inf)
    for r in cells.records:
        margin = np.minimum(margin, np.abs(np.linalg.norm(p - r.o, axis=1) - r.rho) / max(r.rho, 1e-6))
    ap = A.ApproxParams(mode="multipole", order=order, fallback=fallback)
    t = _check_terms(st, p, prep, cells, prm, ap, skip=margin < 1e-4)
    if fallback:
        assert t["fallback"].sum() > 0          # the condition failed somewhere and was handled
    # and against the direct sum: the truncation error is not zero
    Fe, _, _ = A.exact_inverse(p, cells, prm)
    assert np.max(np.abs(t["F"] - Fe) / Fe) > 1e-4


def test_shader_truncation_falls_with_order(ctx):
    """For particles well separated from a cell's atoms (|v| <= 0.25) the
    shader's error against the direct sum of 1/|x - a| falls as the order
    grows (Eq 63): the particles' own cells are empty, so all of F is the
    neighbour cell's expansion."""
    rng = np.random.default_rng(7)
    # a cluster of 10 atoms near the +x face of cell (0, 0, 0) = [0, 6)^3
    centre = np.array([5.0, 3.0, 3.0])
    atoms = (centre + rng.uniform(-0.4, 0.4, (10, 3))).astype(np.float32)
    # particles in cell (1, 0, 0), away from it, with cell (0, 0, 0) among their 8 corner cells
    d = rng.normal(size=(300, 3))
    d[:, 0] = np.abs(d[:, 0]) + 1.0
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = (centre + d * rng.uniform(3.0, 5.0, (300, 1))).astype(np.float32)
    p = p[(p[:, 0] >= 6.05) & (p[:, 0] < 8.9) & (np.abs(p[:, 1:] - 3.0) < 2.9).all(1)]   # cell (0, 0, 0) is a corner
    cells = A.build_cells(atoms, None, CELL, 0.0, H, R)
    o, rho = cells.records[0].o, cells.records[0].rho
    v = rho / np.linalg.norm(p - o, axis=1)
    assert len(p) > 50 and v.max() <= 0.25
    errs = []
    with make_hash(atoms) as h:
        for order in range(3):
            s = gpu_surface(ctx, len(p), "multipole", h, order=order)
            F, _, _ = approx_gpu.evaluate_gpu(s, p)
            s.release()
            Fe, _, _ = A.exact_inverse(p, cells, ref.SurfaceParams())
            errs.append(np.abs(F - Fe) / Fe)
    means = [e.mean() for e in errs]
    assert means[0] > means[1] > means[2], means
    assert means[2] < 1e-3 and np.max(errs[2]) < 0.02


@pytest.mark.parametrize("kw", [{}, {"ama_kernel": "lens"}, {"fixed_atom": True}])
def test_shader_ama_matches_float64(ctx, kw):
    """The shader's AMA (own cell exact, one lens atom per neighbour cell) equals
    the float64 AMA within a relative 1e-4 in F, F^x and the velocity."""
    atoms, vel, p, prep = scene(8)
    cells = A.build_cells(atoms, vel, CELL, 0.0, H, R)
    with make_hash(atoms, vel) as h:
        s = gpu_surface(ctx, len(p), "ama", h, **kw)
        s.write(p, prep)
        s.step(1)
        st = s.read()
        prm = params_of(s)
        s.release()
    _check_terms(st, p, prep, cells, prm, A.ApproxParams(mode="ama", **kw))


def test_shader_inverse_exact_matches_direct_sum(ctx):
    """Mode inverse_exact (the multipole's exact peer) is the float64 direct sum
    of c / |x - a| over the 8 corner cells' atoms."""
    atoms, vel, p, prep = scene(9)
    cells = A.build_cells(atoms, vel, CELL, 0.0, H, R)
    with make_hash(atoms, vel, cells=False) as h:
        s = gpu_surface(ctx, len(p), "inverse_exact", h)
        F, G, _ = approx_gpu.evaluate_gpu(s, p)
        s.release()
    Fe, Ge, _ = A.exact_inverse(p, cells, ref.SurfaceParams())
    assert np.allclose(F, Fe, rtol=1e-5)
    assert np.allclose(G, Ge, rtol=1e-4, atol=1e-5 * np.abs(Ge).max())


@pytest.mark.parametrize("mode,kw,merge,hs", [
    ("exact", {}, False, H), ("ama", {}, False, H), ("multipole", {"order": 0}, False, H),
    ("multipole", {"order": 2}, False, 13), ("multipole", {"order": 2}, True, 13),
    ("multipole", {"order": 1, "fallback": False}, True, 13), ("inverse_exact", {}, False, 13)])
def test_lookup_counts(ctx, mode, kw, merge, hs):
    """The texels the shader reads per particle (SP_COUNT_LOOKUPS: table, atom
    pool, records, fallback cells) are the ones surfpart_study.reference.approx counts."""
    atoms, vel, p, prep = scene(10, n=300)
    cells = A.build_cells(atoms, vel, CELL, 0.0, hs, R, merge=merge)
    with make_hash(atoms, vel, hs, merge) as h:
        s = gpu_surface(ctx, len(p), mode, h, count_lookups=True, **kw)
        _, _, st = approx_gpu.evaluate_gpu(s, p)
        s.release()
    t = A.approx_terms(p, cells, ref.SurfaceParams(), A.ApproxParams(mode=mode, **kw))
    want = np.stack([t["table"], t["atom_texels"], t["record_texels"], t["fallback"]], 1)
    assert np.array_equal(st["lookups"], want)
    if mode in ("ama", "multipole") and not merge:
        assert t["atom_texels"].mean() < A.approx_terms(p, cells, ref.SurfaceParams(),
                                                        A.ApproxParams(mode="exact"))["atom_texels"].mean()


def test_vectorised_field_equals_loop():
    """surfpart_study.reference.approx.approx_field (the bench's) equals approx_terms' F and F^x."""
    atoms, vel, p, _ = scene(11, n=300)
    for merge, hs in ((False, H), (True, 13)):
        cells = A.build_cells(atoms, vel, CELL, 0.0, hs, R, merge=merge)
        for ap in (A.ApproxParams(mode="ama"), A.ApproxParams(mode="ama", ama_kernel="lens"),
                   A.ApproxParams(mode="multipole", order=1), A.ApproxParams(mode="multipole", fallback=False),
                   A.ApproxParams(mode="inverse_exact"), A.ApproxParams(mode="exact")):
            if merge and ap.mode == "ama":
                continue
            v = A.approx_field(p, cells, ref.SurfaceParams(), ap)
            t = A.approx_terms(p, cells, ref.SurfaceParams(), ap)
            assert np.allclose(v["F"], t["F"], rtol=1e-12, atol=1e-12)
            assert np.allclose(v["Fx"], t["Fx"], rtol=1e-12, atol=1e-12)
            assert np.array_equal(v["fallback"], t["fallback"])


# ---------------------------------------------------------------- hard cases

def test_no_nan_at_centres_faces_and_expansion_centres(ctx):
    """No NaN or Inf in any state texture for particles at a cell centre, on cell
    faces, edges and corners, on an atom, and at expansion centres (merged
    records' o, reached with the fallback off, and o on a cell face), for every
    mode."""
    rng = np.random.default_rng(12)
    atoms = rng.uniform(-8, 8, (80, 3)).astype(np.float32)
    atoms[:4] = [[6.0, 1.0, 1.0], [6.0, 2.0, 2.0], [6.0, 1.5, 2.5], [6.0, 2.5, 1.0]]  # on the face x = 6
    vel = rng.normal(0, 1, atoms.shape).astype(np.float32)
    pts = [[3.0, 3.0, 3.0], [-3.0, 3.0, -9.0], [6.0, 3.0, 3.0], [0.0, 0.0, 0.0], [6.0, 6.0, 6.0],
           [0.0, 3.0, 0.0], [-6.0, -6.0, 3.0], atoms[10].tolist(), atoms[11].tolist()]
    cells_pc = A.build_cells(atoms, vel, CELL, 0.0, H, R)
    cells_m = A.build_cells(atoms, vel, CELL, 0.0, 13, R, merge=True)
    for r in cells_pc.records + cells_m.records:
        pts.append(r.o.tolist())
    # just below the face x = 6 the cell of the face atoms is a neighbour with o on the face
    face = next(r for r in cells_pc.records if r.cell[0] == 1.0 and 0 in np.atleast_1d(r.atoms))
    pts.append([float(np.nextafter(np.float32(6.0), np.float32(0.0))), face.o[1], face.o[2]])
    p = np.array(pts, np.float32)
    for mode, kw, merge, hs in [("exact", {}, False, H), ("ama", {}, False, H),
                                ("ama", {"ama_kernel": "lens"}, False, H), ("ama", {"fixed_atom": True}, False, H),
                                ("multipole", {"order": 2}, False, H),
                                ("multipole", {"order": 2, "fallback": False}, False, H),
                                ("multipole", {"order": 2, "fallback": False}, True, 13),
                                ("multipole", {"order": 0}, True, 13), ("inverse_exact", {}, False, H)]:
        with make_hash(atoms, vel, hs, merge) as h:
            s = gpu_surface(ctx, len(p), mode, h, **kw)
            s.write(p, np.zeros_like(p))
            for _ in range(3):
                s.step(1)
                st = s.read()
                for k, v in st.items():
                    assert np.all(np.isfinite(v)), (mode, kw, merge, k)
            s.release()


def test_errors(ctx):
    atoms, vel, p, _ = scene(13)
    with SpatialHash(method="A", hash_size=H, cell_size=1.5, radius=R) as ha:
        with pytest.raises(errors.InvalidArgumentError, match="method 2"):
            approx_gpu.enable_cells(ha)
    sa = Surface(ctx, particle_count=16, hash_method="A")
    with pytest.raises(errors.InvalidArgumentError, match="hash_method = 2"):
        approx_gpu.set_approx(sa, "ama")
    sa.release()
    s = Surface(ctx, particle_count=len(p), hash_method="B")
    with pytest.raises(errors.OutOfRangeError, match="order"):
        approx_gpu.set_approx(s, "multipole", order=3)
    with make_hash(atoms, vel, cells=False) as h:
        approx_gpu.set_approx(s, "ama")
        with pytest.raises(errors.StateError, match="cell records"):
            s.set_hash(h)
    with make_hash(atoms, vel, 13, merge=True) as h:
        with pytest.raises(errors.StateError, match="merge"):
            s.set_hash(h)
        approx_gpu.set_approx(s, "multipole")
        s.set_hash(h)
        approx_gpu.set_approx(s, "ama")          # merged records uploaded: AMA must not use them
        with pytest.raises(errors.StateError, match="no cell records"):
            s.step(1)
    with make_hash(atoms, vel) as h:
        s.set_hash(h)
        s.write(p, np.zeros_like(p))
        s.step(1)
        assert approx_gpu.get_approx(s)["mode"] == 1
    s.release()


def test_scene_option_switches_ama_on(ctx):
    """[effects.monopole] (hash method B) runs the AMA; without it, the exact path."""
    from surfpart.pipeline import Pipeline
    from surfpart.scene import parse_scene
    text = ("[atoms]\n[hash]\nmethod = \"B\"\nhash_size = 2029\n[surface]\nparticle_count = 512\n"
            "[camera]\nwidth = 32\nheight = 32\n[effects.constraint]\n")
    for on in (False, True):
        sc = parse_scene(text + ("[effects.monopole]\n" if on else ""))
        with Pipeline(ctx, sc, timing=False) as pipe:
            assert approx_gpu.get_approx(pipe.surface)["mode"] == (1 if on else 0)
            pipe.settle(5)
            img, rec = pipe.frame()
            assert np.all(np.isfinite(pipe.surface.read()["position"]))


@pytest.mark.slow
def test_bench_approx_quick(tmp_path):
    """`bench approx --quick` writes its CSVs, plots and report (no timing asserted)."""
    import csv
    from conftest import backend_name
    from surfpart_study.bench import approx as bench
    try:
        assert bench.run(out=tmp_path, backend=backend_name(), quick=True) == 0
    except errors.BackendUnavailableError as exc:
        pytest.skip(str(exc))
    for name in ("approx_errors.csv", "approx_lookups_time.csv", "approx_surface.csv",
                 "approx_truncation.csv", "accuracy_points.csv"):
        rows = list(csv.DictReader(open(tmp_path / name)))
        assert rows, name
    tim = list(csv.DictReader(open(tmp_path / "approx_lookups_time.csv")))
    assert all(r["count_matches_cpu"] == "True" for r in tim)
    text = (tmp_path / "report.md").read_text()
    assert "Renderer:" in text and "Timing method:" in text
    for png in ("approx_error_vs_time.png", "approx_density.png", "approx_surface.png", "approx_truncation.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
