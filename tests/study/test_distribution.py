"""Particle distribution: the two-pass image-space neighbour search
of 3.6.4 against brute-force Eq 45-46, repulsion evening out the density,
dispersion (Eq 48) against repulsion alone, and the hard cases."""
import numpy as np
import pytest

from surfpart import errors
from surfpart_study import measures
from surfpart_study.measures import plane_particles
from surfpart_study import reference as ref
from conftest import settled_surface
from surfpart.neighbours import Neighbours, project_pixels
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface

H_P = 0.7


def _surface_with(ctx, p, **kw):
    atoms = np.zeros((1, 3), np.float32)
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5)
    h.build(atoms)
    surf = Surface(ctx, particle_count=len(p), hash_method="A", **kw)
    surf.set_hash(h)
    surf.write(p)
    return surf, h


def assert_finite(surf):
    st = surf.read()
    for k, v in st.items():
        assert np.all(np.isfinite(v)), k
    return st


@pytest.mark.parametrize("accumulate", ["fp32", "fp16"])
def test_two_passes_equal_brute_force_on_a_plane(ctx, accumulate):
    """Particles on a plane facing the projection, no two in one pixel: the
    per-particle force (Eq 46) and density (Eq 45, with the self term) read
    back through the stored projection equal the brute-force sums (3.6.4,
    Figures 19-21): within a relative 1e-4 when pass 2 blends into RGBA32F;
    with the faithful RGBA16F target within 1e-4 plus the bound of the fp16
    rounding, 2 k_i 2^-11 sum_j |term_ij| (ref.accumulation_bound), and
    outside 1e-4 somewhere (the test sees the half precision)."""
    p = plane_particles()
    surf, h = _surface_with(ctx, p)
    dt = surf.params()["dt"]
    nb = Neighbours(surf, resolution=512, radius=H_P, strength=1.0, damping=0.0,
                    tangential=False, rotate_projection=False, accumulate=accumulate)
    nb.set_bounds((0, 0, 0), float(np.abs(p).max() * 1.8 + 1))
    nb.step()
    img = nb.read()
    px, _ = project_pixels(p, img["matrix"], nb.resolution)
    assert len({tuple(x) for x in px}) == len(p), "the configuration must have no pixel collisions"
    # every particle is stored once, in the pixel it projects to (float32 on
    # the GPU may round a particle within 1e-5 px of a pixel edge across it)
    idx = img["image"][..., 3]
    ys, xs = np.nonzero(idx >= 0)
    order = idx[ys, xs].astype(np.int64)
    assert np.array_equal(np.sort(order), np.arange(len(p)))
    assert np.abs(np.c_[xs, ys] - px[order]).max() <= 1
    st = assert_finite(surf)
    force_ref, sigma_ref = ref.repulsion_density(p, H_P, 1.0)
    # P_rep = (0 + f dt) (1 - damping dt), damping ~ 0, keep_normal: f = P / dt
    force = st["repulsion"] / dt
    sigma = st["sigma"]
    fscale = np.linalg.norm(force_ref, axis=1).max()
    f_tol = 1e-4 * np.maximum(np.linalg.norm(force_ref, axis=1), 1e-3 * fscale)
    s_tol = 1e-4 * sigma_ref
    if accumulate == "fp16":
        f_bound, s_bound = ref.accumulation_bound(p, H_P, 1.0)
        assert np.all(np.abs(force - force_ref) <= f_tol[:, None] + f_bound)
        assert np.all(np.abs(sigma - sigma_ref) <= s_tol + s_bound)
        assert np.any(np.abs(sigma - sigma_ref) > s_tol)
    else:
        assert np.all(np.abs(sigma - sigma_ref) <= s_tol)
        assert np.all(np.linalg.norm(force - force_ref, axis=1) <= f_tol)
    nb.release(); surf.release(); h.release()


