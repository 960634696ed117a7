"""Tests of surfpart_study.measures (pure NumPy/SciPy; no GL, no C library)."""
import math

import numpy as np
import pytest

from surfpart_study import measures as M
from surfpart_study import reference as R

P0 = R.SurfaceParams()
SURF_R = P0.h * math.sqrt(1.0 - P0.T ** (1.0 / 3.0))


def fibonacci_sphere(n, radius):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = math.pi * (3 - math.sqrt(5)) * i
    s = np.sqrt(1 - z * z)
    return radius * np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


# =========================================================================== Eq 27

def test_surface_residual():
    """|F - T| / T (Eq 27, 43) is 0 on a lone atom's surface sphere; lost particles
    (F = 0) are reported apart and do not enter the statistics."""
    a = np.zeros((1, 3))
    on = fibonacci_sphere(500, SURF_R)
    far = np.array([[10.0, 0, 0], [0, -20.0, 0]])
    r = M.surface_residual(np.vstack([on, far]), a, P0)
    assert r["max"] < 1e-10 and r["mean"] < 1e-10 and r["p99"] < 1e-10
    assert r["frac_below"] == 1.0
    assert r["n"] == 502 and r["n_lost"] == 2 and r["lost_frac"] == pytest.approx(2 / 502)
    centre = M.surface_residual(a, a, P0)   # F = 1 at the centre: residual (1 - T) / T
    assert centre["max"] == pytest.approx((1 - P0.T) / P0.T)
    assert centre["frac_below"] == 0.0
    allost = M.surface_residual(far, a, P0)
    assert allost["lost_frac"] == 1.0 and math.isnan(allost["mean"])


# =========================================================================== Eq 31

def test_density_evenness_matches_double_sum():
    """E_norm is Eq 31 (sum_i sum_j (sigma_i - sigma_j)^2) over n^2, computed in O(n)."""
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 300):
        s = rng.uniform(1, 3, n)
        e = M.density_evenness(s)
        double = np.sum((s[:, None] - s[None, :]) ** 2) / n ** 2
        assert e["E_norm"] == pytest.approx(double, rel=1e-12, abs=1e-15)
        assert e["cv"] == pytest.approx(np.std(s) / np.mean(s), rel=1e-12, abs=1e-15)
        ident = (2 * n * np.sum(s ** 2) - 2 * np.sum(s) ** 2) / n ** 2
        assert e["E_norm"] == pytest.approx(ident, rel=1e-9, abs=1e-12)


def test_density_evenness_even():
    e = M.density_evenness(np.full(1000, 4.2))
    assert e["E_norm"] < 1e-25 and e["cv"] < 1e-14


# =========================================================================== 3.6.4

def test_recall():
    """recall: the fraction of true pairs found, pairs unordered."""
    t = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    assert M.recall(t, t) == 1.0
    assert M.recall(t[:, ::-1], t) == 1.0
    assert M.recall(t[:2], t) == 0.5
    assert M.recall(np.vstack([t[:2], t[:2], [[7, 8]], [[3, 3]]]), t) == 0.5
    assert M.recall(np.zeros((0, 2), int), t) == 0.0
    assert M.recall(t, np.zeros((0, 2), int)) == 1.0
    # directed rows from an image-space search: one direction suffices
    assert M.recall(np.array([[1, 0], [3, 2]]), t) == 0.5


def test_ortho_layout():
    """ortho returns glOrtho in OpenGL's column-major order; clip_matrix reads it back."""
    m = M.ortho(-1, 3, -2, 2, 0.5, 10)
    Mx = M.clip_matrix(m)
    assert Mx[0, 3] == pytest.approx(-0.5) and Mx[3, 3] == 1.0   # translation in column 3
    np.testing.assert_array_equal(m[12:15], Mx[:3, 3])           # GL layout: m[12..14]
    np.testing.assert_array_equal(M.clip_matrix(Mx, layout="math"), Mx)
    x = np.array([3.0, 2.0, -10.0, 1.0])                          # the (right, top, far) corner
    np.testing.assert_allclose(Mx @ x, [1, 1, 1, 1])


