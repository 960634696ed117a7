"""The mesh seeds' Poisson-disk subset in C (csrc/poisson.c, the greedy set
in priority order) against the vectorised Luby rounds on SciPy's k-d tree
pairs it replaced (surfpart_study.reference.poisson): the same indices, so
the same seeds."""
import numpy as np
import pytest
from skimage.measure import marching_cubes

from surfpart import seeding
from surfpart_study.reference.poisson import poisson_subset_luby


@pytest.mark.parametrize("shape,rho,n", [((1, 1, 0), 0.03, 4000), ((1, 1, 1), 0.08, 5000),
                                         ((1, 0.2, 0.01), 0.02, 3000), ((100, 1, 1), 0.9, 6000)])
def test_poisson_subset_matches_the_luby_rounds(shape, rho, n):
    x = np.random.default_rng(2).random((n, 3)) * shape
    a = seeding.poisson_subset(x, rho, np.random.default_rng(7))
    b = poisson_subset_luby(x, rho, np.random.default_rng(7))
    assert np.array_equal(a, b)


def test_poisson_subset_on_a_far_spread_set_grows_its_cells():
    # a bounding box of far more than 2^22 cells of side rho: the grid's cells
    # grow, the answer does not change
    x = np.random.default_rng(4).random((3000, 3)) * [1e4, 1e4, 1e4]
    x[:1000] = np.random.default_rng(5).random((1000, 3))
    a = seeding.poisson_subset(x, 0.05, np.random.default_rng(1))
    b = poisson_subset_luby(x, 0.05, np.random.default_rng(1))
    assert np.array_equal(a, b)


def test_mesh_seeds_match_the_luby_form(monkeypatch):
    g = np.linspace(-1.3, 1.3, 48)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    v, f, _, _ = marching_cubes(np.sqrt(X * X + Y * Y + Z * Z), 1.0, spacing=(g[1] - g[0],) * 3)
    p = seeding.mesh_seeds(v, f, 2000, 0.07, seed=3)
    monkeypatch.setattr(seeding, "poisson_subset", poisson_subset_luby)
    assert np.array_equal(p, seeding.mesh_seeds(v, f, 2000, 0.07, seed=3))
