"""Sizes that follow the surface (DEVIATIONS N-SIZE-1 .. N-SIZE-3).

The thesis sizes its particles so that "a good coverage of the fluid surface is
achieved when the particles are distributed evenly" (3.7.3, Figures 33-35) and ties the
repulsion radius h' to the drawn disc (3.7.3: "the Smoothing Kernel should
not be smaller than the drawn surface particle", nor much larger); it gives
no rule for either. Ours derives every size from one length, the even
spacing d of n particles on the iso-surface:

    A = surface_area(atoms, ...)          the area of F = T (Eq 43), from the field
    d = even_spacing(A, n)                hexagonal packing: A = n (sqrt(3) / 2) d^2
    sizes = auto_sizes(A, n, bound, ...)  each size a documented multiple of d

    sprite radius   SPRITE_PER_D d        the coverage multiple (bench distribution)
    h'              REPULSION_PER_D d     = 2 sprite radii: the drawn disc (3.7.3)
    resolution      PIXELS_PER_D pixels per d over the pass-1 box (2 x the bound
                    radius), bounded by [16, GL_MAX_TEXTURE_SIZE]
    strength        STRENGTH_NUMBER h'^5 / dt^2: the repulsion's stiffness per
                    step stays the same at every size (Eq 46's force ~ c / h'^4)

The area is measured from the field, not from the particles: F is sampled
on a grid of spacing h / VOXELS_PER_RADIUS around the atoms (each atom adds
its kernel to the voxels within h: CPU work per atom, none per particle; the
sum is csrc/field_grid.c, bit for bit the NumPy form kept as
surfpart_study.reference.field_grid) and the iso-surface F = T is
marching-cubed (scikit-image); its triangles' area is A. For a lone atom (a sphere of radius h sqrt(1 - T^(1/3)), N-REF-1) the
default grid measures A within 1 % (tests/study/test_sizing.py).
"""
import ctypes
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from skimage.measure import marching_cubes, mesh_surface_area

from . import _lib

__all__ = ["surface_area", "surface_mesh", "field_grid", "even_spacing", "auto_sizes", "Sizes", "SPRITE_PER_D",
           "REPULSION_PER_D", "REPULSION_PER_SPRITE", "PIXELS_PER_D", "STRENGTH_NUMBER", "VOXELS_PER_RADIUS",
           "MAX_VOXELS", "clear_mesh_cache", "MIN_RESOLUTION", "AUTO_MAX_RESOLUTION", "SCALE_VOXELS_PER_RADIUS"]

# The rule's multiples of d (DEVIATIONS N-SIZE-2; chosen from bench distribution).
SPRITE_PER_D = 0.9
# h' is the drawn disc's diameter, twice the sprite radius (3.7.3: the kernel
# no smaller than the drawn particle): the rule's multiple of d, and what
# effects.repulsion.radius = 0 means (surfpart.scene.repulsion_radius)
REPULSION_PER_SPRITE = 2.0
REPULSION_PER_D = REPULSION_PER_SPRITE * SPRITE_PER_D
PIXELS_PER_D = 2.5
# Eq 46's force per neighbour is c dW/dr ~ c / h'^4 at r ~ h' / 2: with c =
# STRENGTH_NUMBER h'^5 / dt^2 a displacement of x h' changes a particle's
# repulsion velocity by the same fraction of h' / dt per step at every size.
# The thesis' own setting, c = 1 at h' = 0.7 and dt = 0.05, is 0.0149; at
# h' = 1.8 d that is restless (12.5 % of the particles within 1 % of T at
# 4096), a tenth of it keeps 97.5 % there (bench distribution's sweep, N-SIZE-2).
STRENGTH_NUMBER = 0.0015
MIN_RESOLUTION = 16
# The largest position image the rule asks for by itself: 4096^2 RGBA32F is
# 256 MiB (with pass 2's RGBA16F target 384 MiB). The rule wants more only
# when the neighbours' bounding sphere is far larger than the surface's
# spacing allows (a stray atom far from the fluid); llvmpipe refuses a
# 16384^2 image (GL_OUT_OF_MEMORY). A larger image is an explicit
# effects.repulsion.resolution (N-SIZE-2).
AUTO_MAX_RESOLUTION = 4096

# The area grid (DEVIATIONS N-SIZE-1).
VOXELS_PER_RADIUS = 8
# at a simulation's scale (atoms.particle_radius, h = 4 r) the pipeline's
# grid: spacing h / 4 = r, an eighth of the voxels; on the splashsurf test
# frames the area moves by 0.4 % against h / 8 (N-SEED-MESH)
SCALE_VOXELS_PER_RADIUS = 4
MAX_VOXELS = 1 << 23


