"""the gather variant of pass 2 (`search = "gather"`, DEVIATIONS
N-NEIGH-GATHER) against the same float64 brute force as the scatter pass
(tests/study/test_distribution.py): on a plane facing the projection with no two
particles in one pixel both find every pair within h'; the gather pass
sums in float32 without blending, so its force and density hold the
scatter pass's fp32 tolerance. Then the difference that defines it: a
particle hidden in pass 1 still receives a force; and its bounds."""
import numpy as np
import pytest

from surfpart import errors, paths
from surfpart.neighbours import Neighbours, project_pixels
from surfpart.pipeline import Pipeline
from surfpart.scene import SceneError, load_scene
from surfpart_study import reference as ref
from surfpart_study.measures import plane_particles
from test_distribution import H_P, _surface_with, assert_finite


@pytest.mark.parametrize("radius", [H_P, 0.45])
def test_gather_equals_brute_force_on_a_plane(ctx, radius):
    """Force (Eq 46, from P_rep = f dt with damping 0 and the raw force)
    within a relative 1e-4 and density (Eq 45 with the self term) within
    1e-4 of the float64 sums, for every particle; the same particles'
    scatter result (fp32 target) agrees with it to the same bound."""
    p = plane_particles()
    out = {}
    for search in ("gather", "scatter"):
        surf, h = _surface_with(ctx, p)
        dt = surf.params()["dt"]
        nb = Neighbours(surf, resolution=512, radius=radius, strength=1.0, damping=0.0, tangential=False,
                        rotate_projection=False, speed_limit=False, search=search,
                        accumulate="fp32" if search == "scatter" else "fp16")
        nb.set_bounds((0, 0, 0), float(np.abs(p).max() * 1.8 + 1))
        nb.step()
        img = nb.read()
        assert (img["accum"] is None) == (search == "gather")
        px, _ = project_pixels(p, img["matrix"], nb.resolution)
        assert len({tuple(x) for x in px}) == len(p), "the configuration must have no pixel collisions"
        st = assert_finite(surf)
        out[search] = (st["repulsion"] / dt, st["sigma"])
        if search == "gather":
            s = nb.stats()
            assert s["window"] == int(np.floor(2 * (radius * 512 / (2 * nb_bound(p)) + 1 / 256))) + 2
        nb.release(); surf.release(); h.release()
    force_ref, sigma_ref = ref.repulsion_density(p, radius, 1.0)
    assert np.count_nonzero(np.linalg.norm(force_ref, axis=1)) > len(p) // 2   # pairs exist
    fscale = np.linalg.norm(force_ref, axis=1).max()
    f_tol = 1e-4 * np.maximum(np.linalg.norm(force_ref, axis=1), 1e-3 * fscale)
    for search, (force, sigma) in out.items():
        assert np.all(np.abs(sigma - sigma_ref) <= 1e-4 * sigma_ref), search
        assert np.all(np.linalg.norm(force - force_ref, axis=1) <= f_tol), search
    assert np.all(np.linalg.norm(out["gather"][0] - out["scatter"][0], axis=1) <= 2 * f_tol)


def nb_bound(p):
    return float(np.abs(p).max() * 1.8 + 1)


def test_gather_gives_hidden_particles_a_force(ctx):
    """Two particles on the projection axis, 0.2 apart (one pixel), and a
    third beside them: with the fixed projection along -z the scatter pass
    gives the hidden one nothing (its density unknown, -1: N-NEIGH-1); the
    gather pass gives it the force of the visible ones within h', equal to
    the brute force over those neighbours."""
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2], [0.3, 0.0, 0.1]], np.float32)
    res = {}
    for search in ("scatter", "gather"):
        surf, h = _surface_with(ctx, p)
        dt = surf.params()["dt"]
        nb = Neighbours(surf, resolution=128, radius=H_P, damping=0.0, tangential=False, speed_limit=False,
                        rotate_projection=False, search=search)
        nb.set_bounds((0, 0, 0), 2.0)
        nb.step()
        idx = nb.read()["image"][..., 3]
        st = assert_finite(surf)
        res[search] = (st["repulsion"] / dt, st["sigma"], set(idx[idx >= 0].astype(int).tolist()))
        nb.release(); surf.release(); h.release()
    visible = res["gather"][2]
    assert len(visible) == 2 and visible == res["scatter"][2]
    hidden = ({0, 1} - visible).pop()
    assert res["scatter"][1][hidden] == -1.0
    assert np.all(res["scatter"][0][hidden] == 0)
    # the hidden particle's gather force and density: from the visible ones within h'
    pairs = [(hidden, j) for j in sorted(visible)]
    f_ref, s_ref = ref.repulsion_density_pairs(p, H_P, 1.0, pairs, directed=True)
    f, sigma = res["gather"][0][hidden], res["gather"][1][hidden]
    assert np.linalg.norm(f_ref[hidden]) > 0
    assert np.linalg.norm(f - f_ref[hidden]) <= 1e-4 * np.linalg.norm(f_ref[hidden])
    assert abs(sigma - s_ref[hidden]) <= 1e-4 * s_ref[hidden]


