"""Tests of surfpart_study.reference, the float64 reference the GPU shaders are tested against.

Pure NumPy/SciPy: no GL, no C library. Each test names the thesis equation
(van Kooten 2006) it checks.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import integrate

from surfpart_study import reference as R

KERNEL_NAMES = ["poly6", "spiky", "potential", "viscosity"]
P0 = R.SurfaceParams()
SURF_R = P0.h * math.sqrt(1.0 - P0.T ** (1.0 / 3.0))   # lone atom: (1 - r^2/h^2)^3 = T


def one(x):
    return np.asarray(x, dtype=float).reshape(1, 3)


def central_gradient(f, x, e=1e-6):
    """The gradient of the scalar field f (one value per row of x) by central
    differences of step e along each axis."""
    fd = np.zeros_like(x)
    for k in range(3):
        xp, xm = x.copy(), x.copy()
        xp[:, k] += e
        xm[:, k] -= e
        fd[:, k] = (f(xp) - f(xm)) / (2 * e)
    return fd


# =========================================================================== kernels

@pytest.mark.parametrize("name", KERNEL_NAMES)
@pytest.mark.parametrize("h", [0.7, 1.5, 3.0, 7.0])
def test_kernel_normalised(name, h):
    """Eq 10: int W dV = int_0^h 4 pi r^2 W(r, h) dr = 1 (Eq 19, 20, 21, Example 1)."""
    K = R.KERNELS[name]
    val, err = integrate.quad(lambda r: 4 * math.pi * r * r * float(K.W(r, h)), 0.0, h,
                              epsabs=1e-13, epsrel=1e-12, limit=200)
    assert val == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_kernel_support_and_even(name):
    """Eq 8-9: W is 0 for r >= h, and (with dW/dr) continuous to 0 at r = h."""
    K = R.KERNELS[name]
    h = 3.0
    r = np.array([h, h * 1.0001, 5 * h, 1e9])
    assert np.all(K.W(r, h) == 0) and np.all(K.dW(r, h) == 0)
    near = h * (1 - 1e-6)
    assert abs(float(K.W(near, h))) < 1e-9 and abs(float(K.dW(near, h))) < 1e-6
    d = np.random.default_rng(0).normal(size=(50, 3))
    np.testing.assert_array_equal(K.grad(d, h), -K.grad(-d, h))  # grad of an even W is odd


def test_potential_is_spiky():
    """Eq 20 (15/(pi h^3)(1 - r/h)^3) equals Example 1 (15/(pi h^6)(h - r)^3)."""
    r = np.linspace(0, 4, 401)
    for h in (0.5, 3.0, 7.0):
        np.testing.assert_allclose(R.W_potential(r, h), R.W_spiky(r, h), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(R.dW_potential(r, h), R.dW_spiky(r, h), rtol=1e-12,
                                   atol=1e-15)


def test_kernel_closed_forms():
    """Values at r = 0: W_poly6(0) = 315/(64 pi h^3) (Eq 19), W_spiky(0) = 15/(pi h^3)
    (Example 1), dW_spiky/dr(0) = -45/(pi h^4) (non-vanishing, as Eq 46 needs),
    dW_poly6/dr(0) = 0 (vanishing gradient, 2.3.3)."""
    h = 3.0
    assert float(R.W_poly6(0.0, h)) == pytest.approx(315 / (64 * math.pi * h ** 3), rel=1e-14)
    assert float(R.W_spiky(0.0, h)) == pytest.approx(15 / (math.pi * h ** 3), rel=1e-14)
    assert float(R.dW_spiky(0.0, h)) == pytest.approx(-45 / (math.pi * h ** 4), rel=1e-14)
    assert float(R.dW_poly6(0.0, h)) == 0.0
    assert math.isinf(R.KERNELS["viscosity"].W0(h))


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_kernel_derivative_finite_difference(name):
    """dW/dr of Eq 19, 20, 21 and Example 1 against central differences."""
    K = R.KERNELS[name]
    h = 3.0
    r = np.linspace(0.05 * h, 0.95 * h, 37)
    e = 1e-6
    fd = (K.W(r + e, h) - K.W(r - e, h)) / (2 * e)
    np.testing.assert_allclose(K.dW(r, h), fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", ["poly6", "viscosity"])
def test_kernel_laplacian(name):
    """Laplacian W'' + 2 W'/r against differences of dW/dr; for Eq 21 it is the
    printed 45/(pi h^6)(h - r), positive inside the support (2.3.3)."""
    K = R.KERNELS[name]
    h = 3.0
    r = np.linspace(0.05 * h, 0.95 * h, 37)
    e = 1e-6
    lap_fd = (K.dW(r + e, h) - K.dW(r - e, h)) / (2 * e) + 2 * K.dW(r, h) / r
    np.testing.assert_allclose(K.lap(r, h), lap_fd, rtol=1e-6, atol=1e-9)
    if name == "viscosity":
        np.testing.assert_allclose(K.lap(r, h), 45 / (math.pi * h ** 6) * (h - r), rtol=1e-14)
        assert np.all(K.lap(r, h) > 0)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_grad_vector(name):
    """grad W(d, h) = dW/dr d/|d| against 3D central differences of W(|d|); 0 at d = 0
    (2.3.1, last paragraph) for every kernel, including spiky (whose dW/dr(0) != 0)
    and viscosity (which diverges at 0)."""
    K = R.KERNELS[name]
    h = 3.0
    rng = np.random.default_rng(1)
    d = rng.normal(size=(40, 3))
    d *= (rng.uniform(0.1, 0.9, 40) * h / np.linalg.norm(d, axis=1))[:, None]
    fd = central_gradient(lambda q: K.W(np.linalg.norm(q, axis=1), h), d)
    np.testing.assert_allclose(K.grad(d, h), fd, rtol=1e-5, atol=1e-8)
    g0 = R.grad_W(np.zeros((3, 3)), h, name)
    assert np.all(g0 == 0) and np.all(np.isfinite(g0))


def test_registry_ids():
    """The integer ids the GLSL side selects kernels by: poly6 = 0, spiky = 1."""
    assert R.KERNELS["poly6"].id == 0 and R.KERNELS["spiky"].id == 1
    assert R.get_kernel(0) is R.KERNELS["poly6"] and R.get_kernel(1) is R.KERNELS["spiky"]
    assert len({k.id for k in R.KERNELS.values()}) == len(R.KERNELS)
    with pytest.raises(ValueError):
        R.get_kernel("gauss")
    with pytest.raises(ValueError):
        R.get_kernel(99)


# =========================================================================== Eq 43

def test_defaults():
    """SurfaceParams defaults (3.7.1: h = 3; N-REF-1: c = 1/W_poly6(0,3), T = 0.05)."""
    p = R.SurfaceParams()
    assert (p.h, p.T, p.phi, p.dt, p.max_step, p.kernel) == (3.0, 0.05, 8.0, 0.05, 0.5, "poly6")
    assert p.c == pytest.approx(1 / float(R.W_poly6(0.0, 3.0)), rel=1e-15)
    assert p.eps_grad == 1e-6 and p.grad_eps == pytest.approx(1e-6 * p.c * R.W_poly6(0.0, 3.0) / 3.0, rel=1e-12)
    assert p.use_env is True
    q = R.SurfaceParams.for_radius(1.5)
    assert q.c == pytest.approx(1 / float(R.W_poly6(0.0, 1.5))) and q.eps_grad == 1e-6
    F, _ = R.field(one([0.3, 0, 0]), np.zeros((1, 3)), q.h, q.c)
    assert F[0] == pytest.approx((1 - 0.3 ** 2 / 1.5 ** 2) ** 3)


def test_lone_atom_peak_and_surface_radius():
    """Eq 43 with c = 1/W(0,h): a lone atom has F(a) = 1 and F = (1 - r^2/h^2)^3,
    so its surface F = T is the sphere r = h sqrt(1 - T^(1/3))."""
    a = np.array([[1.0, -2.0, 0.5]])
    F, G = R.field(a, a)
    assert F[0] == pytest.approx(1.0, rel=1e-14) and np.all(G == 0)
    x = a + np.array([[SURF_R, 0, 0], [0, -SURF_R, 0], [0, 0, SURF_R]])
    F, _ = R.field(x, a)
    np.testing.assert_allclose(F, P0.T, rtol=1e-12)
    np.testing.assert_allclose(R.residual(x, a, P0), 0, atol=1e-11)


@pytest.mark.parametrize("kernel", ["poly6", "spiky"])
def test_field_gradient_finite_difference(kernel):
    """F^x of Eq 43 against central differences of F."""
    rng = np.random.default_rng(2)
    atoms = rng.uniform(-3, 3, (30, 3))
    x = rng.uniform(-4, 4, (60, 3))
    h = 3.0
    c = R.default_c(h, kernel)
    F, G = R.field(x, atoms, h, c, kernel)
    fd = central_gradient(lambda q: R.field(q, atoms, h, c, kernel)[0], x)
    np.testing.assert_allclose(G, fd, rtol=1e-6, atol=1e-7)
    # and the brute force over every atom gives the same numbers as the k-d tree path
    Fd, Gd = R.field(x, atoms, h, c, kernel, dense=True)
    np.testing.assert_allclose(F, Fd, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(G, Gd, rtol=1e-13, atol=1e-15)


def test_field_is_plain_sum():
    """Eq 43 literally: c sum_j W(|x - a_j|, h), against a hand-written loop."""
    rng = np.random.default_rng(3)
    atoms = rng.uniform(-2, 2, (12, 3))
    x = rng.uniform(-3, 3, (7, 3))
    F, _ = R.field(x, atoms)
    for i in range(7):
        s = sum(float(R.W_poly6(np.linalg.norm(x[i] - a), 3.0)) for a in atoms)
        assert F[i] == pytest.approx(P0.c * s, rel=1e-12, abs=1e-15)


def test_field_no_atoms():
    F, G = R.field(np.zeros((4, 3)), np.zeros((0, 3)))
    assert np.all(F == 0) and np.all(G == 0)


# =========================================================================== Eq 36

def test_fq_qdot_is_time_derivative():
    """Eq 49-51: F^q . qdot = sum_j (-F^{x-aj}) . v_j equals d/dt F(p, a + v t) at t = 0."""
    rng = np.random.default_rng(4)
    atoms = rng.uniform(-2, 2, (20, 3))
    vel = rng.normal(size=(20, 3))
    p = rng.uniform(-3, 3, (50, 3))
    t = R.constraint_terms(p, atoms, vel, P0)
    e = 1e-6
    fd = (R.field(p, atoms + e * vel)[0] - R.field(p, atoms - e * vel)[0]) / (2 * e)
    np.testing.assert_allclose(t["Fq_qdot"], fd, rtol=1e-6, atol=1e-8)


def test_p_env_weighted_average():
    """Eq 37 (velocities, ERRATA) with the weights of Eq 38, w_j = |F^{aj}| = |F^{x-aj}|,
    against a hand computation for two atoms."""
    atoms = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    vel = np.array([[1.0, 0, 0], [0.0, 3.0, 0]])
    p = one([0.5, 0.7, 0.0])
    t = R.constraint_terms(p, atoms, vel, P0)
    w = [abs(P0.c * float(R.dW_poly6(np.linalg.norm(p[0] - a), 3.0))) for a in atoms]
    expect = (w[0] * vel[0] + w[1] * vel[1]) / (w[0] + w[1])
    np.testing.assert_allclose(t["P_env"][0], expect, rtol=1e-12)
    assert t["count"][0] == 2


@pytest.mark.parametrize("r", [0.6, 1.5, 2.0, 2.3, 2.45, 2.6, 2.8])
def test_feedback_radial_and_reduces_residual(r):
    """Eq 36 with phi (F - T) (ERRATA), one atom at rest, P = 0: the velocity is radial
    (along F^x), outward inside the surface and inward outside, it satisfies
    F^x . v = -phi (F - T) (Eq 33 with the fix) when not clipped, and the step
    lowers |F - T|."""
    a = np.zeros((1, 3))
    u = np.array([0.48, -0.6, 0.64])
    p = one(r * u)
    p1, v, s = R.constraint_step(p, np.zeros((1, 3)), a, np.zeros((1, 3)), P0)
    assert np.linalg.norm(np.cross(v[0], u)) <= 1e-12 * max(1.0, np.linalg.norm(v))
    radial = float(v[0] @ u)
    assert radial > 0 if r < SURF_R else radial < 0
    F, G = R.field(p, a)
    if s[0] == R.STATUS_OK:
        assert float(G[0] @ v[0]) == pytest.approx(-P0.phi * (F[0] - P0.T), rel=1e-12)
    else:
        assert s[0] == R.STATUS_CLIPPED
        assert np.linalg.norm(v[0]) * P0.dt == pytest.approx(P0.max_step, rel=1e-12)
    assert R.residual(p1, a, P0)[0] < R.residual(p, a, P0)[0]


def test_feedback_converges():
    """Repeated steps drive particles onto F = T (Eq 27) from inside and outside."""
    a = np.zeros((1, 3))
    rng = np.random.default_rng(5)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    p = u * rng.uniform(0.3, 2.9, 200)[:, None]
    for _ in range(200):
        p, v, s = R.constraint_step(p, np.zeros_like(p), a, np.zeros((1, 3)), P0)
    assert np.all(s == R.STATUS_OK)
    assert R.residual(p, a, P0).max() < 1e-10


def test_moving_atom_env_velocity():
    """Figures 11-12: an atom moving at constant velocity with the particle on its
    surface. With P = P_env (Eq 37, 41) the particle moves with the atom; with
    P = 0 (use_env=False) its velocity lies along the gradient only, and for a
    velocity orthogonal to F^q it does not move at all (Figure 11)."""
    a = np.array([[0.5, -1.0, 2.0]])
    vel = np.array([[0.3, -0.8, 0.5]])
    u = np.array([0.6, 0.0, 0.8])
    p = a + SURF_R * u
    _, v, s = R.constraint_step(p, np.zeros((1, 3)), a, vel, P0)
    assert s[0] == R.STATUS_OK
    np.testing.assert_allclose(v[0], vel[0], rtol=1e-10, atol=1e-12)

    noenv = P0.replace(use_env=False)
    _, v, s = R.constraint_step(p, np.zeros((1, 3)), a, vel, noenv)
    assert s[0] == R.STATUS_OK
    assert np.linalg.norm(np.cross(v[0], u)) < 1e-12
    np.testing.assert_allclose(v[0], (vel[0] @ u) * u, rtol=1e-10, atol=1e-12)

    ortho = np.array([[0.8, 0.0, -0.6]])   # orthogonal to u: Figure 11
    _, v, _ = R.constraint_step(p, np.zeros((1, 3)), a, ortho, noenv)
    np.testing.assert_allclose(v[0], 0, atol=1e-12)


def test_figure12_lag():
    """Figure 12: with P = 0 the particle lags and ends on the line through the atom
    along its velocity, behind it; with P_env it keeps its place on the surface."""
    vel = np.array([[1.0, 0, 0]])
    for env, expect in ((True, [0, SURF_R, 0]), (False, [-SURF_R, 0, 0])):
        params = P0.replace(use_env=env)
        a = np.zeros((1, 3))
        p = one([0, SURF_R, 0])
        for _ in range(2000):
            p, _, _ = R.constraint_step(p, np.zeros((1, 3)), a, vel, params)
            a = a + vel * params.dt
        np.testing.assert_allclose((p - a)[0], expect, atol=1e-6)


def test_lost_particle():
    """No atom within h: F = 0, the particle is lost: velocity 0, position kept,
    status 1, all finite (Eq 36 would divide by F^x . F^x = 0)."""
    a = np.zeros((2, 3))
    p = np.array([[10.0, 0, 0], [0, 3.0, 0], [0, 0, -3.0 - 1e-12]])
    P_rep = np.ones_like(p)
    p1, v, s = R.constraint_step(p, P_rep, a, np.ones((2, 3)), P0)
    assert np.all(s == R.STATUS_LOST)
    assert np.all(v == 0) and np.array_equal(p1, p)
    assert np.all(np.isfinite(p1))


def test_degenerate_gradient():
    """F^x . F^x < eps_grad^2 (the gap in Eq 36): at an atom's centre (poly6 has
    zero gradient there) and midway between two equal atoms. No correction:
    velocity = P, status 2, finite."""
    a = np.array([[0.0, 0, 0], [4.0, 0, 0]])
    vel = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    p = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    P_rep = np.array([[0.1, 0, 0], [0, 0.2, 0]])
    p1, v, s, t = R.constraint_step(p, P_rep, a, vel, P0, return_terms=True)
    assert np.all(s == R.STATUS_DEGENERATE)
    np.testing.assert_allclose(v, t["P_env"] + P_rep, rtol=1e-15)
    np.testing.assert_array_equal(t["P_env"][0], 0)            # no weight: sum w = 0
    np.testing.assert_allclose(t["P_env"][1], vel[0])           # equal weights, equal v
    np.testing.assert_allclose(p1, p + v * P0.dt)
    assert np.all(np.isfinite(v))


def test_degenerate_threshold_is_eps_c_over_h():
    """The degenerate test is |F^x| < eps_grad c W(0, h) / h (as the C side, N-REF-3): near a
    lone atom's centre |F^x| ~ 6 r / h^2 (c = 1/W(0,h)), so r at half the threshold
    radius is degenerate and at twice it is not."""
    a = np.zeros((1, 3))
    r_thr = P0.grad_eps * P0.h ** 2 / 6.0
    for r, want in ((0.5 * r_thr, {R.STATUS_DEGENERATE}), (2 * r_thr, {R.STATUS_OK, R.STATUS_CLIPPED})):
        _, _, s, t = R.constraint_step(one([r, 0, 0]), np.zeros((1, 3)), a, np.zeros((1, 3)), P0,
                                       return_terms=True)
        assert s[0] in want
        assert (np.linalg.norm(t["Fx"][0]) < P0.grad_eps) == (s[0] == R.STATUS_DEGENERATE)


def test_step_bound_clips():
    """The step bound (ERRATA gap): near the kernel's edge F^x is tiny and Eq 36's
    correction huge; it is clipped to |corr| dt = max_step, status 3."""
    a = np.zeros((1, 3))
    p = one([2.97, 0, 0])
    _, v, s, t = R.constraint_step(p, np.zeros((1, 3)), a, np.zeros((1, 3)), P0, return_terms=True)
    assert s[0] == R.STATUS_CLIPPED
    assert np.linalg.norm(v[0]) * P0.dt == pytest.approx(P0.max_step, rel=1e-12)
    assert v[0, 0] < 0   # still towards the surface
    lam_full = P0.phi * (t["F"][0] - P0.T) / float(t["Fx"][0] @ t["Fx"][0])
    assert abs(lam_full) * np.linalg.norm(t["Fx"][0]) * P0.dt > P0.max_step
    # a wider bound does not clip the same particle
    _, v2, s2 = R.constraint_step(p, np.zeros((1, 3)), a, np.zeros((1, 3)),
                                  P0.replace(max_step=1e9))
    assert s2[0] == R.STATUS_OK and np.linalg.norm(v2[0]) > np.linalg.norm(v[0])


def test_constraint_tree_equals_dense():
    """The k-d tree restriction to atoms within h is exact: same result as the sum over
    every atom, including status."""
    rng = np.random.default_rng(6)
    atoms = rng.uniform(-6, 6, (300, 3))
    vel = rng.normal(size=(300, 3))
    p = rng.uniform(-9, 9, (3000, 3))
    P_rep = rng.normal(size=(3000, 3)) * 0.1
    a = R.constraint_step(p, P_rep, atoms, vel, P0)
    b = R.constraint_step(p, P_rep, atoms, vel, P0, dense=True)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(a[2], b[2])
    assert set(np.unique(a[2])) >= {R.STATUS_OK, R.STATUS_LOST, R.STATUS_CLIPPED}


def test_constraint_many_neighbours():
    """More atoms within h than the first k-nearest query asks for (32): still all."""
    rng = np.random.default_rng(7)
    atoms = rng.uniform(-1, 1, (500, 3))
    p = rng.uniform(-2, 2, (50, 3))
    t1 = R.constraint_terms(p, atoms, np.ones_like(atoms), P0)
    t2 = R.constraint_terms(p, atoms, np.ones_like(atoms), P0, dense=True)
    assert t1["count"].max() > 100
    np.testing.assert_array_equal(t1["count"], t2["count"])
    np.testing.assert_allclose(t1["F"], t2["F"], rtol=1e-12)


def test_empty_inputs():
    """No particles, or no atoms (every particle lost): finite, right shapes."""
    p1, v, s = R.constraint_step(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((3, 3)),
                                 np.zeros((3, 3)), P0)
    assert p1.shape == (0, 3) and v.shape == (0, 3) and s.shape == (0,)
    p = np.ones((4, 3))
    p1, v, s = R.constraint_step(p, np.zeros((4, 3)), np.zeros((0, 3)), np.zeros((0, 3)), P0)
    assert np.all(s == R.STATUS_LOST) and np.array_equal(p1, p) and np.all(v == 0)


def test_p_rep_enters_eq41():
    """Eq 41: P = P_env + P_repulsion; a tangential P_rep on the surface of a resting
    atom survives Eq 36 unchanged (F^x . P = 0)."""
    a = np.zeros((1, 3))
    p = one([SURF_R, 0, 0])
    P_rep = one([0, 0.3, -0.2])
    _, v, s = R.constraint_step(p, P_rep, a, np.zeros((1, 3)), P0)
    np.testing.assert_allclose(v, P_rep, atol=1e-12)


# =========================================================================== Eq 45-48

def test_repulsion_two_particles_by_hand():
    """Eq 45-46 for two particles at distance d < h': sigma = c W(0) + c W(d) each
    (self term, ERRATA), forces c |dW/dr(d)| along the separation, pushing apart."""
    h, c, d = 1.0, 2.5, 0.4
    p = np.array([[0.0, 0, 0], [d, 0, 0]])
    f, s = R.repulsion_density(p, h, c)
    W0 = 15 / (math.pi * h ** 3)
    Wd = 15 / (math.pi * h ** 6) * (h - d) ** 3
    dW = 45 / (math.pi * h ** 6) * (h - d) ** 2
    np.testing.assert_allclose(s, [c * (W0 + Wd)] * 2, rtol=1e-14)
    np.testing.assert_allclose(f, [[-c * dW, 0, 0], [c * dW, 0, 0]], rtol=1e-14)


def test_repulsion_edge_cases():
    """r >= h' contributes nothing; coincident particles add W(0) to sigma but no force
    (grad W(0) = 0, 2.3.1); Newton's third law: forces sum to 0."""
    h, c = 1.0, 1.0
    W0 = 15 / math.pi
    f, s = R.repulsion_density(np.array([[0.0, 0, 0], [1.0, 0, 0]]), h, c)
    np.testing.assert_allclose(s, [W0, W0])
    np.testing.assert_array_equal(f, 0)
    f, s = R.repulsion_density(np.array([[0.5, 0.5, 0.5]] * 2), h, c)
    np.testing.assert_allclose(s, [2 * W0, 2 * W0])
    np.testing.assert_array_equal(f, 0)
    rng = np.random.default_rng(8)
    p = rng.uniform(0, 3, (400, 3))
    f, s = R.repulsion_density(p, 0.6, 1.7)
    np.testing.assert_allclose(f.sum(axis=0), 0, atol=1e-9)
    assert np.all(s >= 1.7 * 15 / (math.pi * 0.6 ** 3) - 1e-12)


