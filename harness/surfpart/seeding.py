"""Seeds that start on the surface, spread at the spacing d (DEVIATIONS
N-SEED-MESH).

The thesis seeds its particles at random inside the atoms and lets the
constraint (Eq 36) pull them onto F = T and the repulsion (Eq 47) spread
them (3.6, 3.7): at a simulation's scale that costs tens of settle steps
before the first frame. The sizes already marching-cube F = T on a grid
(surfpart.sizing.surface_mesh); this module places the particles on that
mesh and spreads them there, all on the CPU in vectorised NumPy:

    p = mesh_seeds(verts, faces, n, d, seed)       # (n, 3) float32

1. candidates: CANDIDATES_PER_SEED (3) x n points, area-weighted uniform on the
   triangles (seeded RNG);
2. a maximal Poisson-disk subset of radius RHO_PER_D d (Luby's parallel
   maximal independent set on the candidates' pairs within that radius: a
   candidate joins when its random priority beats every undecided
   neighbour's; computed as the greedy set it equals, in C): a blue-noise
   set whose nearest neighbour distances vary far less than random seeds'
   (cv 0.12-0.16 against 0.52);
3. exactly n: random ones of the set dropped (a set short of n is drawn
   again at a smaller radius; leftover candidates fill what is still short).

The pipeline stores the seeds in SEED_ORDER (Morton order of their
positions, surfpart.vertex_order.morton_permutation), not in the candidates'
random order: particles of neighbouring texels then lie side by side, so the
fragments a SIMD row of the constraint pass shades read the same buckets of
the hash and loop alike, and consecutive points of the point passes fall on
neighbouring pixels (measured in docs/SPH_SPEED.md, section Seeds in Morton order and the bucket walk).

The mesh lies on F = T within the grid's interpolation error (spacing
h / 8), so a few constraint steps (Newton steps of Eq 33 at phi dt = 1)
take the particles the rest of the way, and a few repulsion steps even them.
"""
import ctypes
import math

import numpy as np

from . import _lib

__all__ = ["mesh_seeds", "poisson_subset", "CANDIDATES_PER_SEED", "RHO_PER_D", "SEED_ORDER"]

CANDIDATES_PER_SEED = 3
# the storage order of the mesh seeds (a surfpart.vertex_order.ORDERS name):
# plain Morton order measured faster than shuffled batches for the constraint
# steps and the gather search (docs/SPH_SPEED.md, section Seeds in Morton order and the bucket walk)
SEED_ORDER = "morton"
# a maximal disk set of radius rho on 3 n candidates holds about 0.38 A / rho^2
# points, the hexagonal packing of spacing d 1.155 A / d^2: rho = 0.57 d gives
# a few more than n (measured on the splashsurf frames: n = 18786 on the sailors
# knot, 20759 at 0.55 d, 18526 at 0.6 d; nn cv 0.14-0.16 after the drop; 4 n
# candidates even to 0.133 at twice the time), so step 3 drops rather than
# adds (a short set is redone at a smaller radius)
RHO_PER_D = 0.57


def _points_on_triangles(verts, faces, m, rng):
    """m points uniform over the mesh's area."""
    # (np.take: the same rows as fancy indexing, 3 x faster on (m, 3) arrays)
    a, b, c = (np.take(verts, faces[:, k], axis=0) for k in range(3))
    ab, ac = b - a, c - a
    area = 0.5 * np.linalg.norm(np.cross(ab, ac), axis=1)
    cdf = np.cumsum(area)
    q = rng.random(m) * cdf[-1]
    order = np.argsort(q)                 # sorted queries: the same answers, found faster
    t = np.empty(m, np.int64)
    t[order] = np.searchsorted(cdf, q[order])
    t = np.minimum(t, len(faces) - 1)
    u, v = rng.random(m), rng.random(m)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    p = np.take(a, t, axis=0)
    p += u[:, None] * np.take(ab, t, axis=0)
    p += v[:, None] * np.take(ac, t, axis=0)
    return p


def poisson_subset(points, rho, rng):
    """Indices (ascending) of a maximal subset of `points` with no two within
    rho: Luby's maximal independent set on the pairs within rho with random
    priorities, whose one answer is the greedy set in decreasing priority (a
    point is in exactly when no neighbour of higher priority is in). That
    greedy set is csrc/poisson.c (sweeps over the points sorted by grid
    cell); the same set as the vectorised rounds on SciPy's k-d tree pairs
    (surfpart_study.reference.poisson.poisson_subset_luby, np.array_equal in
    tests/study/test_poisson.py), 3-4 x faster on hilbert2's candidates."""
    pts = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    n = len(pts)
    prio = rng.random(n)
    order = np.ascontiguousarray(np.argsort(-prio, kind="stable"), np.int64)
    keep = np.zeros(n, np.uint8)
    if n:
        _lib.call("sp_poisson_greedy", pts.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), n,
                  order.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), float(rho),
                  keep.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)))
    return np.flatnonzero(keep)


def mesh_seeds(verts, faces, count, spacing, seed=1):
    """`count` points spread over the mesh at about the even spacing d =
    `spacing` (see the module's docstring); None when the mesh is empty."""
    verts = np.asarray(verts, np.float64)
    faces = np.asarray(faces, np.int64)
    n = int(count)
    if len(faces) == 0 or n < 1 or not (math.isfinite(spacing) and spacing > 0):
        return None
    rng = np.random.default_rng(seed)
    cand = _points_on_triangles(verts, faces, CANDIDATES_PER_SEED * n, rng)
    rho = RHO_PER_D * float(spacing)
    for _ in range(4):      # a smaller radius when the set came out short of n
        keep = poisson_subset(cand, rho, rng)
        if len(keep) >= n:
            break
        rho *= 0.98 * math.sqrt(len(keep) / n)
    if len(keep) >= n:
        keep = rng.choice(keep, n, replace=False)
    else:
        rest = np.setdiff1d(np.arange(len(cand)), keep)
        keep = np.concatenate([keep, rng.choice(rest, n - len(keep), replace=False)])
    return cand[np.sort(keep)].astype(np.float32)
