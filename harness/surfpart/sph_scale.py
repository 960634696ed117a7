"""A simulation's own scale: the sizes the method needs, derived
from one number, the SPH particle radius r (splashsurf's
--particle-radius), each a documented multiple of r.

    d = derived(r=0.025)   # {"kernel_radius": 0.1, "surface_radius": 0.1, ...}

| size | rule | why |
| --- | --- | --- |
| lattice spacing d | 2 r | a particle is a cube of fluid of edge 2 r (splashsurf's particle volume (2 r)^3) |
| SPH kernel radius h | 4 r = 2 d | splashsurf's compact support at its recommended smoothing length 2 r; about 33 neighbours on the lattice |
| SPH mass | rho0 (2 r)^3 | the cube particle at rest density |
| surface radius h (Eq 43) | 4 r | the same support as splashsurf's kernel |
| threshold T (Eq 24) | slab_threshold(h / r) = 2.593 at 4 r, poly6 | on a flat slab of the lattice our iso-surface lies where splashsurf's does (iso value 0.6, smoothing length 2 r): see below |
| hash cell size | h / 2 (A), 3 h / 4 (A_culled), 2 h (B) | A: the thesis' ratio, cell 1.5 for h = 3 (3.7.2); A_culled: the least per frame at this scale (bench hash_scale: 2.4 x fewer elements than A at h / 2, 1.5 x fewer atoms per lookup); B needs 2 h (8 corner queries) |
| max step per constraint step | h / 6 | the thesis' ratio 0.5 / 3 |

The threshold (DEVIATIONS N-SCALE-T): splashsurf's surface is the level 0.6
of its colour field phi(x) = sum_j (m / rho_j) W(x - x_j) with the cubic
spline of support 2 * smoothing length = 4 r, rho_j = m sum_k W(x_j - x_k)
(splashsurf_lib, density_map.rs and kernel.rs); ours is F(x) = c sum_j
W(x - x_j, h) = T with c = 1 / W(0, h), no density normalisation. On the
top of a half-infinite simple cubic lattice of spacing 2 r, both iso
heights vary a little over the lattice cell; T is chosen so that our mean
iso height over the cell equals splashsurf's (0.970 r above the top layer
at 4 r). Tested against pysplashsurf's own mesh of a slab and against the
GPU's particles on it (tests/lib/test_scale.py). T > 1 leaves lone atoms
and thin sheets without a surface; for atom files surfpart.droplets counts
those atoms more than once (N-DROPLET).
"""
import functools
import math

import numpy as np

SPACING = 2.0            # d / r
KERNEL_RADIUS = 4.0      # SPH h / r
SURFACE_RADIUS = 4.0     # Eq 43's h / r
CELL_A = 0.5             # cell / h, method A
CELL_A_CULLED = 0.75     # cell / h, method A_culled (bench hash_scale, docs/SPH_SPEED.md)
CELL_B = 2.0             # cell / h, method B
MAX_STEP = 1.0 / 6.0     # max step / h
SPLASHSURF_ISO = 0.6     # splashsurf's default iso value of its colour field
SPLASHSURF_SMOOTHING = 2.0   # splashsurf's recommended smoothing length / r (support twice that)

__all__ = ["derived", "slab_threshold", "compute_slab_threshold", "slab_heights", "cubic_spline", "SPACING", "KERNEL_RADIUS",
           "SURFACE_RADIUS"]


def cubic_spline(dist, support):
    """splashsurf's cubic spline kernel (splashsurf_lib kernel.rs): sigma =
    8 / H^3, q = 2 |x| / H, support H."""
    q = 2.0 * np.asarray(dist, np.float64) / support
    f = np.where(q < 1.0, 1.5 / math.pi * (2.0 / 3.0 - q * q + 0.5 * q ** 3),
                 np.where(q < 2.0, 0.25 / math.pi * np.clip(2.0 - q, 0.0, None) ** 3, 0.0))
    return 8.0 / support ** 3 * f


def surface_kernel(dist2, h, kernel="poly6"):
    """Our Eq 43 kernel over c = 1 / W(0, h): W(d, h) / W(0, h)."""
    dist2 = np.asarray(dist2, np.float64)
    if kernel == "spiky":
        return np.clip(1.0 - np.sqrt(dist2) / h, 0.0, None) ** 3
    return np.clip(1.0 - dist2 / (h * h), 0.0, None) ** 3


def _lattice(reach, layers):
    """A (2 L + 1)^2 x layers block of the unit lattice (spacing 1), top layer at z = 0."""
    L = int(math.ceil(reach)) + 1
    ij = np.arange(-L, L + 1, dtype=np.float64)
    g = np.stack(np.meshgrid(ij, ij, -np.arange(layers, dtype=np.float64), indexing="ij"), -1)
    return g.reshape(-1, 3)


def _crossing(values, zs, level):
    """Per row, the first z where values fall below level (linear between samples)."""
    below = values < level
    k = np.argmax(below, axis=1)
    if not below[np.arange(len(k)), k].all():
        raise ValueError("the iso level is not crossed on the sampled range")
    k = np.maximum(k, 1)
    i = np.arange(len(k))
    v0, v1 = values[i, k - 1], values[i, k]
    t = (v0 - level) / (v0 - v1)
    return zs[k - 1] + t * (zs[k] - zs[k - 1])


def _offsets(n=4):
    # a quarter of the lattice cell suffices: the slab is symmetric in x and y
    u = (np.arange(n) + 0.5) / n * 0.5
    return np.stack(np.meshgrid(u, u, indexing="ij"), -1).reshape(-1, 2)


