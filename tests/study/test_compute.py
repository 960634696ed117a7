"""the compute options beside the faithful point passes (GL 4.3, outside
the Shader Model 3.0 profile; DEVIATIONS N-COMPUTE-PASS1, N-COMPUTE-RENDER):

- pass1 = "compute" stores at every pixel the front-most particle the
  float64 projection puts there (ties to the lowest index), as the point
  pass does, and the same image as the point pass, pixel for pixel;
- camera.rasteriser = "compute" (the tiled rasteriser, raster_tiled.comp)
  draws the image of the point sprites within a stated tolerance (fraction
  of pixels off by more than 8/255 in a channel, and SSIM), in every mode
  and target format, with discs larger than a tile, discs cut by the image
  border, 262144 small discs, and tiles whose bins overflow;
- a context without compute (a 3.3 context on either backend) refuses both
  options, naming them (SP_ERR_LIMIT)."""
import dataclasses

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from conftest import settled_surface

from surfpart import errors
from surfpart.gl import Context
from surfpart.neighbours import Neighbours, project_pixels
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Camera, Surface

H_P = 0.5
N = 8192
RES = 256
# the render tolerance: pixels off by more than OFF / 255 in some channel
OFF, MAX_FRACTION, MIN_SSIM = 8, 0.002, 0.99


@pytest.fixture(scope="module")
def settled(ctx, rest_atoms):
    if not ctx.info()["compute"]:
        pytest.skip("the context has no GL 4.3 compute")
    with settled_surface(ctx, rest_atoms, N, seed=3, steps=30) as surf:
        yield surf


def _image(surf, atoms, pass1, seed=1):
    nb = Neighbours(surf, resolution=RES, radius=H_P, pass1=pass1, search="gather", seed=seed)
    nb.set_bounds_from_atoms(atoms, margin=4.0)
    nb.step()
    out = nb.read()
    nb.release()
    return out


def _check_front_most(img, ref_img, p):
    """img (the compute pass 1) against the float64 projection of p and
    against ref_img (the point pass); returns the number of pixels where two
    or more particles tie at the front-most 24-bit depth."""
    n = len(p)
    px, clip = project_pixels(p, img["matrix"], RES)
    w = (clip[:, :2] * 0.5 + 0.5) * RES
    snap = 1.0 / 256.0
    safe = np.all(np.abs(w - np.round(w)) > snap, axis=1)
    key = px[:, 1] * RES + px[:, 0]
    depth24 = np.round((clip[:, 2] * 0.5 + 0.5) * 16777215.0)
    reach = {int(np.floor(y) * RES + np.floor(x)) for i in np.nonzero(~safe)[0]
             for x in (w[i, 0] - snap, w[i, 0] + snap) for y in (w[i, 1] - snap, w[i, 1] + snap)}
    order = np.lexsort((np.arange(n), depth24, key))
    ks, ds = key[order], depth24[order]
    first = np.r_[True, ks[1:] != ks[:-1]]
    winner = dict(zip(ks[first].tolist(), order[first].tolist()))
    # a tie: the next particle of the pixel's sorted run has the winner's depth
    ties = int(np.sum(first[:-1] & ~first[1:] & (ds[1:] == ds[:-1])))
    idx = img["image"][..., 3].reshape(-1)
    clean = [k for k in winner if k not in reach and all(safe[j] for j in np.nonzero(key == k)[0])]
    assert len(clean) > 0.9 * len(winner)
    got = np.array([idx[k] for k in clean])
    want = np.array([winner[k] for k in clean])
    assert np.array_equal(got, want)
    stored = idx >= 0
    assert np.array_equal(img["image"].reshape(-1, 4)[stored, :3], p[idx[stored].astype(int)].astype(np.float32))
    # the point pass's image, pixel for pixel, but where a particle lies
    # within 1e-4 px of the rasteriser's rounding point (1/512 px off a
    # 1/256 px grid line), which float rounding may put either side
    a, b = ref_img["image"].reshape(-1, 4), img["image"].reshape(-1, 4)
    differ = np.nonzero(np.any(a != b, axis=1))[0]
    grid = w * 256.0
    edge = np.any(np.abs(grid - np.floor(grid) - 0.5) < 256.0 * 1e-4, axis=1)
    for k in differ:
        who = [int(v) for v in (a[k, 3], b[k, 3]) if v >= 0]
        assert any(edge[j] for j in who), (k, who)
    assert len(differ) <= 1e-3 * max(1, (a[:, 3] >= 0).sum())
    return ties


