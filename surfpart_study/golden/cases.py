"""The golden-image producers: each renders one reference image in a given
context. `surfpart golden update [NAMES]` regenerates them (an
explicit step whose reason goes in the commit message); the tests compare
against them with the tolerance stored beside each golden.

Tolerances: the goldens are made on Mesa llvmpipe; both backends (EGL and
OSMesa) run the same rasteriser and give identical images, so the
tolerance covers only what another llvmpipe build or a GPU may change at
disc edges (anti-aliasing-free point sprites flip whole pixels at their rim)."""
from surfpart.image import to_uint8
from surfpart.paths import SCENES
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene

from .store import register


def render_testpattern(ctx, width=256, height=256):
    """The foundation's end-to-end image: program with an include, RGBA32F
    target, readback, 8-bit conversion."""
    prog = ctx.program("fullscreen.vert", "testpattern.frag")
    tex = ctx.texture(width, height)
    try:
        prog["size"] = (float(width), float(height))
        ctx.draw(prog, tex)
        img = tex.read()
    finally:
        prog.release()
        tex.release()
    return to_uint8(img)


@register("testpattern", tolerance={"max_diff": 0, "max_pixels": 0},
          description="issue 2: the whole stack end to end (include, RGBA32F target, readback)")
def testpattern(ctx):
    return render_testpattern(ctx)


def scene_frame(ctx, scene_file, frames=1, **overrides):
    """The last of `frames` frames of a shipped scene."""
    ov = {"scene.frames": frames}
    ov.update(overrides)
    scene = load_scene(SCENES / scene_file, overrides=ov)
    with Pipeline(ctx, scene, timing=False) as pipe:
        pipe.settle()
        image = None
        for _ in range(frames):
            image, _ = pipe.frame(render=True)
    return image


# Discs flip at their rims between rasterisers: allow a few in 1000 pixels.
SCENE_TOLERANCE = {"max_diff": 255, "max_pixels": 800}


@register("default_scene", tolerance=SCENE_TOLERANCE,
          description="issue 4: the thesis' 100 atoms at rest, 65536 particles settled (make run)")
def default_scene(ctx):
    return scene_frame(ctx, "default.toml")


# One frame of every shipped scene (issue 6), at a small size so the suite
# stays fast: 2048 particles, 128 x 128, 10 settle steps, the 3rd frame; a
# fixed sprite radius grows as the particles get fewer (radius x sqrt(n /
# 2048), the rule of Figures 33-35), an "auto" one follows the count by
# itself (issue 14), so the small image still shows the surface.
SMALL_SCENE = {"surface.particle_count": 2048, "scene.settle_steps": 10, "camera.width": 128,
               "camera.height": 128}
SMALL_TOLERANCE = {"max_diff": 255, "max_pixels": 160}   # 1 % of the pixels


def _register_scene(path):
    name = f"scene_{path.stem}"

    @register(name, tolerance=SMALL_TOLERANCE,
              description=f"issue 6: scenes/{path.name}, frame 3 at 2048 particles, 128 x 128")
    def producer(ctx):
        full = load_scene(path)
        if full.camera["sprite_radius"] == "auto":       # sized from the surface (issue 14)
            return scene_frame(ctx, path.name, frames=3, **SMALL_SCENE)
        grow = (full.surface["particle_count"] / SMALL_SCENE["surface.particle_count"]) ** 0.5
        radius = min(full.camera["sprite_radius"] * max(grow, 1.0), 2.0)
        return scene_frame(ctx, path.name, frames=3, **SMALL_SCENE, **{"camera.sprite_radius": radius})
    return producer


SCENE_PRODUCERS = {p.stem: _register_scene(p) for p in sorted(SCENES.glob("*.toml"))}
