"""How well surface particles agree with a triangle mesh (
splashsurf's marching-cubes surface as the peer), in float64 NumPy/SciPy.

* ``point_triangle_distances``  exact distance from points to given
  triangles (Ericson, Real-Time Collision Detection, 5.1.5, vectorised).
* ``point_mesh_distances``  each point's distance to the mesh: the exact
  distance to the `k` triangles whose centroids are nearest (a KD-tree);
  exact whenever the closest triangle is among them, which holds on a
  marching-cubes mesh whose triangles are all smaller than a cube (tested
  against the brute force over every triangle).
* ``mesh_area`` and ``area_within``  the mesh's area, and the fraction of
  it with a point within `radius` (each triangle sampled at the centroids of
  its four midpoint sub-triangles, a quarter of its area each).
"""
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["point_triangle_distances", "point_mesh_distances", "mesh_area", "area_within"]


def point_triangle_distances(p, a, b, c):
    """|p - closest point of triangle abc|, row by row (all (N, 3)). An
    edge of zero length is no edge region (d1 - d3 = |ab|^2 and so on), so a
    degenerate triangle (two or three equal corners, which marching cubes
    makes) measures as its segment or point, never NaN."""
    p, a, b, c = (np.asarray(v, np.float64) for v in (p, a, b, c))
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    out = np.empty_like(p)
    done = np.zeros(len(p), bool)

    def put(mask, q):
        m = mask & ~done
        out[m] = q[m] if q.ndim == 2 else q
        done[m] = True

    with np.errstate(divide="ignore", invalid="ignore"):
        put((d1 <= 0) & (d2 <= 0), a)                                          # vertex a
        put((d3 >= 0) & (d4 <= d3), b)                                         # vertex b
        put((d6 >= 0) & (d5 <= d6), c)                                         # vertex c
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0) & (d1 - d3 > 0), a + v[:, None] * ab)           # edge ab
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0) & (d2 - d6 > 0), a + w[:, None] * ac)           # edge ac
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0) & ((d4 - d3) + (d5 - d6) > 0), b + w[:, None] * (c - b))   # edge bc
        den = va + vb + vc
        den = np.where(den == 0, 1.0, den)
        v, w = vb / den, vc / den
        put(np.ones(len(p), bool), a + v[:, None] * ab + w[:, None] * ac)     # the face
    return np.linalg.norm(p - out, axis=1)


def point_mesh_distances(points, vertices, triangles, k=8, chunk=200000):
    """Each point's distance to the mesh (see the module docstring)."""
    pts = np.asarray(points, np.float64)
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    cen = v[t].mean(axis=1)
    k = min(k, len(t))
    tree = cKDTree(cen)
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s:s + chunk]
        _, idx = tree.query(p, k=k)
        idx = idx.reshape(len(p), k)
        tri = t[idx.ravel()]
        d = point_triangle_distances(np.repeat(p, k, axis=0), v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]])
        out[s:s + chunk] = d.reshape(len(p), k).min(axis=1)
    return out


def mesh_area(vertices, triangles):
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    return float(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum())


def area_within(vertices, triangles, points, radius):
    """The fraction of the mesh's area with one of `points` within `radius`."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if area.sum() == 0:
        return float("nan")
    # centroids of the four midpoint sub-triangles
    samples = [(4 * a + b + c) / 6, (a + 4 * b + c) / 6, (a + b + 4 * c) / 6, (a + b + c) / 3]
    tree = cKDTree(np.asarray(points, np.float64))
    hit = np.zeros(len(t))
    for s in samples:
        d, _ = tree.query(s, k=1, distance_upper_bound=radius)
        hit += np.isfinite(d) & (d <= radius)
    return float((area * hit / 4).sum() / area.sum())


# a ray direction no axis-aligned grid mesh is parallel to (the parity test below)
_RAY = np.array([0.5773, 0.5774, 0.5775]) / np.linalg.norm([0.5773, 0.5774, 0.5775])


def _ray_crossed(origin, a, b, c):
    """Which of the triangles (a, b, c) the ray origin + s _RAY (s > 0)
    crosses (Moeller-Trumbore, float64): a boolean mask."""
    e1, e2 = b - a, c - a
    p = np.cross(_RAY, e2)
    det = (e1 * p).sum(axis=1)
    ok = np.abs(det) > 1e-18
    inv = np.zeros_like(det)
    inv[ok] = 1.0 / det[ok]
    s = origin - a
    u = (s * p).sum(axis=1) * inv
    q = np.cross(s, e1)
    v = (q @ _RAY) * inv
    t = (e2 * q).sum(axis=1) * inv
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)


def outer_triangles(vertices, triangles):
    """The triangles of the mesh's outer surface: a connected component
    (shared vertices) is dropped where one of its vertices lies inside
    another component (an odd number of that component's triangles
    crossed by a ray from it): the closed surfaces of voids inside the
    fluid, which a reconstruction of the particles' density draws and no
    view of the fluid shows. Returns a boolean mask over the triangles."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    if len(t) == 0:
        return np.zeros(0, bool)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    k, label = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(v), len(v))),
                                    directed=False)
    tl = label[t[:, 0]]
    keep = np.ones(len(t), bool)
    if k == 1:
        return keep
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    comps, at = np.unique(tl, return_index=True)
    for comp, vert in zip(comps, t[at, 0]):
        crossings = np.bincount(tl[_ray_crossed(v[vert], a, b, c)], minlength=k)
        crossings[comp] = 0
        if np.any(crossings % 2 == 1):
            keep[tl == comp] = False
    return keep
