"""Eq 36 divides by F^x . F^x: where the gradient of Eq 43 vanishes (an atom's
centre, midway between two equal atoms, the centre of a symmetric group of
atoms) or F itself is 0 (no atom within h), the defined behaviour of
constraint.frag applies (DEVIATIONS N-REF-3): lost (status 1): v = 0,
position kept; degenerate (status 2): no correction, v = P.

The particle at one atom's centre and midway between two atoms are
tests/study/test_surface.py::test_particle_at_atom_centre_is_degenerate_not_nan and
::test_particle_midway_between_equal_atoms; out of reach is
::test_particle_out_of_reach_is_lost_and_kept."""
import numpy as np
import pytest

from .helpers import Run, run_steps

OCTAHEDRON = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                      np.float32)


@pytest.mark.parametrize("method", ["A", "A_culled", "B"])
def test_centre_of_symmetric_octahedron_is_degenerate(ctx, method):
    """Six equal atoms at +-1 on the axes: at the centre every term of F^x
    cancels exactly (the offsets are exact floats), F = 6 (1 - 1/9)^3 > T:
    degenerate, v = P = 0, the particle stays put, forever (a fixed point:
    no other mechanism moves a degenerate particle while P = 0)."""
    centre = np.float32([0.25, -0.5, 0.125])   # dyadic: the offsets stay exact
    atoms = OCTAHEDRON + centre
    st = run_steps(ctx, atoms, [centre], steps=5, method=method)
    assert st["status"][0] == 2
    assert np.array_equal(st["position"][0], centre)
    assert np.all(st["velocity"][0] == 0)
    assert st["grad_norm"][0] == 0
    assert st["F"][0] == pytest.approx(6 * (1 - 1 / 9) ** 3, rel=1e-5)


def test_degenerate_particle_moves_with_p_env(ctx):
    """The same octahedron moving at u: the particle at its centre is
    degenerate and its velocity is exactly P = P_env = u (Eq 37 with equal
    weights, Eq 38), so it rides along at the centre."""
    u = np.float32([0.5, -0.25, 2.0])
    atoms = OCTAHEDRON.copy()
    with Run(ctx, atoms, [[0, 0, 0]], vel=np.tile(u, (6, 1))) as r:
        for _ in range(10):
            r.step(1)                       # the particle moves by P dt ...
            st = r.last()
            assert st["status"][0] == 2
            assert np.array_equal(st["velocity"][0], u)
            r.move_atoms(r.params.dt)       # ... and so do the atoms
        # the particle travelled with the atoms (float32 sums of u dt)
        assert np.allclose(st["position"][0], r.atoms.mean(0), atol=1e-5)


def test_centre_of_hexagonal_ring(ctx):
    """Six atoms on a ring of radius 1 (cos / sin in float32): at the centre
    the gradient cancels up to rounding (|F^x| ~ 1e-7, below the threshold
    eps_grad c W(0, h) / h = 3.3e-7): degenerate; if rounding left a gradient above
    the threshold, the correction would still be bounded by max_step."""
    th = np.arange(6) * (np.pi / 3)
    centre = np.float32([0.2, 0.1, 0.3])
    atoms = (np.c_[np.cos(th), np.sin(th), np.zeros(6)] + centre).astype(np.float32)
    with Run(ctx, atoms, [centre]) as r:
        r.step(20)
        st = r.last()
        assert st["status"][0] in (0, 2, 3)
        move = np.linalg.norm(st["position"][0] - centre)
        assert move <= 20 * r.params.max_step * (1 + 1e-5)
        # what llvmpipe computes: exactly degenerate, the particle stays
        assert st["status"][0] == 2 and move == 0.0


@pytest.mark.parametrize("kernel", ["poly6", "spiky"])
def test_particle_at_atom_centre_with_either_kernel(ctx, kernel):
    """grad W(0) = 0 for both kernels (2.3.1): spiky's dW/dr(0) != 0 but its
    gradient direction is undefined at r = 0 and is defined as 0."""
    st = run_steps(ctx, [[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]], kernel=kernel)
    assert st["status"][0] == 2
    assert np.array_equal(st["position"][0], np.float32([1, 2, 3]))


def test_edge_of_the_support(ctx):
    """F = 0 exactly at r = h (all kernels vanish there, Eq 9): a particle at
    distance h is lost (status 1, kept, v = 0); one float inside is within
    reach (F ~ 1e-20, |F^x| below the threshold): degenerate, no correction."""
    h = np.float32(3.0)
    inside = np.nextafter(h, np.float32(0))
    p = np.float32([[h, 0, 0], [inside, 0, 0], [0, 0, 4.0]])
    st = run_steps(ctx, [[0, 0, 0]], p)
    assert st["status"][0] == 1 and st["status"][2] == 1
    assert np.array_equal(st["position"][[0, 2]], p[[0, 2]])
    assert np.all(st["velocity"][[0, 2]] == 0)
    assert st["status"][1] in (2, 3)
    assert np.linalg.norm(st["position"][1] - p[1]) <= 3 * 0.5 * (1 + 1e-5)
