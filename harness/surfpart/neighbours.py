"""Particle distribution (thesis 3.3.2-3.3.3, 3.6.4): the image-space
neighbour search with local repulsion (Eq 45-47) and global dispersion
(Eq 48), over a Surface's textures.

    nb = Neighbours(surf, resolution=512, radius=0.7, strength=1.0)
    nb.set_bounds(centre, radius)      # a sphere holding every particle
    nb.step()                          # passes 1, 2 and Eq 47 into P_repulsion
    surf.step()                        # the constraint uses P = P_env + P_rep (Eq 41)
    nb.disperse()                      # every t seconds (3.3.3)
"""
import ctypes as C

import numpy as np

from . import _lib
from ._lib import call, fptr
from .errors import InvalidArgumentError
from .camera_framing import bounding_sphere
from .params import param, set_field


def neighbours_defaults(**overrides):
    d = _lib.NeighboursDesc()
    for k, v in overrides.items():
        setattr(d, k, v)
    _lib.fn("sp_neighbours_desc_defaults")(C.byref(d))
    return _lib.struct_dict(d)


class Neighbours(_lib.Releasable):
    """Keywords left None take the library's defaults (surfpart.params).
    resolution: the position image's side in pixels; radius: h';
    strength: c of Eq 45-46; damping: per second (Eq 47; 0 is Eq 47
    exactly); tangential: keep
    only the tangential part of P_repulsion (False: Eq 47 as printed);
    rotate_projection: a new projection direction each step (False: one
    fixed direction, 3.6.4 as printed); dispersion_factor: Eq 48's threshold
    in units of c W(0, h'); max_speed: the repulsion limit on |P_rep|
    (default 0.25 h' / dt); seed: directions and dispersion draws;
    accumulate: "fp16" (pass 2 blends into RGBA16F, as a GeForce 6 could:
    the faithful default) or "fp32" (an option outside the Shader Model 3.0
    profile, docs/SM3_PROFILE.md); speed_limit: clamp |P_rep| to max_speed
    (False: Eq 47 as printed); own_pixel: a particle reads only the pass-2
    sums stored for itself (False: those of the pixel it projects to, the
    front particle's where another hides it, 3.6.4 as printed);
    dispersion_tangent_plane: a dispersed particle goes to j's tangent plane
    (Figure 37 as printed) instead of a place tilted into the surface;
    dispersion_placement: "boundary" (on j's influence boundary, Figure 37:
    the default) or "exact" (exactly onto j, the original placement of 3.3.3
    that Figure 37 improves on);
    search: "scatter" (pass 2 of 3.6.4, blended sprites: the faithful
    default) or "gather" (each particle sums its neighbours in the pass-1
    image itself and integrates Eq 47 in the same pass; no
    pass-2 accumulation to read); layers: K depth-peeled pass-1 layers in
    [1, 4] (1: 3.6.4's single image; layer k holds the front-most particle
    of each pixel that the layers before it did not store); pass1: "points"
    (3.6.4's GL_POINTS pass, the faithful default) or "compute" (the same
    image by compute atomics, GL 4.3, outside the Shader Model 3.0 profile:
    DEVIATIONS N-COMPUTE-PASS1; layers 1)."""

    ACCUMULATE = ("fp16", "fp32")
    SEARCH = ("scatter", "gather")
    PASS1 = ("points", "compute")
    PLACEMENT = ("boundary", "exact")   # dispersion's new place (Figure 37)

    def __init__(self, surface, resolution=None, radius=None, strength=None, damping=None, tangential=True,
                 rotate_projection=True, dispersion_factor=None, max_speed=None, seed=1, accumulate="fp16",
                 speed_limit=True, own_pixel=True, dispersion_tangent_plane=False, search="scatter", layers=None,
                 pass1="points", dispersion_placement="boundary"):
        if accumulate not in self.ACCUMULATE:
            raise InvalidArgumentError(f"accumulate = {accumulate!r}: must be one of {self.ACCUMULATE}")
        if dispersion_placement not in self.PLACEMENT:
            raise InvalidArgumentError(f"dispersion_placement = {dispersion_placement!r}: must be one of "
                                       f"{self.PLACEMENT}")
        if search not in self.SEARCH:
            raise InvalidArgumentError(f"search = {search!r}: must be one of {self.SEARCH}")
        if pass1 not in self.PASS1:
            raise InvalidArgumentError(f"pass1 = {pass1!r}: must be one of {self.PASS1}")
        if layers is not None:
            param("sp_neighbours_desc", "layers").check(layers)   # an int field: 0.5 would truncate to 0
        d = _lib.NeighboursDesc()
        for name, v in (("resolution", resolution), ("radius", radius), ("strength", strength),
                        ("damping", damping), ("dispersion_factor", dispersion_factor),
                        ("max_speed", max_speed), ("layers", layers)):
            if v is not None:
                set_field(d, "sp_neighbours_desc", name, v)
        d.keep_normal = int(not tangential)
        d.fixed_projection = int(not rotate_projection)
        d.seed = C.c_uint32(int(seed) & 0xFFFFFFFF).value or 1
        d.accumulate_fp32 = int(accumulate == "fp32")
        d.no_speed_limit = int(not speed_limit)
        d.front_particle_reads = int(not own_pixel)
        d.tangent_plane_dispersion = int(bool(dispersion_tangent_plane))
        d.dispersion_exact = int(dispersion_placement == "exact")
        d.search = self.SEARCH.index(search)
        d.pass1 = self.PASS1.index(pass1)
        self.pass1 = pass1
        self.search = search
        self.surface = surface
        self._h = C.c_void_p()
        call("sp_neighbours_create", surface.handle, C.byref(d), C.byref(self._h))
        out = _lib.NeighboursDesc()
        call("sp_neighbours_get_desc", self._h, C.byref(out))
        self.desc = _lib.struct_dict(out)
        self.resolution = self.desc["resolution"]
        k = self.desc["layers"]
        # the passes one step draws, as the run report names them
        self.passes = ["positions" if pass1 == "points" else "positions_compute"] + ["positions_peel"] * (k - 1) + \
            (["repulsion_gather"] if search == "gather" else ["repulsion", "repulsion_integrate"])
        surface.ctx._objects.append(self)

    def set_sizes(self, radius=None, resolution=None, strength=None):
        """Changes h', the position image's resolution and c of Eq 45-46
        (None keeps one); P_repulsion is kept (sizes that follow
        a growing or shrinking surface)."""
        for name, v in (("radius", radius), ("resolution", resolution), ("strength", strength)):
            if v is not None:
                param("sp_neighbours_desc", name).check(v)     # 0 would mean "keep" in C
        call("sp_neighbours_set_sizes", self._h, float(radius or 0.0), int(resolution or 0),
             float(strength or 0.0))
        out = _lib.NeighboursDesc()
        call("sp_neighbours_get_desc", self._h, C.byref(out))
        self.desc = _lib.struct_dict(out)
        self.resolution = self.desc["resolution"]

    def set_bounds(self, centre, radius):
        c = np.ascontiguousarray(centre, np.float32).reshape(3)
        call("sp_neighbours_set_bounds", self._h, fptr(c), float(radius))

    def set_bounds_from_atoms(self, atom_positions, margin):
        """The atoms' bounding sphere grown by `margin` (the surface radius
        plus a step): every particle with F > 0 lies inside."""
        centre, radius = bounding_sphere(atom_positions, margin)
        self.set_bounds(centre, max(radius, 1e-3))
        return centre, radius

    def step(self, n=1):
        for _ in range(int(n)):
            call("sp_neighbours_step", self._h)

    def disperse(self):
        call("sp_neighbours_disperse", self._h)

    def read(self):
        """dict(image (R,R,4): position and index or -1 per pixel, accum
        (R,R,4): force and density sums (None for the gather search: it has
        no pass-2 target), matrix (16,) column-major)."""
        r = self.resolution
        image = np.empty((r, r, 4), np.float32)
        accum = np.empty((r, r, 4), np.float32) if self.search == "scatter" else None
        m = np.empty(16, np.float32)
        call("sp_neighbours_read", self._h, fptr(image), fptr(accum) if accum is not None else None, fptr(m))
        return {"image": image, "accum": accum, "matrix": m}

    def read_layers(self):
        """The pass-1 image of every layer, (K, R, R, 4): position and
        index or -1 per pixel (layer 0 is read()["image"])."""
        r, k = self.resolution, self.desc["layers"]
        out = np.empty((k, r, r, 4), np.float32)
        for i in range(k):
            call("sp_neighbours_read_layer", self._h, int(i), fptr(out[i]), None)
        return out

    def stats(self):
        s = _lib.NeighboursStats()
        call("sp_neighbours_get_stats", self._h, C.byref(s))
        return _lib.struct_dict(s)

    def release(self):
        if self._h:
            _lib.fn("sp_neighbours_destroy")(self._h)
            self._h = C.c_void_p()


def project_pixels(positions, matrix, resolution):
    """The pixel (x, y) each position maps to under a column-major
    world-to-clip matrix (as the shaders compute it, in float64)."""
    m = np.asarray(matrix, np.float64).reshape(4, 4).T  # row-major
    p = np.c_[np.asarray(positions, np.float64), np.ones(len(positions))]
    clip = p @ m.T
    px = np.floor((clip[:, :2] * 0.5 + 0.5) * resolution).astype(np.int64)
    return px, clip
