"""Denormal (1e-40) and huge (1e30, 3e38) coordinates, NaN and Inf in the
inputs, and parameter values at the ends of their accepted ranges.

Defined behaviour: a value that cannot be represented where it goes is
rejected with an error naming it (the index of the atom or particle); an
accepted value never puts NaN or Inf into a state buffer. NaN / Inf atoms
in sp_atoms_create / sp_atoms_set are tests/study/test_atoms.py::
test_nan_position_names_index, in sp_hash_build / sp_hash_indices
tests/study/test_hash.py::test_bad_input_errors, in sp_texture_upload
tests/lib/test_gpu_basics.py::test_nan_upload_rejected, in sp_surface_write
tests/study/test_surface.py::test_bad_surface_parameters."""
import numpy as np
import pytest

from surfpart import errors
from surfpart.atoms import Atoms
from surfpart.neighbours import Neighbours
from surfpart.spatial_hash import SpatialHash
from surfpart_study.longrun import check_invariants
from surfpart.surface import Surface

from .helpers import Run, run_child, run_steps

DENORMAL = np.float32(1e-40)


# ---------------------------------------------------------------- denormals

def test_denormal_coordinates_on_the_gpu(ctx):
    """Atoms and particles at 1e-40 (a float32 denormal): the GPU may flush
    denormals to zero (llvmpipe does: a particle at 1e-40 reads back as 0),
    so a particle there coincides with an atom at 0 or 1e-40 - degenerate,
    finite - and one 1 unit away is corrected normally."""
    atoms = np.float32([[DENORMAL, DENORMAL, DENORMAL], [0, 0, 0]])
    p = np.float32([[0, 0, 0], [DENORMAL, 0, 0], [1.0, DENORMAL, 0]])
    st = run_steps(ctx, atoms, p, steps=5)
    assert st["status"][0] == 2 and st["status"][1] == 2
    assert np.all(np.abs(st["position"][:2]) <= DENORMAL)
    assert st["status"][2] in (0, 3)


def test_denormal_coordinates_in_the_hash_and_sph():
    """Denormal atom positions hash like 0 (cell 0) on the CPU and keep SPH
    finite (coincident-like atoms: grad W = 0 at r = 0)."""
    x = np.float32([[DENORMAL, 0, 0], [0, DENORMAL, 0], [0, 0, 0], [-DENORMAL, 0, DENORMAL]])
    with SpatialHash() as h:
        st = h.build(x)
        assert st["unique_grid_cells"] > 0
        assert set(h.query((0, 0, 0)).tolist()) == {0, 1, 2, 3}
    with Atoms(x, effects={"sph"}) as a:
        a.step(50)
        assert np.isfinite(a.positions).all() and np.isfinite(a.velocities).all()


# ---------------------------------------------------------------- huge values

@pytest.mark.parametrize("far", [1e30, 3e38, -3.4e38])
def test_huge_particle_coordinates_are_lost_and_kept(ctx, far):
    """A particle at 1e30 or near FLT_MAX: p - a overflows |d|^2 to inf >= h^2,
    so no atom is within reach: lost (status 1), position kept, v = 0, and
    the others are unaffected. No NaN anywhere (the hash of its cell is
    clamped into [0, h))."""
    p = np.float32([[far, -far / 2, far], [1.0, 0.0, 0.0]])
    st = run_steps(ctx, [[0, 0, 0]], p, steps=3)
    assert st["status"][0] == 1
    assert np.array_equal(st["position"][0], p[0])
    assert np.all(st["velocity"][0] == 0)
    assert st["status"][1] in (0, 3)


def test_huge_particles_with_repulsion_stay_finite(ctx):
    """The image-space search (3.6.4) with particles at 1e30 and 3e38 among
    normal ones: they fall outside the orthographic box and are not drawn;
    P_rep stays finite and within the repulsion limit."""
    atoms = np.float32([[0, 0, 0]])
    p = np.float32([[1e30, 0, 0], [3e38, 3e38, -3e38], [2.3, 0, 0], [0, 2.3, 0], [2.3, 0.2, 0]])
    with Run(ctx, atoms, p) as r:
        nb = Neighbours(r.surface, resolution=64)
        nb.set_bounds((0, 0, 0), 5.0)
        r.repulsion = nb.desc["max_speed"]
        for _ in range(3):
            nb.step()
            nb.disperse()
            r.step(1)
        st = r.last()
        assert np.array_equal(st["position"][:2], p[:2])
        assert st["sigma"][0] == -1 and st["sigma"][1] == -1
        nb.release()


def test_huge_atom_coordinates_in_sph_stay_finite():
    """SPH at 1e30 (the CPU grid clamps its cell indices to +-2^40, the sums
    run in double): two atoms 1 apart near x = 1e30 interact as near 0
    (their float32 x coincide), stay finite."""
    x = np.float32([[1e30, 0, 0], [1e30, 1, 0], [-1e30, 5, 5]])
    with Atoms(x, effects={"sph", "gravity"}) as a:
        a.step(20)
        assert np.isfinite(a.positions).all() and np.isfinite(a.velocities).all()
        assert np.isfinite(a.densities).all()