def _sigma_cv(positions):
    _, sigma = ref.repulsion_density(positions, H_P, 1.0)
    return measures.density_evenness(sigma)["cv"]


def test_repulsion_halves_the_density_variation(settled, rest_atoms):
    """On the default scene, the coefficient of variation of sigma after a
    fixed number of repulsion steps is at most half of what it is after
    random seeding (3.3.2, Figures 26-28)."""
    n = 4096
    with settled(rest_atoms, n, seed=3, steps=60) as surf:   # on the surface, randomly spread
        cv0 = _sigma_cv(surf.positions())
        nb = Neighbours(surf, resolution=512, radius=H_P, strength=2.0, damping=1.0)
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        for _ in range(150):
            nb.step()
            surf.step()
        st = assert_finite(surf)
        cv1 = _sigma_cv(st["position"])
        nb.release(); surf.release()
    print(f"cv after seeding {cv0:.3f}, after 150 repulsion steps {cv1:.3f}")
    assert cv1 <= 0.5 * cv0


def two_blobs():
    rng = np.random.default_rng(11)
    big = rng.normal(0, 2.0, (40, 3)) + [-9, 0, 0]
    small = rng.normal(0, 0.6, (6, 3)) + [9, 0, 0]
    return np.vstack([big, small]).astype(np.float32)


def _steps_to_cv(ctx, atoms, dispersion, target, max_steps=300, interval=5):
    with settled_surface(ctx, atoms, 3000, seed=5, steps=40) as surf:
        nb = Neighbours(surf, resolution=512, radius=H_P, strength=2.0, damping=1.0,
                        dispersion_factor=0.5, seed=9)
        nb.set_bounds_from_atoms(atoms, margin=4.0)
        cvs = []
        reached = None
        for step in range(1, max_steps + 1):
            nb.step()
            surf.step()
            if dispersion and step % interval == 0:
                nb.disperse()
            if step % 10 == 0:
                st = assert_finite(surf)
                ok = st["status"] != 1
                cv = _sigma_cv(st["position"][ok])
                cvs.append(cv)
                if cv <= target and reached is None:
                    reached = step
                    break
        nb.release(); surf.release()
    return reached, cvs


def test_dispersion_reaches_evenness_sooner(ctx):
    """Two disconnected blobs of different size: repulsion cannot move
    particles between them, dispersion can (3.3.3). A target coefficient of
    variation below repulsion's plateau is reached with dispersion on and
    not (or later) without. The target, 0.05, lies under the plateau that
    repulsion alone settles at (cv 0.08-0.09 over seeds 5-7, fp16 and fp32
    accumulation) and above dispersion's (0.03-0.04); the former 0.30 lay in
    the settling transient, where which run got there first was noise (the
    fp16 accumulation turned 50 < 60 steps into 50 against 50)."""
    atoms = two_blobs()
    target = 0.05
    with_d, cvs_d = _steps_to_cv(ctx, atoms, True, target, max_steps=150)
    without, cvs_r = _steps_to_cv(ctx, atoms, False, target, max_steps=150)
    print(f"steps to cv <= {target}: dispersion {with_d}, repulsion alone {without}; "
          f"cv series dispersion {np.round(cvs_d, 3)}, repulsion {np.round(cvs_r, 3)}")
    assert with_d is not None
    assert without is None or with_d < without


# ------------------------------------------------------------------ hard cases

def test_all_particles_in_one_pixel(ctx):
    p = np.zeros((500, 3), np.float32) + 0.001 * np.arange(500)[:, None].astype(np.float32) * 0
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=64, radius=H_P)
    nb.set_bounds((0, 0, 0), 5.0)
    nb.step(3)
    nb.disperse()
    st = assert_finite(surf)
    # one particle is seen, the rest are hidden: their density is unknown (-1)
    raw = surf.read(("repulsion",))
    assert np.all(np.isfinite(raw["repulsion"]))
    nb.release(); surf.release(); h.release()


