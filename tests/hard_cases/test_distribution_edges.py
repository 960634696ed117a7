"""The image-space neighbour search (3.6.4), Eq 45-48, at its edges.

All particles in one pixel, coincident particles and h' below one pixel are
tests/study/test_distribution.py::test_all_particles_in_one_pixel,
::test_two_particles_at_the_same_position and ::test_radius_below_one_pixel
(finiteness). Here: the same cases with the whole step (repulsion, the
constraint, dispersion) under the invariants of surfpart_study.longrun, including
the repulsion limit, and the overflow cases."""
import numpy as np
import pytest

from surfpart import errors
from surfpart.neighbours import Neighbours

from .helpers import Run, lone_atom_radius, run_child


def _sphere_points(n, r, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return (d / np.linalg.norm(d, axis=1, keepdims=True) * r).astype(np.float32)


def _full_steps(r, nb, n, disperse_every=5):
    for i in range(n):
        nb.step()
        r.step(1)
        if i % disperse_every == disperse_every - 1:
            nb.disperse()


def test_all_particles_in_one_pixel_full_step(ctx):
    """2000 particles at one point on a lone atom's sphere, 64^2 image: pass
    1 stores one of them, the others are hidden (sigma = -1, no force);
    with the constraint and dispersion every 5 steps the invariants hold
    (|P_rep| <= the repulsion limit h' / (4 dt), |v| within the bound).
    Defined behaviour (a limitation of the method): exactly coincident
    particles never separate - grad W_spiky(0) = 0 gives no force between
    them (N-REF-2), every projection puts them in one pixel, and dispersion
    skips the hidden ones (sigma = -1) and never draws a visible partner for
    the stored one. They stay one point on the surface."""
    p0 = np.float32([lone_atom_radius(), 0, 0])
    with Run(ctx, [[0, 0, 0]], np.tile(p0, (2000, 1))) as r:
        nb = Neighbours(r.surface, resolution=64)
        nb.set_bounds((0, 0, 0), 4.0)
        r.repulsion = nb.desc["max_speed"]
        _full_steps(r, nb, 30)
        st = r.last()
        assert np.all(st["status"] != 1)
        assert len(np.unique(st["position"], axis=0)) == 1
        assert np.sum(st["sigma"] >= 0) == 1
        nb.release()


def test_coincident_particles_full_step(ctx):
    """Pairs of coincident particles (grad W_spiky(0) = 0: density, no force,
    N-REF-2) through 20 full steps: finite, within the limits."""
    base = _sphere_points(200, lone_atom_radius(), seed=1)
    with Run(ctx, [[0, 0, 0]], np.repeat(base, 2, axis=0)) as r:
        nb = Neighbours(r.surface, resolution=256)
        nb.set_bounds((0, 0, 0), 4.0)
        r.repulsion = nb.desc["max_speed"]
        _full_steps(r, nb, 20)
        nb.release()


def test_radius_below_one_pixel_full_step(ctx):
    """h' = 0.002, a pixel 8 / 64 = 0.125 wide: the pass-2 sprite is the
    minimum (4 px), a particle finds only itself (sigma = the self term c
    W(0, h'), no force): P_rep stays 0 and the constraint runs as without
    repulsion."""
    p = _sphere_points(500, lone_atom_radius(), seed=2)
    with Run(ctx, [[0, 0, 0]], p) as r:
        nb = Neighbours(r.surface, resolution=64, radius=0.002)
        nb.set_bounds((0, 0, 0), 4.0)
        r.repulsion = nb.desc["max_speed"]
        _full_steps(r, nb, 10)
        st = r.last()
        assert np.all(st["repulsion"] == 0)
        seen = st["sigma"] >= 0
        w0 = 15.0 / (np.pi * 0.002 ** 3)
        assert np.allclose(st["sigma"][seen], w0, rtol=1e-5)
        nb.release()


# Fixed (was BUG-NB-SIGMA, found by tests/study/test_fuzz_api.py): h' = 1e-8 made
# sp_pow6(h') underflow (W_spiky(0, h') = inf) and strength 3.4e38 made the
# sums of Eq 45 overflow: sigma = inf was stored in the repulsion texture.
@pytest.mark.parametrize("kw", [{"radius": 1e-8}, {"strength": 3.4e38, "radius": 1.0}],
                         ids=["tiny-radius", "huge-strength"])
def test_density_never_overflows(ctx, kw):
    """Fixed: h' and c are bounded ([1e-3, 1e4], (0, 1e6]) so that Eq 45-46
    stay finite; the overflowing values are rejected, naming the bound."""
    p = np.float32([[2.3, 0, 0], [2.3, 0.5, 0]])
    with Run(ctx, [[0, 0, 0]], p) as r:
        with pytest.raises(errors.OutOfRangeError, match="radius|strength"):
            Neighbours(r.surface, resolution=64, **kw)


# Fixed: the sprite size is computed in double and checked before the int
# conversion (bound 1e-30 gives a LimitError; h' = 1e12 is rejected at creation).
@pytest.mark.parametrize("radius,bound", [(0.7, 1e-30), (1e12, 1.0)])
def test_huge_sprite_is_a_limit_error(radius, bound):
    """In a child process: the unchecked conversion is undefined behaviour,
    which the sanitizer build (make test-asan) aborts on."""
    rc, out, err = run_child(f"""
import numpy as np, pytest
from surfpart import errors
from surfpart.neighbours import Neighbours
from surfpart.gl import Context
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
with Context() as ctx:
    h = SpatialHash()
    h.build(np.zeros((1, 3), np.float32))
    s = Surface(ctx, particle_count=1)
    s.set_hash(h)
    s.write(np.float32([[2.3, 0, 0]]))
    if {radius!r} > 1e4:   # h' beyond its bound: rejected when created
        with pytest.raises(errors.OutOfRangeError, match="radius"):
            Neighbours(s, resolution=64, radius={radius!r})
    else:
        nb = Neighbours(s, resolution=64, radius={radius!r})
        nb.set_bounds((0, 0, 0), {bound!r})
        with pytest.raises(errors.LimitError, match="point size limit"):
            nb.step()
print("ok")
""")
    assert rc == 0 and out.strip() == "ok", (rc, err[-1500:])