@pytest.mark.parametrize("seed", [1, 7])
def test_compute_pass1_keeps_the_front_most_particle_of_each_pixel(settled, rest_atoms, seed):
    """Against the float64 projection: every pixel no edge particle may reach
    (within 1/256 px of a pixel edge: the rasteriser's snap) holds the
    particle of least depth the projection puts there, the lowest index
    among equal 24-bit depths; and the whole image equals the point pass's
    (positions.*) exactly."""
    img = _image(settled, rest_atoms, "compute", seed)
    ref_img = _image(settled, rest_atoms, "points", seed)
    _check_front_most(img, ref_img, settled.read(("position",))["position"].astype(np.float64))


def test_compute_pass1_gives_a_tie_to_the_lowest_index(ctx, rest_atoms):
    """Particles at one position tie at one depth in one pixel: the lowest
    index wins, as in the point pass, whichever of them the index stage met
    first (the first comer writes the pixel, the tie pass mends it). Copies
    one particle onto another 1, 64 (the next work group, run beside it on
    the other thread: either may come first) or 4096 indices away, in both
    directions, and onto two others at once; the float64 projection counts
    the ties. Without the mending the test fails in most runs (4 of 5)."""
    if not ctx.info()["compute"]:
        pytest.skip("the context has no GL 4.3 compute")
    with settled_surface(ctx, rest_atoms, N, seed=5, steps=10) as surf:
        p = surf.read(("position",))["position"].copy()
        rng = np.random.default_rng(3)
        picks = rng.permutation(N - 4096)[:2000]
        for k, i in enumerate(picks):
            gap = (1, 64, 64, 64, 4096)[k % 5]
            if k % 2:
                p[i + gap] = p[i]          # the lower index keeps its place
            else:
                p[i] = p[i + gap]          # the higher one's position copied down
        for i in picks[:50]:               # three at one position
            p[i + 2] = p[i + 3] = p[i]
        surf.write(positions=p)
        img = _image(surf, rest_atoms, "compute")
        ref_img = _image(surf, rest_atoms, "points")
        ties = _check_front_most(img, ref_img, surf.read(("position",))["position"].astype(np.float64))
        assert ties > 100
        assert np.array_equal(_image(surf, rest_atoms, "compute")["image"], img["image"])   # the same again


def test_compute_pass1_feeds_the_same_forces(settled, rest_atoms):
    """Pass 2 and Eq 47 run unchanged on the compute image: the gather
    search gives the same P_repulsion and sigma bit for bit."""
    out = {}
    for pass1 in ("points", "compute"):
        settled.clear_repulsion()
        nb = Neighbours(settled, resolution=RES, radius=H_P, pass1=pass1, search="gather")
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step(2)
        out[pass1] = settled.read(("repulsion",))["repulsion"]
        nb.release()
    settled.clear_repulsion()
    assert np.array_equal(out["points"], out["compute"])


def _render_pair(surf, mode, fmt, size=(320, 240)):
    ims = []
    for r in ("sprites", "compute"):
        tex = surf.ctx.texture(size[0], size[1], fmt)
        surf.render_into(Camera(eye=(8.0, 6.0, 38.0), mode=mode, rasteriser=r), tex)
        ims.append(tex.read())
        tex.release()
    return ims


@pytest.mark.parametrize("mode, fmt", [("shaded", "rgba8"), ("shaded", "rgba32f"), ("residual", "rgba8"),
                                       ("density", "rgba8")])
def test_compute_render_equals_the_sprite_render(settled, mode, fmt):
    """The compute rasteriser against the point sprites (the independent
    path through the GL rasteriser): at most 0.2 % of the pixels differ by
    more than 8/255 in a channel (a disc edge the rasteriser snaps the other
    way), SSIM >= 0.99 on the RGB image, and the covered pixel counts agree
    to 0.5 %."""
    a, b = _render_pair(settled, mode, fmt)
    _assert_agrees(a, b)


