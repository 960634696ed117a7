"""A triangle mesh drawn through the particles' camera: a peer's
surface - splashsurf's marching cubes - rendered beside our frame, lit as
the sprites are (csrc/mesh.c, glsl/mesh.*).

    with Mesh(ctx, vertices, triangles) as m:
        image = m.render(camera, 640, 480)       # 8-bit RGB, row 0 at the top
"""
import ctypes as C

import numpy as np

from . import _lib
from .image import to_uint8
from .surface import Camera


class Mesh(_lib.Owned):
    """vertices (V, 3) and triangles (T, 3) indices, uploaded once."""

    DESTROY = "sp_mesh_destroy"

    def __init__(self, ctx, vertices, triangles):
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        t = np.asarray(triangles)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices: shape {v.shape}, expected (V, 3)")
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"triangles: shape {t.shape}, expected (T, 3)")
        if t.size and (t.min() < 0 or t.max() >= 2 ** 32):
            raise ValueError(f"triangles: indices in [{t.min()}, {t.max()}], expected [0, {len(v)})")
        t = np.ascontiguousarray(t, dtype=np.uint32)
        self.ctx = ctx
        self._handle = None
        self._target = None
        h = C.c_void_p()
        _lib.call("sp_mesh_create", ctx.handle, _lib.fptr(v), len(v),
                  t.ctypes.data_as(C.POINTER(C.c_uint32)), len(t), C.byref(h))
        self._handle = h
        self.vertex_count, self.triangle_count = len(v), len(t)

    def render(self, camera, width=512, height=512):
        """An 8-bit RGB image of the mesh through `camera` (a Camera)."""
        if self._target is None or (self._target.width, self._target.height) != (width, height):
            if self._target is not None:
                self._target.release()
            self._target = self.ctx.texture(width, height)
        cam = camera.to_c() if isinstance(camera, Camera) else camera
        _lib.call("sp_mesh_render", self._h(), C.byref(cam), self._target.handle)
        return to_uint8(self._target.read())

    def release(self):
        if self._target is not None:
            self._target.release()
            self._target = None
        super().release()
