"""The approximations of thesis 3.8 in float64: the reference the GPU paths
(surfpart.approx) are tested and measured against.

Two ways to cut the atom lookups of a surface particle by replacing the atoms
of its neighbouring cells (hash method B, cell size s = 2 r) with a few
per-cell numbers built beside the hash:

* The Adaptive Monopole Approximation (3.8.4, Eq 54-55). The particle's own
  cell is summed atom by atom. Each neighbour cell is replaced by ONE atom at
  the centroid of the lens where the particle's sphere (radius r = h) meets
  the "grid cell sphere" (centre: the grid cell's centre, radius R), carrying
  N_ia = N_ga V_lens / V_cell atoms (Eq 55) and the cell's average velocity.
  Choices (DEVIATIONS N-AMA-*):
    - R = s / 2 by default, the atom radius r of Eq 54 at s = 2 r (N-AMA-1);
      the sphere with the cell's volume, R = s (3 / (4 pi))^(1/3) = 1.24 r,
      is measured beside it (`equal_volume_radius`): the kernel at the lens
      centroid overcounts and R = r's lens undercounts, and the two partly
      cancel, so the equal-volume sphere is worse.
    - The lens volume is the general two-sphere lens (Eq 54 corrected, E-5);
      for R = r it is pi (4r + d)(2r - d)^2 / 12.
    - The approximating atom sits at the lens' centroid, t = d V2 / V from
      the particle towards the cell centre (V2: the cell sphere's cap). For
      R = r that is the midpoint the thesis names.
    - F = c N_ia W(t) ("centre", 3.8.4) or the same mass spread over the lens
      ("lens": c n / s^3 times the integral of W over the lens, N-AMA-3); its
      gradient is the gradient of that function of the particle position,
      -u dF/dd (u the unit vector to the cell centre), which includes how the
      lens' mass and centre move with the particle (N-AMA-2);
      `fixed_atom=True` gives the gradient of a fixed atom instead.
    - F^q.q' = -grad F_cell . v_cell and the Eq 38 weight |grad F_cell|, as for
      one atom moving with the cell's average velocity.

* Multipole moments (3.8.1-3.8.3, Appendix A, Eq 56-75) of the kernel
  K = 1 / |x - a| (Eq 59), which is not a smoothing kernel (3.8.3): per grid
  cell, about an expansion centre o (the centre of the atoms' bounding box)
  with rho = max |a - o|, the moments M_s^t of Eq 74 for s <= 2 in real form
  (1, 4, 9 values). The own cell is summed exactly (same kernel); a
  neighbour cell uses the truncated expansion where Figure 40's condition
  |x - o| > rho holds, and falls back to its atoms where it does not (or,
  with `fallback=False`, uses the divergent expansion anyway). The exact
  reference with the same kernel sums 1/|x - a| over the atoms of the same
  8 cells. Y_s^t in Greengard's normalisation, for which Eq 69 holds as
  printed (with Eq 70's normalisation Eq 69 is off by (2s + 1) / (4 pi):
  N-MP-2).

Everything here is float64 except where a step must reproduce the float32
arithmetic of the library to pick the same cells (Eq 52 for atoms and the
particle's query box): those use NumPy float32 operation by operation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from . import equations as ref
from surfpart.spatial_hash import P1, P2, P3
from surfpart_study.reference.hash import hash_cells_float32

F64 = np.float64
F32 = np.float32

RECORD_TEXELS = 6          # texels per cell record (csrc/approx.c, SP_CELL_RECORD_TEXELS)
MODES = {"exact": 0, "ama": 1, "multipole": 2, "inverse_exact": 3}
EQUAL_VOLUME = (3.0 / (4.0 * math.pi)) ** (1.0 / 3.0)   # R / s of the sphere with the cell's volume


def default_sphere_radius(cell_size):
    """The library's default R of the grid cell sphere: s / 2, the atom radius r of
    Eq 54 when s = 2 r (N-AMA-1)."""
    return float(F32(0.5) * F32(cell_size))


def equal_volume_radius(cell_size):
    """The alternative R of N-AMA-1: the sphere with the cell's volume, s (3 / (4 pi))^(1/3)."""
    return float(F32(F32(cell_size) * F32(EQUAL_VOLUME)))


# =========================================================================== lens (Eq 54)

def lens_volume_eq54_printed(d, r):
    """Eq 54 as printed: (4r + d)(2r - d)^2 / (12 pi) (off by pi^2: E-5)."""
    d = np.asarray(d, F64)
    return np.where(d < 2 * r, (4 * r + d) * (2 * r - d) ** 2 / (12 * math.pi), 0.0)


def lens_volume_eq54(d, r):
    """Eq 54 corrected (E-5): pi (4r + d)(2r - d)^2 / 12, two spheres of radius r at
    distance d: two caps of height r - d/2, each pi h^2 (3r - h) / 3."""
    d = np.asarray(d, F64)
    return np.where(d < 2 * r, math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12.0, 0.0)