# Fixed (was BUG-ATOMS-OVERFLOW): finite inputs overflowed float in the update
# of csrc/atoms.c step_once - v + a dt beyond FLT_MAX became inf and
# clamp_speed(inf) gave inf * 0 = NaN; x + v dt beyond FLT_MAX became inf.
# Updates now run in double and are stored clamped to float.


OVERFLOW_CHILD = """
import sys
import numpy as np
from surfpart.atoms import Atoms
case = sys.argv[1] if len(sys.argv) > 1 else "{case}"
if case == "wall-far-outside":
    # penalty acceleration 50 * 3e38 = 1.5e40, times dt: inf
    a = Atoms(np.float32([[-3e38, 0, 0], [1, 1, 0]]), effects={{"walls"}},
              box_min=(0, 0, 0), box_max=(10, 10, 10))
elif case == "huge-gravity":
    a = Atoms(np.float32([[0, 0, 0]]), effects={{"gravity"}}, gravity=(0, -3e38, 0),
              max_speed=3.4e38, dt=0.6)
else:
    a = Atoms(np.float32([[3.4e38, 0, 0], [0, 0, 0]]), np.float32([[3e38, 0, 0], [0, 0, 0]]),
              effects={{"sph"}}, max_speed=3.4e38)
a.step(30)
assert np.isfinite(a.positions).all() and np.isfinite(a.velocities).all(), a.positions
print("ok")
"""


@pytest.mark.parametrize("case", ["wall-far-outside", "huge-gravity", "position-overflow"])
def test_atoms_update_never_overflows(case):
    """Whatever finite inputs sp_atoms_create accepts, positions and
    velocities stay finite after steps. In a child process: the NaN this
    makes can crash the SPH grid (BUG-GRID-NAN)."""
    rc, out, err = run_child(OVERFLOW_CHILD.format(case=case))
    assert rc == 0 and out.strip() == "ok", (rc, err[-1500:])


GRID_CHILD = """
import numpy as np
from surfpart.atoms import Atoms
v = np.float32([[-1.5, -3.4, 3.3], [-2.0, -1.1, 1.27]])
a = Atoms(np.float32([[0, 0, 0], [3.4e38, 0, 0]]), v, effects={"sph", "walls", "gravity"},
          box_min=(-12, -12, -12), box_max=(15, 15, 15), wall_stiffness=100.0, dt=0.01,
          gravity=(0, 2, -7.5))
a.step(3)
assert np.isfinite(a.positions).all(), a.positions
print("ok")
"""


# Fixed (was BUG-GRID-NAN): a NaN made by an overflowing update crashed the
# SPH grid; updates now run in double and are stored clamped to float.
def test_nan_atom_among_finite_ones_does_not_crash_the_grid():
    rc, out, err = run_child(GRID_CHILD)
    assert rc == 0 and out.strip() == "ok", (rc, err[-1500:])


# Fixed: where rho underflows to 0 the SPH acceleration is 0, not f / 0.
@pytest.mark.parametrize("field,value", [("kernel_radius", 1e30), ("mass", 1e-45)])
def test_extreme_sph_parameters_stay_finite(field, value):
    """In a child process: the NaN this makes can reach the SPH grid
    (BUG-GRID-NAN)."""
    rc, out, err = run_child(f"""
import numpy as np
from surfpart.atoms import Atoms
with Atoms(np.float32([[0, 0, 0], [3.5, 0, 0]]), effects={{"sph"}}, {field}={value!r}) as a:
    a.step(3)
    assert np.isfinite(a.positions).all() and np.isfinite(a.velocities).all()
    assert np.isfinite(a.densities).all()
print("ok")
""")
    assert rc == 0 and out.strip() == "ok", (rc, err[-1500:])


# ---------------------------------------------------------------- NaN / Inf inputs

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_hash_velocity_names_the_atom(bad):
    x = np.zeros((6, 3), np.float32)
    v = np.zeros((6, 3), np.float32)
    v[4, 1] = bad
    with SpatialHash() as h:
        with pytest.raises(errors.InvalidArgumentError, match=r"velocities\[4\]"):
            h.build(x, v)


def test_non_finite_query_point_and_bounds_rejected(ctx):
    with SpatialHash() as h:
        h.build(np.zeros((2, 3), np.float32))
        with pytest.raises(errors.InvalidArgumentError, match="point"):
            h.query((np.nan, 0, 0))
    with Run(ctx, [[0, 0, 0]], [[1, 0, 0]]) as r:
        nb = Neighbours(r.surface, resolution=16)
        with pytest.raises(errors.InvalidArgumentError, match="centre"):
            nb.set_bounds((0, np.inf, 0), 1.0)
        nb.release()


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_atoms_never_reach_the_gpu(ctx, bad):
    """The paths by which atoms get to the GPU all refuse NaN / Inf before
    anything is uploaded: the hash build (names the atom), the seeding, the
    particle write (names the particle); the state stays what it was."""
    x = np.zeros((5, 3), np.float32)
    x[2, 0] = bad
    with Run(ctx, [[0, 0, 0]], [[1.0, 0, 0], [0, 2.0, 0]]) as r:
        r.step(1)
        before = r.last()["position"].copy()
        with pytest.raises(errors.InvalidArgumentError, match=r"positions\[2\]"):
            r.hash.build(x)
        with pytest.raises(errors.InvalidArgumentError):
            r.surface.seed(x)
        p = np.float32([[1.0, 0, 0], [bad, 0, 0]])
        with pytest.raises(errors.InvalidArgumentError, match="particle 1"):
            r.surface.write(p)
        assert np.array_equal(r.surface.positions(), before)
        inv = check_invariants(r.surface, r.atoms, r.vel, residual=False)
        assert inv["ok"], inv["violations"]


