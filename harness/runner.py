"""`python -m harness run SCENE`: for the foundation, the test pattern job
(the fluid scene replaces it once the surface pipeline exists)."""
import json
from pathlib import Path

import numpy as np

from .compare import write_png
from .gl import Context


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


def to_uint8(rgba_float):
    """A float RGBA image (row 0 at the bottom, GL's order) as 8-bit RGB with
    row 0 at the top, for PNG."""
    rgb = np.clip(rgba_float[::-1, :, :3], 0.0, 1.0)
    return (rgb * 255.0 + 0.5).astype(np.uint8)


def main(args):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with Context(backend=args.backend) as ctx:
        img = render_testpattern(ctx)
        path = out / "testpattern.png"
        write_png(path, img)
        (out / "stats.json").write_text(json.dumps({"job": "testpattern", "renderer": ctx.renderer,
                                                     "backend": ctx.backend}, indent=2))
    print(f"wrote {path}")
    return 0