def test_repulsion_matches_brute_loop():
    """Eq 45-46 against an O(n^2) loop over every pair."""
    rng = np.random.default_rng(9)
    p = rng.uniform(0, 2, (60, 3))
    h, c = 0.5, 0.8
    f, s = R.repulsion_density(p, h, c)
    fs = np.zeros_like(p)
    ss = np.full(60, c * float(R.W_spiky(0.0, h)))
    for i in range(60):
        for j in range(60):
            if i != j:
                d = p[i] - p[j]
                ss[i] += c * float(R.W_spiky(np.linalg.norm(d), h))
                fs[i] -= c * R.grad_W_spiky(d, h)
    np.testing.assert_allclose(s, ss, rtol=1e-12)
    np.testing.assert_allclose(f, fs, rtol=1e-10, atol=1e-12)


def test_repulsion_pairs():
    """The pair-restricted Eq 45-46 equals the full one given all pairs (either order,
    duplicated, or as both directed rows); with pairs missing it lacks exactly them."""
    rng = np.random.default_rng(10)
    p = rng.uniform(0, 2, (200, 3))
    h, c = 0.4, 1.3
    f, s = R.repulsion_density(p, h, c)
    pr = R.true_pairs(p, h)
    for pairs, directed in ((pr, False), (pr[:, ::-1], False), (np.vstack([pr, pr]), False),
                            (np.vstack([pr, pr[:, ::-1]]), True)):
        f2, s2 = R.repulsion_density_pairs(p, h, c, pairs, directed=directed)
        np.testing.assert_allclose(f2, f, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s2, s, rtol=1e-12)
    # one direction only: the receiver gets the contribution, the source nothing
    i, j = pr[0]
    f3, s3 = R.repulsion_density_pairs(p, h, c, pr[:1], directed=True)
    W0 = c * float(R.W_spiky(0.0, h))
    assert s3[i] > W0 and s3[j] == pytest.approx(W0)
    np.testing.assert_array_equal(f3[j], 0)
    # no pairs: self term only
    f4, s4 = R.repulsion_density_pairs(p, h, c, np.zeros((0, 2), int))
    np.testing.assert_allclose(s4, W0)
    np.testing.assert_array_equal(f4, 0)