def _assert_agrees(a, b, min_covered=0.1):
    a8 = np.round(np.clip(a, 0, 1) * 255).astype(np.int16)
    b8 = np.round(np.clip(b, 0, 1) * 255).astype(np.int16)
    off = np.abs(a8 - b8).max(axis=-1) > OFF
    assert off.mean() <= MAX_FRACTION
    covered_a, covered_b = (a[..., 3] > 0).sum(), (b[..., 3] > 0).sum()
    assert covered_a > min_covered * a[..., 3].size
    assert abs(int(covered_a) - int(covered_b)) <= 0.005 * covered_a
    ssim = structural_similarity(a8[..., :3].astype(np.float64), b8[..., :3].astype(np.float64),
                                 channel_axis=-1, data_range=255)
    assert ssim >= MIN_SSIM


# csrc/compute_render.c's tiles and bins
TILE_W, TILE_H, BIN_MIN, BIN_PER_MEAN = 8, 16, 1024, 8


def _discs(surf, cam, size):
    """float64 of the visible discs (sprite.vert's cull and size): centre
    (px), diameter (px), independent of the library's matrices."""
    st = surf.read(("position", "normal"))
    p, n = st["position"][:, :3].astype(np.float64), st["normal"][:, :3].astype(np.float64)
    eye, target = np.array(cam.eye, np.float64), np.array(cam.target, np.float64)
    f = (target - eye) / np.linalg.norm(target - eye)
    side = np.cross(f, np.array(cam.up, np.float64))
    side /= np.linalg.norm(side)
    up = np.cross(side, f)
    d = p - eye
    depth = d @ f
    to_eye = -d / np.linalg.norm(d, axis=1)[:, None]
    back = ((n * n).sum(1) > 0) & ((n * to_eye).sum(1) < -0.2)
    p11 = 1.0 / np.tan(np.radians(cam.fov_y_degrees) / 2)
    x = (d @ side) * p11 * size[1] / size[0] / depth
    y = (d @ up) * p11 / depth
    keep = ~back & (np.abs(x) < 1) & (np.abs(y) < 1) & (depth > cam.near_plane)
    centre = np.stack([(x * 0.5 + 0.5) * size[0], (y * 0.5 + 0.5) * size[1]], axis=1)
    diameter = np.clip(cam.sprite_radius * p11 * size[1] / depth, 1.0, 255.0)
    return centre[keep], diameter[keep]


