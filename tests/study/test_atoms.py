"""SPH fluid atoms (csrc/atoms.c, harness/surfpart/atoms.py) against independent
float64 NumPy references of thesis section 2."""
import math

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import cKDTree

from surfpart import atoms
from surfpart_study import measures
from surfpart import errors
from surfpart.atoms import Atoms

H = 7.0
RHO0 = 0.05
DEFAULT_MASS = 1.75   # SP_ATOMS_DEFAULT_MASS (DEVIATIONS N-ATOMS-1)
SOME_MASS = 8.3       # a non-default mass (the former default), passed explicitly


# ---------------------------------------------------------------- float64 kernels


def w_poly6(r, h=H):
    """Eq 19."""
    r = np.asarray(r, dtype=np.float64)
    return np.where(r <= h, 315.0 / (64 * math.pi * h ** 9) * (h * h - r * r) ** 3, 0.0)


def w_spiky(r, h=H):
    """Eq 20: W_potential = 15 / (pi h^3) (1 - r/h)^3."""
    r = np.asarray(r, dtype=np.float64)
    return np.where(r <= h, 15.0 / (math.pi * h ** 3) * (1 - r / h) ** 3, 0.0)


def w_visc(r, h=H):
    """Eq 21."""
    r = np.asarray(r, dtype=np.float64)
    with np.errstate(divide="ignore"):
        v = 15.0 / (2 * math.pi * h ** 3) * (-r ** 3 / (2 * h ** 3) + r ** 2 / h ** 2 + h / (2 * r) - 1)
    return np.where(r <= h, v, 0.0)


