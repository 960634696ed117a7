"""Render goldens: a stored particle state (golden/states/, see states.py)
drawn through the render pass alone, one golden per render path:

    render_<state>_rgba8      shaded discs into the RGBA8 display target (Surface.render)
    render_<state>_rgba32f    shaded discs into the RGBA32F target (Surface.render_texture),
                              seen from the side (RGBA8 and RGBA32F give the same bytes,
                              DEVIATIONS N-RENDER-2: one view would be one image twice)
    render_<state>_residual   camera mode 1, |F - T| / T on a log scale
    render_<state>_density    camera mode 2, sigma of Eq 45 (grey where unknown)
    render_mesh               a marching-cubes mesh of the same atoms (csrc/mesh.c, glsl/mesh.*)

No simulation step runs, so the image depends only on the render path and the
rasteriser's disc rims and rounding: one stored image holds on every
renderer measured (docs/GOLDENS.md gives the spread and the tolerances).

The states are made once by `surfpart golden state` (capture_all());
that is data, not a golden update.
"""
from __future__ import annotations

import math

import numpy as np

from surfpart.image import to_uint8
from surfpart.mesh import Mesh
from surfpart.paths import SCENES
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene

from surfpart_study.reference import SurfaceParams, field

from . import states
from .cases import small_overrides
from .store import register

SIZE = 512
# (state name, scene file, settle steps, frames): the scenes at the golden
# size of cases.small_overrides (1/32 of their particles).
STATE_SCENES = {
    "default": ("default.toml", 60, 1),
    "blobs": ("two_blobs_dispersion.toml", 20, 3),
}
LOST_EVERY = 17


def capture(ctx, name, root=None):
    """Run scene STATE_SCENES[name] and store its state (every LOST_EVERY-th
    particle marked lost) with the scene's camera; returns the path."""
    scene_file, settle, frames = STATE_SCENES[name]
    full = load_scene(SCENES / scene_file)
    ov = {**small_overrides(full), "scene.settle_steps": settle, "scene.frames": frames}
    scene = load_scene(SCENES / scene_file, overrides=ov)
    with Pipeline(ctx, scene, timing=False) as pipe:
        pipe.settle()
        for _ in range(frames):
            pipe.frame(render=False)
        tex = states.read_textures(pipe.surface)
        lost = states.mark_lost(tex, pipe.surface.count, LOST_EVERY)
        meta = {"scene": f"scenes/{scene_file}", "overrides": {k: v for k, v in ov.items()},
                "particle_count": int(pipe.surface.count),
                "threshold": float(pipe.surface.params()["threshold"]),
                "camera": states.camera_dict(pipe.camera()), "lost_marked": int(len(lost)),
                "atoms": np.asarray(pipe.atom_positions, float).round(6).tolist(),
                "renderer": ctx.info()["gl_renderer"]}
    path = (root or states.STATE_DIR) / f"{name}.npz"
    states.save_state(path, tex, meta)
    return path