def _tile_counts(centre, diameter, size):
    tx, ty = -(-size[0] // TILE_W), -(-size[1] // TILE_H)
    counts = np.zeros((ty, tx), np.int64)
    r = diameter / 2
    lo = np.clip(np.floor(centre - r[:, None] - 0.5) + 1, 0, None).astype(int)
    hi = np.minimum(np.floor(centre + r[:, None] - 0.5), np.array(size) - 1).astype(int)
    for (x0, y0), (x1, y1) in zip(lo, hi):
        counts[y0 // TILE_H:y1 // TILE_H + 1, x0 // TILE_W:x1 // TILE_W + 1] += 1
    return counts


def _pair(surf, cam, size, fmt="rgba8"):
    ims = []
    for r in ("sprites", "compute"):
        tex = surf.ctx.texture(size[0], size[1], fmt)
        surf.render_into(dataclasses.replace(cam, rasteriser=r), tex)
        ims.append(tex.read())
        tex.release()
    return ims


@pytest.mark.parametrize("case", ["discs larger than a tile", "discs at the image border"])
def test_compute_render_large_and_border_discs(settled, case):
    """Discs spanning several tiles (median diameter above the 16-pixel tile
    height), and a close camera whose discs the image border cuts (the
    points clipped as the point pass clips them): the sprites' image within
    the tolerance."""
    size = (320, 240)
    if case == "discs larger than a tile":
        cam = Camera(eye=(8.0, 6.0, 38.0), sprite_radius=1.6)
        _, diameter = _discs(settled, cam, size)
        assert np.median(diameter) > TILE_H
    else:
        cam = Camera(eye=(3.0, 2.0, 17.0), target=(4.0, 3.0, 0.0))
        centre, diameter = _discs(settled, cam, size)
        r = diameter / 2
        cut = (centre - r[:, None] < 0) | (centre + r[:, None] > np.array(size))
        assert cut.any(axis=1).sum() > 20
    a, b = _pair(settled, cam, size)
    _assert_agrees(a, b, min_covered=0.3)


def test_compute_render_overflowing_bins(settled):
    """Discs so large that more discs touch some tiles than their bins hold
    (float64 count of the discs' pixel boxes against the bin capacity of
    csrc/compute_render.c): those tiles walk every particle, and the image
    is still the sprites'."""
    size = (160, 128)
    cam = Camera(eye=(8.0, 6.0, 38.0), sprite_radius=6.0)
    centre, diameter = _discs(settled, cam, size)
    counts = _tile_counts(centre, diameter, size)
    capacity = max(BIN_MIN, BIN_PER_MEAN * N // counts.size)
    assert (counts > 1.2 * capacity).sum() >= 4 and (counts < 0.8 * capacity).sum() >= 4
    a, b = _pair(settled, cam, size)
    _assert_agrees(a, b, min_covered=0.3)


def test_compute_render_many_small_discs(ctx, rest_atoms):
    """262144 particles drawn as discs of 1-3 pixels at 512x512 (many
    particles a tile, near the 1-pixel clamp): the sprites' image within
    the tolerance, in RGBA8 and RGBA32F."""
    if not ctx.info()["compute"]:
        pytest.skip("the context has no GL 4.3 compute")
    with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as h:
        h.build(rest_atoms)
        surf = Surface(ctx, particle_count=262144, hash_method="A")
        try:
            surf.set_hash(h)
            surf.seed(rest_atoms, seed=5)
            surf.step(3)
            cam = Camera(eye=(8.0, 6.0, 38.0), sprite_radius=0.06)
            _, diameter = _discs(surf, cam, (512, 512))
            assert len(diameter) > 100000 and np.percentile(diameter, 95) < 3.0
            for fmt in ("rgba8", "rgba32f"):
                a, b = _pair(surf, cam, (512, 512), fmt)
                _assert_agrees(a, b)
        finally:
            surf.release()


def test_compute_options_bad_values(settled):
    with pytest.raises(errors.InvalidArgumentError, match="pass1"):
        Neighbours(settled, pass1="fragment")
    with pytest.raises(errors.InvalidArgumentError, match="layers"):
        Neighbours(settled, pass1="compute", layers=2)
    with pytest.raises(errors.InvalidArgumentError, match="rasteriser"):
        Camera(rasteriser="mesh").to_c()


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_a_context_without_compute_refuses_the_options(backend, rest_atoms):
    """A 3.3 context (sp_context_desc.gl_version = 33) refuses pass1 =
    compute at sp_neighbours_create and rasteriser = compute at the render,
    each with SP_ERR_LIMIT naming the option; the faithful passes run."""
    try:
        c = Context(backend=backend, gl_version="3.3")
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"{backend}: {exc}")
    with c:
        assert c.info()["compute"] == 0 and c.info()["gl_version_number"] == 33
        with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as h:
            h.build(rest_atoms)
            surf = Surface(c, particle_count=256)
            surf.set_hash(h)
            surf.seed(rest_atoms)
            with pytest.raises(errors.LimitError, match=r"pass1 = 1 \(compute\).*GL 4\.3"):
                Neighbours(surf, pass1="compute")
            nb = Neighbours(surf, resolution=64)
            nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
            nb.step()
            with pytest.raises(errors.LimitError, match=r"camera\.rasteriser = 1 \(compute\)"):
                surf.render(Camera(eye=(0, 0, 40), rasteriser="compute"), 32, 32)
            assert surf.render(Camera(eye=(0, 0, 40)), 32, 32).shape == (32, 32, 3)
            nb.release()
            surf.release()


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_the_highest_core_version_is_asked_for(backend):
    """By default the backend gives its highest core version; on llvmpipe
    (GL 4.5) that has compute, on both EGL and OSMesa."""
    try:
        c = Context(backend=backend)
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"{backend}: {exc}")
    with c:
        info = c.info()
        major, minor = (int(x) for x in info["gl_version"].split()[0].split(".")[:2])
        assert info["gl_version_number"] == 10 * major + minor
        assert info["compute"] == int(10 * major + minor >= 43)
        if "llvmpipe" in info["gl_renderer"]:
            assert info["gl_version_number"] >= 45