def _field_on_lines(kernel_fn, reach, layers, zs, weights=None):
    """sum_j w_j K(x - x_j) on vertical lines over the quarter cell: (lines, len(zs))."""
    lat = _lattice(reach, layers)
    w = np.ones(len(lat)) if weights is None else weights(lat)
    off = _offsets()
    out = np.empty((len(off), len(zs)))
    for i, (u, v) in enumerate(off):
        p = np.stack([np.full_like(zs, u), np.full_like(zs, v), zs], 1)
        d2 = ((p[:, None, :] - lat[None, :, :]) ** 2).sum(-1)
        out[i] = (kernel_fn(d2) * w[None, :]).sum(1)
    return out


@functools.lru_cache(maxsize=32)
def slab_heights(surface_radius=SURFACE_RADIUS, kernel="poly6", threshold=None):
    """Mean iso heights above the top layer of a half-infinite lattice of
    spacing 2 r, in units of r: (splashsurf's at iso 0.6 and smoothing length
    2 r, ours at `threshold`, or None). Lengths in units of r."""
    d = SPACING
    H = 2.0 * SPLASHSURF_SMOOTHING                      # the cubic spline's support, in r
    zs = np.linspace(0.0, H, 401)
    layers = int(math.ceil(2 * H / d)) + 2
    deep = _lattice(H / d, 3 * layers)
    # splashsurf's particle volumes m / rho_j, per layer (laterally infinite)
    vol = []
    for k in range(layers):
        p = np.array([0.0, 0.0, -float(k)])
        vol.append(1.0 / cubic_spline(np.linalg.norm(deep - p, axis=1) * d, H).sum())
    vol = np.array(vol)
    phi = _field_on_lines(lambda d2: cubic_spline(np.sqrt(d2) * d, H), H / d, layers, zs / d,
                          weights=lambda lat: vol[np.round(-lat[:, 2]).astype(int)])
    z_ss = float(_crossing(phi, zs, SPLASHSURF_ISO).mean())
    if threshold is None:
        return z_ss, None
    return z_ss, float(_crossing(_ours(surface_radius, kernel, zs), zs, threshold).mean())


@functools.lru_cache(maxsize=32)
def _ours_cached(surface_radius, kernel, n):
    zs = np.linspace(0.0, surface_radius, n)
    layers = int(math.ceil(surface_radius / SPACING)) + 2
    return zs, _field_on_lines(lambda d2: surface_kernel(d2 * SPACING ** 2, surface_radius, kernel),
                               surface_radius / SPACING, layers, zs / SPACING)


def _ours(surface_radius, kernel, zs):
    z, f = _ours_cached(float(surface_radius), kernel, len(zs))
    return np.array([np.interp(zs, z, row) for row in f])


# slab_threshold of the default sizes, as compute_slab_threshold finds it (about
# 3 s of NumPy a process otherwise; tests/lib/test_scale.py recomputes it)
KNOWN_THRESHOLDS = {(4.0, "poly6"): 2.5930005908387246}


def slab_threshold(surface_radius=SURFACE_RADIUS, kernel="poly6"):
    """T (with c = 1 / W(0, h)) whose iso-surface lies, on average over the
    lattice cell, where splashsurf's does on the slab; surface_radius in
    units of r, kernel "poly6" or "spiky" (KNOWN_THRESHOLDS, else
    compute_slab_threshold)."""
    known = KNOWN_THRESHOLDS.get((float(surface_radius), kernel))
    return known if known is not None else compute_slab_threshold(surface_radius, kernel)


@functools.lru_cache(maxsize=32)
def compute_slab_threshold(surface_radius=SURFACE_RADIUS, kernel="poly6"):
    """slab_threshold by bisection on the slab's mean iso heights."""
    if not (SPACING / 2 < surface_radius <= 64.0):
        raise ValueError(f"surface radius = {surface_radius:g} r: must be in (1, 64] r for the slab rule")
    z_ss, _ = slab_heights()
    zs, f = _ours_cached(float(surface_radius), kernel, 401)
    if z_ss >= zs[-1]:
        raise ValueError(f"surface radius = {surface_radius:g} r does not reach splashsurf's surface "
                         f"({z_ss:.3f} r above the top atoms)")
    lo, hi = 1e-9, float(f[:, 0].min())
    for _ in range(80):                                  # our mean height falls as T grows
        t = 0.5 * (lo + hi)
        if _crossing(f, zs, t).mean() > z_ss:
            lo = t
        else:
            hi = t
    return 0.5 * (lo + hi)


def derived(r, surface_radius=None, kernel="poly6", method="A", rest_density=None):
    """The sizes the particle radius r gives (the table in the module's
    docstring); surface_radius: a hand-set Eq 43 radius (world units) that
    the threshold, cell and step follow instead of 4 r."""
    if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        raise ValueError(f"particle radius = {r!r}: must be a finite number > 0")
    h = SURFACE_RADIUS * r if surface_radius is None else float(surface_radius)
    out = {
        "spacing": SPACING * r,
        "kernel_radius": KERNEL_RADIUS * r,
        "surface_radius": h,
        "threshold": slab_threshold(round(h / r, 9), kernel),
        "cell_size": {"B": CELL_B, "A_culled": CELL_A_CULLED}.get(method, CELL_A) * h,
        "max_step": MAX_STEP * h,
    }
    if rest_density is not None:
        out["mass"] = rest_density * (SPACING * r) ** 3
    return out