def lens(d, r, R):
    """The lens of a sphere of radius r (the particle's) and one of radius R (the grid
    cell sphere) whose centres are d apart, and what the AMA needs of it.

    Returns a dict of float64 arrays:
      V    volume: 0 for d >= r + R; the smaller ball for d <= |r - R|; else
           pi (r + R - d)^2 (d + 2 (r + R) - 3 (r - R)^2 / d) / 12
           (= pi (4r + d)(2r - d)^2 / 12 for R = r: Eq 54 corrected)
      V2   the part of V inside the cap of the R-sphere (beyond the plane of the
           intersection circle, on the particle's side)
      x1   distance of the intersection plane from the particle, (d^2 + r^2 - R^2) / (2d)
      ac2  squared radius of the intersection circle, r^2 - x1^2
      t    distance of the lens' centroid from the particle along the axis: d V2 / V
           (the first moment of the two caps about the particle is d V2, the pi ac^4 / 4
           parts cancel); d / 2 for R = r
      dV   dV/dd = -pi ac2 (the intersection disc)
      dt   dt/dd = V2 / V + pi ac2 (t - x1) / V
    """
    d = np.asarray(d, F64)
    r = F64(r)
    R = F64(R)
    a = r + R
    out = {k: np.zeros(d.shape) for k in ("V", "V2", "x1", "ac2", "t", "dV", "dt")}
    inner = d <= abs(r - R)
    mid = ~inner & (d < a)
    small = min(r, R)
    out["V"][inner] = 4.0 / 3.0 * math.pi * small ** 3
    if R >= r:                       # the particle's ball inside the cell sphere: centroid at p
        out["V2"][inner] = 0.0
        out["t"][inner] = 0.0
    else:                            # the cell sphere inside the particle's ball
        out["V2"][inner] = out["V"][inner]
        out["t"][inner] = d[inner]
        out["dt"][inner] = 1.0
    dm = d[mid]
    if dm.size:
        # cap heights in factored form (no cancellation near d = r + R):
        # h1 = r - x1 = (a - d)(R + d - r) / (2d), h2 = R - x2 = (a - d)(r + d - R) / (2d)
        e = a - dm
        h1 = e * (R + dm - r) / (2 * dm)
        h2 = e * (r + dm - R) / (2 * dm)
        V1 = math.pi * h1 * h1 * (3 * r - h1) / 3.0
        V2 = math.pi * h2 * h2 * (3 * R - h2) / 3.0
        V = V1 + V2       # = pi (a - d)^2 (d + 2a - 3 (r - R)^2 / d) / 12
        x1 = r - h1
        ac2 = h1 * (2 * r - h1)
        t = dm * V2 / V
        out["V"][mid], out["V2"][mid], out["x1"][mid], out["ac2"][mid], out["t"][mid] = V, V2, x1, ac2, t
        out["dV"][mid] = -math.pi * ac2
        out["dt"][mid] = V2 / V + math.pi * ac2 * (t - x1) / V
    return out


def lens_volume(d, r, R):
    """The lens volume alone (see `lens`)."""
    return lens(d, r, R)["V"]


def lens_volume_mc(d, r, R, n=400000, seed=0):
    """Monte Carlo estimate of the lens volume: n uniform points in the cube around the
    particle's ball (side 2 min(r, R) around the smaller ball), counted inside both.
    Returns (estimate, standard error)."""
    rng = np.random.default_rng(seed)
    d = float(d)
    # sample around the smaller sphere: it bounds the lens
    if r <= R:
        c, rad = np.zeros(3), float(r)
    else:
        c, rad = np.array([d, 0.0, 0.0]), float(R)
    pts = c + rng.uniform(-rad, rad, (int(n), 3))
    inside = (np.sum(pts ** 2, 1) < r * r) & (np.sum((pts - [d, 0.0, 0.0]) ** 2, 1) < R * R)
    box = (2 * rad) ** 3
    p = inside.mean()
    return box * p, box * math.sqrt(max(p * (1 - p), 1e-300) / n)


def lens_centroid_mc(d, r, R, n=400000, seed=0):
    """Monte Carlo estimate of the lens centroid's distance t from the particle."""
    rng = np.random.default_rng(seed)
    rad = float(min(r, R))
    c = np.zeros(3) if r <= R else np.array([float(d), 0.0, 0.0])
    pts = c + rng.uniform(-rad, rad, (int(n), 3))
    inside = (np.sum(pts ** 2, 1) < r * r) & (np.sum((pts - [d, 0.0, 0.0]) ** 2, 1) < R * R)
    return float(pts[inside, 0].mean()) if inside.any() else float("nan")


# =========================================================================== cells (method B)

def cells_float32(points, cell, offset):
    """Eq 52 in float32, operation by operation as csrc/hash.c and glsl/hash.glsl:
    floor((x + c) / s). float32 (N, 3)."""
    p = np.asarray(points, F32).reshape(-1, 3)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.floor((p + F32(offset)) / F32(cell))


def cell_keys_float32(cells):
    """Bx p1 + By p2 + Bz p3 summed left to right in float32 (N-HASH-3)."""
    b = np.asarray(cells, F32).reshape(-1, 3)
    with np.errstate(over="ignore", invalid="ignore"):
        s = b[:, 0] * F32(P1) + b[:, 1] * F32(P2)
        return s + b[:, 2] * F32(P3)


def cell_centres_float32(cells, cell, offset):
    """The grid cell's centre (B + 0.5) s - c in float32 (as csrc/approx.c)."""
    b = np.asarray(cells, F32).reshape(-1, 3)
    return (b + F32(0.5)) * F32(cell) - F32(offset)


@dataclass
class Cell:
    """One record: a grid cell (or, merged, a whole bucket)."""
    cell: tuple               # B (float32 values as floats); merged: the bucket's first cell
    key: float
    bucket: int
    atoms: np.ndarray         # atom indices
    count: int
    velocity: np.ndarray      # average velocity (float64)
    centre: np.ndarray        # grid cell centre (float32 values)
    o: np.ndarray             # expansion centre (float32 values)
    rho: float                # max |a - o| (float64)
    moments: np.ndarray       # the 9 real values of Eq 74 (see `moments`)
    cells_merged: int = 1     # distinct grid cells in the record