def _kernel_w(kernel, r2, h):
    """W_poly6 (Eq 19) or W_spiky (Example 1) at squared distance r2."""
    if kernel == "spiky":
        q = np.maximum(h - np.sqrt(r2), 0.0)
        return 15.0 / (math.pi * h ** 6) * q * q * q
    q = np.maximum(h * h - r2, 0.0)
    return 315.0 / (64.0 * math.pi * h ** 9) * q * q * q


def field_grid_layout(atoms, radius=3.0, scale=None, kernel="poly6", spacing=None, max_voxels=MAX_VOXELS):
    """The grid field_grid sums on, checked: (atoms (n, 3) float64, h, c,
    spacing, origin, shape, the voxel offsets within h, each atom's nearest
    voxel). Shared with the NumPy form the C sum is tested against."""
    a = np.asarray(atoms, np.float64).reshape(-1, 3)
    if a.shape[0] == 0:
        raise ValueError("atoms: no atoms, no surface")
    if kernel not in ("poly6", "spiky"):
        raise ValueError(f"kernel = {kernel!r}: must be 'poly6' or 'spiky'")
    h = float(radius)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"radius = {radius!r}: must be finite and > 0")
    c = 1.0 / float(_kernel_w(kernel, 0.0, h)) if scale is None else float(scale)
    s = h / VOXELS_PER_RADIUS if spacing is None else float(spacing)
    lo0, hi0 = a.min(axis=0), a.max(axis=0)
    while True:
        pad = h + 2.0 * s
        lo = np.floor((lo0 - pad) / s) * s            # aligned to the spacing: deterministic
        shape = (np.ceil((hi0 + pad - lo) / s).astype(np.int64) + 1)
        if int(np.prod(shape)) <= max_voxels:
            break
        s *= (np.prod(shape) / max_voxels) ** (1.0 / 3.0) * 1.01
    k = int(math.ceil(h / s))
    off = np.arange(-k, k + 1)
    O = np.stack(np.meshgrid(off, off, off, indexing="ij"), axis=-1).reshape(-1, 3)
    # only the offsets that can lie within h of an atom (its nearest voxel is
    # at most sqrt(3) / 2 spacings away): about half the box
    O = O[np.sqrt((O * O).sum(axis=1)) <= h / s + 0.87]
    base = np.ascontiguousarray(np.rint((a - lo) / s).astype(np.int64))      # each atom's nearest voxel
    return a, h, c, s, lo, shape, O, base


def field_grid(atoms, radius=3.0, scale=None, kernel="poly6", spacing=None, max_voxels=MAX_VOXELS):
    """F of Eq 43 (float64) on a regular grid around the atoms, padded by
    h + 2 spacings so F = 0 on its border (the surface is closed inside).
    spacing: default h / VOXELS_PER_RADIUS, coarsened so the grid holds at
    most max_voxels. Returns (F (nx, ny, nz), origin (3,), spacing)."""
    a, h, c, s, lo, shape, O, base = field_grid_layout(atoms, radius, scale, kernel, spacing, max_voxels)
    F = np.zeros(int(np.prod(shape)))
    # |voxel - atom|^2 = |e|^2 + 2 s e.o + s^2 |o|^2 with e = the nearest
    # voxel's offset from the atom, and flat indices as the base voxel's plus
    # the offset's (the padding keeps them inside). The sum is csrc/field_grid.c:
    # the float64 operations, their order and the chunks of `per` atoms of the
    # NumPy form (surfpart_study.reference.field_grid), so F is the same bit for bit
    strides = np.array([shape[1] * shape[2], shape[2], 1], np.int64)
    o_flat = np.ascontiguousarray(O @ strides)
    o2 = np.ascontiguousarray((s * s) * (O * O).sum(axis=1))
    Of = np.ascontiguousarray((2.0 * s) * O.T.astype(np.float64))
    per = max(1, (1 << 21) // len(O))
    K = (15.0 / (math.pi * h ** 6)) if kernel == "spiky" else (315.0 / (64.0 * math.pi * h ** 9))
    a = np.ascontiguousarray(a)
    lo = np.ascontiguousarray(lo, np.float64)
    dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64)
    _lib.call("sp_field_grid", a.ctypes.data_as(dp), base.ctypes.data_as(ip), len(a), lo.ctypes.data_as(dp),
              float(s), Of.ctypes.data_as(dp), o2.ctypes.data_as(dp), o_flat.ctypes.data_as(ip), len(O),
              strides.ctypes.data_as(ip), int(per), 1 if kernel == "spiky" else 0, h, K, c,
              F.ctypes.data_as(dp), F.size)
    return F.reshape(tuple(shape)), lo, s


_MESH_CACHE = {}
_MESH_MS = {}
# the last surface_mesh call: whether the cache answered it, and the ms its
# mesh took to compute (the pipeline's profile counts a mesh made before it)
LAST_MESH = {"cached": False, "ms": 0.0}


