"""The float64 reference labelling of the iso-surface's components (
surfpart_study.reference.components) against analytic cases: a sphere is one
component, two separated spheres two, a hollow shell two (outer and cavity),
a torus one; the areas against the closed form of a lone atom's sphere; and
which components hold particles."""
import math

import numpy as np
import pytest

from surfpart_study.reference import SurfaceParams
from surfpart_study.reference import components as rc
from surfpart_study.reference import surface as rsurf

P = SurfaceParams()
R_ATOM = 3.0 * math.sqrt(1 - 0.05 ** (1 / 3))     # a lone atom's surface radius (N-REF-1)


def fibonacci_sphere(n, radius, centre=(0.0, 0.0, 0.0)):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = math.pi * (3 - math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.c_[r * np.cos(phi), r * np.sin(phi), z] * radius + np.asarray(centre)


def test_one_sphere_is_one_component_with_its_area():
    c = rc.label_surfaces(np.zeros((1, 3)), P)
    assert c.count == 1
    # marching cubes at h / 6 over-estimates a sphere by ~2 %
    assert c.areas[0] == pytest.approx(rsurf.sphere_area(P), rel=0.03)
    # every crossing point lies on the sphere, within the linear
    # interpolation's error on a grid of spacing h / 6 = 0.5 (0.064 measured)
    assert c.spacing == pytest.approx(0.5)
    assert np.abs(np.linalg.norm(c.points, axis=1) - R_ATOM).max() < 0.1


@pytest.mark.parametrize("gap", [6.5, 20.0])
def test_two_separated_spheres_are_two(gap):
    atoms = np.array([[0.0, 0, 0], [gap, 0.1, -0.2]])
    c = rc.label_surfaces(atoms, P)
    assert c.count == 2
    assert c.areas == pytest.approx([rsurf.sphere_area(P)] * 2, rel=0.03)


def test_two_overlapping_atoms_are_one():
    """Closer than 2 h the fields add up and the two spheres merge."""
    c = rc.label_surfaces(np.array([[0.0, 0, 0], [3.0, 0, 0]]), P)
    assert c.count == 1


def test_hollow_shell_has_two_surfaces():
    """Atoms on a sphere of radius 8 (spacing ~1.5): a thick shell of F >= T
    around a cavity: the outer surface and the cavity's, the outer larger."""
    atoms = fibonacci_sphere(360, 8.0)
    c = rc.label_surfaces(atoms, P)
    assert c.count == 2
    outer, inner = sorted(c.areas, reverse=True)
    # radii between the atoms' sphere +- the kernel radius h (no atom reaches further)
    assert 4 * math.pi * 8.0 ** 2 < outer < 4 * math.pi * (8.0 + 3.0) ** 2
    assert 4 * math.pi * (8.0 - 3.0) ** 2 < inner < 4 * math.pi * 8.0 ** 2


def test_torus_is_one_component():
    t = np.linspace(0, 2 * math.pi, 40, endpoint=False)
    atoms = np.c_[8 * np.cos(t), 8 * np.sin(t), np.zeros_like(t)]
    assert rc.label_surfaces(atoms, P).count == 1


def test_which_components_hold_particles():
    """Particles on one of two spheres: that one is found, the other not;
    a particle far from both belongs to none."""
    atoms = np.array([[0.0, 0, 0], [12.0, 0, 0]])
    c = rc.label_surfaces(atoms, P)
    on_first = fibonacci_sphere(50, R_ATOM)
    far = np.array([[6.0, 30.0, 0.0], [np.nan, 0, 0]])
    counts, owner = rc.particles_per_component(c, np.vstack([on_first, far]))
    assert sorted(counts.tolist()) == [0, 50]
    assert (owner[-2:] == -1).all()
    f = rc.components_found(c, on_first)
    assert (f["present"], f["found"]) == (2, 1)
    assert f["missing_area"] == pytest.approx(rsurf.sphere_area(P), rel=0.03)
    both = np.vstack([on_first, fibonacci_sphere(5, R_ATOM, (12.0, 0, 0))])
    assert rc.components_found(c, both)["found"] == 2
    # a minimum area above a sphere's leaves none present
    assert rc.components_found(c, on_first, min_area=2 * rsurf.sphere_area(P))["present"] == 0


def test_no_surface_and_bad_input():
    """Atoms too weak for F to reach T: no component; bad atoms named."""
    weak = SurfaceParams(c=0.01)
    c = rc.label_surfaces(np.zeros((1, 3)), weak)
    assert c.count == 0
    assert rc.components_found(c, np.zeros((3, 3))) == dict(present=0, found=0, missing_area=0.0)
    with pytest.raises(ValueError, match="atoms"):
        rc.label_surfaces(np.zeros((0, 3)), P)
    with pytest.raises(ValueError, match="spacing"):
        rc.label_surfaces(np.zeros((1, 3)), P, spacing=-1.0)