@dataclass
class Cells:
    """The per-cell records of a set of atoms, in the layout of csrc/approx.c."""
    cell_size: float
    offset: float
    hash_size: int
    radius: float
    sphere_radius: float
    merged: bool
    atoms: np.ndarray
    velocities: np.ndarray
    atom_cells: np.ndarray            # (m, 3) float32 B of each atom
    atom_keys: np.ndarray
    atom_buckets: np.ndarray
    records: list = field(default_factory=list)
    by_bucket: dict = field(default_factory=dict)    # bucket -> [record index]
    by_cell: dict = field(default_factory=dict)      # B tuple -> [atom indices]

    def record_for(self, cell_b, key, bucket):
        """The record the shader uses for a queried cell: the one with its key in its
        bucket (None if the cell is empty), or with merged records the bucket's one."""
        ids = self.by_bucket.get(int(bucket), [])
        if self.merged:
            return self.records[ids[0]] if ids else None
        for i in ids:
            if self.records[i].key == key:
                return self.records[i]
        return None


def expansion_centre(a):
    """The expansion centre of a cell: the centre of its atoms' bounding box, rounded
    to float32 as the library stores it; rho = max |a - o| in float64."""
    a = np.asarray(a, F32)
    mn = a.min(0).astype(F64)
    mx = a.max(0).astype(F64)
    o = ((mn + mx) * 0.5).astype(F32)
    rho = float(np.sqrt(np.max(np.sum((a.astype(F64) - o.astype(F64)) ** 2, 1))))
    return o, rho


def build_cells(atoms, velocities=None, cell_size=6.0, offset=0.0, hash_size=2029, radius=3.0,
                sphere_radius=None, merge=False):
    """The per-cell records of method B (float64 from the float32 atoms): one per
    distinct grid cell, or with merge=True one per bucket (colliding grid cells
    merged into one record, the situation 3.8.3 warns about)."""
    a = np.asarray(atoms, F32).reshape(-1, 3)
    v = np.zeros_like(a) if velocities is None else np.asarray(velocities, F32).reshape(-1, 3)
    b = cells_float32(a, cell_size, offset)
    keys = cell_keys_float32(b)
    buckets = hash_cells_float32(b, hash_size).astype(np.int64)
    R = default_sphere_radius(cell_size) if sphere_radius is None else float(sphere_radius)
    cs = Cells(float(cell_size), float(offset), int(hash_size), float(radius), R, bool(merge),
               a, v, b, keys, buckets)
    by_cell = {}
    for i, bb in enumerate(map(tuple, b.tolist())):
        by_cell.setdefault(bb, []).append(i)
    cs.by_cell = {k: np.asarray(ix) for k, ix in by_cell.items()}
    groups = {}
    if merge:
        for i, bk in enumerate(buckets.tolist()):
            groups.setdefault((bk,), []).append(i)
    else:
        for bb, ix in by_cell.items():
            groups[bb] = ix
    # records in bucket order, cells sorted by (z, y, x) inside a bucket (csrc/approx.c)
    def order(item):
        ix = item[1]
        bb = tuple(b[ix[0]].tolist())
        return (int(buckets[ix[0]]), bb[2], bb[1], bb[0])
    for _, ix in sorted(groups.items(), key=order):
        ix = np.asarray(sorted(ix, key=lambda i: (b[i, 2], b[i, 1], b[i, 0], i)))
        first = ix[0]
        o, rho = expansion_centre(a[ix])
        rec = Cell(cell=tuple(b[first].tolist()), key=float(keys[first]), bucket=int(buckets[first]),
                   atoms=ix, count=len(ix), velocity=v[ix].astype(F64).mean(0),
                   centre=cell_centres_float32(b[first], cell_size, offset)[0].astype(F64),
                   o=o.astype(F64), rho=rho, moments=moments(a[ix], o),
                   cells_merged=len({tuple(x) for x in b[ix].tolist()}))
        cs.by_bucket.setdefault(rec.bucket, []).append(len(cs.records))
        cs.records.append(rec)
    return cs


# =========================================================================== Legendre, Y (Appendix A)

def legendre(s, u):
    """P_s(u) by the recurrence (E-6: Eq 65 in one index):
    (s + 1) P_{s+1} = (2s + 1) u P_s - s P_{s-1}, P_0 = 1, P_1 = u."""
    u = np.asarray(u, F64)
    p0, p1 = np.ones_like(u), u.copy()
    if s == 0:
        return p0
    for k in range(1, s):
        p0, p1 = p1, ((2 * k + 1) * u * p1 - k * p0) / (k + 1)
    return p1


def legendre_rodrigues(s, u):
    """P_s(u) by Rodrigues' formula (E-6: Eq 66 in one index),
    1 / (2^s s!) d^s/du^s (u^2 - 1)^s, via NumPy's polynomial derivative."""
    poly = np.polynomial.Polynomial([-1.0, 0.0, 1.0]) ** s
    return poly.deriv(s)(np.asarray(u, F64)) / (2.0 ** s * math.factorial(s))


def assoc_legendre(s, t, u):
    """P_s^t(u) = (1 - u^2)^(t/2) d^t/du^t P_s(u) (Eq 71, t >= 0, no Condon-Shortley sign)."""
    u = np.asarray(u, F64)
    poly = (np.polynomial.Polynomial([-1.0, 0.0, 1.0]) ** s).deriv(s) / (2.0 ** s * math.factorial(s))
    return (1 - u * u) ** (t / 2.0) * poly.deriv(t)(u)