def test_hidden_fraction():
    """3.6.4 pass 1: of the particles in one pixel only the front-most is stored.
    Looking down -z (glOrtho), larger z is nearer the eye."""
    proj = M.ortho(-1, 1, -1, 1, -5, 5)       # eye at z = +5 .. -5, looks along -z
    p = np.array([[0.1, 0.1, 0.0], [0.1, 0.1, 1.0], [0.1, 0.1, -1.0], [-0.5, -0.5, 0.0]])
    fm = M.front_most(p, proj, 4)
    np.testing.assert_array_equal(fm["front"], [False, True, False, True])
    assert fm["pixel"][0] == fm["pixel"][1] == fm["pixel"][2]
    assert fm["pixel"][0] == 2 * 4 + 2 and fm["pixel"][3] == 1 * 4 + 1
    assert M.hidden_fraction(p, proj, 4) == 0.5
    # the same as a (4, 4) array in math layout
    assert M.hidden_fraction(p, M.clip_matrix(proj), 4, layout="math") == 0.5
    # outside the clip volume: not stored, so hidden
    q = np.vstack([p, [[2.0, 0, 0], [0, 0, 6.0]]])
    assert M.hidden_fraction(q, proj, 4) == pytest.approx(4 / 6)
    # equal depth: the first drawn (lowest index) wins under GL_LESS
    e = np.array([[0.3, 0.3, 0.2], [0.3, 0.3, 0.2]])
    np.testing.assert_array_equal(M.front_most(e, proj, (8, 2))["front"], [True, False])
    # every particle in its own pixel: nothing hidden
    g = np.stack(np.meshgrid(np.linspace(-0.9, 0.9, 10), np.linspace(-0.9, 0.9, 10)), -1).reshape(-1, 2)
    g = np.hstack([g, np.zeros((100, 1))])
    assert M.hidden_fraction(g, proj, 10) == 0.0
    assert M.hidden_fraction(g, proj, 1) == pytest.approx(0.99)


# =========================================================================== coverage

def test_surface_samples_on_surface():
    """Newton-projected samples satisfy F = T (Eq 43) and, for a lone atom, lie on the
    sphere r = h sqrt(1 - T^(1/3)) with directions spread evenly; seeded."""
    a = np.array([[1.0, 2.0, 3.0]])
    s = M.surface_samples(a, P0, 4000, seed=1)
    assert s.shape == (4000, 3)
    assert R.residual(s, a, P0).max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(s - a, axis=1), SURF_R, rtol=1e-9)
    u = (s - a) / SURF_R
    assert np.linalg.norm(u.mean(axis=0)) < 0.05
    np.testing.assert_array_equal(s, M.surface_samples(a, P0, 4000, seed=1))
    rng = np.random.default_rng(2)
    atoms = rng.uniform(-4, 4, (40, 3))
    s2 = M.surface_samples(atoms, P0, 3000, seed=3)
    assert s2.shape == (3000, 3) and R.residual(s2, atoms, P0).max() < 1e-9


def test_coverage_dense_and_sparse():
    """Coverage near 1 for a dense particle sampling of a lone atom's surface sphere,
    and for one particle the spherical cap fraction rho^2 / (4 R^2)."""
    a = np.zeros((1, 3))
    dense = fibonacci_sphere(3000, SURF_R)
    c = M.coverage(dense, a, P0, radius=0.2, n_samples=20000)
    assert c["n_samples"] == 20000 and c["fraction"] > 0.999
    rho = 1.0
    c1 = M.coverage(np.array([[0, 0, SURF_R]]), a, P0, radius=rho, n_samples=20000)
    expect = rho ** 2 / (4 * SURF_R ** 2)
    assert c1["fraction"] == pytest.approx(expect, abs=4 * math.sqrt(expect / 20000))
    few = fibonacci_sphere(5, SURF_R)                       # caps far apart: 5 caps
    e5 = 5 * 0.3 ** 2 / (4 * SURF_R ** 2)
    assert M.coverage(few, a, P0, radius=0.3)["fraction"] == pytest.approx(
        e5, abs=4 * math.sqrt(e5 / 20000))
    assert e5 < 0.02
    assert M.coverage(np.zeros((0, 3)), a, P0, radius=0.3)["fraction"] == 0.0
