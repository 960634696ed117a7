"""Droplets and thin sheets of SPH data: sparse atoms counted more than
once in F (DEVIATIONS N-DROPLET).

At a simulation's scale the threshold T of Eq 24 is the slab rule's (N-SCALE-T,
2.593 at h = 4 r): above 1, the peak F of a lone atom (c = 1 / W(0, h)),
and above the F of a pair, a filament, or a sheet one atom thick whose
square spacing exceeds 2.2 r (3.19 at 2 r). splashsurf's colour field
phi(x) = sum_j (m / rho_j) W(x - x_j) divides each particle by its own
density estimate, so a lone particle peaks at phi = 1 > 0.6 and a thin
sheet keeps a surface; ours has none there. The rule gives a sparse atom
the weight splashsurf's normalisation gives it, in our units, up to the
weight of a lone atom:

    F_j = c sum_k W(x_j - x_k, h)            the atom's own F (Eq 43 at the atom, itself included)
    w_j = max(1, alpha / F_j)                alpha: the rule's parameter
    k_j = round(w_j)                         the atom enters the hash k_j times

The anchor of alpha is lone_weight(): the weight that makes a lone atom's
surface of ours, alpha W(rho) / W(0) = T, the sphere where a lone
particle's splashsurf colour field falls to its iso value 0.6 (cubic
spline of support 2 x smoothing length = 4 r: rho = 1.244 r); alpha =
T W(0) / W(rho) = 3.52 at the default sizes (tested against a float64
root finding and against pysplashsurf's mesh of one particle). Atom-file
scenes use alpha = 1.1 x that = 3.87 (sequence.DROPLET_PER_LONE, from the
droplet sweep of docs/SPH_SPEED.md). On a resting lattice of spacing 2 r
every atom keeps k_j = 1: inside F_j = 5.2, on a flat top 4.2, on an
edge 3.3, at a corner 2.65 (alpha / F_j = 1.46 < 1.5), so the slab rule's
surface (N-SCALE-T) does not move. A lone atom counts 4 times (F = T at
1.47 r), an atom of a sparse sheet or filament twice. The weight is an integer
because the GPU's F (glsl/constraint.frag) sums the atoms the hash returns
and has no per-atom weight: an atom counted k times is an atom of weight k,
there and on the CPU side (sizes, count, seeds).

    x2, v2, k = with_droplets(x, v, h, alpha)    # atoms repeated k_j times
"""
import math

import numpy as np
from scipy.spatial import cKDTree

from . import sph_scale
from .atoms import Atoms, max_dt

__all__ = ["lone_weight", "splashsurf_lone_radius", "own_field", "multiplicity", "with_droplets"]


def splashsurf_lone_radius(smoothing=sph_scale.SPLASHSURF_SMOOTHING, iso=sph_scale.SPLASHSURF_ISO):
    """The radius (units of r) where a lone particle's splashsurf colour
    field falls to `iso`: m / rho_j = 1 / W(0) for a lone particle, so
    phi(rho) = W(rho) / W(0) of the cubic spline of support H = 2 x
    smoothing; W(q) / W(0) = 1 - 1.5 q^2 + 0.75 q^3 for q = 2 rho / H < 1."""
    if not 0.25 < iso < 1.0:
        raise ValueError(f"iso = {iso!r}: the lone-particle root is taken in q < 1 (iso in (0.25, 1))")
    roots = np.roots([0.75, -1.5, 0.0, 1.0 - float(iso)])
    q = min(x.real for x in roots if abs(x.imag) < 1e-9 and 0.0 < x.real < 1.0)
    return q * float(smoothing)          # rho = q H / 2 = q x smoothing


def lone_weight(surface_radius=sph_scale.SURFACE_RADIUS, threshold=None, kernel="poly6"):
    """alpha: the weight that makes a lone atom's F = T surface the sphere
    of splashsurf's lone droplet (splashsurf_lone_radius); surface_radius
    in units of r, threshold default the slab rule's."""
    T = sph_scale.slab_threshold(surface_radius, kernel) if threshold is None else float(threshold)
    rho = splashsurf_lone_radius()
    if rho >= surface_radius:
        raise ValueError(f"surface radius = {surface_radius:g} r: no larger than splashsurf's lone droplet "
                         f"({rho:.3f} r)")
    w = float(sph_scale.surface_kernel(rho * rho, float(surface_radius), kernel))
    return T / w


def own_field(x, h, kernel="poly6"):
    """F_j = c sum_k W(x_j - x_k, h) (Eq 43 at each atom, itself included,
    c = 1 / W(0, h)), from Eq 14's density of csrc/atoms.c (its grid
    search, poly6 of radius h, unit mass: rho_j = F_j W(0, h)); float64.
    spiky: a float64 KD-tree sum (no C path)."""
    x = np.ascontiguousarray(x, np.float32).reshape(-1, 3)
    if len(x) == 0:
        return np.zeros(0)
    h = float(h)
    if kernel == "poly6":
        fields = dict(kernel_radius=h, mass=1.0, rest_density=1.0)
        with Atoms(x, effects=set(), dt=max_dt(len(x), set(), **fields), **fields) as a:
            return a.densities.astype(np.float64) * (64.0 * math.pi * h ** 3 / 315.0)   # / W_poly6(0, h), Eq 19
    x = x.astype(np.float64)
    tree = cKDTree(x)
    pairs = tree.query_pairs(h, output_type="ndarray")
    w = sph_scale.surface_kernel(((x[pairs[:, 0]] - x[pairs[:, 1]]) ** 2).sum(axis=1), h, kernel)
    return 1.0 + np.bincount(pairs[:, 0], w, len(x)) + np.bincount(pairs[:, 1], w, len(x))


def multiplicity(x, h, alpha, kernel="poly6"):
    """k_j = round(max(1, alpha / F_j)) per atom (int64); all ones when
    alpha <= 1."""
    x = np.asarray(x, np.float64).reshape(-1, 3)
    if not (alpha > 1.0) or len(x) == 0:
        return np.ones(len(x), np.int64)
    F = own_field(x, h, kernel)
    return np.maximum(1, np.rint(alpha / np.maximum(F, 1e-12))).astype(np.int64)


def with_droplets(positions, velocities, h, alpha, kernel="poly6"):
    """The atoms the field is made of: each atom followed by its k_j - 1
    copies at the end (the file's atoms keep their indices 0..N-1).
    Returns (positions, velocities, k) in the input dtype; unchanged arrays
    when every k_j is 1."""
    x = np.asarray(positions)
    k = multiplicity(x, float(h), float(alpha), kernel)
    extra = np.repeat(np.arange(len(x)), k - 1)
    if len(extra) == 0:
        return positions, velocities, k
    v = None if velocities is None else np.concatenate([velocities, np.asarray(velocities)[extra]])
    return np.concatenate([x, x[extra]]), v, k

