"""The Pythonic GL layer: a Context (a context manager) that creates
Textures and Programs, draws into float targets, and moves NumPy arrays in
and out. Objects are made only through their context and carry a
`release()` that is safe to call twice (the moderngl shape).

    with Context(backend="egl") as ctx:
        tex = ctx.texture(64, 64)
        prog = ctx.program("fullscreen.vert", "test_constant.frag")
        prog["value"] = (1.0, 2.0, 3.0, 4.0)
        ctx.draw(prog, tex)
        data = tex.read()          # float32 (64, 64, 4)
"""
import ctypes as C
import os

import numpy as np

from . import _lib, paths
from ._lib import call, fptr
from .errors import InvalidArgumentError

BACKENDS = {"auto": 0, "egl": 1, "osmesa": 2}
BACKEND_NAMES = {v: k for k, v in BACKENDS.items()}
FORMATS = {"rgba32f": 0, "rgba16f": 1, "rgba8": 2}   # rgba8: a display target only
GLSL_DIR = paths.GLSL


def _backend_id(backend):
    if backend is None:
        backend = os.environ.get("SURFPART_BACKEND", "auto") or "auto"
    if isinstance(backend, str):
        key = backend.lower()
        if key not in BACKENDS:
            raise InvalidArgumentError(
                f"backend = {backend!r}: must be one of {', '.join(BACKENDS)}")
        return BACKENDS[key]
    return int(backend)


def _debug_default():
    return os.environ.get("SURFPART_DEBUG", "1") not in ("0", "", "false", "no")


def _defines_text(defines):
    """Defines as the C loader takes them: a dict {NAME: value} or text."""
    if not defines:
        return None
    if isinstance(defines, dict):
        return "".join(f"#define {k} {v}\n" for k, v in defines.items())
    return str(defines)


class Texture:
    """A 2D RGBA float texture (RGBA32F by default) in one context."""

    def __init__(self, ctx, width, height, fmt="rgba32f", data=None):
        if fmt not in FORMATS:
            raise InvalidArgumentError(f"format = {fmt!r}: must be one of {', '.join(FORMATS)}")
        self.ctx = ctx
        self.format = fmt
        self._h = C.c_void_p()
        call("sp_texture_create", ctx._h, int(width), int(height), FORMATS[fmt], C.byref(self._h))
        self.width, self.height = int(width), int(height)
        ctx._objects.append(self)
        if data is not None:
            self.upload(data)

    @property
    def handle(self):
        return self._h

    @property
    def shape(self):
        return (self.height, self.width, 4)

    def upload(self, data):
        a = np.ascontiguousarray(data, dtype=np.float32)
        call("sp_texture_upload", self._h, fptr(a), C.c_size_t(a.size))

    def read(self):
        out = np.empty(self.shape, dtype=np.float32)
        call("sp_texture_read", self._h, fptr(out), C.c_size_t(out.size))
        return out

    def clear(self, value=(0.0, 0.0, 0.0, 0.0)):
        v = np.asarray(value, dtype=np.float32).reshape(4)
        call("sp_texture_clear", self._h, fptr(v))

    def release(self):
        if self._h:
            _lib.fn("sp_texture_destroy")(self._h)
            self._h = C.c_void_p()

    def __repr__(self):
        return f"<Texture {self.width}x{self.height} {self.format}>"


class Program:
    """A vertex + fragment program from glsl/ (with #include resolved).
    Uniforms are set with prog[name] = value: a float, a sequence of 1-4
    floats, an int (np.integer or bool for samplers-free ints), a 4x4 matrix
    or a Texture (bound to the next free unit)."""

    def __init__(self, ctx, vert, frag, defines=None):
        self.ctx = ctx
        self._h = C.c_void_p()
        text = _defines_text(defines)
        call("sp_program_create", ctx._h, vert.encode(), frag.encode(),
             text.encode() if text else None, C.byref(self._h))
        self.name = f"{vert}+{frag}"
        self._units = {}
        self._keep = {}
        ctx._objects.append(self)

    def __setitem__(self, name, value):
        key = name.encode()
        if isinstance(value, Texture):
            unit = self._units.setdefault(name, len(self._units))
            self._keep[name] = value  # the C side holds a pointer to it
            call("sp_program_set_texture", self._h, key, unit, value.handle)
            return
        if isinstance(value, (bool, int, np.integer)):
            call("sp_program_set_int", self._h, key, int(value))
            return
        a = np.ascontiguousarray(value, dtype=np.float32)
        if a.size == 16 and a.ndim == 2:
            # NumPy matrices are row-major; GL wants column-major.
            m = np.ascontiguousarray(a.T, dtype=np.float32)
            call("sp_program_set_mat4", self._h, key, fptr(m))
            return
        a = a.reshape(-1)
        call("sp_program_set_float", self._h, key, int(a.size), fptr(a))

    def set_texture(self, name, unit, tex):
        self._units[name] = unit
        self._keep[name] = tex
        call("sp_program_set_texture", self._h, name.encode(), int(unit),
             tex.handle if tex is not None else None)

    def release(self):
        if self._h:
            _lib.fn("sp_program_destroy")(self._h)
            self._h = C.c_void_p()
            self._keep.clear()

    @property
    def handle(self):
        return self._h


