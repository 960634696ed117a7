"""Surface particles on the GPU (thesis 3.3-3.5): the Pythonic layer over
sp_surface_*. NumPy in and out; the particle state never leaves the GPU
unless `read()` is called.

    with Context() as ctx, SpatialHash(method="A") as h:
        h.build(atom_positions, atom_velocities)
        surf = Surface(ctx, particle_count=65536, hash_method="A")
        surf.set_hash(h)
        surf.seed(atom_positions, seed=1)
        surf.step(50)
        state = surf.read()          # dict of float32 arrays
        image = surf.render(Camera(eye=(0, 0, 40)), 512, 512)
"""
import ctypes as C
from dataclasses import dataclass

import numpy as np

from . import _lib
from ._lib import call, fptr
from .errors import InvalidArgumentError
from .image import to_uint8
from .params import param, set_field
from .spatial_hash import hash_function_code

HASH_METHODS = {"A": 0, "A_culled": 1, "B": 2}
KERNELS = {"poly6": 0, "spiky": 1}
STATUS = {0: "ok", 1: "lost", 2: "degenerate", 3: "clipped"}
# SurfaceDesc fields settable by keyword, with the thesis' names beside them.
PARAMS = ("radius", "scale", "threshold", "feedback", "dt", "max_step", "eps_grad", "trap_residual")


def surface_defaults(**overrides):
    """The resolved C defaults (sp_surface_desc_defaults) as a dict."""
    d = _lib.SurfaceDesc()
    for k, v in overrides.items():
        setattr(d, k, v)
    _lib.fn("sp_surface_desc_defaults")(C.byref(d))
    return _lib.struct_dict(d)


# sp_camera fields a Camera holds; None takes the library's default (sp_camera_defaults)
_CAMERA_FIELDS = ("eye", "target", "up", "fov_y_degrees", "near_plane", "far_plane", "sprite_radius",
                  "background", "colour", "light_dir", "density_ref")


@dataclass
class Camera:
    """A perspective camera and the look of the sprites (sp_camera). A field
    left None takes the library's default (surfpart.params); a colour of
    (0, 0, 0) is black, not "default"."""
    eye: tuple = (0.0, 0.0, 50.0)
    target: tuple = (0.0, 0.0, 0.0)
    up: tuple = None
    fov_y_degrees: float = None
    near_plane: float = None
    far_plane: float = None
    sprite_radius: float = None
    mode: str = "shaded"            # "residual" (|F - T| / T) or "density" (sigma, Figure 36)
    background: tuple = None
    colour: tuple = None
    light_dir: tuple = None
    density_ref: float = None
    rasteriser: str = "sprites"     # "compute": GL 4.3 compute rasterisation (N-COMPUTE-RENDER)

    RASTERISERS = ("sprites", "compute")

    def __post_init__(self):
        for name in _CAMERA_FIELDS:
            if getattr(self, name) is None:
                setattr(self, name, param("sp_camera", name).default)

    def to_c(self):
        c = _lib.Camera()
        for name in _CAMERA_FIELDS:
            set_field(c, "sp_camera", name, getattr(self, name))
        modes = {"shaded": 0, "residual": 1, "density": 2}
        if self.mode not in modes:
            raise InvalidArgumentError(f"camera.mode = {self.mode!r}: must be 'shaded', 'residual' or 'density'")
        c.mode = modes[self.mode]
        if self.rasteriser not in self.RASTERISERS:
            raise InvalidArgumentError(f"camera.rasteriser = {self.rasteriser!r}: must be one of {self.RASTERISERS}")
        c.rasteriser = self.RASTERISERS.index(self.rasteriser)
        return c