def _brute_pairs(p, h):
    n = len(p)
    out = [(i, j) for i in range(n) for j in range(i + 1, n) if np.linalg.norm(p[i] - p[j]) < h]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def test_true_pairs_brute_force():
    """true_pairs (k-d tree) equals the O(n^2) brute force, strict r < h'."""
    rng = np.random.default_rng(11)
    p = rng.uniform(0, 3, (300, 3))
    np.testing.assert_array_equal(R.true_pairs(p, 0.5), _brute_pairs(p, 0.5))
    q = np.array([[0.0, 0, 0], [0.5, 0, 0], [0.25, 0, 0], [5, 5, 5]])
    np.testing.assert_array_equal(R.true_pairs(q, 0.5), [[0, 2], [1, 2]])
    assert R.true_pairs(q[:1], 1.0).shape == (0, 2)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-2, 2, allow_nan=False)] * 3), min_size=0, max_size=25),
       st.floats(0.05, 2.0))
def test_true_pairs_property(pts, h):
    """true_pairs equals brute force for arbitrary small point sets (hypothesis)."""
    p = np.array(pts, dtype=float).reshape(-1, 3)
    np.testing.assert_array_equal(R.true_pairs(p, h), _brute_pairs(p, h))


def test_repulsion_velocity_step():
    """Eq 47: P_new = P_old + f dt; with damping, times max(0, 1 - damping dt)."""
    P = np.array([[1.0, 2, 3]])
    f = np.array([[0.5, -1, 0]])
    np.testing.assert_allclose(R.repulsion_velocity_step(P, f, 0.1), [[1.05, 1.9, 3.0]])
    np.testing.assert_allclose(R.repulsion_velocity_step(P, f, 0.1, damping=2.0),
                               0.8 * np.array([[1.05, 1.9, 3.0]]))
    np.testing.assert_array_equal(R.repulsion_velocity_step(P, f, 0.1, damping=50.0), 0)