def Y(s, t, y, normalisation="greengard"):
    """Y_s^t of the direction of y (n, 3), complex.

    "greengard": sqrt((s - |t|)! / (s + |t|)!) P_s^|t|(cos theta) e^(i t phi), for which
    Eq 69 holds as printed: P_s(cos gamma) = sum_t Y_s^-t(a) Y_s^t(x).
    "eq70": Eq 70 as printed, with the extra sqrt((2s + 1) / (4 pi)) and (-1)^t: then
    the sum of Eq 69 gives (2s + 1) / (4 pi) P_s (N-MP-2)."""
    y = np.asarray(y, F64).reshape(-1, 3)
    rr = np.sqrt(np.sum(y * y, 1))
    u = np.where(rr > 0, y[:, 2] / np.where(rr > 0, rr, 1.0), 1.0)
    phi = np.arctan2(y[:, 1], y[:, 0])
    m = abs(t)
    norm = math.sqrt(math.factorial(s - m) / math.factorial(s + m))
    if normalisation == "eq70":
        norm *= (-1) ** t * math.sqrt((2 * s + 1) / (4 * math.pi))
    return norm * assoc_legendre(s, m, u) * np.exp(1j * t * phi)


SQ2 = math.sqrt(2.0)
SQ32 = math.sqrt(1.5)
SQ38 = math.sqrt(3.0 / 8.0)


def solid_cs(y):
    """The real and imaginary parts C_s^t, S_s^t of the regular solid harmonics
    R_s^t(y) = |y|^s Y_s^t(y) (Greengard normalisation), s <= 2, t >= 0, as 9
    columns (C00, C10, C11, S11, C20, C21, S21, C22, S22) and their gradients
    (n, 9, 3). Polynomials: C10 = z, C11 = x / sqrt 2, S11 = y / sqrt 2,
    C20 = z^2 - (x^2 + y^2) / 2, C21 = sqrt(3/2) z x, S21 = sqrt(3/2) z y,
    C22 = sqrt(3/8) (x^2 - y^2), S22 = sqrt(3/8) 2 x y."""
    y = np.asarray(y, F64).reshape(-1, 3)
    X, Yy, Z = y[:, 0], y[:, 1], y[:, 2]
    one, zero = np.ones_like(X), np.zeros_like(X)
    v = np.stack([one, Z, X / SQ2, Yy / SQ2, Z * Z - 0.5 * (X * X + Yy * Yy), SQ32 * Z * X, SQ32 * Z * Yy,
                  SQ38 * (X * X - Yy * Yy), SQ38 * 2 * X * Yy], 1)
    g = np.stack([
        np.stack([zero, zero, zero], 1),
        np.stack([zero, zero, one], 1),
        np.stack([one / SQ2, zero, zero], 1),
        np.stack([zero, one / SQ2, zero], 1),
        np.stack([-X, -Yy, 2 * Z], 1),
        np.stack([SQ32 * Z, zero, SQ32 * X], 1),
        np.stack([zero, SQ32 * Z, SQ32 * Yy], 1),
        np.stack([SQ38 * 2 * X, -SQ38 * 2 * Yy, zero], 1),
        np.stack([SQ38 * 2 * Yy, SQ38 * 2 * X, zero], 1),
    ], 1)
    return v, g


DEGREE = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])     # s of each of the 9 columns
TWICE = np.array([1, 1, 2, 2, 1, 2, 2, 2, 2], F64)  # t = 0 once; t > 0 twice (M^-t = conj M^t)
IMAG = np.array([False, False, False, True, False, False, True, False, True])


def moments(atoms, o):
    """Eq 74 with c = 1 about o: M_s^t = sum_j |a_j'|^s Y_s^-t(a_j') = sum_j conj(R_s^t(a_j')),
    a' = a - o, as the 9 stored real values
    (M00, M10, Re M11, Im M11, M20, Re M21, Im M21, Re M22, Im M22):
    Re M = sum C, Im M = -sum S."""
    ap = np.asarray(atoms, F64).reshape(-1, 3) - np.asarray(o, F64)
    v, _ = solid_cs(ap)
    s = v.sum(0)
    return np.where(IMAG, -s, s)


def moments_complex(atoms, o, smax=2):
    """Eq 74 literally, complex: {(s, t): M_s^t} for |t| <= s <= smax (Greengard Y)."""
    ap = np.asarray(atoms, F64).reshape(-1, 3) - np.asarray(o, F64)
    rr = np.sqrt(np.sum(ap * ap, 1))
    return {(s, t): np.sum(rr ** s * Y(s, -t, ap)) for s in range(smax + 1) for t in range(-s, s + 1)}


def expansion_complex(x, o, M, order):
    """Eq 74 evaluated literally: sum_{s <= order} sum_t M_s^t Y_s^t(y) / |y|^(s+1), y = x - o."""
    y = np.asarray(x, F64).reshape(-1, 3) - np.asarray(o, F64)
    rr = np.sqrt(np.sum(y * y, 1))
    f = np.zeros(len(y), complex)
    for (s, t), m in M.items():
        if s <= order:
            f += m * Y(s, t, y) / rr ** (s + 1)
    return f


def expansion(x, o, M, order, rmin=0.0):
    """The truncated expansion (Eq 74, s <= order) and its gradient at x (n, 3), from the
    9 real moments: f = sum_s [M_s^0 C_s^0 + 2 sum_{t>=1} (Re M C - Im M S)] / r^(2s+1),
    r = max(|x - o|, rmin). Returns (f (n,), grad (n, 3))."""
    y = np.asarray(x, F64).reshape(-1, 3) - np.asarray(o, F64)
    rr = np.maximum(np.sqrt(np.sum(y * y, 1)), rmin)
    v, g = solid_cs(y)
    M = np.asarray(M, F64)
    coef = np.where(IMAG, -M, M) * TWICE          # sum C(a') C(y) + sum S(a') S(y), times 2 for t > 0
    use = DEGREE <= order
    f = np.zeros(len(y))
    G = np.zeros((len(y), 3))
    for k in np.nonzero(use)[0]:
        s = DEGREE[k]
        den = rr ** (2 * s + 1)
        f += coef[k] * v[:, k] / den
        G += coef[k] * (g[:, k, :] / den[:, None] - (2 * s + 1) * (v[:, k] / (den * rr * rr))[:, None] * y)
    return f, G


