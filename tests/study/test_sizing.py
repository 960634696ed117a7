"""Sizes from the surface (DEVIATIONS N-SIZE-1, N-SIZE-2): the
iso-surface area measure against analytic values and an independent
float64 quadrature, the even spacing, and the rule's multiples."""
import math

import numpy as np
import pytest

from surfpart import sizing
from surfpart_study import reference as ref
from surfpart_study.reference import SurfaceParams
from surfpart_study.reference import surface as rsurf

P = SurfaceParams()


def test_reference_quadrature_equals_the_closed_form_for_one_atom():
    """The reference itself: one atom's poly6 surface is the sphere of
    radius h sqrt(1 - T^(1/3)) (N-REF-1)."""
    r = 3.0 * math.sqrt(1 - 0.05 ** (1 / 3))
    assert rsurf.sphere_area(P) == pytest.approx(4 * math.pi * r * r, rel=1e-12)
    assert rsurf.axisymmetric_area([0.0], P) == pytest.approx(rsurf.sphere_area(P), rel=1e-6)


@pytest.mark.parametrize("centre", [(0.0, 0.0, 0.0), (0.37, -12.1, 5.5)])
def test_one_atom_area(centre):
    """One atom: the sphere's area 4 pi h^2 (1 - T^(1/3)) within 1 % on the
    default grid (h / 8), within 0.3 % on a grid twice as fine; the
    measure converges to it (marching cubes over-estimates a sphere's area
    slightly)."""
    exact = rsurf.sphere_area(P)
    a = sizing.surface_area(np.array([centre]))
    fine = sizing.surface_area(np.array([centre]), spacing=3.0 / 16)
    assert abs(a / exact - 1) < 0.01, a / exact
    assert abs(fine / exact - 1) < 0.003, fine / exact
    assert abs(fine / exact - 1) < abs(a / exact - 1)


def test_one_atom_area_spiky_and_other_threshold():
    """The spiky kernel's sphere r = h (1 - T^(1/3)), and another T."""
    for kernel, T, r in (("spiky", 0.05, 3.0 * (1 - 0.05 ** (1 / 3))),
                         ("poly6", 0.3, 3.0 * math.sqrt(1 - 0.3 ** (1 / 3)))):
        a = sizing.surface_area(np.zeros((1, 3)), threshold=T, kernel=kernel)
        assert a == pytest.approx(4 * math.pi * r * r, rel=0.015), (kernel, T)


@pytest.mark.parametrize("distance", [1.0, 2.5, 4.0])
def test_two_overlapping_atoms_area(distance):
    """Two overlapping atoms (the surface of a peanut): the grid measure
    against the float64 quadrature of the surface of revolution
    (surfpart_study.reference.surface.axisymmetric_area) within 1.5 %."""
    exact = rsurf.axisymmetric_area([-distance / 2, distance / 2], P)
    assert rsurf.sphere_area(P) < exact < 2 * rsurf.sphere_area(P)
    atoms = np.array([[-distance / 2, 0.0, 0.0], [distance / 2, 0.0, 0.0]])
    a = sizing.surface_area(atoms)
    assert a == pytest.approx(exact, rel=0.015), a / exact
    # rotated and moved: the same area (the grid is axis-aligned)
    rot = np.array([[0.6, -0.8, 0.0], [0.8, 0.6, 0.0], [0.0, 0.0, 1.0]]) @ np.array([[0.0, 0.6, 0.8],
                                                                                      [1.0, 0.0, 0.0],
                                                                                      [0.0, 0.8, -0.6]])
    b = sizing.surface_area(atoms @ rot.T + [3.3, -1.0, 7.0])
    assert b == pytest.approx(exact, rel=0.015)


def test_field_grid_equals_the_reference_field():
    rng = np.random.default_rng(4)
    atoms = rng.normal(0, 2.0, (7, 3))
    F, lo, s = sizing.field_grid(atoms)
    idx = np.stack([rng.integers(0, n, 400) for n in F.shape], axis=1)
    Fr, _ = ref.field(lo + idx * s, atoms, P.h, P.c)
    np.testing.assert_allclose(F[tuple(idx.T)], Fr, rtol=1e-12, atol=1e-12)
    assert F[0].max() == 0 and F[-1].max() == 0       # closed inside the grid
    assert F.size <= sizing.MAX_VOXELS


def test_no_surface_has_no_area():
    # T above a lone atom's peak F = 1: no surface
    assert sizing.surface_area(np.zeros((1, 3)), threshold=1.5) == 0.0
    with pytest.raises(ValueError, match="threshold"):
        sizing.surface_area(np.zeros((1, 3)), threshold=0.0)
    with pytest.raises(ValueError, match="no atoms"):
        sizing.surface_area(np.zeros((0, 3)))


def test_even_spacing_is_the_hexagonal_packing():
    """n particles of spacing d on a hexagonal lattice take (sqrt 3 / 2) d^2
    each: a lattice patch of 40 x 40 points at spacing 0.5 over its area."""
    d = 0.5
    area = 40 * 40 * math.sqrt(3) / 2 * d * d
    assert sizing.even_spacing(area, 1600) == pytest.approx(d, rel=1e-12)
    assert sizing.even_spacing(4 * area, 1600) == pytest.approx(2 * d, rel=1e-12)
    for bad in ((0.0, 10), (float("nan"), 10), (1.0, 0)):
        with pytest.raises(ValueError):
            sizing.even_spacing(*bad)


def test_auto_sizes_are_the_documented_multiples():
    s = sizing.auto_sizes(1500.0, 65536, bound_radius=25.0, dt=0.05)
    d = sizing.even_spacing(1500.0, 65536)
    assert s.spacing == d
    assert s.sprite_radius == pytest.approx(sizing.SPRITE_PER_D * d)
    assert s.repulsion_radius == pytest.approx(sizing.REPULSION_PER_D * d)
    assert s.repulsion_radius == pytest.approx(2 * s.sprite_radius)     # 3.7.3: the drawn disc
    assert s.resolution == math.ceil(sizing.PIXELS_PER_D * 50.0 / d) and not s.resolution_clamped
    assert s.strength == pytest.approx(sizing.STRENGTH_NUMBER * s.repulsion_radius ** 5 / 0.05 ** 2)
    # four times the particles: half the spacing, twice the pixels
    s4 = sizing.auto_sizes(1500.0, 4 * 65536, bound_radius=25.0, dt=0.05)
    assert s4.spacing == pytest.approx(d / 2) and s4.resolution == pytest.approx(2 * s.resolution, abs=1)
    # the texture limit bounds the resolution, and says so
    big = sizing.auto_sizes(1500.0, 1 << 23, bound_radius=25.0, max_resolution=4096)
    assert big.resolution == 4096 and big.resolution_clamped
    small = sizing.auto_sizes(1500.0, 4, bound_radius=25.0)
    assert small.resolution == sizing.MIN_RESOLUTION and small.resolution_clamped