def test_two_particles_at_the_same_position(ctx):
    """grad W at r = 0 is 0 (2.3.1): no NaN from the normalisation."""
    p = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.9, 0.5, 0.0]], np.float32)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=128, radius=H_P, rotate_projection=False)
    nb.set_bounds((0, 0, 0), 3.0)
    nb.step(2)
    assert_finite(surf)
    nb.release(); surf.release(); h.release()


def test_radius_below_one_pixel(ctx):
    p = plane_particles(n_side=8, spacing=0.5)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=32, radius=0.01)
    nb.set_bounds((0, 0, 0), 10.0)
    nb.step(2)
    st = assert_finite(surf)
    assert np.all(st["repulsion"] == 0)  # nobody within h'
    nb.release(); surf.release(); h.release()


def test_flat_bounding_box(ctx):
    """All particles on one plane (a degenerate bounding box): the bounding
    sphere still has a radius and a valid projection."""
    p = plane_particles(n_side=10, spacing=0.2, jitter=0.0)
    p[:, 2] = 0.0
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=256, radius=H_P)
    centre, radius = nb.set_bounds_from_atoms(p, margin=0.0)
    assert radius > 0
    nb.step(4)
    assert_finite(surf)
    nb.release(); surf.release(); h.release()


def test_comparison_particle_is_itself(ctx):
    """One particle: every draw picks itself, and it stays (3.3.3)."""
    p = np.array([[0.1, 0.2, 0.3]], np.float32)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=64, radius=H_P, dispersion_factor=1e-6)
    nb.set_bounds((0, 0, 0), 2.0)
    nb.step()
    nb.disperse()
    st = assert_finite(surf)
    assert np.array_equal(st["position"][0], p[0])
    nb.release(); surf.release(); h.release()


def test_bad_neighbour_parameters(ctx):
    p = plane_particles(n_side=4)
    surf, h = _surface_with(ctx, p)
    with pytest.raises(errors.OutOfRangeError, match=r"resolution = 8: must be in \[16"):
        Neighbours(surf, resolution=8)
    with pytest.raises(errors.OutOfRangeError, match="radius = -1"):
        Neighbours(surf, radius=-1.0)
    nb = Neighbours(surf, resolution=1024, radius=5.0)
    with pytest.raises(errors.StateError, match="set_bounds first"):
        nb.step()
    nb.set_bounds((0, 0, 0), 1.0)
    with pytest.raises(errors.LimitError, match="point size limit"):
        nb.step()
    with pytest.raises(errors.OutOfRangeError, match="bounding sphere"):
        nb.set_bounds((0, 0, 0), float("nan"))
    nb.release(); surf.release(); h.release()


def test_recall_measure_shows_hidden_particles(settled, rest_atoms):
    """The recall of the image-space search against brute-force pairs
    within h' (3.6.4): a pair (i, j) is found for j when j is front-most in
    its pixel. Reported, and hidden particles are what it misses."""
    with settled(rest_atoms, 8192, seed=3, steps=60) as surf:
        nb = Neighbours(surf, resolution=512, radius=H_P)
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step()
        img = nb.read()
        pos = surf.positions()
        nb.release(); surf.release()
    visible = np.zeros(len(pos), bool)
    idx = img["image"][..., 3]
    visible[idx[idx >= 0].astype(np.int64)] = True
    model = measures.front_most(pos, img["matrix"], 512)["front"]
    # the float64 model of pass 1 ignores the rasteriser's subpixel snapping and
    # 24-bit depth: it agrees with the GPU on all but particles at pixel edges
    assert np.mean(model == visible) > 0.995
    pairs = ref.true_pairs(pos, H_P)
    found = pairs[visible[pairs[:, 0]] & visible[pairs[:, 1]]]
    rec = measures.recall(found, pairs)
    print(f"recall {rec:.3f}, hidden {1 - visible.mean():.3f}")
    assert 0.0 < rec <= 1.0
