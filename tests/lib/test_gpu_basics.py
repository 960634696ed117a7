"""Foundation GPU helpers: exact RGBA32F readback,
exact additive blending, point-sprite coverage against the analytic disc,
shader includes and error reporting, and bad input that names its bound."""
import numpy as np
import pytest

from surfpart import errors


def test_constant_write_reads_back_exactly(ctx):
    """A shader writes known floats; readback is bit-exact (RGBA32F)."""
    tex = ctx.texture(17, 5)  # odd sizes on purpose
    prog = ctx.program("fullscreen.vert", "test_constant.frag")
    value = np.array([1.0 / 3.0, -2.5e-7, 12345.678, 3.4e38], np.float32)
    prog["value"] = value
    ctx.draw(prog, tex)
    out = tex.read()
    assert out.shape == (5, 17, 4)
    assert np.array_equal(out.view(np.uint32), np.broadcast_to(value, out.shape).view(np.uint32))
    prog.release(); tex.release()


def test_upload_and_copy_roundtrip(ctx):
    """Upload, sample with texture() at texel centres (nearest), write: the
    copy equals the source exactly (the SM 3.0 data path of 3.6.3)."""
    rng = np.random.default_rng(0)
    data = rng.standard_normal((33, 65, 4)).astype(np.float32) * 1e3
    src = ctx.texture(65, 33, data=data)
    dst = ctx.texture(65, 33)
    prog = ctx.program("fullscreen.vert", "test_copy.frag")
    prog["source"] = src
    ctx.draw(prog, dst)
    assert np.array_equal(dst.read(), data)
    assert np.array_equal(src.read(), data)
    for o in (prog, src, dst):
        o.release()


def test_additive_blending_is_exact(ctx):
    """Additive blending into RGBA32F accumulates exactly for exactly
    representable values (3.6.4 accumulates forces this way)."""
    tex = ctx.texture(8, 8)
    prog = ctx.program("fullscreen.vert", "test_constant.frag")
    values = [0.5, 0.25, 1024.0, -3.0, 0.125, 7.0]
    tex.clear((0, 0, 0, 0))
    for v in values:
        prog["value"] = (v, 2 * v, -v, 1.0)
        ctx.draw(prog, tex, blend="add")
    s = sum(values)
    out = tex.read()
    assert np.array_equal(out, np.broadcast_to(np.array([s, 2 * s, -s, len(values)], np.float32), out.shape))
    prog.release(); tex.release()


def _analytic_disc_count(cx, cy, size, w, h):
    """Pixels whose centre lies in the disc of diameter `size` at (cx, cy):
    gl_PointCoord = (centre_px - (cx, cy)) / size + 0.5, kept when
    |2 PointCoord - 1|^2 <= 1."""
    ys, xs = np.mgrid[0:h, 0:w]
    d2 = ((xs + 0.5 - cx) * 2 / size) ** 2 + ((ys + 0.5 - cy) * 2 / size) ** 2
    return int(np.count_nonzero(d2 <= 1.0))


@pytest.mark.parametrize("size,cx,cy", [(9.0, 32.5, 32.5), (16.0, 32.0, 32.0), (31.0, 20.5, 40.5),
                                        (64.0, 32.0, 32.0)])
def test_point_sprite_disc_coverage(ctx, size, cx, cy):
    tex = ctx.texture(64, 64)
    prog = ctx.program("test_points.vert", "test_points.frag")
    prog["target_size"] = (64.0, 64.0)
    prog["centre"] = (cx, cy)
    prog["point_size"] = size
    prog["value"] = (1.0, 1.0, 1.0, 1.0)
    ctx.draw(prog, tex, primitive="points", count=1, clear=(0, 0, 0, 0))
    covered = int(np.count_nonzero(tex.read()[..., 3] > 0))
    expected = _analytic_disc_count(cx, cy, size, 64, 64)
    # A pixel centre exactly on the circle is a rasteriser tie: allow those.
    ys, xs = np.mgrid[0:64, 0:64]
    d2 = ((xs + 0.5 - cx) * 2 / size) ** 2 + ((ys + 0.5 - cy) * 2 / size) ** 2
    ties = int(np.count_nonzero(np.isclose(d2, 1.0, atol=1e-5)))
    assert abs(covered - expected) <= ties, (covered, expected, ties)
    prog.release(); tex.release()


