"""Stored particle states for the render goldens: golden/states/NAME.npz.

A state is the four RGBA32F state textures of a Surface as the render pass
reads them (glsl/sprite.vert: position with the status in w, normal,
velocity with F in w, repulsion with sigma in w), whole textures, together
with the camera and the surface parameters the render uses (T for the
residual mode). A render golden uploads a state and runs the render pass
alone (sp_surface_render), so what it guards is the render path, not the
simulation steps: rasterisers may then differ only at disc rims and in
rounding, and the same stored image holds on every conforming renderer.

States are data, made once on one renderer by the explicit command
`surfpart golden state NAME` (capture()); they change only when the state
layout does.
"""
from __future__ import annotations

import ctypes as C
import io
import json

import numpy as np

from surfpart import _lib, paths
from surfpart.surface import Camera, Surface

STATE_DIR = paths.ROOT / "golden" / "states"
TEXTURES = ("position", "velocity", "normal", "repulsion")   # sp_surface_texture 0..3
_CAMERA_KEYS = ("eye", "target", "up", "fov_y_degrees", "near_plane", "far_plane", "sprite_radius",
                "mode", "background", "colour", "light_dir", "density_ref")


def texture_size(handle) -> tuple[int, int]:
    w, h = C.c_int(), C.c_int()
    _lib.call("sp_texture_size", C.c_void_p(handle), C.byref(w), C.byref(h))
    return w.value, h.value


def read_textures(surface) -> dict:
    """The four state textures, whole, as float32 (H, W, 4) arrays."""
    out = {}
    for i, name in enumerate(TEXTURES):
        hnd = surface.texture_handle(i)
        w, h = texture_size(hnd)
        a = np.empty((h, w, 4), np.float32)
        _lib.call("sp_texture_read", C.c_void_p(hnd), _lib.fptr(a), C.c_size_t(a.size))
        out[name] = a
    return out


def write_textures(surface, textures) -> None:
    for i, name in enumerate(TEXTURES):
        hnd = surface.texture_handle(i)
        w, h = texture_size(hnd)
        a = np.ascontiguousarray(textures[name], np.float32)
        if a.shape != (h, w, 4):
            raise ValueError(f"state texture {name}: shape {a.shape}, the surface's is {(h, w, 4)}")
        _lib.call("sp_texture_upload", C.c_void_p(hnd), _lib.fptr(a), C.c_size_t(a.size))


def camera_dict(cam: Camera) -> dict:
    d = {}
    for k in _CAMERA_KEYS:
        v = getattr(cam, k)
        d[k] = list(map(float, v)) if isinstance(v, (tuple, list, np.ndarray)) else v
    return d


def save_state(path, textures, meta) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta, sort_keys=True)), **textures)
    tmp = path.with_suffix(".tmp.npz")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(path)


def load_state(name, root=None) -> tuple[dict, dict]:
    """(textures, meta) of golden/states/NAME.npz."""
    p = (root or STATE_DIR) / f"{name}.npz"
    with np.load(p) as z:
        meta = json.loads(str(z["meta"]))
        tex = {k: z[k] for k in TEXTURES}
    return tex, meta


def state_surface(ctx, name, root=None):
    """A Surface holding stored state NAME (nothing stepped) and its meta."""
    tex, meta = load_state(name, root)
    surf = Surface(ctx, particle_count=meta["particle_count"], threshold=meta["threshold"])
    write_textures(surf, tex)
    return surf, meta


def camera_of(meta, **changes) -> Camera:
    d = dict(meta["camera"])
    d.update(changes)
    for k in ("eye", "target", "up", "background", "colour", "light_dir"):
        d[k] = tuple(d[k])
    return Camera(**d)


def mark_lost(textures, count, every=17):
    """Status 1 ("lost", particle_state.glsl) on every `every`-th particle, so
    the render goldens also guard that lost particles are not drawn."""
    pos = textures["position"].reshape(-1, 4)
    idx = np.arange(0, count, every)
    stuck = np.floor(pos[idx, 3] / 4.0)
    pos[idx, 3] = stuck * 4.0 + 1.0
    return idx