def grad_spiky(d, h=H):
    """Gradient of Eq 20 at offset vectors d (N, 3); 0 at r = 0 (2.3.1)."""
    r = np.sqrt((d ** 2).sum(-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where((r > 0) & (r < h), -45.0 / (math.pi * h ** 6) * (h - r) ** 2 / r, 0.0)
    return s[..., None] * d


def lapl_visc(r, h=H):
    """Laplacian of Eq 21: 45 / (pi h^6) (h - r)."""
    return np.where(r < h, 45.0 / (math.pi * h ** 6) * (h - r), 0.0)


def brute_sph(x, v, m, k=20.0, mu=0.5, h=H, rho0=RHO0):
    """Eq 14, 4, 16, 17 by brute force over all pairs, float64."""
    x = x.astype(np.float64)
    v = v.astype(np.float64)
    d = x[:, None, :] - x[None, :, :]
    r = np.sqrt((d ** 2).sum(-1))
    rho = m * w_poly6(r, h).sum(1)
    p = k * (rho - rho0)
    gw = grad_spiky(d, h)
    fp = -(m * (p[:, None] + p[None, :]) / (2 * rho[None, :]))[..., None] * gw
    lw = lapl_visc(r, h)
    np.fill_diagonal(lw, 0.0)
    fv = mu * ((m / rho[None, :] * lw)[..., None] * (v[None, :, :] - v[:, None, :]))
    return rho, (fp + fv).sum(1)


def random_atoms(n, seed, side=None, m=DEFAULT_MASS):
    """n atoms uniform in a cube 0.8 x the side of the rest volume n m / rho0."""
    rng = np.random.default_rng(seed)
    side = side or (n * m / RHO0) ** (1 / 3) * 0.8
    return ((rng.random((n, 3)) - 0.5) * side).astype(np.float32)


# ---------------------------------------------------------------- kernels


@pytest.mark.parametrize("kernel", [w_poly6, w_spiky, w_visc])
@pytest.mark.parametrize("h", [0.7, 3.0, 7.0])
def test_kernels_normalised(kernel, h):
    """Eq 10: each smoothing kernel (Eq 19, 20, 21) integrates to 1 over its
    support (radial quadrature 4 pi r^2 W(r) dr); Eq 9: 0 beyond h."""
    val, _ = integrate.quad(lambda r: 4 * math.pi * r * r * float(kernel(r, h)), 0, h, limit=200)
    assert val == pytest.approx(1.0, rel=1e-9)
    assert float(kernel(h * 1.0001, h)) == 0.0


@pytest.mark.parametrize("kernel", [w_poly6, w_spiky, w_visc])
def test_kernels_even(kernel):
    """Eq 8: W(r) = W(-r) for vector arguments (the kernels are radial)."""
    rng = np.random.default_rng(1)
    d = rng.normal(size=(100, 3)) * 3
    a = kernel(np.sqrt((d ** 2).sum(1)))
    b = kernel(np.sqrt(((-d) ** 2).sum(1)))
    assert np.array_equal(a, b)
    # and the spiky gradient is odd, 0 at the origin (2.3.1)
    assert np.allclose(grad_spiky(d), -grad_spiky(-d))
    assert np.all(grad_spiky(np.zeros((1, 3))) == 0)


def test_kernel_derivatives_match_equations():
    """The closed forms used by atoms.c: d/dr of Eq 20 is -45/(pi h^6)(h-r)^2
    and the radial Laplacian f'' + 2 f'/r of Eq 21 is 45/(pi h^6)(h - r),
    checked by central differences of the printed kernels."""
    r = np.linspace(0.5, 6.5, 25)
    e = 1e-4
    d20 = (w_spiky(r + e) - w_spiky(r - e)) / (2 * e)
    assert np.allclose(d20, -45 / (math.pi * H ** 6) * (H - r) ** 2, rtol=1e-6)
    f1 = (w_visc(r + e) - w_visc(r - e)) / (2 * e)
    f2 = (w_visc(r + e) - 2 * w_visc(r) + w_visc(r - e)) / e ** 2
    assert np.allclose(f2 + 2 * f1 / r, lapl_visc(r), rtol=1e-4)


def test_single_atom_density_is_self_term():
    """Eq 14 with one atom: rho = m W_poly6(0) = m 315 / (64 pi h^3), from the
    C side (sp_atoms_get densities)."""
    for m in (1.0, DEFAULT_MASS, SOME_MASS):
        with Atoms(np.zeros((1, 3)), mass=m) as a:
            rho = a.densities
        assert rho[0] == pytest.approx(m * 315 / (64 * math.pi * H ** 3), rel=1e-6)


# ---------------------------------------------------------------- brute force


@pytest.mark.parametrize("seed,offset", [(0, 0.0), (1, -1234.5), (2, 3.0e4)])
def test_density_and_forces_match_brute_force(seed, offset):
    """Eq 14 (density) and Eq 16 + 17 (force density) from the grid
    neighbour search equal a float64 brute force over all pairs: density
    within 1e-5 relative (so the grid finds every neighbour within h), force
    within 1e-4 of the largest force. Negative and far-from-origin
    coordinates included."""
    m = SOME_MASS
    x = random_atoms(600, seed, m=m) + np.float32(offset)
    rng = np.random.default_rng(seed + 10)
    v = rng.normal(size=x.shape).astype(np.float32)
    with Atoms(x, v, mass=m) as a:
        rho = a.densities
        f = a.sph_forces()
    rho_ref, f_ref = brute_sph(x, v, m)
    assert np.allclose(rho, rho_ref, rtol=1e-5, atol=0)
    assert np.abs(f - f_ref).max() <= 1e-4 * np.abs(f_ref).max()


def test_threads_give_the_same_sums():
    """Eq 14-17's sums split over threads (csrc/parallel.c): densities,
    forces and 20 SPH steps are the same bit for bit at 1, 2, 3 and 8
    threads, on enough atoms that the threads run (one thread is the sum
    test_density_and_forces_match_brute_force holds to the brute force)."""
    x = random_atoms(5000, 4, m=SOME_MASS)
    v = np.random.default_rng(5).normal(size=x.shape).astype(np.float32)
    want = None
    for threads in (1, 2, 3, 8):
        with Atoms(x, v, mass=SOME_MASS, threads=threads) as a:
            got = [a.densities, a.sph_forces(), a.step(20).positions, a.velocities, a.stats()["pairs_tested"]]
        if want is None:
            want = got
            continue
        for g, w in zip(got, want):
            assert np.array_equal(g, w), threads


def test_sparse_atoms_use_hashed_grid():
    """Atoms far apart (bounding box far larger than the atom count: the
    hashed-grid path of atoms_grid.c) still find exactly their neighbours:
    Eq 14 equals brute force (default mass)."""
    rng = np.random.default_rng(3)
    centres = rng.normal(size=(8, 3)) * 1e5
    x = np.concatenate([c + rng.normal(size=(30, 3)) * 4 for c in centres]).astype(np.float32)
    with Atoms(x) as a:
        rho = a.densities
    rho_ref, _ = brute_sph(x, np.zeros_like(x), DEFAULT_MASS)
    assert np.allclose(rho, rho_ref, rtol=1e-5)


# ---------------------------------------------------------------- conservation


def test_total_sph_force_is_zero():
    """Eq 16 and 17 are symmetrised so that atom i pushes j as j pushes i:
    the force on an atom is its force density times its volume m / rho_i
    (Eq 3: m a_i = m f_i / rho_i), and the pair terms m^2 (p_i + p_j) /
    (2 rho_i rho_j) grad W and m^2 mu (v_j - v_i) / (rho_i rho_j) lapl W are
    antisymmetric, so sum_i m f_i / rho_i = 0 (up to float32 output
    rounding: 1e-5 of sum |.|). The raw force densities f_i alone do not
    sum to 0 where densities differ."""
    x = random_atoms(300, 5)
    v = np.random.default_rng(6).normal(size=x.shape).astype(np.float32)
    with Atoms(x, v) as a:
        f = a.sph_forces().astype(np.float64)
        rho = a.densities.astype(np.float64)
    F = DEFAULT_MASS * f / rho[:, None]
    assert np.abs(F.sum(0)).max() <= 1e-5 * np.abs(F).sum()


def test_momentum_conserved_100_steps():
    """Without external forces total momentum sum m v is conserved (Eq 16-17
    symmetric, Eq 22 applies the same dt to every atom). Tolerance: each
    step rounds the velocities to float32, a relative 6e-8 of each |v|, so
    after 100 steps the drift is below 100 * 6e-8 * sum |m v| ~ 1e-5 of the
    total |momentum| scale; we allow 1e-4."""
    x = random_atoms(200, 7)
    v = np.random.default_rng(8).normal(size=x.shape).astype(np.float32)
    v -= v.mean(0)
    v += np.float32([0.5, -0.2, 0.1])
    with Atoms(x, v) as a:
        p0 = a.velocities.astype(np.float64).sum(0)
        a.step(100)
        vv = a.velocities.astype(np.float64)
    p1 = vv.sum(0)
    scale = np.abs(vv).sum()
    assert np.abs(p1 - p0).max() <= 1e-4 * scale
    assert np.abs(vv).max() < 100  # speeds never reached the clamp


# ---------------------------------------------------------------- integration


def test_euler_and_semi_implicit():
    """Eq 22: Euler moves x with the OLD v; semi-implicit with the new one
    (gravity only, one step)."""
    x = np.zeros((1, 3), np.float32)
    v = np.float32([[1.0, 0.0, 0.0]])
    g, dt = -9.8, 0.05
    with Atoms(x, v, effects={"gravity"}, dt=dt) as a:
        a.step(1)
        assert np.allclose(a.positions, [[dt, 0, 0]], atol=1e-7)
        assert np.allclose(a.velocities, [[1, g * dt, 0]], atol=1e-6)
    with Atoms(x, v, effects={"gravity"}, dt=dt, integrator="semi_implicit") as a:
        a.step(1)
        assert np.allclose(a.positions, [[dt, g * dt * dt, 0]], atol=1e-7)


def test_gravity_moves_centre_of_mass():
    """With SPH and gravity, internal forces cancel (Eq 16-17) and the mean
    velocity gains g t exactly (to float rounding)."""
    x = random_atoms(100, 9)
    with Atoms(x, effects={"sph", "gravity"}) as a:
        a.step(20)
        vm = a.velocities.astype(np.float64).mean(0)
    assert np.allclose(vm, [0, -9.8 * 20 * 0.05, 0], atol=1e-3)


def test_walls_keep_atoms_in_box():
    """WALLS: the penalty force and normal damping bring atoms thrown out of
    the box back inside (to within the penalty's penetration)."""
    rng = np.random.default_rng(10)
    x = rng.random((50, 3)).astype(np.float32) * 10
    v = (rng.normal(size=(50, 3)) * 10).astype(np.float32)
    with Atoms(x, v, effects={"walls"}, box_min=(0, 0, 0), box_max=(10, 10, 10),
               wall_stiffness=50.0) as a:
        a.step(400)
        p = a.positions
    assert p.min() > -1.0 and p.max() < 11.0


def test_walls_need_a_box():
    """WALLS without box_min < box_max is rejected, naming box_min."""
    with pytest.raises(errors.OutOfRangeError, match="box_min"):
        Atoms(np.zeros((2, 3)), effects={"walls"})


def test_bullet_pushes_atoms_out():
    """BULLET: atoms inside the moving sphere are projected to its surface
    and move at least at its normal velocity."""
    rng = np.random.default_rng(11)
    x = (rng.random((200, 3)) * 6 - 3).astype(np.float32)
    x[0] = 0  # one exactly at the centre
    with Atoms(x, effects={"bullet"}, bullet_position=(0, 0, 0), bullet_velocity=(1, 0, 0),
               bullet_radius=2.0, dt=0.05) as a:
        a.step(1)
        p = a.positions.astype(np.float64)
        v = a.velocities.astype(np.float64)
    c = np.array([0.05, 0, 0])
    r = np.sqrt(((p - c) ** 2).sum(1))
    assert r.min() >= 2.0 - 1e-5
    was_inside = np.sqrt(((x.astype(np.float64) - c) ** 2).sum(1)) < 2.0
    n = (p - c) / r[:, None]
    vn = (v * n).sum(1)
    assert np.all(vn[was_inside] >= n[was_inside, 0] - 1e-5)


# ---------------------------------------------------------------- hard cases


def test_coincident_atoms_stay_finite():
    """Two atoms at the same position: grad W_spiky is defined as 0 at r = 0
    (2.3.1), so nothing divides by zero; every value stays finite."""
    x = np.float32([[1, 2, 3], [1, 2, 3], [1, 2, 3.5]])
    with Atoms(x) as a:
        f = a.sph_forces()
        a.step(200)
        assert np.isfinite(f).all()
        assert np.isfinite(a.positions).all() and np.isfinite(a.velocities).all()
        assert np.isfinite(a.densities).all()


def test_single_atom_at_rest_stays():
    """One atom alone: density is the self term, no force (Eq 16 has j != i)."""
    with Atoms(np.float32([[5, 5, 5]])) as a:
        a.step(50)
        assert np.array_equal(a.positions, np.float32([[5, 5, 5]]))
        assert np.all(a.velocities == 0)


def test_flying_apart_and_speed_clamp():
    """Atoms flying apart at speeds above max_speed are clamped to it and
    leave each other's reach; positions stay finite far out."""
    x = np.float32([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    v = np.float32([[-1e4, 0, 0], [1e4, 0, 0], [0, 1e4, 0]])
    with Atoms(x, v, max_speed=100.0) as a:
        a.step(1000)
        vv = a.velocities
        p = a.positions
    assert np.isfinite(p).all()
    assert np.sqrt((vv.astype(np.float64) ** 2).sum(1)).max() <= 100.0 * (1 + 1e-6)
    assert np.abs(p).max() > 1000


def test_dt_too_large_rejected():
    """dt above sp_atoms_max_dt = min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu)
    is rejected with OUT_OF_RANGE naming dt and the bound."""
    bound = atoms.max_dt(2)
    assert bound == pytest.approx(min(0.4 * 7 / math.sqrt(20), 0.125 * 49 * 0.05 / 0.5), rel=1e-6)
    with pytest.raises(errors.OutOfRangeError, match=r"dt = 1(\.0*)?: must be <= max_dt = 0\.61"):
        Atoms(np.zeros((2, 3)), dt=1.0)
    Atoms(np.zeros((2, 3)), dt=bound).release()


def test_nan_position_names_index():
    """NaN/Inf positions or velocities: INVALID_ARGUMENT naming the first
    bad index."""
    x = np.zeros((5, 3), np.float32)
    x[3, 1] = np.nan
    x[4, 0] = np.inf
    with pytest.raises(errors.InvalidArgumentError, match=r"positions\[3\]"):
        Atoms(x)
    v = np.zeros((5, 3), np.float32)
    v[2, 2] = np.inf
    with pytest.raises(errors.InvalidArgumentError, match=r"velocities\[2\]"):
        Atoms(np.zeros((5, 3)), v)
    with Atoms(np.zeros((5, 3))) as a:
        with pytest.raises(errors.InvalidArgumentError, match=r"positions\[3\]"):
            a.set(positions=x)


def test_count_out_of_range():
    """count < 1 is OUT_OF_RANGE naming count ([1, 2^24))."""
    with pytest.raises(errors.OutOfRangeError, match="count = 0"):
        Atoms(np.zeros((0, 3)))


def test_release_idempotent():
    a = Atoms(np.zeros((2, 3)))
    a.release()
    a.release()
    with pytest.raises(ValueError):
        a.step(1)


# ---------------------------------------------------------------- defaults


def test_desc_defaults():
    """Zero fields take the documented defaults (h 7, rho0 0.05 from 3.7.1)."""
    d = atoms.resolved_desc(100)
    assert d["kernel_radius"] == 7.0
    assert d["rest_density"] == pytest.approx(0.05)
    assert d["mass"] == pytest.approx(DEFAULT_MASS)
    assert d["stiffness"] == 20.0 and d["viscosity"] == 0.5 and d["dt"] == pytest.approx(0.05)
    assert d["gravity"] == pytest.approx([0, -9.8, 0])
    assert d["max_speed"] == 100.0


def test_default_rest_atoms():
    """3.7.1: 100 atoms, h 7, rho0 0.05, no external forces, relaxed to rest.
    Deterministic for a seed; at rest (no atom faster than REST_EPS after the
    relaxation; plain SPH steps keep it still); one connected blob; densities
    at rho0 (p = 0, Eq 4).

    Distance (N-ATOMS-1): with the default mass 1.75 the thesis' "average
    distance between two fluid atoms has been measured to be 4.8 units" is read as the mean over pairs
    closer than h = 7: 4.95 for seed 0 (4.90-4.95 over seeds 0-5), checked
    within 5 % of 4.8 (the seed spread is 1 %; 5 % is the thesis' one
    printed digit, 4.8 for anything in [4.75, 4.85), plus the blob's seed
    dependence). The other reading, the mean nearest-neighbour distance, is
    1.04 (0.91-1.24 over seeds 0-5): the SPH atoms pair up. It is printed,
    and only checked to stay well above 0 (no collapsed pairs) and below
    the 4.8 that needed mass 8.3."""
    x = atoms.default_rest_atoms(0)
    assert x.dtype == np.float32 and x.shape == (100, 3)
    assert np.array_equal(x, atoms.default_rest_atoms(0))
    assert not np.array_equal(x, atoms.default_rest_atoms(1))
    nn, within = measures.neighbour_distances(x)
    print(f"rest blob (seed 0, mass {atoms.resolved_desc(100)['mass']:g}): mean distance over "
          f"pairs < h {within:.3f}, mean nearest neighbour {nn:.3f}, "
          f"{atoms.rest_steps(0)} relaxation steps")
    assert within == pytest.approx(4.8, rel=0.05)
    assert 0.5 < nn < 2.0
    with Atoms(x) as a:
        rho = a.densities
        a.step(200)
        speed = np.sqrt((a.velocities.astype(np.float64) ** 2).sum(1)).max()
    assert speed < 0.05
    assert np.abs(rho - RHO0).max() < 0.005
    d = np.sqrt(((x[:, None].astype(np.float64) - x[None]) ** 2).sum(-1))
    reach = d < H
    seen, todo = {0}, [0]
    while todo:
        i = todo.pop()
        for j in np.nonzero(reach[i])[0]:
            if j not in seen:
                seen.add(int(j))
                todo.append(int(j))
    assert len(seen) == 100


@pytest.mark.slow
def test_neighbour_search_work_is_linear_in_the_atoms():
    """The uniform grid keeps a step linear in the atom count: at one density
    the candidate pairs per atom stay the same from 10^4 to 10^5 atoms
    (counted by the library, sp_atoms_stats), and the pairs it finds within
    h are exactly the pairs a k-d tree finds (an independent search): the
    grid hands out about 27 / (4 pi / 3) = 6.4 candidates per true neighbour
    (27 cells of side h around a ball of radius h), never fewer."""
    per_atom = {}
    for n in (10000, 100000):
        x = random_atoms(n, 12, side=(n * DEFAULT_MASS / RHO0) ** (1 / 3))
        with Atoms(x) as a:
            a.step(1)
            st = a.stats()
            assert st["density_evaluations"] == 1
            within = cKDTree(x.astype(np.float64)).count_neighbors(cKDTree(x.astype(np.float64)), 7.0)
            assert st["pairs_within_h"] == pytest.approx(within, rel=1e-4)   # float vs double at the rim
            per_atom[n] = st["pairs_tested"] / n
            assert 1.0 < st["pairs_tested"] / st["pairs_within_h"] < 8.0
    assert per_atom[100000] == pytest.approx(per_atom[10000], rel=0.15)