def test_include_is_resolved(ctx):
    """testpattern.frag includes testpattern_lib.glsl."""
    prog = ctx.program("fullscreen.vert", "testpattern.frag")
    tex = ctx.texture(64, 64)
    prog["size"] = (64.0, 64.0)
    ctx.draw(prog, tex)
    img = tex.read()
    assert img[32, 32, 0] == 1.0  # inside the disc
    prog.release(); tex.release()


def test_compile_error_names_file_and_line(ctx):
    with pytest.raises(errors.ShaderError) as exc:
        ctx.program("fullscreen.vert", "test_broken.frag")
    msg = str(exc.value)
    assert "test_broken_lib.glsl:3" in msg, msg
    assert "undefined_symbol" in msg


def test_missing_shader_file(ctx):
    with pytest.raises(errors.IOFailure, match="nope.frag"):
        ctx.program("fullscreen.vert", "nope.frag")


@pytest.mark.parametrize("w,h,param", [(0, 4, "width"), (4, -1, "height")])
def test_zero_sized_target_names_parameter(ctx, w, h, param):
    with pytest.raises(errors.OutOfRangeError, match=rf"{param} = -?\d+: must be in \[1, \d+\]"):
        ctx.texture(w, h)


def test_texture_beyond_limit(ctx):
    limit = ctx.max_texture_size
    with pytest.raises(errors.LimitError, match=rf"width = {limit + 1} exceeds GL_MAX_TEXTURE_SIZE = {limit}"):
        ctx.texture(limit + 1, 1)


def test_nan_upload_rejected(ctx):
    tex = ctx.texture(2, 2)
    data = np.zeros((2, 2, 4), np.float32)
    data[1, 0, 2] = np.nan
    with pytest.raises(errors.InvalidArgumentError, match="texel 2, channel 2"):
        tex.upload(data)
    with pytest.raises(errors.InvalidArgumentError, match="count_floats = 4"):
        tex.upload(np.zeros(4, np.float32))
    tex.release()


def test_feedback_loop_rejected(ctx):
    tex = ctx.texture(4, 4)
    prog = ctx.program("fullscreen.vert", "test_copy.frag")
    prog["source"] = tex
    with pytest.raises(errors.InvalidArgumentError, match="ping-pong"):
        ctx.draw(prog, tex)
    prog.release(); tex.release()


def test_mismatched_target_sizes(ctx):
    a, b = ctx.texture(4, 4), ctx.texture(8, 8)
    prog = ctx.program("fullscreen.vert", "test_constant.frag")
    with pytest.raises(errors.InvalidArgumentError, match="sizes must match"):
        ctx.draw(prog, [a, b])
    for o in (a, b, prog):
        o.release()


def test_rgba16f_option(ctx):
    """RGBA16F is a measured option beside RGBA32F: 1/3 rounds to half."""
    tex = ctx.texture(4, 4, fmt="rgba16f")
    prog = ctx.program("fullscreen.vert", "test_constant.frag")
    prog["value"] = (1.0 / 3.0, 65504.0, 1e5, 0.0)
    ctx.draw(prog, tex)
    out = tex.read()[0, 0]
    assert out[0] == np.float32(np.float16(1.0 / 3.0))
    assert out[1] == 65504.0
    # Beyond 65504 the GL spec leaves the result to the implementation:
    # llvmpipe clamps to the largest half, hardware may give inf. Either way
    # the value is no longer the one written (an RGBA16F hard case).
    assert out[2] == 65504.0 or np.isinf(out[2])
    prog.release(); tex.release()