def inverse_sum(x, atoms, rmin=0.0):
    """Eq 56 with Eq 59, c = 1: sum_j 1 / |x - a_j| and its gradient -sum (x - a_j) / |x - a_j|^3,
    |x - a_j| floored at rmin (gradient 0 below it). Returns (f (n,), grad (n, 3))."""
    x = np.asarray(x, F64).reshape(-1, 3)
    a = np.asarray(atoms, F64).reshape(-1, 3)
    if a.size == 0:
        return np.zeros(len(x)), np.zeros((len(x), 3))
    d = x[:, None, :] - a[None, :, :]
    rr = np.sqrt(np.sum(d * d, -1))
    near = rr < rmin
    r = np.where(near, rmin, rr)
    f = (1.0 / r).sum(1)
    w = np.where(near, 0.0, 1.0 / r ** 3)
    return f, -np.einsum("nk,nkd->nd", w, d)


# =========================================================================== the shader's lookup

def query_cells(p, cell, offset, radius):
    """The 8 corner cells of [p - r, p + r] as glsl/atom_lookup.glsl visits them (a
    repeated corner once), and the own cell B(p): (list of float32 B tuples, own B tuple)."""
    p = np.asarray(p, F32).reshape(3)
    r = F32(radius)
    lo = cells_float32(p - r, cell, offset)[0]
    hi = cells_float32(p + r, cell, offset)[0]
    own = tuple(cells_float32(p, cell, offset)[0].tolist())
    out = []
    for i in range(8):
        sel = ((i & 1), (i >> 1) & 1, (i >> 2) & 1)
        if any(sel[k] and lo[k] == hi[k] for k in range(3)):
            continue
        out.append(tuple(float(hi[k] if sel[k] else lo[k]) for k in range(3)))
    return out, own


@dataclass
class ApproxParams:
    """What the approximated constraint needs besides SurfaceParams."""
    mode: str = "ama"               # "exact", "ama", "multipole", "inverse_exact"
    order: int = 2                  # multipole order 0..2
    fallback: bool = True           # multipole: atoms where |x - o| <= rho
    fixed_atom: bool = False        # AMA: gradient of a fixed atom (N-AMA-2 alternative)
    ama_kernel: str = "centre"      # AMA: "centre" (3.8.4) or "lens" (the kernel averaged over the lens)
    min_distance: float = 0.0       # 1/r floored here; 0: 1e-3 h


def min_distance(params, ap):
    return ap.min_distance if ap.min_distance > 0 else 1e-3 * float(params.h)


def ama_cell(p, rec, cells, params, fixed_atom=False, kernel="centre"):
    """The AMA term of one neighbour cell at one particle: (F, grad, N_ia)."""
    p = np.asarray(p, F64)
    K = ref.get_kernel(params.kernel)
    h, c = float(params.h), float(params.c)
    g = np.asarray(rec.centre, F64)
    dv = g - p
    d = float(np.sqrt(dv @ dv))
    vol = F64(F32(F32(cells.cell_size) * F32(cells.cell_size)) * F32(cells.cell_size))
    u = dv / d if d > 0 else np.zeros(3)
    if kernel == "lens":
        I, dI = lens_integral(d, h, cells.sphere_radius, h, params.kernel)
        if I[0] <= 0.0 or rec.count == 0:
            return 0.0, np.zeros(3), 0.0
        return c * rec.count / vol * I[0], -u * c * rec.count / vol * dI[0], \
            rec.count * float(lens_volume(np.array([d]), h, cells.sphere_radius)[0]) / vol
    L = lens(np.array([d]), h, cells.sphere_radius)
    V, t = float(L["V"][0]), float(L["t"][0])
    if V <= 0.0 or rec.count == 0:
        return 0.0, np.zeros(3), 0.0
    N = rec.count * V / vol
    W = float(K.W(np.array(t), h))
    dW = float(K.dW(np.array(t), h))
    F = c * N * W
    if fixed_atom:
        grad = -c * N * dW * u          # grad W(p - l) with l = p + t u fixed
    else:
        dF = c * rec.count / vol * (float(L["dV"][0]) * W + V * dW * float(L["dt"][0]))
        grad = -u * dF
    return F, grad, N


