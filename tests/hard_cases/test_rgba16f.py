"""RGBA16F state textures (sp_surface_desc.format = 1, "a measured option,
never the default"): what happens where half floats run out.

Defined behaviour observed on Mesa llvmpipe (EGL and OSMesa): values beyond
the half range +-65504 are clamped to +-65504 - on upload (sp_surface_write)
and when a pass writes them (positions, velocities) - never Inf or NaN; a
particle whose stored position was clamped or rounded (the half spacing is
32 units at 6e4) out of its atoms' reach is lost and kept. The precision
costs the residual near the origin too (half spacing 2^-10 relative).
The GL spec leaves the conversion of out-of-range values to half
implementation-dependent, so another driver may store Inf instead; RGBA32F
(the default, the thesis' format) is exact."""
import numpy as np

from surfpart.gl import FORMATS
from surfpart.scene import SCHEMA
from surfpart.surface import surface_defaults

from .helpers import Run

HALF_MAX = 65504.0


def test_rgba32f_is_the_default():
    assert surface_defaults()["format"] == FORMATS["rgba32f"] == 0
    assert SCHEMA["surface"]["format"].default == "rgba32f"


def test_positions_beyond_the_half_range_are_clamped(ctx):
    """Particles written at 1e5 and -7e4 (atoms in the RGBA32F pools at the
    same places): stored as +-65504, out of reach, lost and kept; never Inf
    or NaN; particles near the origin are unaffected."""
    atoms = np.float32([[1e5, 0, 0], [-7e4, 0, 0], [0, 0, 0]])
    p = np.float32([[1e5 + 1, 0, 0], [-7e4, 1.0, 0], [2.0, 0, 0]])
    with Run(ctx, atoms, p, fmt="rgba16f") as r:
        r.step(3)
        st = r.last()
    assert np.array_equal(st["position"][:2, 0], np.float32([HALF_MAX, -HALF_MAX]))
    assert np.all(st["status"][:2] == 1)
    assert st["status"][2] != 1


def test_velocities_beyond_the_half_range_are_clamped(ctx):
    """An atom at 10^5 units/s: the particles' P_env velocity (10^5) is
    stored as 65504; the position (computed in float32 before the store,
    0 + 10^5 dt = 5000) is exact; nothing is Inf or NaN."""
    atoms = np.float32([[0, 0, 0]])
    vel = np.float32([[1e5, 0, 0]])
    p = np.float32([[2.3, 0, 0], [0, 2.3, 0]])
    with Run(ctx, atoms, p, vel=vel, fmt="rgba16f", max_step=1e5) as r:
        r.step(1)
        st = r.last()
    assert np.all(st["velocity"][:, 0] == np.float32(HALF_MAX))
    assert np.allclose(st["position"][:, 0], 5000.0, atol=4.0)


def test_half_spacing_far_from_the_origin(ctx):
    """At x = 6e4 the half spacing is 32 units, ten times the radius h: a
    particle 1 unit from its atom is stored 1 unit off, or rounded onto a
    neighbouring multiple of 32 - finite, lost where it falls out of reach."""
    atoms = np.float32([[6e4, 0, 0]])
    p = np.float32([[6e4, 1.0, 0], [6e4 + 5.0, 0, 0]])
    with Run(ctx, atoms, p, fmt="rgba16f") as r:
        r.step(3)
        st = r.last()
    assert np.all(np.mod(st["position"][:, 0], 32.0) == 0)
    assert st["status"][1] == 1 or st["position"][1, 0] == 6e4


def test_half_precision_costs_residual(ctx, rest_atoms):
    """Near the origin, with everything else equal, RGBA16F settles to a
    median residual of ~8e-3 (half spacing ~0.002 at |x| ~ 2-16) where
    RGBA32F reaches ~1e-6: both finite, none lost."""
    med = {}
    for fmt in ("rgba32f", "rgba16f"):
        with Run(ctx, rest_atoms, count=4000, seed=2, fmt=fmt) as r:
            r.step(150)
            assert np.all(r.last()["status"] != 1)
            med[fmt] = float(np.median(r.residual()))
    assert med["rgba32f"] < 1e-4
    assert 10 * med["rgba32f"] < med["rgba16f"] < 0.05, med
