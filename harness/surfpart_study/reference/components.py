"""Float64 reference labelling of the connected components of the
iso-surface F = T (van Kooten 2006, 4.2, on disconnected components
and new holes), independent of the library and of the GPU's state.

The thesis' open problem is a part of the surface that no particle ever
reaches: a droplet that separates, a hole that opens inside a blob. To
count such parts the surface is cut into its connected pieces here, from
the field alone:

1. F (Eq 43, ``equations.field``: a float64 k-d tree over the atoms, no
   hash, no grid of the library) is sampled on a regular grid padded by
   h + 2 spacings, so F = 0 on the border and the exterior is one region.
2. The inside {F >= T} is labelled with face connectivity (6) and the
   outside {F < T} with full connectivity (26): the dual pair that makes
   the digital boundary a set of closed surfaces (``scipy.ndimage.label``).
3. Every grid edge from an inside voxel to an outside one crosses F = T once
   (linear interpolation gives the point); its (inside label, outside label)
   pair names the surface it lies on. In R^3 the common boundary of a
   connected region and one component of its complement is connected, so
   each distinct pair is one component of the iso-surface: a sphere is one
   pair, two separated spheres two, a hollow shell two (exterior, cavity),
   a torus one.
4. Each component's area is that of the marching-cubes triangles
   (scikit-image) whose centroids lie nearest to its crossing points.

``particles_per_component`` then says which components hold particles: a
particle belongs to the component of its nearest crossing point if that is
within ``tol`` (default two grid spacings), and to none otherwise (a lost
particle, or one far off the surface).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from .equations import SurfaceParams, field

__all__ = ["SurfaceComponents", "label_surfaces", "particles_per_component", "components_found"]

# Grid spacing h / VOXELS_PER_RADIUS, coarsened to at most MAX_VOXELS samples.
VOXELS_PER_RADIUS = 6
MAX_VOXELS = 1 << 21


@dataclass
class SurfaceComponents:
    """The components of F = T on one grid.

    count     number of components
    areas     (count,) their areas (marching cubes)
    points    (k, 3) crossing points of grid edges with F = T
    labels    (k,) the component of each point, 0 .. count - 1
    spacing   the grid spacing; origin its first sample
    """
    count: int
    areas: np.ndarray
    points: np.ndarray
    labels: np.ndarray
    spacing: float
    origin: np.ndarray

    def tree(self):
        if not hasattr(self, "_tree"):
            self._tree = cKDTree(self.points) if len(self.points) else None
        return self._tree


def _grid(atoms, params, spacing, max_voxels):
    a = np.asarray(atoms, np.float64).reshape(-1, 3)
    if a.shape[0] == 0:
        raise ValueError("atoms: no atoms, no surface")
    if not np.isfinite(a).all():
        raise ValueError("atoms: contains NaN or inf")
    h = float(params.h)
    s = h / VOXELS_PER_RADIUS if spacing is None else float(spacing)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"spacing = {spacing!r}: must be finite and > 0")
    lo0, hi0 = a.min(axis=0), a.max(axis=0)
    while True:
        pad = h + 2.0 * s
        lo = lo0 - pad
        shape = np.ceil((hi0 + pad - lo) / s).astype(np.int64) + 1
        if int(np.prod(shape)) <= max_voxels:
            break
        s *= (np.prod(shape) / max_voxels) ** (1.0 / 3.0) * 1.01
    axes = [lo[i] + s * np.arange(shape[i]) for i in range(3)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    F, _ = field(X, a, params.h, params.c, params.kernel)
    return F.reshape(tuple(shape)), lo, s


def label_surfaces(atoms, params: SurfaceParams = SurfaceParams(), spacing=None,
                   max_voxels=MAX_VOXELS) -> SurfaceComponents:
    """The connected components of F = T (Eq 43, Eq 24) of `atoms`, with
    their areas and crossing points (see the module's text)."""
    F, lo, s = _grid(atoms, params, spacing, max_voxels)
    T = float(params.T)
    inside = F >= T
    lab_in, n_in = ndimage.label(inside, structure=ndimage.generate_binary_structure(3, 1))
    lab_out, _ = ndimage.label(~inside, structure=ndimage.generate_binary_structure(3, 3))
    pts, keys = [], []
    for ax in range(3):
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[ax] = slice(0, -1)
        b[ax] = slice(1, None)
        a, b = tuple(a), tuple(b)
        for u, v in ((a, b), (b, a)):            # u inside, v outside
            m = inside[u] & ~inside[v]
            if not m.any():
                continue
            iu = np.argwhere(m)
            iv = iu.copy()
            iv[:, ax] += 1 if u is a else 0
            iu[:, ax] += 0 if u is a else 1
            Fu, Fv = F[tuple(iu.T)], F[tuple(iv.T)]
            t = (Fu - T) / (Fu - Fv)            # in [0, 1): Fu >= T > Fv
            pts.append(lo + s * (iu + t[:, None] * (iv - iu)))
            keys.append(lab_in[tuple(iu.T)].astype(np.int64) * (lab_out.max() + 1)
                        + lab_out[tuple(iv.T)])
    if not pts or n_in == 0:
        z = np.zeros((0, 3))
        return SurfaceComponents(0, np.zeros(0), z, np.zeros(0, np.int64), s, lo)
    points = np.vstack(pts)
    uniq, labels = np.unique(np.concatenate(keys), return_inverse=True)
    count = len(uniq)
    areas = np.zeros(count)
    verts, faces, _, _ = marching_cubes(F, T, spacing=(s, s, s))
    verts = verts + lo
    tri = verts[faces]
    tri_area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    _, near = cKDTree(points).query(tri.mean(axis=1))
    np.add.at(areas, labels[near], tri_area)
    return SurfaceComponents(count, areas, points, labels.astype(np.int64), s, lo)


def particles_per_component(comp: SurfaceComponents, particles, tol=None):
    """(counts (comp.count,), owner (n,)): how many particles lie on each
    component, and each particle's component (-1: none within `tol` of a
    crossing point, default 2 grid spacings; non-finite positions count
    for none)."""
    p = np.asarray(particles, np.float64).reshape(-1, 3)
    owner = np.full(len(p), -1, np.int64)
    counts = np.zeros(comp.count, np.int64)
    ok = np.isfinite(p).all(axis=1)
    if comp.count == 0 or not ok.any():
        return counts, owner
    tol = 2.0 * comp.spacing if tol is None else float(tol)
    dist, near = comp.tree().query(p[ok])
    own = np.where(dist <= tol, comp.labels[near], -1)
    owner[ok] = own
    counts += np.bincount(own[own >= 0], minlength=comp.count)
    return counts, owner


def components_found(comp: SurfaceComponents, particles, min_area=0.0, tol=None):
    """dict(present, found, missing_area): the components with an area above
    `min_area` (the issue's 4 d^2), how many of them hold at least one
    particle, and the total area of those that hold none."""
    counts, _ = particles_per_component(comp, particles, tol)
    big = comp.areas > float(min_area)
    has = counts > 0
    return dict(present=int(big.sum()), found=int((big & has).sum()),
                missing_area=float(comp.areas[big & ~has].sum()))