def approx_terms(p, cells: Cells, params=ref.SurfaceParams(), ap: ApproxParams = ApproxParams()):
    """The terms of Eq 36 (as reference.constraint_terms) with the neighbour cells
    approximated as the shader does (own cell exact with the mode's kernel).

    Also returns per particle the lookups the shader makes: table texels, atom
    texels (pool entries read: velocity always, position when the key matches),
    record texels, fallback cells (multipole cells evaluated by their atoms), and
    for the error split F_own (the own cell's part)."""
    p = np.asarray(p, F64).reshape(-1, 3)
    p32 = p.astype(F32)
    K = ref.get_kernel(params.kernel)
    h, c = float(params.h), float(params.c)
    rmin = min_distance(params, ap)
    n = len(p)
    out = dict(F=np.zeros(n), Fx=np.zeros((n, 3)), Fq_qdot=np.zeros(n), P_env=np.zeros((n, 3)),
               count=np.zeros(n, np.int64), table=np.zeros(n, np.int64), atom_texels=np.zeros(n, np.int64),
               record_texels=np.zeros(n, np.int64), fallback=np.zeros(n, np.int64), F_own=np.zeros(n))
    A, Vv = cells.atoms.astype(F64), cells.velocities.astype(F64)
    inverse = ap.mode in ("multipole", "inverse_exact")
    approx = ap.mode in ("ama", "multipole")
    moment_texels = {0: 1, 1: 1, 2: 3}[int(ap.order)]

    def atoms_of_cell(bb):
        return cells.by_cell.get(bb, np.zeros(0, np.int64))

    for i in range(n):
        corners, own = query_cells(p32[i], cells.cell_size, cells.offset, cells.radius)
        F = 0.0
        G = np.zeros(3)
        fq = 0.0
        wv = np.zeros(3)
        w = 0.0
        cnt = 0

        def add(Fj, gj, vj):
            nonlocal F, G, fq, wv, w
            F += Fj
            G += gj
            fq -= gj @ vj
            gn = math.sqrt(gj @ gj)
            wv += gn * vj
            w += gn

        def exact_cell(bb):
            nonlocal cnt
            b32 = np.asarray(bb, F32)
            key = cell_keys_float32(b32)[0]
            bucket = int(hash_cells_float32(b32[None], cells.hash_size)[0])
            # texels: every entry of the bucket (velocity) + the matching ones (position)
            in_bucket = np.nonzero(cells.atom_buckets == bucket)[0]
            out["atom_texels"][i] += len(in_bucket)
            ix = in_bucket[cells.atom_keys[in_bucket] == key]
            out["atom_texels"][i] += len(ix)
            if not len(ix):
                return 0.0
            d = p[i] - A[ix]
            rr = np.sqrt(np.sum(d * d, 1))
            Fc = 0.0
            for j in range(len(ix)):
                if inverse:
                    r = max(rr[j], rmin)
                    Fj = c / r
                    gj = np.zeros(3) if rr[j] < rmin else -c * d[j] / r ** 3
                else:
                    if rr[j] >= h:
                        continue
                    Fj = c * float(K.W(np.array(rr[j]), h))
                    gj = c * K.grad(d[j][None], h)[0]
                add(Fj, gj, Vv[ix[j]])
                Fc += Fj
                cnt += 1
            return Fc

        for bb in corners:
            out["table"][i] += 1
            if not approx or bb == own:
                Fc = exact_cell(bb)
                if bb == own:
                    out["F_own"][i] = Fc
                continue
            b32 = np.asarray(bb, F32)
            key = float(cell_keys_float32(b32)[0])
            bucket = int(hash_cells_float32(b32[None], cells.hash_size)[0])
            ids = cells.by_bucket.get(bucket, [])
            rec = None
            if cells.merged:
                rec = cells.records[ids[0]] if ids else None
            else:
                for k in ids:
                    out["record_texels"][i] += 1          # k0: (centre, key)
                    if cells.records[k].key == key:
                        rec = cells.records[k]
                        break
            if rec is None:
                continue
            out["record_texels"][i] += 1                  # k1: (velocity, count)
            if ap.mode == "ama":
                Fj, gj, N = ama_cell(p[i], rec, cells, params, ap.fixed_atom, ap.ama_kernel)
                if N > 0.0:
                    add(Fj, gj, rec.velocity)
                    cnt += 1
                continue
            out["record_texels"][i] += 1                  # k2: (o, rho)
            y = p[i] - rec.o
            far = math.sqrt(y @ y) > rec.rho
            if far or not ap.fallback:
                out["record_texels"][i] += moment_texels
                f, g = expansion(p[i][None], rec.o, rec.moments, ap.order, rmin)
                add(c * f[0], c * g[0], rec.velocity)
                cnt += 1
            else:
                out["fallback"][i] += 1               # the cell's atoms through the atom pool
                exact_cell(bb)
        out["F"][i], out["Fx"][i], out["Fq_qdot"][i] = F, G, fq
        out["P_env"][i] = wv / w if w > 0 else 0.0
        out["count"][i] = cnt
    return out


def step_from_terms(p, P_rep, t, params=ref.SurfaceParams()):
    """Eq 36 from given terms: the same rules as reference.constraint_step."""
    p = np.asarray(p, F64).reshape(-1, 3)
    P = (t["P_env"] if params.use_env else 0.0) + np.asarray(P_rep, F64)
    F, Fx, Fq = t["F"], t["Fx"], t["Fq_qdot"]
    gg = np.einsum("nd,nd->n", Fx, Fx)
    lost = t["count"] == 0
    degen = ~lost & (gg < params.grad_eps ** 2)
    ok = ~lost & ~degen
    lam = np.zeros(len(p))
    num = np.einsum("nd,nd->n", Fx, P) + Fq + float(params.phi) * (F - float(params.T))
    lam[ok] = num[ok] / gg[ok]
    corr = lam[:, None] * Fx
    step = np.sqrt(np.einsum("nd,nd->n", corr, corr)) * params.dt
    clip = ok & (step > params.max_step)
    sc = np.ones(len(p))
    sc[clip] = params.max_step / step[clip]
    corr *= sc[:, None]
    v = P - corr
    v[lost] = 0.0
    status = np.zeros(len(p), np.int8)
    status[lost], status[degen], status[clip] = 1, 2, 3
    return p + v * params.dt, v, status


# =========================================================================== exact references

def exact_poly6(p, cells: Cells, params=ref.SurfaceParams()):
    """F and F^x of Eq 43 over every atom (method B reads all atoms within h): the
    exact function the AMA rows are compared with."""
    return ref.field(p, cells.atoms.astype(F64), params.h, params.c, params.kernel)


def exact_inverse(p, cells: Cells, params=ref.SurfaceParams(), rmin=None):
    """c sum 1/|x - a| over the atoms of the particle's 8 corner cells (the same cells
    the shader reads, collision-filtered; 1/|x - a| floored at rmin, default 1e-3 h):
    the exact function with the multipole's kernel, summed directly. Returns
    (F, grad, F_own)."""
    ap = ApproxParams(mode="inverse_exact", min_distance=0.0 if rmin is None else float(rmin))
    r = approx_field(p, cells, params, ap)
    return r["F"], r["Fx"], r["F_own"]


# =========================================================================== vectorised field