def test_gather_finds_every_stored_neighbour_on_a_blob(settled, rest_atoms):
    """On the settled 3.7.1 blob (8192 particles, many pixel collisions) the
    gather pass sums exactly the directed pairs (i receives from j) within h'
    whose j is front-most in its pass-1 pixel: force and density equal the
    float64 sums over those pairs within a relative 1e-4 of the sum of the
    terms' magnitudes (float32 summation), for every particle."""
    with settled(rest_atoms, 8192, seed=3, steps=30) as surf:
        p0 = surf.read(("position",))["position"].astype(np.float64)
        dt = surf.params()["dt"]
        nb = Neighbours(surf, resolution=256, radius=0.5, strength=1.0, damping=0.0, tangential=False,
                        speed_limit=False, search="gather")
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step()
        img = nb.read()["image"]
        st = assert_finite(surf)
        nb.release(); surf.release()
    idx = img[..., 3]
    stored = np.zeros(len(p0), bool)
    stored[idx[idx >= 0].astype(np.int64)] = True
    assert 0.2 < stored.mean() < 0.95          # pixel collisions happen
    pr = ref.true_pairs(p0, 0.5)
    directed = np.r_[pr, pr[:, ::-1]]
    directed = directed[stored[directed[:, 1]]]
    f_ref, s_ref = ref.repulsion_density_pairs(p0, 0.5, 1.0, directed, directed=True)
    # the magnitude of each particle's terms: the scale of its float32 rounding
    d = p0[directed[:, 0]] - p0[directed[:, 1]]
    mag = np.zeros(len(p0))
    np.add.at(mag, directed[:, 0], np.linalg.norm(ref.grad_W_spiky(d, 0.5), axis=1))
    force = st["repulsion"] / dt
    assert np.all(np.linalg.norm(force - f_ref, axis=1) <= 1e-4 * mag + 1e-6 * mag.max())
    assert np.all(np.abs(st["sigma"] - s_ref) <= 1e-4 * s_ref)
    # hidden particles receive too (the scatter pass gives them nothing)
    assert np.count_nonzero(np.linalg.norm(force[~stored], axis=1)) > 0.5 * (~stored).sum()


def test_gather_bounds_and_options(ctx):
    p = plane_particles(n_side=4)
    surf, h = _surface_with(ctx, p)
    with pytest.raises(errors.InvalidArgumentError, match="search = 'sideways'"):
        Neighbours(surf, search="sideways")
    with pytest.raises(errors.InvalidArgumentError, match="accumulate_fp32 = 1 with search = 1"):
        Neighbours(surf, search="gather", accumulate="fp32")
    with pytest.raises(errors.InvalidArgumentError, match="front_particle_reads = 1 with search = 1"):
        Neighbours(surf, search="gather", own_pixel=False)
    nb = Neighbours(surf, resolution=2048, radius=5.0, search="gather")
    nb.set_bounds((0, 0, 0), 10.0)   # h' = 512 px: a window of 1026 rows
    with pytest.raises(errors.LimitError, match=r"gather window of 1026 px exceeds 255"):
        nb.step()
    nb.release(); surf.release(); h.release()


def test_scene_selects_gather(ctx):
    """`[effects.repulsion] search = "gather"` builds the gather pass and no
    pass-2 sprite or read-back program; options of the scatter pass alone
    are refused with the key named."""
    sc = load_scene(paths.SCENES / "default.toml",
                    {"surface.particle_count": 1024, "scene.settle_steps": 3, "effects.repulsion.enabled": True,
                     "effects.repulsion.search": "gather", "effects.dispersion.enabled": True})
    before = {(r["vert"], r["frag"]) for r in ctx.programs()}
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        st = pipe.surface.read(("repulsion",))
        assert np.all(np.isfinite(st["repulsion"]))
        assert pipe.neighbours.stats()["pass2_ms"] > 0
        passes = pipe.frame(render=False)[1]["passes"]
        assert "repulsion_gather" in passes and "repulsion" not in passes and "repulsion_integrate" not in passes
    built = {(r["vert"], r["frag"]) for r in ctx.programs()} - before
    assert ("fullscreen.vert", "repulsion_gather.frag") in built | before
    assert ("repulsion.vert", "repulsion.frag") not in built
    for key, value in (("accumulate", "fp32"), ("own_pixel", False)):
        with pytest.raises(SceneError, match=f"effects.repulsion.{key}"):
            load_scene(paths.SCENES / "default.toml", {"effects.repulsion.enabled": True,
                                                      "effects.repulsion.search": "gather",
                                                      f"effects.repulsion.{key}": value})


def test_gather_all_particles_in_one_pixel(ctx):
    """500 particles at one point: one is stored; every hidden one reads it
    at r = 0 (density c W(0, h') more, no force: grad W(0) = 0), the stored
    one skips itself; dispersion runs on these densities; nothing NaN."""
    p = np.zeros((500, 3), np.float32)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=64, radius=H_P, search="gather")
    nb.set_bounds((0, 0, 0), 5.0)
    nb.step()
    st = assert_finite(surf)
    w0 = 15.0 / (np.pi * H_P ** 6) * H_P ** 3
    assert np.all(st["repulsion"] == 0)
    assert np.sort(st["sigma"]) == pytest.approx([w0] + [2 * w0] * 499, rel=1e-5)
    nb.step(2)
    nb.disperse()
    assert_finite(surf)
    nb.release(); surf.release(); h.release()


def test_gather_radius_below_one_pixel(ctx):
    p = plane_particles(n_side=8, spacing=0.5)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=32, radius=0.01, search="gather")
    nb.set_bounds((0, 0, 0), 10.0)
    nb.step(2)
    st = assert_finite(surf)
    assert nb.stats()["window"] == 2            # the pixel and its neighbour: the snap's margin
    assert np.all(st["repulsion"] == 0)
    assert st["sigma"] == pytest.approx(np.full(len(p), 15.0 / (np.pi * 0.01 ** 3)), rel=1e-5)
    nb.release(); surf.release(); h.release()
