"""Seeds on the surface (surfpart.seeding, N-SEED-MESH), the field grid's
mesh they come from (surfpart.sizing.surface_mesh) and the count rule
(N-COUNT-AREA): against analytic shapes and a brute-force field."""
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from surfpart import seeding, sizing
from surfpart.sequence import MAX_COUNT, MIN_COUNT, SPACING_PER_R, count_for_area


def _sphere_mesh(radius=1.0, n=64):
    g = np.linspace(-1.3, 1.3, n)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    s = g[1] - g[0]
    v, f, _, _ = marching_cubes(np.sqrt(X * X + Y * Y + Z * Z), radius, spacing=(s, s, s))
    return v - 1.3, f


def test_mesh_seeds_lie_on_the_mesh_evenly_spread():
    v, f = _sphere_mesh()
    area = 4 * math.pi
    n = 3000
    d = sizing.even_spacing(area, n)
    p = seeding.mesh_seeds(v, f, n, d, seed=4)
    assert p.shape == (n, 3) and p.dtype == np.float32
    assert np.abs(np.linalg.norm(p, axis=1) - 1.0).max() < 0.01          # on the (faceted) sphere
    nn = cKDTree(p).query(p, 2)[0][:, 1]
    assert nn.min() > 0.5 * d                                            # no two seeds close together
    assert nn.std() / nn.mean() < 0.2                                    # random seeds: about 0.52
    # spread over the whole sphere: every octant holds its share
    octant = (p[:, 0] > 0) * 4 + (p[:, 1] > 0) * 2 + (p[:, 2] > 0)
    assert np.bincount(octant, minlength=8).min() > 0.8 * n / 8
    assert np.array_equal(p, seeding.mesh_seeds(v, f, n, d, seed=4))    # seeded
    assert seeding.mesh_seeds(np.zeros((0, 3)), np.zeros((0, 3), int), n, d) is None


def test_poisson_subset_is_maximal_and_separated():
    rng = np.random.default_rng(1)
    x = rng.random((4000, 3)) * [1, 1, 0]
    rho = 0.03
    k = seeding.poisson_subset(x, rho, rng)
    tree = cKDTree(x[k])
    assert cKDTree(x[k]).query(x[k], 2)[0][:, 1].min() >= rho          # separated
    assert (tree.query(x)[0] < rho).all()                               # maximal: every point is near one


def test_poisson_subset_is_the_greedy_set_in_priority_order():
    # brute force: visit the points in decreasing priority (the rng's first
    # draw), keep one when no kept point lies within rho
    rng = np.random.default_rng(3)
    x = rng.random((600, 3)) * [1, 1, 0.1]
    rho = 0.06
    prio = np.random.default_rng(9).random(len(x))
    kept = []
    for i in np.argsort(-prio):
        if all(((x[i] - x[j]) ** 2).sum() > rho * rho for j in kept):
            kept.append(i)
    assert np.array_equal(seeding.poisson_subset(x, rho, np.random.default_rng(9)), np.sort(kept))
    assert len(seeding.poisson_subset(np.zeros((0, 3)), rho, rng)) == 0


def test_surface_mesh_of_a_lone_atom_is_its_sphere():
    """F = (1 - r^2 / h^2)^3 = T on the sphere of radius h sqrt(1 - T^(1/3))."""
    h, T = 3.0, 0.3
    v, f, area = sizing.surface_mesh(np.zeros((1, 3)), h, T)
    rad = h * math.sqrt(1 - T ** (1 / 3))
    assert np.abs(np.linalg.norm(v, axis=1) - rad).max() < 0.01 * rad
    assert area == pytest.approx(4 * math.pi * rad * rad, rel=0.01)
    assert sizing.surface_area(np.zeros((1, 3)), h, T) == area


def test_field_grid_matches_a_brute_force_sum():
    rng = np.random.default_rng(3)
    a = rng.random((40, 3))
    h = 0.4
    F, lo, s = sizing.field_grid(a, h, spacing=h / 4)
    idx = np.argwhere(F > 0)[::37]
    pts = lo + idx * s
    d2 = ((pts[:, None, :] - a[None]) ** 2).sum(-1)
    ref = (np.clip(1 - d2 / (h * h), 0, None) ** 3).sum(1)
    np.testing.assert_allclose(F[tuple(idx.T)], ref, rtol=1e-12, atol=1e-12)


def test_count_rule_packs_the_area_at_the_spacing():
    r = 0.025
    d = SPACING_PER_R * r
    n = count_for_area(10.0, r)
    assert n == math.ceil(2 * 10.0 / (math.sqrt(3) * d * d))
    assert count_for_area(1e-9, r) == MIN_COUNT and count_for_area(1e9, r) == MAX_COUNT


def test_surface_mesh_is_shared_between_python_and_float32_sizes(monkeypatch):
    """The count rule (Python floats h, T, spacing, c defaulted) and the
    pipeline (the same sizes read back from the C side at float32, c given)
    make one field grid for one frame, not two; other sizes make their own."""
    calls = []
    grid = sizing.field_grid
    monkeypatch.setattr(sizing, "field_grid", lambda *a, **k: calls.append(1) or grid(*a, **k))
    sizing.clear_mesh_cache()
    a = np.random.default_rng(5).random((30, 3)).astype(np.float32)
    h, T = 0.1, 2.5930005908387246
    first = sizing.surface_mesh(a, h, T, None, "poly6", h / 4)
    f32 = np.float32
    c = 1.0 / (315.0 / (64.0 * math.pi * float(f32(h)) ** 3))
    again = sizing.surface_mesh(a, float(f32(h)), float(f32(T)), float(f32(c)), "poly6", float(f32(h / 4)))
    assert len(calls) == 1 and sizing.LAST_MESH["cached"] and again is first
    sizing.surface_mesh(a, h, 1.01 * T, None, "poly6", h / 4)
    assert len(calls) == 2 and not sizing.LAST_MESH["cached"]