class Context(_lib.Releasable):
    """A headless GL 3.3 core context on the EGL or OSMesa backend.

    backend: "egl", "osmesa", "auto" or None ($SURFPART_BACKEND, else auto).
    debug: KHR_debug error reporting (default on; $SURFPART_DEBUG=0 turns it
    off), so every GL error becomes an exception at the call that made it.
    gl_version: None (the highest core version the backend gives), "3.3"
    (a context whose compute options are refused) or "4.3".."4.6" (at least
    that one); the faithful path runs the same in any of them.
    """

    GL_VERSIONS = {None: 0, "3.3": 33, "4.3": 43, "4.4": 44, "4.5": 45, "4.6": 46}

    def __init__(self, backend=None, debug=None, glsl_dir=None, gl_version=None):
        if gl_version not in self.GL_VERSIONS:
            raise InvalidArgumentError(
                f"gl_version = {gl_version!r}: must be one of {[v for v in self.GL_VERSIONS if v]} or None")
        self._h = C.c_void_p()
        self._objects = []
        desc = _lib.ContextDesc(
            backend=_backend_id(backend),
            debug=int(_debug_default() if debug is None else bool(debug)),
            glsl_dir=str(glsl_dir or GLSL_DIR).encode(),
            gl_version=self.GL_VERSIONS[gl_version],
        )
        call("sp_context_create", C.byref(desc), C.byref(self._h))
        info = _lib.ContextInfo()
        call("sp_context_get_info", self._h, C.byref(info))
        self._info = _lib.struct_dict(info)
        self._info["backend"] = BACKEND_NAMES.get(self._info["backend"], "?")

    # -- lifetime
    def release(self):
        if self._h:
            for obj in reversed(self._objects):
                obj.release()
            self._objects.clear()
            _lib.fn("sp_context_destroy")(self._h)
            self._h = C.c_void_p()

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass

    # -- facts
    def info(self):
        """backend, gl_version, gl_renderer, glsl_version, max_texture_size, ..."""
        return dict(self._info)

    @property
    def backend(self):
        return self._info["backend"]

    @property
    def renderer(self):
        return self._info["gl_renderer"]

    @property
    def max_texture_size(self):
        return self._info["max_texture_size"]

    def object_counts(self):
        c = _lib.ObjectCounts()
        call("sp_context_get_object_counts", self._h, C.byref(c))
        return _lib.struct_dict(c)

    def shader_source(self, file, defines=None):
        """The text sp_program_create compiles for `file` with `defines` (a
        string or a dict), includes expanded; each file starts at a line
        "#line 1 N // name"."""
        text = _defines_text(defines)
        arg = text.encode() if text else None
        n = C.c_size_t()
        call("sp_shader_source", self._h, file.encode(), arg, None, 0, C.byref(n))
        buf = C.create_string_buffer(n.value + 1)
        call("sp_shader_source", self._h, file.encode(), arg, buf, n.value + 1, None)
        return buf.value.decode()

    def programs(self):
        """Every distinct (vert, frag, defines) program this context built,
        with its builds, draws, most render targets, draws that blended into
        RGBA32F and points draws that sampled a non-RGBA32F texture (what
        the Shader Model 3.0 profile checks, docs/SM3_PROFILE.md)."""
        n = C.c_int()
        call("sp_context_get_programs", self._h, None, 0, C.byref(n))
        arr = (_lib.ProgramRecord * max(n.value, 1))()
        call("sp_context_get_programs", self._h, arr, n.value, C.byref(n))
        return [_lib.struct_dict(arr[i]) for i in range(n.value)]

    def finish(self):
        call("sp_context_finish", self._h)

    def check(self, where="check"):
        call("sp_context_check", self._h, where.encode())

    @property
    def handle(self):
        return self._h

    # -- objects
    def texture(self, width, height, fmt="rgba32f", data=None):
        return Texture(self, width, height, fmt, data)

    def program(self, vert, frag, defines=None):
        return Program(self, vert, frag, defines)

    def timer_begin(self):
        """Starts the context's GL_TIME_ELAPSED query (the clock on a
        hardware GPU; llvmpipe's misses its deferred rasterisation)."""
        call("sp_context_timer_begin", self._h)

    def timer_end(self):
        """Ends the query and returns its milliseconds (waits for them)."""
        ms = C.c_double()
        call("sp_context_timer_end", self._h, C.byref(ms))
        return ms.value

    def draw(self, program, targets, primitive="fullscreen", count=0, blend=None, clear=None,
             depth_test=False):
        """Renders `program` into one Texture or a list of them (MRT).
        primitive: "fullscreen" or "points"; blend: None or "add";
        clear: None or an RGBA value the targets are cleared to first."""
        if isinstance(targets, Texture):
            targets = [targets]
        arr = (C.c_void_p * len(targets))(*[t.handle for t in targets])
        d = _lib.DrawDesc()
        d.primitive = {"fullscreen": 0, "points": 1}[primitive]
        d.count = int(count)
        d.blend = {None: 0, "none": 0, "add": 1}[blend]
        if clear is not None:
            d.clear = 1
            d.clear_color[:] = [float(x) for x in np.broadcast_to(np.asarray(clear, float), (4,))]
        d.depth_test = int(bool(depth_test))
        call("sp_draw", self._h, program.handle, arr, len(targets), C.byref(d))