def test_seed_with_non_finite_atom_names_the_index(ctx):
    x = np.zeros((5, 3), np.float32)
    x[3, 1] = np.nan
    with Run(ctx, [[0, 0, 0]], [[1.0, 0, 0]]) as r:
        with pytest.raises(errors.InvalidArgumentError, match=r"\b3\b"):
            r.surface.seed(x)


# ---------------------------------------------------------------- parameter extremes

def test_tiny_surface_radius_is_rejected(ctx):
    """Fixed: h^9 underflowed float below h ~ 6e-5 (F = inf, NaN positions);
    radius is now bounded to [1e-3, 1e4] and h = 1e-5 is rejected, naming
    the bound, while h = 1e-3 runs finite."""
    with pytest.raises(errors.OutOfRangeError, match=r"radius = 1e-05: must be in \[0.001, 10000\]"):
        Surface(ctx, particle_count=3, radius=1e-5)
    r_ = 1e-3
    atoms = np.float32([[0, 0, 0]])
    with SpatialHash(radius=r_, cell_size=1.5) as h:
        h.build(atoms)
        s = Surface(ctx, particle_count=3, radius=r_)
        s.set_hash(h)
        s.write(np.float32([[0.3 * r_, 0, 0], [0.1 * r_, 0.2 * r_, 0.3 * r_], [0, 0, 0]]))
        s.step(2)
        inv = check_invariants(s, atoms, np.zeros_like(atoms), residual=False)
        s.release()
    assert inv["ok"], inv["violations"]


@pytest.mark.parametrize("kw", [{"eps_grad": 1e-12}, {"scale": 1.001e-6 * 64 * np.pi * 27 / 315}],
                         ids=["eps_grad", "scale"])
def test_particle_at_atom_centre_with_tiny_threshold(ctx, kw):
    """Fixed: (eps_grad c / h)^2 underflowed to 0 in float and a particle at
    an atom's centre divided by zero. The threshold is now squared in double
    and floored at FLT_MIN, and eps_grad and c have lower bounds: at the
    smallest accepted values the particle at the centre is degenerate, not NaN.
    (eps_grad = 1e-20 or c W(0,h) = 1e-30 are rejected.)"""
    with pytest.raises(errors.OutOfRangeError, match="eps_grad = 1e-20"):
        Surface(ctx, particle_count=2, eps_grad=1e-20)
    atoms = np.float32([[0, 0, 0]])
    with SpatialHash() as h:
        h.build(atoms)
        s = Surface(ctx, particle_count=2, **kw)
        s.set_hash(h)
        s.write(np.float32([[0, 0, 0], [1.0, 0, 0]]))
        s.step(2)
        inv = check_invariants(s, atoms, np.zeros_like(atoms), residual=False)
        s.release()
    assert inv["ok"], inv["violations"]


def test_huge_scale_stays_finite(ctx):
    """Fixed: c = 1e25 overflowed F^x . F^x (NaN positions); c W(0, h) is now
    bounded to [1e-6, 1e6]: 1e25 is rejected, the largest accepted c runs finite."""
    with pytest.raises(errors.OutOfRangeError, match="scale = 1e\\+25"):
        Surface(ctx, particle_count=3, scale=1e25)
    atoms = np.float32([[0, 0, 0], [1, 0, 0]])
    with SpatialHash() as h:
        h.build(atoms)
        s = Surface(ctx, particle_count=3, scale=0.999e6 * 64 * np.pi * 27 / 315)
        s.set_hash(h)
        s.write(np.float32([[2.0, 0.3, 0], [0.5, 0.2, 0.3], [0.9, 1.5, 0]]))
        s.step(3)
        inv = check_invariants(s, atoms, np.zeros_like(atoms), residual=False)
        s.release()
    assert inv["ok"], inv["violations"]


def test_large_radius_still_corrects(ctx):
    h_ = 200.0
    atoms = np.float32([[0, 0, 0]])
    with SpatialHash(radius=h_, cell_size=h_) as h:
        h.build(atoms)
        s = Surface(ctx, particle_count=3, radius=h_)
        s.set_hash(h)
        s.write(np.float32([[0.3 * h_, 0, 0], [0.1 * h_, 0.2 * h_, 0.3 * h_], [0, 0.9 * h_, 0]]))
        s.step(2)
        st = s.read()
        s.release()
    assert np.all(st["status"] != 2), st["status"]