class Surface(_lib.Releasable):
    """Surface particles in RGBA32F textures of one context.

    particle_count: [1, 2^24); hash_method: "A", "A_culled" or "B" (the
    constraint shader is compiled for one); kernel: "poly6" or "spiky";
    use_environment: P_env of Eq 37 on (True) or off (P = P_repulsion,
    Figure 12); collision_filter: skip atoms of other grid cells that
    collide into a bucket (DEVIATIONS N-HASH-FILTER); timing: glFinish
    around each pass (timings in stats()); reseed_lost: a particle out of
    reach of every atom is placed inside a random atom's sphere (seeded GPU
    draws), and so is one off the surface for trap_steps steps in a row
    (trapped in a pocket where F stays above T); hash_function: "float" (Eq 53
    in float arithmetic, the thesis') or "uint32" (the integer option,
    DEVIATIONS N-HASH-UINT), as the uploaded SpatialHash was built with;
    atoms_at_rest: the uploaded atoms rest during the steps (a file
    sequence's jump once a frame): Eq 36 without F^q q', P_env still
    advects (DEVIATIONS N-SEQ-VELOCITY).
    Other keywords: radius (h), scale
    (c), threshold (T), feedback (phi), dt, max_step, eps_grad.
    """

    def __init__(self, ctx, particle_count=65536, hash_method="A", kernel="poly6",
                 use_environment=True, collision_filter=True, fmt="rgba32f", timing=False,
                 reseed_lost=False, seed=1, trap_steps=None, hash_function="float", atoms_at_rest=False,
                 **params):
        unknown = set(params) - set(PARAMS)
        if unknown:
            raise InvalidArgumentError(f"unknown surface parameter(s) {sorted(unknown)}: known {PARAMS}")
        if hash_method not in HASH_METHODS:
            raise InvalidArgumentError(f"hash_method = {hash_method!r}: must be one of {list(HASH_METHODS)}")
        if kernel not in KERNELS:
            raise InvalidArgumentError(f"kernel = {kernel!r}: must be one of {list(KERNELS)}")
        d = _lib.SurfaceDesc()
        d.particle_count = int(particle_count)
        d.kernel = KERNELS[kernel]
        d.hash_method = HASH_METHODS[hash_method]
        d.hash_function = hash_function_code(hash_function)
        d.no_environment = int(not use_environment)
        d.no_collision_filter = int(not collision_filter)
        state_formats = {"rgba32f": 0, "rgba16f": 1}   # rgba8 is a display target only
        if fmt not in state_formats:
            raise InvalidArgumentError(f"fmt = {fmt!r}: the state textures must be one of {sorted(state_formats)}")
        d.format = state_formats[fmt]
        d.timing = int(bool(timing))
        d.reseed_lost = int(bool(reseed_lost))
        d.atoms_at_rest = int(bool(atoms_at_rest))
        d.trap_steps = int(trap_steps or 0)
        d.seed = C.c_uint32(int(seed) & 0xFFFFFFFF).value or 1
        for k, v in params.items():
            if v is not None:
                set_field(d, "sp_surface_desc", k, v)
        self.ctx = ctx
        self._h = C.c_void_p()
        call("sp_surface_create", ctx.handle, C.byref(d), C.byref(self._h))
        out = _lib.SurfaceDesc()
        call("sp_surface_get_desc", self._h, C.byref(out))
        self.desc = _lib.struct_dict(out)
        self.count = self.desc["particle_count"]
        self.hash_method = hash_method
        self._target = None
        self._target8 = None          # the 8-bit display target of render()
        self.image_bytes_read = 0
        ctx._objects.append(self)

    @property
    def handle(self):
        return self._h

    def params(self):
        """The resolved parameters (h, c, T, phi, dt, ...) as a dict."""
        return dict(self.desc)

    def set_hash(self, spatial_hash):
        handle = spatial_hash._h() if callable(getattr(spatial_hash, "_h", None)) else spatial_hash.handle
        call("sp_surface_set_hash", self._h, handle)

    def seed(self, atom_positions, seed=1):
        a = np.ascontiguousarray(atom_positions, dtype=np.float32).reshape(-1, 3)
        call("sp_surface_seed", self._h, fptr(a), int(len(a)), C.c_uint32(int(seed) & 0xFFFFFFFF))

    def step(self, steps=1):
        call("sp_surface_step", self._h, int(steps))

    def read(self, what=("position", "velocity", "normal", "repulsion")):
        """The particle state: position (N,3), status (N,) int, velocity
        (N,3), F (N,) at the position before the last step, normal (N,3),
        grad_norm (N,), repulsion (N,3), sigma (N,): the density of the last
        neighbour step (Eq 45, -1 where the particle was hidden in pass 1)."""
        bufs = {k: np.empty((self.count, 4), np.float32) for k in what}
        ptr = [fptr(bufs[k]) if k in bufs else None
               for k in ("position", "velocity", "normal", "repulsion")]
        call("sp_surface_read", self._h, *ptr)
        out = {}
        if "position" in bufs:
            out["position"] = bufs["position"][:, :3].copy()
            w = bufs["position"][:, 3].astype(np.int64)
            out["status"] = (w % 4).astype(np.int32)
            out["stuck"] = (w // 4).astype(np.int32)
        if "velocity" in bufs:
            out["velocity"] = bufs["velocity"][:, :3].copy()
            out["F"] = bufs["velocity"][:, 3].copy()
        if "normal" in bufs:
            out["normal"] = bufs["normal"][:, :3].copy()
            out["grad_norm"] = bufs["normal"][:, 3].copy()
        if "repulsion" in bufs:
            out["repulsion"] = bufs["repulsion"][:, :3].copy()
            out["sigma"] = bufs["repulsion"][:, 3].copy()   # Eq 45 density; -1: hidden in pass 1
        return out

    def positions(self):
        return self.read(("position",))["position"]

    def write(self, positions=None, repulsion=None):
        def pack(a):
            a = np.asarray(a, np.float32)
            if a.shape != (self.count, 3) and a.shape != (self.count, 4):
                raise InvalidArgumentError(f"array of shape {a.shape}: must be ({self.count}, 3)")
            out = np.zeros((self.count, 4), np.float32)
            out[:, :3] = a[:, :3]
            return out
        p = pack(positions) if positions is not None else None
        r = pack(repulsion) if repulsion is not None else None
        call("sp_surface_write", self._h, fptr(p) if p is not None else None,
             fptr(r) if r is not None else None)

    def clear_repulsion(self):
        """P_repulsion to zero (xyz) and sigma to -1 ("unknown", w): the
        constraint steps after a frame's distribution steps add no stale
        repulsion (a clear on the GPU, nothing crosses the bus)."""
        call("sp_texture_clear", C.c_void_p(self.texture_handle(3)), fptr(np.array([0, 0, 0, -1], np.float32)))

    def render_texture(self, camera, width, height):
        """Renders into this surface's RGBA32F target (reused while the size
        holds) and returns the Texture, without reading it back."""
        if self._target is None or (self._target.width, self._target.height) != (width, height):
            if self._target is not None:
                self._target.release()
            self._target = self.ctx.texture(width, height)
        cam = camera.to_c() if isinstance(camera, Camera) else camera
        call("sp_surface_render", self._h, C.byref(cam), self._target.handle)
        return self._target

    def render_into(self, camera, target):
        """Renders into a Texture of the caller's (any format: "rgba8" is the
        display target bench constraint measures)."""
        cam = camera.to_c() if isinstance(camera, Camera) else camera
        call("sp_surface_render", self._h, C.byref(cam), target.handle)
        return target

    def render(self, camera, width=512, height=512):
        """An 8-bit RGB image (row 0 at the top), rendered into an RGBA8
        target: the same bytes as from RGBA32F (bench constraint compares
        them) at less fill cost (DEVIATIONS N-RENDER-2)."""
        if self._target8 is None or (self._target8.width, self._target8.height) != (width, height):
            if self._target8 is not None:
                self._target8.release()
            self._target8 = self.ctx.texture(width, height, "rgba8")
        tex = self.render_into(camera, self._target8)
        self.image_bytes_read += width * height * 16   # counted in the run report
        return to_uint8(tex.read())

    def stats(self):
        s = _lib.SurfaceStats()
        call("sp_surface_get_stats", self._h, C.byref(s))
        return _lib.struct_dict(s)

    def reset_stats(self):
        call("sp_surface_reset_stats", self._h)

    def texture_handle(self, which):
        """The C texture handle of a state texture: 0 position, 1 velocity,
        2 normal, 3 repulsion (valid until the next step)."""
        return _lib.fn("sp_surface_texture")(self._h, int(which))

    def release(self):
        for t in (self._target, self._target8):
            if t is not None:
                t.release()
        self._target = self._target8 = None
        if self._h:
            _lib.fn("sp_surface_destroy")(self._h)
            self._h = C.c_void_p()
