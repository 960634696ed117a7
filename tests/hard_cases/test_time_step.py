"""Time steps at the stability limit and beyond, and atoms faster than one
hash cell per step.

Surface: Eq 33's feedback F' = -phi (F - T) integrated by Euler gives
(F - T) <- (1 - phi dt) (F - T) to first order: stable for phi dt < 2,
which sp_surface_create enforces (tests/study/test_surface.py::test_bad_surface_parameters
checks phi = 50). Atoms: sp_atoms_max_dt (DEVIATIONS N-ATOMS-2;
tests/study/test_atoms.py::test_dt_too_large_rejected). Atoms at 10^4 units/s
are tests/study/test_surface.py::test_very_fast_atoms_are_clipped_not_thrown."""
import numpy as np
import pytest

from surfpart import atoms as atoms_mod
from surfpart import errors
from surfpart.atoms import Atoms
from surfpart.surface import Surface

from .helpers import Run, lone_atom_radius


def _off_surface(centre, n=400, seed=0, lo=1.9, hi=2.8):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (np.float32(centre) + d * rng.uniform(lo, hi, (n, 1))).astype(np.float32)


@pytest.mark.parametrize("phi_dt", [1.0, 1.5, 1.99])
def test_feedback_up_to_the_stability_limit(ctx, phi_dt):
    """phi dt in [1, 2): the residual of a lone atom's particles, started
    0.5 units off the surface on either side, stays bounded (the speed bound
    holds every step) and decays: phi dt = 1 is deadbeat to first order, 1.99
    oscillates with factor -0.99 per step (first order) and still shrinks."""
    dt = 0.05
    a = np.float32([[0.5, 0.25, -0.5]])
    p = _off_surface(a[0])
    with Run(ctx, a, p, feedback=phi_dt / dt, dt=dt) as r:
        r0 = r.residual(p)
        r.step(200)
        r1 = r.residual()
    assert np.all(r.last()["status"] != 1)
    # first order: |1 - phi dt|^200 (0.13 for 1.99), with room for the
    # nonlinear start
    assert np.median(r1) < max(3 * abs(1 - phi_dt) ** 200, 1e-3) * np.median(r0)
    if phi_dt == 1.0:
        with Run(ctx, a, p, feedback=phi_dt / dt, dt=dt, max_step=10.0) as r:
            r.step(3)
            assert np.median(r.residual()) < 1e-3 * np.median(r0)


@pytest.mark.parametrize("feedback,dt", [(40.0, 0.05), (50.0, 0.05), (8.0, 0.25), (1e30, 0.05)])
def test_feedback_at_and_beyond_the_limit_is_rejected(ctx, feedback, dt):
    """phi dt >= 2 (Euler of Eq 33 diverges): OUT_OF_RANGE naming feedback,
    the rule and dt."""
    with pytest.raises(errors.OutOfRangeError, match=r"feedback = .*feedback \* dt < 2"):
        Surface(ctx, particle_count=4, feedback=feedback, dt=dt)


def test_atoms_at_max_dt_stay_finite(rest_atoms):
    """SPH at dt = sp_atoms_max_dt exactly (accepted) for 300 steps: finite,
    speeds within max_speed; the next float above is rejected."""
    mdt = np.float32(atoms_mod.max_dt(len(rest_atoms), {"sph"}))
    with Atoms(rest_atoms, effects={"sph"}, dt=float(mdt)) as a:
        a.step(300)
        x, v = a.positions, a.velocities
    assert np.isfinite(x).all() and np.isfinite(v).all()
    assert np.sqrt((v.astype(np.float64) ** 2).sum(1)).max() <= 100.0 * (1 + 1e-6)
    above = float(np.nextafter(mdt, np.float32(np.inf)))
    with pytest.raises(errors.OutOfRangeError, match="max_dt"):
        Atoms(rest_atoms, effects={"sph"}, dt=above)


@pytest.mark.parametrize("cells_per_step", [3.3, 20.0])
def test_atom_faster_than_a_cell_per_step(ctx, cells_per_step):
    """A lone atom moving 3.3 or 20 hash cells (cell 1.5) per step, the hash
    rebuilt every step: P_env (Eq 37) carries the particles with it and the
    F^q term of Eq 50-51 cancels the motion in Eq 36, so in the atom's frame
    they settle as around a resting atom: on its sphere (|r - r*| < 1e-3 r*),
    none lost, the speed bound (max atom speed + max_step / dt) held every
    step. The exception is the defined degenerate band at the support's edge:
    for r in (2.9994, 3) |F^x| < eps_grad c W(0, h) / h, so a particle there has
    status 2, is never corrected and rides along with P = P_env."""
    dt = 0.05
    speed = cells_per_step * 1.5 / dt
    a = np.float32([[0, 0, 0]])
    vel = np.float32([[speed * 0.8, -speed * 0.6, 0.0]])
    with Run(ctx, a, count=500, vel=vel, seed=2) as r:
        for _ in range(100):
            r.step(1)                   # the particles move by P dt,
            r.move_atoms(dt)            # the atom by its velocity
        st = r.last()
        d = np.linalg.norm(st["position"].astype(np.float64) - r.atoms, axis=1)
    rs = lone_atom_radius()
    band = (st["status"] == 2) & (d > 2.997) & (d < 3.0)
    assert np.all(st["status"] != 1)
    assert np.abs(d - rs)[~band].max() < 1e-3 * rs, np.abs(d - rs)[~band].max()
    assert band.mean() < 0.02
    assert np.allclose(st["velocity"][band], vel[0], rtol=1e-6)


def test_blob_faster_than_a_cell_per_step(ctx, rest_atoms):
    """The rest blob translating at 2 cells per step: the particles follow,
    none is lost, the residual stays where it was at rest."""
    dt = 0.05
    vel = np.tile(np.float32([60.0, 0.0, 0.0]), (len(rest_atoms), 1))
    with Run(ctx, rest_atoms, count=3000, vel=vel, seed=4) as r:
        r.step(100)
        before = float(np.mean(r.residual() < 1e-3))
        for _ in range(30):
            r.step(1)
            r.move_atoms(dt)
        after = float(np.mean(r.residual() < 1e-3))
        assert np.all(r.last()["status"] != 1)
    assert after >= before - 0.02, (before, after)
