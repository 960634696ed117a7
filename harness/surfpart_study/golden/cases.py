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
          description="the whole stack end to end (include, RGBA32F target, readback)")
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
          description="the thesis' 100 atoms at rest, 65536 particles settled (make run)")
def default_scene(ctx):
    return scene_frame(ctx, "default.toml")


# One frame of every shipped scene, at a small size so the suite
# stays fast: 1/32 of the scene's particles (at least 64), 128 x 128, 10
# settle steps, the 3rd frame. "auto" sizes follow the count by themselves
#; fixed ones grow as the particles get fewer (radius x
# sqrt(32), the rule of Figures 33-35: the covered area count x radius^2
# stays the scene's), h' with them, and the position image shrinks by the
# same factor (the same pixels per particle spacing). So the small image
# still shows the surface and each scene keeps its own ratio (the three LOD
# levels differ).
SMALL_FACTOR = 32
SMALL_SCENE = {"scene.settle_steps": 10, "camera.width": 128, "camera.height": 128}
SMALL_TOLERANCE = {"max_diff": 255, "max_pixels": 160}   # 1 % of the pixels


def small_overrides(full):
    """The overrides that shrink scene `full` for its golden."""
    n = max(full.surface["particle_count"] // SMALL_FACTOR, 64)
    grow = (full.surface["particle_count"] / n) ** 0.5
    ov = {**SMALL_SCENE, "surface.particle_count": n}
    if full.camera["sprite_radius"] != "auto":
        ov["camera.sprite_radius"] = full.camera["sprite_radius"] * grow
    r = full.effects.get("repulsion")
    if r is not None:   # the same pixels per particle spacing in the position image
        if r["radius"] != "auto":
            ov["effects.repulsion.radius"] = r["radius"] * grow
        if r["resolution"] != "auto":
            ov["effects.repulsion.resolution"] = max(16, round(r["resolution"] / grow))
    return ov


def _register_scene(path):
    name = f"scene_{path.stem}"

    @register(name, tolerance=SMALL_TOLERANCE,
              description=f"scenes/{path.name}, frame 3 at 1/{SMALL_FACTOR} of its particles, 128 x 128")
    def producer(ctx):
        return scene_frame(ctx, path.name, frames=3, **small_overrides(load_scene(path)))
    return producer


SCENE_PRODUCERS = {p.stem: _register_scene(p) for p in sorted(SCENES.glob("*.toml"))}
