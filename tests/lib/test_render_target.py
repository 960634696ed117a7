"""the display render goes into an RGBA8 target (DEVIATIONS
N-RENDER-2); its 8-bit image is the RGBA32F render's, to the rounding of
the float-to-8-bit conversion, and the texture format is a display target
only (the surface's state textures stay float)."""
import numpy as np
import pytest

from surfpart import errors
from surfpart.image import to_uint8
from surfpart.surface import Camera, Surface


@pytest.mark.parametrize("mode", ["shaded", "residual"])
def test_rgba8_render_equals_the_float_render_in_8_bits(settled, rest_atoms, mode):
    with settled(rest_atoms, 4096, seed=2, steps=20) as surf:
        cam = Camera(eye=(0, 0, 40), mode=mode)
        ref = to_uint8(surf.render_texture(cam, 256, 256).read())
        img = surf.render(cam, 256, 256)
        surf.release()
    assert img.shape == ref.shape == (256, 256, 3)
    diff = np.abs(img.astype(int) - ref.astype(int))
    assert diff.max() <= 1
    assert (diff == 0).mean() > 0.999
    assert (ref != 255).any(axis=2).mean() > 0.05       # the surface is in the picture


def test_rgba8_is_not_a_state_format(ctx):
    with pytest.raises(errors.InvalidArgumentError, match="fmt = 'rgba8'"):
        Surface(ctx, particle_count=16, fmt="rgba8")
    t = ctx.texture(2, 2, "rgba8", data=np.full((2, 2, 4), 0.3, np.float32))
    assert t.read() == pytest.approx(np.full((2, 2, 4), round(0.3 * 255) / 255), abs=1e-7)
    t.release()