_CODE_BIAS = 1 << 20


def _codes(b):
    """An int64 code per cell (B components within +-2^20)."""
    b = np.asarray(b, F64).astype(np.int64) + _CODE_BIAS
    return (b[..., 0] << 42) | (b[..., 1] << 21) | b[..., 2]


def _expand(keys_sorted, order, want):
    """For each code in `want` (k,), the positions in `order` of the items with that
    code: (row index into want (K,), item index (K,))."""
    lo = np.searchsorted(keys_sorted, want, "left")
    hi = np.searchsorted(keys_sorted, want, "right")
    cnt = hi - lo
    rows = np.repeat(np.arange(len(want)), cnt)
    first = np.repeat(lo, cnt)
    within = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return rows, order[first + within]


def _expansion_pairs(y, M, order, rmin):
    """The truncated expansion per pair: y (k, 3) = x - o, M (k, 9). (f (k,), grad (k, 3))."""
    rr = np.maximum(np.sqrt(np.sum(y * y, 1)), rmin)
    v, g = solid_cs(y)
    coef = np.where(IMAG, -M, M) * TWICE
    f = np.zeros(len(y))
    G = np.zeros((len(y), 3))
    for k in range(9):
        s = DEGREE[k]
        if s > order:
            continue
        den = rr ** (2 * s + 1)
        f += coef[:, k] * v[:, k] / den
        G += coef[:, k, None] * (g[:, k, :] / den[:, None]
                                 - (2 * s + 1) * (v[:, k] / (den * rr * rr))[:, None] * y)
    return f, G


def approx_field(p, cells: Cells, params=ref.SurfaceParams(), ap: ApproxParams = ApproxParams()):
    """F and F^x of the approximated function at many points, vectorised (the same
    rules as approx_terms, without the velocity terms and lookup counts). Returns a
    dict: F, Fx, F_own (the own cell's part), count (atoms and approximated cells
    contributing), fallback (multipole cells read atom by atom)."""
    p = np.asarray(p, F64).reshape(-1, 3)
    p32 = p.astype(F32)
    n = len(p)
    K = ref.get_kernel(params.kernel)
    h, c = float(params.h), float(params.c)
    rmin = min_distance(params, ap)
    inverse = ap.mode in ("multipole", "inverse_exact")
    approx = ap.mode in ("ama", "multipole")
    r32 = F32(cells.radius)
    lo = cells_float32(p32 - r32, cells.cell_size, cells.offset)
    hi = cells_float32(p32 + r32, cells.cell_size, cells.offset)
    own = cells_float32(p32, cells.cell_size, cells.offset)
    own_code = _codes(own)
    A = cells.atoms.astype(F64)
    acode = _codes(cells.atom_cells)
    aorder = np.argsort(acode, kind="stable")
    asorted = acode[aorder]
    out = dict(F=np.zeros(n), Fx=np.zeros((n, 3)), F_own=np.zeros(n), count=np.zeros(n, np.int64),
               fallback=np.zeros(n, np.int64))
    exact_rows, exact_cells, exact_own = [], [], []
    appr_rows, appr_cells = [], []
    for i in range(8):
        sel = np.array([(i & 1), (i >> 1) & 1, (i >> 2) & 1], bool)
        cc = np.where(sel, hi, lo)
        valid = ~np.any(sel & (lo == hi), axis=1)
        code = _codes(cc)
        is_own = code == own_code
        ex = valid & (is_own | (not approx))
        exact_rows.append(np.nonzero(ex)[0])
        exact_cells.append(cc[ex])
        exact_own.append(is_own[ex])
        ax = valid & ~is_own & approx
        appr_rows.append(np.nonzero(ax)[0])
        appr_cells.append(cc[ax])

    def add_exact(rows, cc, is_own):
        r_, a_ = _expand(asorted, aorder, _codes(cc))
        i_ = rows[r_]
        d = p[i_] - A[a_]
        rr = np.sqrt(np.sum(d * d, 1))
        if inverse:
            rf = np.maximum(rr, rmin)
            f = c / rf
            g = np.where((rr < rmin)[:, None], 0.0, -c * d / (rf ** 3)[:, None])
            use = np.ones(len(rr), bool)
        else:
            use = rr < h
            f = np.where(use, c * K.W(rr, h), 0.0)
            g = c * K.grad(d, h) * use[:, None]
        np.add.at(out["F"], i_, f)
        np.add.at(out["Fx"], i_, g)
        np.add.at(out["count"], i_, use.astype(np.int64))
        if is_own is not None:
            o = is_own[r_]
            np.add.at(out["F_own"], i_[o], f[o])

    for rows, cc, io in zip(exact_rows, exact_cells, exact_own):
        if len(rows):
            add_exact(rows, cc, io)
    if not approx:
        return out
    # the record of each approximated (particle, cell)
    recs = cells.records
    if cells.merged:
        rec_of = {r.bucket: k for k, r in enumerate(recs)}
    else:
        rec_of = {_codes(np.asarray(r.cell, F32)).item(): k for k, r in enumerate(recs)}
    cen = np.array([r.centre for r in recs]).reshape(-1, 3)
    oo = np.array([r.o for r in recs]).reshape(-1, 3)
    rho = np.array([r.rho for r in recs])
    cnt = np.array([r.count for r in recs], F64)
    MM = np.array([r.moments for r in recs]).reshape(-1, 9)
    vol = F64(F32(F32(cells.cell_size) * F32(cells.cell_size)) * F32(cells.cell_size))
    for rows, cc in zip(appr_rows, appr_cells):
        if not len(rows):
            continue
        if cells.merged:
            keys = hash_cells_float32(cc, cells.hash_size).astype(np.int64).tolist()
        else:
            keys = _codes(cc).tolist()
        k = np.array([rec_of.get(x, -1) for x in keys])
        have = k >= 0
        rows, cc, k = rows[have], cc[have], k[have]
        if not len(rows):
            continue
        if ap.mode == "ama":
            dv = cen[k] - p[rows]
            d = np.sqrt(np.sum(dv * dv, 1))
            u = np.where((d > 0)[:, None], dv / np.where(d > 0, d, 1.0)[:, None], 0.0)
            if ap.ama_kernel == "lens":
                I, dI = lens_integral(d, h, cells.sphere_radius, h, params.kernel)
                F = c * cnt[k] / vol * I
                G = -u * (c * cnt[k] / vol * dI)[:, None]
                use = I > 0
            else:
                L = lens(d, h, cells.sphere_radius)
                N = cnt[k] * L["V"] / vol
                W, dW = K.W(L["t"], h), K.dW(L["t"], h)
                F = c * N * W
                if ap.fixed_atom:
                    G = -u * (c * N * dW)[:, None]
                else:
                    G = -u * (c * cnt[k] / vol * (L["dV"] * W + L["V"] * dW * L["dt"]))[:, None]
                use = L["V"] > 0
            np.add.at(out["F"], rows, np.where(use, F, 0.0))
            np.add.at(out["Fx"], rows, G * use[:, None])
            np.add.at(out["count"], rows, use.astype(np.int64))
            continue
        y = p[rows] - oo[k]
        far = np.sqrt(np.sum(y * y, 1)) > rho[k]
        ex = ~far & ap.fallback
        if ex.any():
            np.add.at(out["fallback"], rows[ex], 1)
            add_exact(rows[ex], cc[ex], None)
        e = ~ex
        f, g = _expansion_pairs(y[e], MM[k[e]], ap.order, rmin)
        np.add.at(out["F"], rows[e], c * f)
        np.add.at(out["Fx"], rows[e], c * g)
        np.add.at(out["count"], rows[e], 1)
    return out