def surface_mesh(atoms, radius=3.0, threshold=0.05, scale=None, kernel="poly6", spacing=None):
    """The iso-surface F = T (Eq 43, Eq 24) of the atoms as a triangle mesh
    in world coordinates, from marching cubes on field_grid (every
    component, inner ones included): (vertices float64 (V, 3), faces (F, 3),
    area). Empty arrays and area 0.0 when F stays below T everywhere. The
    last call's result is kept, so the count rule, the sizes and the seeding
    of one frame (surfpart.seeding) share one field grid: radius, threshold,
    scale and spacing are compared at float32 (the C side's precision), and
    a call that differs from the kept one only below that gets the kept
    mesh."""
    T = float(threshold)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"threshold = {threshold!r}: must be finite and > 0")
    a = np.ascontiguousarray(atoms, np.float64).reshape(-1, 3)
    # c defaulted as the C side makes it, from h at float32
    c = 1.0 / float(_kernel_w(kernel, 0.0, float(np.float32(radius)))) if scale is None else float(scale)
    # one key for c given or defaulted, and for h, T and the spacing given as
    # Python floats (sequence.surface_counts) or read back from the C side's
    # float32 desc (the pipeline): the key compares them at float32, so the
    # count rule's mesh serves the pipeline's sizes and seeds
    f32 = np.float32
    key = (hash(a.tobytes()), a.shape, float(f32(radius)), float(f32(T)), float(f32(c)), kernel,
           None if spacing is None else float(f32(spacing)))
    if key in _MESH_CACHE:
        LAST_MESH.update(cached=True, ms=_MESH_MS[key])
        return _MESH_CACHE[key]
    t0 = time.perf_counter()
    F, lo, s = field_grid(a, radius, scale, kernel, spacing)
    if not F.max() > T:
        out = (np.zeros((0, 3)), np.zeros((0, 3), np.int64), 0.0)
    else:
        verts, faces, _, _ = marching_cubes(F, T, spacing=(s, s, s))
        out = (verts + lo, faces.astype(np.int64), float(mesh_surface_area(verts, faces)))
    _MESH_CACHE.clear()
    _MESH_MS.clear()
    _MESH_CACHE[key] = out
    _MESH_MS[key] = (time.perf_counter() - t0) * 1e3
    LAST_MESH.update(cached=False, ms=_MESH_MS[key])
    return out


def clear_mesh_cache():
    """Forgets the kept mesh (a benchmark's cold first frame)."""
    _MESH_CACHE.clear()
    _MESH_MS.clear()


def surface_area(atoms, radius=3.0, threshold=0.05, scale=None, kernel="poly6", spacing=None):
    """The area of the iso-surface F = T (Eq 43, Eq 24) of the atoms, from
    marching cubes on field_grid (surface_mesh). 0.0 when F stays below T
    everywhere (no surface)."""
    return surface_mesh(atoms, radius, threshold, scale, kernel, spacing)[2]


def even_spacing(area, count):
    """d of n particles spread evenly over the area A: the hexagonal
    packing's spacing, A = n (sqrt(3) / 2) d^2."""
    area, n = float(area), int(count)
    if not (math.isfinite(area) and area > 0):
        raise ValueError(f"area = {area!r}: must be finite and > 0")
    if n < 1:
        raise ValueError(f"count = {count!r}: must be >= 1")
    return math.sqrt(2.0 * area / (math.sqrt(3.0) * n))


@dataclass(frozen=True)
class Sizes:
    """The sizes of one surface, each a multiple of d (see auto_sizes)."""
    area: float
    count: int
    spacing: float
    sprite_radius: float
    repulsion_radius: float
    resolution: int
    strength: float
    resolution_clamped: bool = False

    def to_dict(self):
        return asdict(self)


def auto_sizes(area, count, bound_radius, dt=0.05, max_resolution=AUTO_MAX_RESOLUTION):
    """The rule of N-SIZE-2 for n = count particles on area A: d =
    even_spacing(A, n); sprite radius SPRITE_PER_D d; h' REPULSION_PER_D d;
    the position image PIXELS_PER_D pixels per d across the pass-1 box of
    side 2 bound_radius (the neighbours' bounding sphere), in
    [MIN_RESOLUTION, max_resolution] (resolution_clamped when bounded);
    strength STRENGTH_NUMBER h'^5 / dt^2 (dt: the surface step)."""
    d = even_spacing(area, count)
    b = float(bound_radius)
    if not (math.isfinite(b) and b > 0):
        raise ValueError(f"bound_radius = {bound_radius!r}: must be finite and > 0")
    want = int(math.ceil(PIXELS_PER_D * 2.0 * b / d))
    res = min(max(want, MIN_RESOLUTION), int(max_resolution))
    h_p = REPULSION_PER_D * d
    return Sizes(area=float(area), count=int(count), spacing=d, sprite_radius=SPRITE_PER_D * d,
                 repulsion_radius=h_p, resolution=res, strength=STRENGTH_NUMBER * h_p ** 5 / float(dt) ** 2,
                 resolution_clamped=res != want)