def test_tangential():
    """The tangential option for Eq 47 (ERRATA): the normal part of P is removed
    (n = gradF / |gradF|); idempotent; a zero normal leaves P unchanged."""
    rng = np.random.default_rng(12)
    P = rng.normal(size=(100, 3))
    g = rng.normal(size=(100, 3)) * rng.uniform(0.01, 10, (100, 1))
    Pt = R.tangential(P, g)
    np.testing.assert_allclose(np.sum(Pt * g, axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(R.tangential(Pt, g), Pt, atol=1e-14)
    n = g / np.linalg.norm(g, axis=1, keepdims=True)
    np.testing.assert_allclose(P - Pt, np.sum(P * n, axis=1, keepdims=True) * n, atol=1e-12)
    np.testing.assert_array_equal(R.tangential(P[:2], np.zeros((2, 3))), P[:2])


def test_dispersion_moves_is_eq42():
    """Eq 48 is the solution of Eq 42: moving one particle's self term k = c W(0, h')
    from x to y lowers (sigma_x - sigma_y)^2 exactly when sigma_x - sigma_y > k."""
    h, c = 0.8, 1.7
    k = c * float(R.W_spiky(0.0, h))
    rng = np.random.default_rng(13)
    si = rng.uniform(0, 5 * k, 2000)
    sj = rng.uniform(0, 5 * k, 2000)
    moves = R.dispersion_moves(si, sj, 1.0, c, h)
    eq42 = ((si - k) - (sj + k)) ** 2 < (si - sj) ** 2
    np.testing.assert_array_equal(moves, eq42)
    assert not R.dispersion_moves(k * 1.5, 0.0, 2.0, c, h)
    assert R.dispersion_moves(k * 2.5, 0.0, 2.0, c, h)