def capture_mesh(ctx, root=None):
    """A marching-cubes mesh (scikit-image, float64 field of Eq 43) of the
    'default' state's atoms at F = T, stored as golden/states/mesh.npz."""
    from skimage.measure import marching_cubes   # slow to import: only when a mesh is made

    _, meta = states.load_state("default", root)
    atoms = np.asarray(meta["atoms"], np.float64)
    p = SurfaceParams()
    lo, hi = atoms.min(0) - p.h, atoms.max(0) + p.h
    step = 0.5
    axes = [np.arange(a, b + step, step) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    F, _ = field(grid, atoms, p.h, p.c, p.kernel)
    vol = F.reshape(len(axes[0]), len(axes[1]), len(axes[2]))
    v, t, _, _ = marching_cubes(vol, p.T, spacing=(step, step, step))
    v = (v + lo).astype(np.float32)
    path = (root or states.STATE_DIR) / "mesh.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, vertices=v, triangles=t.astype(np.int32))
    return path


def capture_all(ctx, root=None):
    return [capture(ctx, n, root) for n in STATE_SCENES] + [capture_mesh(ctx, root)]


def side_view(meta):
    """The state's camera turned 90 degrees about the vertical through its
    target (so a golden of another target format is not the same image)."""
    c = meta["camera"]
    t, e = np.asarray(c["target"]), np.asarray(c["eye"])
    v = e - t
    return {"eye": tuple(float(x) for x in t + np.array([v[2], v[1], -v[0]]))}


def render_state(ctx, name, target="rgba8", mode="shaded", size=SIZE, view="front", density_ref=None):
    surf, meta = states.state_surface(ctx, name)
    try:
        look = dict(side_view(meta) if view == "side" else {})
        if density_ref is not None:
            look["density_ref"] = density_ref
        cam = states.camera_of(meta, mode=mode, **look)
        if target == "rgba8":
            return surf.render(cam, size, size)
        return to_uint8(surf.render_texture(cam, size, size).read())
    finally:
        surf.release()


def render_mesh(ctx, size=SIZE):
    _, meta = states.load_state("default")
    with np.load(states.STATE_DIR / "mesh.npz") as z:
        v, t = z["vertices"], z["triangles"]
    with Mesh(ctx, v, t) as m:
        return m.render(states.camera_of(meta), size, size)


# The render goldens' tolerance (docs/GOLDENS.md): two levels, at most
# max_pixels pixels differ by more than 2 (rounding dropped: a colour
# change) and by more than 64 (a disc against the background: geometry);
# each max_pixels = 1.5 x the largest count measured between llvmpipe (EGL,
# the maker), llvmpipe OSMesa and softpipe (OSMesa), rounded up to ten, at
# least 20. llvmpipe EGL and OSMesa gave identical images; the counts are
# softpipe's (disc rims), at 512 x 512.
THRESHOLDS = (2, 64)
SPREAD = {"render_default_rgba8": (1445, 412), "render_default_rgba32f": (1360, 428),
          "render_default_residual": (1295, 163), "render_blobs_rgba8": (1330, 447),
          "render_blobs_density": (1242, 620), "render_mesh": (41, 4)}
MARGIN = 1.5


def render_tolerance(name):
    lv = [{"threshold": t, "max_pixels": max(20, -(-int(math.ceil(MARGIN * n)) // 10) * 10)}
          for t, n in zip(THRESHOLDS, SPREAD[name])]
    return {"metric": "over", "levels": lv}


RENDER_PATHS = {
    "rgba8": dict(target="rgba8", mode="shaded"),
    "rgba32f": dict(target="rgba32f", mode="shaded", view="side"),
    "residual": dict(target="rgba8", mode="residual"),
    # the blobs state's sigma (Eq 45) is 18.5 at the median, 25.8 at p95:
    # density_ref 40 spreads it over the colour scale (the scene's 1.0
    # would saturate every disc red and hide a wrong scale)
    "density": dict(target="rgba8", mode="density", density_ref=40.0),
}
# which paths each state is drawn through
STATE_PATHS = {"default": ("rgba8", "rgba32f", "residual"), "blobs": ("rgba8", "density")}


def _register(state, path):
    kw = RENDER_PATHS[path]

    name = f"render_{state}_{path}"

    @register(name, tolerance=render_tolerance(name), kind="render",
              description=f"state golden/states/{state}.npz through the render pass: "
                          f"{kw['mode']} into {kw['target']}, {kw.get('view', 'front')} view, "
                          f"{SIZE} x {SIZE}")
    def producer(ctx):
        return render_state(ctx, state, **kw)
    return producer


RENDER_PRODUCERS = {f"render_{s}_{p}": _register(s, p) for s, ps in STATE_PATHS.items() for p in ps}


@register("render_mesh", tolerance=render_tolerance("render_mesh"), kind="render",
          description=f"golden/states/mesh.npz (marching cubes of the default state's atoms) through "
                      f"the mesh render, {SIZE} x {SIZE}")
def mesh_golden(ctx):
    return render_mesh(ctx)