# =========================================================================== measures

def local_density(points, atoms, radius):
    """Atoms within `radius` of each point (float64 k-d tree)."""
    tree = cKDTree(np.asarray(atoms, F64))
    return np.array([len(x) for x in tree.query_ball_point(np.asarray(points, F64), float(radius))])


def density_classes(counts):
    """'sparse', 'medium', 'dense' by the tertiles of the counts; returns (labels, edges)."""
    counts = np.asarray(counts, F64)
    q1, q2 = np.quantile(counts, [1 / 3, 2 / 3])
    lab = np.where(counts <= q1, "sparse", np.where(counts <= q2, "medium", "dense"))
    return lab, (float(q1), float(q2))


def rel_errors(F, G, F_ref, G_ref, floor=1e-3, F_floor=0.0):
    """Per point |F - F_ref| / max(|F_ref|, F_floor) and |G - G_ref| / |G_ref|; the
    gradient error is NaN where |G_ref| is below `floor` times its median (a relative
    error of a vanishing gradient means nothing). F_floor = T measures F below the
    threshold in units of T (far outside the fluid F_ref -> 0)."""
    F, G, F_ref, G_ref = (np.asarray(a, F64) for a in (F, G, F_ref, G_ref))
    with np.errstate(divide="ignore", invalid="ignore"):
        eF = np.abs(F - F_ref) / np.maximum(np.abs(F_ref), F_floor)
        gn = np.linalg.norm(G_ref, axis=1)
        eG = np.linalg.norm(G - G_ref, axis=1) / gn
    eF[~np.isfinite(eF)] = np.nan
    eG[~(gn > floor * np.median(gn))] = np.nan
    return eF, eG


def summarise(x):
    x = np.asarray(x, F64)
    x = x[np.isfinite(x)]
    if not x.size:
        return dict(mean=float("nan"), p99=float("nan"), n=0)
    return dict(mean=float(x.mean()), p99=float(np.quantile(x, 0.99)), n=int(x.size))


# =========================================================================== lens-averaged kernel

GAUSS5_X, GAUSS5_W = np.polynomial.legendre.leggauss(5)


def lens_integral(d, r, R, h, kernel="poly6"):
    """I(d) = integral over the lens (particle ball radius r, cell sphere R at distance d)
    of W(|a - p|, h) da, and dI/dd. The sphere of radius rho around p lies inside the
    cell sphere for rho <= R - d (area 4 pi rho^2) and cuts it for |d - R| < rho < d + R
    (area pi rho (R^2 - (rho - d)^2) / d), so I is two 1D integrals of polynomials
    (poly6: degree <= 9, spiky: <= 6), exact with 5-point Gauss-Legendre. The boundary
    terms of dI/dd cancel (the area is continuous, and vanishes or meets W(h) = 0 at
    the other limits). Returns (I, dI) float64 arrays."""
    K = ref.get_kernel(kernel)
    d = np.atleast_1d(np.asarray(d, F64))[:, None]
    b = np.minimum(r, np.maximum(R - d, 0.0))
    x = 0.5 * b * (GAUSS5_X + 1)
    I = np.sum(0.5 * b * GAUSS5_W * K.W(x, h) * 4 * math.pi * x * x, 1)
    lo, hi = np.abs(d - R), np.minimum(r, d + R)
    ok = (hi > lo) & (d > 0)
    span = np.where(ok, hi - lo, 0.0)
    dd = np.where(d > 0, d, 1.0)
    x = lo + 0.5 * span * (GAUSS5_X + 1)
    w = 0.5 * span * GAUSS5_W * K.W(x, h)
    q = (R - x + dd) * (R + x - dd)
    I = I + np.sum(w * math.pi * x * q / dd, 1)
    dI = np.sum(w * math.pi * x * (2 * (x - dd) / dd - q / (dd * dd)), 1)
    return I, dI
