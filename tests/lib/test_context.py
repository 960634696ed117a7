"""Foundation: contexts on both backends, the info command, errors with
messages, object lifetimes (items 4, 6, 7, 9)."""
import json
import sys

import pytest

import subproc
from surfpart import errors
from surfpart import _lib
from surfpart.gl import Context
from conftest import backend_name


def test_context_is_gl33_core(ctx):
    info = ctx.info()
    assert info["backend"] == backend_name()
    major, minor = (int(x) for x in info["gl_version"].split()[0].split(".")[:2])
    assert (major, minor) >= (3, 3)
    assert "Core Profile" in info["gl_version"] or info["backend"] == "egl"
    assert info["max_texture_size"] >= 2048
    assert info["debug"] == 1, "KHR_debug is active in the test context"


def test_platform_names_the_path(ctx):
    expected = {"egl": ("egl-device", "egl-surfaceless"), "osmesa": ("osmesa",)}
    assert ctx.info()["platform"] in expected[backend_name()]


def test_unknown_backend_names_parameter():
    with pytest.raises(errors.InvalidArgumentError, match="backend = 'vulkan'.*egl, osmesa"):
        Context(backend="vulkan")


def test_unknown_backend_id_from_c():
    with pytest.raises(errors.InvalidArgumentError, match="backend = 7"):
        Context(backend=7)


def test_bad_env_backend(monkeypatch):
    monkeypatch.setenv("SURFPART_BACKEND", "directx")
    # Python rejects it first; the C library does too when asked for auto.
    with pytest.raises(errors.InvalidArgumentError, match="directx"):
        Context(backend=None)


def test_missing_backend_lists_what_was_tried(monkeypatch):
    """With the EGL platform forced to one that cannot exist, the failure
    lists the backend and why it failed."""
    monkeypatch.setenv("SURFPART_EGL_PLATFORM", "nonexistent")
    with pytest.raises(errors.BackendUnavailableError, match=r"tried egl: .*nonexistent"):
        Context(backend="egl")


def test_version_and_result_names():
    lib = _lib.lib()
    assert lib.sp_version_string().decode().count(".") == 2
    for code, name in _lib.RESULT_NAMES.items():
        assert lib.sp_result_name(code).decode() == name
        assert lib.sp_result_text(code)


def test_release_twice_is_safe(fresh_ctx):
    t = fresh_ctx.texture(4, 4)
    t.release()
    t.release()
    counts = fresh_ctx.object_counts()
    assert counts["textures"] == 0


def test_objects_counted_and_freed(fresh_ctx):
    before = fresh_ctx.object_counts()
    texs = [fresh_ctx.texture(8, 8) for _ in range(5)]
    prog = fresh_ctx.program("fullscreen.vert", "test_constant.frag")
    mid = fresh_ctx.object_counts()
    assert mid["textures"] == before["textures"] + 5
    assert mid["programs"] == before["programs"] + 1
    for t in texs:
        t.release()
    prog.release()
    assert fresh_ctx.object_counts() == before


def test_info_command_prints_json():
    """`surfpart info --backend B` prints one JSON object."""
    out = subproc.run([sys.executable, "-m", "surfpart", "info", "--backend", backend_name()],
                      cwd=_lib.ROOT, timeout=120)
    if out.returncode != 0 and "unavailable" in out.stderr:
        pytest.skip(out.stderr)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    for key in ("backend", "gl_version", "gl_renderer", "glsl_version", "max_texture_size"):
        assert key in info
    assert info["backend"] == backend_name()


def test_info_command_bad_backend_exit_code():
    out = subproc.run([sys.executable, "-m", "surfpart", "info", "--backend", "metal"],
                      cwd=_lib.ROOT, timeout=120)
    assert out.returncode == 2
    assert "backend" in out.stderr and "Traceback" not in out.stderr
