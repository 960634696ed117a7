"""Float64 NumPy reference of the surface-particle method (van Kooten 2006).

This module is what the GPU shaders are tested against, so it is written to be
independent of them: every sum runs over *all* atoms (or particles) that lie
within the kernel radius, found exactly (brute force, or a float64 k-d tree
over the atoms, which returns the same set), never through the spatial hash of
3.6.2-3.6.3 and never through the image-space search of 3.6.4.

Contents, with the thesis equations they implement:

* Smoothing kernels (2.3.1, 2.3.3): W_poly6 (Eq 19), W_spiky (Example 1),
  W_potential (Eq 20, the same function as W_spiky) and W_viscosity (Eq 21);
  value, dW/dr, Laplacian, and the gradient vector with grad W(0) = 0 (2.3.1).
  ``KERNELS`` maps names to ``Kernel`` objects; ``Kernel.id`` is the integer
  the C/GLSL side selects a kernel by (poly6 = 0, spiky = 1).
* The implicit function F (Eq 43) and its gradient F^x: ``field``.
* One constraint step (Eq 36 with ERRATA: phi (F - T); Eq 37 over atom
  velocities with the weights of Eq 38; F^q from Eq 50-51; a degenerate
  gradient case and a step bound): ``constraint_step``, ``constraint_terms``,
  ``residual``; defaults in ``SurfaceParams``.
* Particle repulsion and density (Eq 45-46, spiky kernel, self term in sigma):
  ``repulsion_density``, ``repulsion_density_pairs``, ``true_pairs``.
* Eq 47 (integrated repulsion velocity, optional damping), the tangential
  projection (ERRATA gap on Eq 47) and Eq 48 (dispersion test):
  ``repulsion_velocity_step``, ``tangential``, ``dispersion_moves``.

Everything is float64. Inputs are converted with ``np.asarray(..., float64)``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "Kernel", "KERNELS", "KERNELS_BY_ID", "get_kernel",
    "W_poly6", "dW_poly6", "lap_W_poly6", "grad_W_poly6",
    "W_spiky", "dW_spiky", "grad_W_spiky",
    "W_potential", "dW_potential", "grad_W_potential",
    "W_viscosity", "dW_viscosity", "lap_W_viscosity", "grad_W_viscosity",
    "grad_W",
    "SurfaceParams", "default_c", "grad_threshold",
    "STATUS_OK", "STATUS_LOST", "STATUS_DEGENERATE", "STATUS_CLIPPED",
    "field", "constraint_terms", "constraint_step", "residual",
    "repulsion_density", "repulsion_density_pairs", "true_pairs", "accumulation_bound", "FP16_UNIT",
    "repulsion_velocity_step", "tangential", "dispersion_moves",
]

F64 = np.float64


def _f64(a):
    return np.asarray(a, dtype=F64)


# =========================================================================== kernels
#
# Every kernel is a function of the distance r = |r| >= 0 and the radius h, is 0
# for r >= h (Eq 9; all four kernels and their first derivatives are already 0
# at r = h, so r < h and r <= h give the same values), and integrates to 1 over
# its support (Eq 10).


def W_poly6(r, h):
    """Eq 19: W_poly6(r, h) = 315 / (64 pi h^9) (h^2 - r^2)^3 for r < h, else 0."""
    r = _f64(r)
    h = float(h)
    q = h * h - r * r
    return np.where(r < h, (315.0 / (64.0 * math.pi * h ** 9)) * q * q * q, 0.0)


def dW_poly6(r, h):
    """dW/dr of Eq 19: -945 / (32 pi h^9) r (h^2 - r^2)^2 for r < h, else 0."""
    r = _f64(r)
    h = float(h)
    q = h * h - r * r
    return np.where(r < h, (-945.0 / (32.0 * math.pi * h ** 9)) * r * q * q, 0.0)


def lap_W_poly6(r, h):
    """Laplacian of Eq 19 (W'' + 2 W'/r): -945 / (32 pi h^9) (h^2 - r^2)(3 h^2 - 7 r^2)."""
    r = _f64(r)
    h = float(h)
    q = h * h - r * r
    return np.where(r < h, (-945.0 / (32.0 * math.pi * h ** 9)) * q * (3.0 * h * h - 7.0 * r * r),
                    0.0)


def W_spiky(r, h):
    """Example 1: W_spiky(r, h) = 15 / (pi h^6) (h - r)^3 for r < h, else 0.

    W_spiky(0, h) = 15 / (pi h^3) is finite, and dW/dr(0) = -45 / (pi h^4) does
    not vanish: the two properties Eq 46 and Eq 48 need."""
    r = _f64(r)
    h = float(h)
    q = h - r
    return np.where(r < h, (15.0 / (math.pi * h ** 6)) * q * q * q, 0.0)


def dW_spiky(r, h):
    """dW/dr of Example 1: -45 / (pi h^6) (h - r)^2 for r < h, else 0."""
    r = _f64(r)
    h = float(h)
    q = h - r
    return np.where(r < h, (-45.0 / (math.pi * h ** 6)) * q * q, 0.0)


def W_potential(r, h):
    """Eq 20: W_potential(r, h) = 15 / (pi h^3) (1 - r/h)^3 for r < h, else 0.

    Algebraically identical to W_spiky (Example 1): 15/(pi h^3)(1 - r/h)^3 =
    15/(pi h^6)(h - r)^3. Written here in the Eq 20 form."""
    r = _f64(r)
    h = float(h)
    q = 1.0 - r / h
    return np.where(r < h, (15.0 / (math.pi * h ** 3)) * q * q * q, 0.0)


def dW_potential(r, h):
    """dW/dr of Eq 20: -45 / (pi h^4) (1 - r/h)^2 for r < h, else 0."""
    r = _f64(r)
    h = float(h)
    q = 1.0 - r / h
    return np.where(r < h, (-45.0 / (math.pi * h ** 4)) * q * q, 0.0)


def W_viscosity(r, h):
    """Eq 21: 15 / (2 pi h^3) (-r^3 / (2 h^3) + r^2 / h^2 + h / (2 r) - 1) for r < h, else 0.

    Diverges like h/(2r) at r = 0 (returns +inf there); integrable in 3D."""
    r = _f64(r)
    h = float(h)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = (15.0 / (2.0 * math.pi * h ** 3)) * (
            -(r ** 3) / (2.0 * h ** 3) + (r * r) / (h * h) + h / (2.0 * r) - 1.0)
    return np.where(r < h, v, 0.0)


def dW_viscosity(r, h):
    """dW/dr of Eq 21: 15 / (2 pi h^3) (-3 r^2 / (2 h^3) + 2 r / h^2 - h / (2 r^2)).

    -inf at r = 0."""
    r = _f64(r)
    h = float(h)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = (15.0 / (2.0 * math.pi * h ** 3)) * (
            -3.0 * r * r / (2.0 * h ** 3) + 2.0 * r / (h * h) - h / (2.0 * r * r))
    return np.where(r < h, v, 0.0)


def lap_W_viscosity(r, h):
    """Laplacian of Eq 21: 45 / (pi h^6) (h - r) for r < h, else 0 (positive everywhere
    inside the support, the property 2.3.3 chooses it for)."""
    r = _f64(r)
    h = float(h)
    return np.where(r < h, (45.0 / (math.pi * h ** 6)) * (h - r), 0.0)


def _grad_from_dW(dW: Callable, d_vec, h):
    """dW/dr(|d|) * d / |d|, defined as 0 at d = 0 (2.3.1, last paragraph)."""
    d = _f64(d_vec)
    r = np.sqrt(np.sum(d * d, axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(r > 0.0, dW(r, h) / np.where(r > 0.0, r, 1.0), 0.0)
    return d * s[..., None]


def grad_W_poly6(d_vec, h):
    """Gradient of Eq 19 with respect to d = x - a: dW/dr * d/|d|, 0 at d = 0."""
    return _grad_from_dW(dW_poly6, d_vec, h)


def grad_W_spiky(d_vec, h):
    """Gradient of Example 1: dW/dr * d/|d|, 0 at d = 0 (2.3.1: the derivative of the
    spiky kernel over r is discontinuous at 0; the thesis defines it as 0 there)."""
    return _grad_from_dW(dW_spiky, d_vec, h)


def grad_W_potential(d_vec, h):
    """Gradient of Eq 20 (same as grad_W_spiky), 0 at d = 0."""
    return _grad_from_dW(dW_potential, d_vec, h)


def grad_W_viscosity(d_vec, h):
    """Gradient of Eq 21, 0 at d = 0 (where the kernel itself diverges)."""
    return _grad_from_dW(dW_viscosity, d_vec, h)


@dataclass(frozen=True)
class Kernel:
    """A smoothing kernel (Eq 7-10). ``id`` is the integer the C/GLSL side selects
    the kernel by; ``lap`` is None where the Laplacian is singular at r = 0."""

    name: str
    id: int
    W: Callable
    dW: Callable
    grad: Callable
    lap: Optional[Callable]
    equation: str

    def W0(self, h) -> float:
        """W(0, h), the value at the kernel's centre (inf for viscosity)."""
        return float(self.W(np.zeros(()), h))


KERNELS = {
    "poly6": Kernel("poly6", 0, W_poly6, dW_poly6, grad_W_poly6, lap_W_poly6, "Eq 19"),
    "spiky": Kernel("spiky", 1, W_spiky, dW_spiky, grad_W_spiky, None, "Example 1"),
    "potential": Kernel("potential", 2, W_potential, dW_potential, grad_W_potential, None,
                        "Eq 20"),
    "viscosity": Kernel("viscosity", 3, W_viscosity, dW_viscosity, grad_W_viscosity,
                        lap_W_viscosity, "Eq 21"),
}
KERNELS_BY_ID = {k.id: k for k in KERNELS.values()}


def get_kernel(kernel) -> Kernel:
    """A Kernel from a Kernel, a name ("poly6", "spiky", ...) or an integer id."""
    if isinstance(kernel, Kernel):
        return kernel
    if isinstance(kernel, (int, np.integer)) and not isinstance(kernel, bool):
        try:
            return KERNELS_BY_ID[int(kernel)]
        except KeyError:
            raise ValueError(f"unknown kernel id {kernel!r}") from None
    try:
        return KERNELS[kernel]
    except (KeyError, TypeError):
        raise ValueError(f"unknown kernel {kernel!r}; known: {sorted(KERNELS)}") from None


def grad_W(d_vec, h, kernel="poly6"):
    """grad W(d, h) = dW/dr(|d|) d / |d| for the named kernel; 0 at d = 0 (2.3.1)."""
    return get_kernel(kernel).grad(d_vec, h)


# =========================================================================== parameters

def default_c(h=3.0, kernel="poly6") -> float:
    """c = 1 / W(0, h): a lone atom's F (Eq 43) peaks at exactly 1 (the thesis never
    gives c; docs/DEVIATIONS.md N-REF-1)."""
    return 1.0 / get_kernel(kernel).W0(h)


def grad_threshold(eps_grad, c, h, kernel="poly6") -> float:
    """The absolute degenerate-gradient threshold on |F^x|:
    eps_grad * c W(0, h) / h, i.e. eps_grad times the scale of a lone atom's
    gradient (its peak F over its radius), so it scales with c and h as
    |F^x| does. The same expression as the C side (sp_surface_desc.eps_grad),
    so statuses agree with the shader. With the defaults (c W(0, h) = 1):
    1e-6 / 3 = 3.33e-7. (Earlier eps_grad c / h grew like h^2 while |F^x|
    falls like 1/h: from h ~ 140 every particle was degenerate; found by
    tests/hard_cases.) docs/DEVIATIONS.md N-REF-3."""
    return float(eps_grad) * float(c) * get_kernel(kernel).W0(float(h)) / float(h)


_H_DEFAULT = 3.0
_C_DEFAULT = default_c(_H_DEFAULT, "poly6")


@dataclass(frozen=True)
class SurfaceParams:
    """Parameters of the implicit function (Eq 43) and the constraint step (Eq 36).

    h         kernel radius of the visualisation, 3.0 (3.7.1, Figure 22)
    c         scale of Eq 43, 1 / W_poly6(0, 3) so a lone atom peaks at F = 1 (N-REF-1)
    T         iso threshold of Eq 24 / 43, 0.05 (N-REF-1)
    phi       feedback constant of Eq 33-36 in 1/s, 8.0
    dt        time step in s, 0.05
    kernel    name or id of W in Eq 43, "poly6" (2.3.3: color field uses poly6)
    max_step  bound on |correction| * dt in world units per step, 0.5 (N-REF-4)
    eps_grad  relative degenerate-gradient threshold, 1e-6: the step is degenerate
              where |F^x| < eps_grad * c W(0, h) / h (``grad_eps``; N-REF-3)
    use_env   include P_env (Eq 37) in P (Eq 41); False gives P = P_repulsion only

    The fields map one to one onto sp_surface_desc (radius, scale, threshold,
    feedback, dt, max_step, eps_grad, kernel, no_environment = not use_env).
    c is a plain number: changing h with ``replace`` keeps it; use
    ``SurfaceParams.for_radius(h, ...)`` to rederive c = 1/W(0, h).
    """

    h: float = _H_DEFAULT
    c: float = _C_DEFAULT
    T: float = 0.05
    phi: float = 8.0
    dt: float = 0.05
    max_step: float = 0.5
    kernel: object = "poly6"
    eps_grad: float = 1e-6
    use_env: bool = True

    @classmethod
    def for_radius(cls, h, kernel="poly6", **kw) -> "SurfaceParams":
        """Params with c = 1/W(0, h) for this h and kernel (c can still be given in kw)."""
        c = kw.pop("c", default_c(h, kernel))
        return cls(h=float(h), c=float(c), kernel=kernel, **kw)

    @property
    def grad_eps(self) -> float:
        """The absolute threshold on |F^x|: eps_grad * c W(0, h) / h (grad_threshold)."""
        return grad_threshold(self.eps_grad, self.c, self.h, self.kernel)

    def replace(self, **kw) -> "SurfaceParams":
        return dataclasses.replace(self, **kw)


STATUS_OK = 0          # corrected by Eq 36
STATUS_LOST = 1        # no atom within h: F = 0, velocity 0, position kept
STATUS_DEGENERATE = 2  # |F^x| < eps_grad: no correction, velocity = P
STATUS_CLIPPED = 3     # corrected by Eq 36, correction clipped by max_step


# =========================================================================== neighbours

def _as_points(x, name):
    x = _f64(x)
    if x.ndim == 1 and x.shape[0] == 3:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


def _ball_neighbours(tree: cKDTree, m: int, x: np.ndarray, h: float, k0: int = 32):
    """Indices (n, K) of *all* points of `tree` within distance h of each row of x
    (padded with m), found exactly: the k-nearest query is repeated with a larger
    k for every row whose k-th neighbour was still inside the ball. The bound is
    widened by a relative 1e-9 so that no point with float64 |x - a| < h is lost
    to rounding inside the tree; callers apply r < h themselves."""
    n = x.shape[0]
    bound = h * (1.0 + 1e-9) + 1e-300
    k = int(min(max(1, k0), m))
    _, idx = tree.query(x, k=k, distance_upper_bound=bound, workers=-1)
    idx = np.asarray(idx).reshape(n, k)
    while k < m:
        full = idx[:, -1] < m
        if not np.any(full):
            break
        k2 = int(min(2 * k, m))
        _, more = tree.query(x[full], k=k2, distance_upper_bound=bound, workers=-1)
        more = np.asarray(more).reshape(-1, k2)
        new = np.full((n, k2), m, dtype=idx.dtype)
        new[:, :k] = idx
        new[full] = more
        idx, k = new, k2
    return idx


def _chunks(n, per_row, budget=1 << 22):
    step = max(1, budget // max(1, per_row))
    for s in range(0, n, step):
        yield s, min(n, s + step)


def _gather(x, atoms, h, dense=False):
    """Yield (lo, hi, idx, valid, d, r) over chunks of x: idx (k, K) atom indices,
    valid the mask of existing neighbours with r < h, d = x - a_j (k, K, 3),
    r = |d|. dense=True uses every atom (pure brute force, for small tests)."""
    m = atoms.shape[0]
    n = x.shape[0]
    if m == 0:
        for lo, hi in _chunks(n, 1):
            z = np.zeros((hi - lo, 0))
            yield lo, hi, z.astype(np.intp), z.astype(bool), np.zeros((hi - lo, 0, 3)), z
        return
    if dense:
        for lo, hi in _chunks(n, m):
            d = x[lo:hi, None, :] - atoms[None, :, :]
            r = np.sqrt(np.sum(d * d, axis=-1))
            idx = np.broadcast_to(np.arange(m), r.shape)
            yield lo, hi, idx, r < h, d, r
        return
    tree = cKDTree(atoms)
    padded = np.vstack([atoms, np.full((1, 3), np.inf)])
    for lo0, hi0 in _chunks(n, 256):
        idx0 = _ball_neighbours(tree, m, x[lo0:hi0], h)
        cnt = (idx0 < m).sum(axis=1)            # neighbours come first (sorted by distance)
        s = 0
        while s < hi0 - lo0:
            kmax = max(1, int(cnt[s:s + 1024].max()))
            e = min(hi0 - lo0, s + max(1, (1 << 22) // kmax))
            kmax = max(1, int(cnt[s:e].max()))
            while (e - s) * kmax > (1 << 22) and e - s > 1:   # keep (rows, K, 3) bounded
                e = s + max(1, (e - s) // 2)
                kmax = max(1, int(cnt[s:e].max()))
            idx = idx0[s:e, :kmax]
            a = padded[idx]
            with np.errstate(invalid="ignore"):
                d = x[lo0 + s:lo0 + e, None, :] - a
                r = np.sqrt(np.sum(d * d, axis=-1))
            valid = (idx < m) & (r < h)
            d = np.where(valid[..., None], d, 0.0)
            r = np.where(valid, r, 0.0)
            yield lo0 + s, lo0 + e, idx, valid, d, r
            s = e


# =========================================================================== Eq 43

def field(x, atoms, h=3.0, c=None, kernel="poly6", *, dense=False):
    """Eq 43 and its gradient: F(x) = c sum_j W(|x - a_j|, h) and
    F^x(x) = c sum_j dW/dr(r_j) (x - a_j) / r_j (a term is 0 at r_j = 0).

    x (n, 3) or (3,), atoms (m, 3); c defaults to 1 / W(0, h) (N-REF-1).
    Sums run over all atoms with r_j < h. Returns (F (n,), gradF (n, 3))."""
    x = _as_points(x, "x")
    atoms = _as_points(atoms, "atoms") if np.size(atoms) else np.zeros((0, 3))
    K = get_kernel(kernel)
    h = float(h)
    c = default_c(h, K) if c is None else float(c)
    F = np.zeros(x.shape[0])
    G = np.zeros((x.shape[0], 3))
    for lo, hi, idx, valid, d, r in _gather(x, atoms, h, dense=dense):
        w = np.where(valid, K.W(r, h), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(valid & (r > 0.0), K.dW(r, h) / np.where(r > 0.0, r, 1.0), 0.0)
        F[lo:hi] = c * w.sum(axis=1)
        G[lo:hi] = c * np.einsum("nk,nkd->nd", s, d)
    return F, G


# =========================================================================== Eq 36

def constraint_terms(p, atoms_pos, atoms_vel, params: SurfaceParams = SurfaceParams(), *,
                     dense=False):
    """The per-particle terms of Eq 36, each a sum over all atoms j with r_j < h:

        g_j     = c dW/dr(r_j) (p - a_j) / r_j   (0 at r_j = 0)      F^{x-aj}, Eq 50
        F       = c sum_j W(r_j)                                      Eq 43
        Fx      = sum_j g_j                                           F^x
        Fq_qdot = sum_j (-g_j) . v_j                                  F^q . qdot, Eq 50-51
        P_env   = sum_j |g_j| v_j / sum_j |g_j|   (0 if the sum is 0) Eq 37 (velocities,
                                                                       ERRATA) with Eq 38
        count   = number of atoms with r_j < h

    Returns a dict of arrays F (n,), Fx (n,3), Fq_qdot (n,), P_env (n,3), count (n,)."""
    p = _as_points(p, "p")
    atoms_pos = _as_points(atoms_pos, "atoms_pos") if np.size(atoms_pos) else np.zeros((0, 3))
    atoms_vel = (_as_points(atoms_vel, "atoms_vel") if np.size(atoms_vel)
                 else np.zeros((0, 3)))
    if atoms_vel.shape != atoms_pos.shape:
        raise ValueError("atoms_vel must have the shape of atoms_pos")
    K = get_kernel(params.kernel)
    h, c = float(params.h), float(params.c)
    n = p.shape[0]
    m = atoms_pos.shape[0]
    out = dict(F=np.zeros(n), Fx=np.zeros((n, 3)), Fq_qdot=np.zeros(n),
               P_env=np.zeros((n, 3)), count=np.zeros(n, dtype=np.int64))
    vel_padded = np.vstack([atoms_vel, np.zeros((1, 3))])
    for lo, hi, idx, valid, d, r in _gather(p, atoms_pos, h, dense=dense):
        w = np.where(valid, K.W(r, h), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(valid & (r > 0.0), K.dW(r, h) / np.where(r > 0.0, r, 1.0), 0.0)
        g = (c * s)[..., None] * d                      # (k, K, 3): F^{x-aj}
        v = atoms_vel[idx] if dense else vel_padded[np.minimum(idx, m)]
        v = np.where(valid[..., None], v, 0.0)
        gn = np.sqrt(np.sum(g * g, axis=-1))            # Eq 38 weights |F^{aj}| = |g_j|
        wsum = gn.sum(axis=1)
        wv = np.einsum("nk,nkd->nd", gn, v)
        out["F"][lo:hi] = c * w.sum(axis=1)
        out["Fx"][lo:hi] = g.sum(axis=1)
        out["Fq_qdot"][lo:hi] = -np.einsum("nkd,nkd->n", g, v)
        with np.errstate(divide="ignore", invalid="ignore"):
            out["P_env"][lo:hi] = np.where((wsum > 0.0)[:, None],
                                           wv / np.where(wsum > 0.0, wsum, 1.0)[:, None], 0.0)
        out["count"][lo:hi] = valid.sum(axis=1)
    return out


def constraint_step(p, P_rep, atoms_pos, atoms_vel, params: SurfaceParams = SurfaceParams(),
                    *, dense=False, return_terms=False):
    """One constraint step of every particle: Eq 36 (with the ERRATA fixes), Eq 41, Euler.

    p (n,3) particle positions, P_rep (n,3) their repulsion velocities (Eq 47; zeros
    for none), atoms_pos / atoms_vel (m,3). With the terms of ``constraint_terms``:

        P = P_env + P_rep                                        Eq 41 (P_env = 0 if
                                                                 not params.use_env)
        lost        (count == 0, F == 0):  v = 0, status 1
        degenerate  (Fx.Fx < grad_threshold^2 = (eps_grad c W(0,h) / h)^2):  v = P, status 2
        otherwise:  lam  = (Fx.P + Fq_qdot + phi (F - T)) / (Fx.Fx)   Eq 36, phi (F - T)
                    corr = lam Fx;  if |corr| dt > max_step:
                                        corr *= max_step / (|corr| dt), status 3
                    v = P - corr,   status 0 (or 3)
        p_new = p + v dt                                         Euler (3.5.2 step 2)

    Returns (p_new (n,3), v (n,3), status (n,) int8); with return_terms=True a 4th
    item, the dict of constraint_terms plus P and lam (0 where not corrected)."""
    p = _as_points(p, "p")
    P_rep = _f64(P_rep)
    if P_rep.ndim == 1:
        P_rep = np.broadcast_to(P_rep, p.shape)
    if P_rep.shape != p.shape:
        raise ValueError("P_rep must have the shape of p")
    t = constraint_terms(p, atoms_pos, atoms_vel, params, dense=dense)
    F, Fx, Fq = t["F"], t["Fx"], t["Fq_qdot"]
    P = (t["P_env"] if params.use_env else 0.0) + P_rep
    P = np.array(P, dtype=F64, copy=True)
    dt = float(params.dt)
    gg = np.einsum("nd,nd->n", Fx, Fx)
    lost = t["count"] == 0
    degen = ~lost & (gg < params.grad_eps ** 2)
    ok = ~lost & ~degen
    lam = np.zeros(p.shape[0])
    num = np.einsum("nd,nd->n", Fx, P) + Fq + float(params.phi) * (F - float(params.T))
    lam[ok] = num[ok] / gg[ok]
    corr = lam[:, None] * Fx
    step = np.sqrt(np.einsum("nd,nd->n", corr, corr)) * dt
    clip = ok & (step > float(params.max_step))
    scale = np.ones(p.shape[0])
    scale[clip] = float(params.max_step) / step[clip]
    corr *= scale[:, None]
    v = P - corr
    v[lost] = 0.0
    status = np.full(p.shape[0], STATUS_OK, dtype=np.int8)
    status[lost] = STATUS_LOST
    status[degen] = STATUS_DEGENERATE
    status[clip] = STATUS_CLIPPED
    p_new = p + v * dt
    if return_terms:
        t = dict(t, P=P, lam=lam * scale)
        return p_new, v, status, t
    return p_new, v, status


def residual(p, atoms, params: SurfaceParams = SurfaceParams(), *, dense=False):
    """|F(p) - T| / T per particle (Eq 27 / 43: 0 on the surface, 1 where F = 0)."""
    F, _ = field(p, atoms, params.h, params.c, params.kernel, dense=dense)
    return np.abs(F - float(params.T)) / float(params.T)


# =========================================================================== Eq 45-48

def true_pairs(p, h_p):
    """All unordered particle pairs (i < j) with float64 |p_i - p_j| < h_p, as a (k, 2)
    int64 array sorted by (i, j). Exact (k-d tree query_pairs with a slightly widened
    radius, then the strict float64 test); no hash, no image-space search."""
    p = _as_points(p, "p")
    h_p = float(h_p)
    if p.shape[0] < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tree = cKDTree(p)
    pr = tree.query_pairs(h_p * (1.0 + 1e-9), output_type="ndarray").astype(np.int64)
    if pr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    pr = np.sort(pr, axis=1)
    d = p[pr[:, 0]] - p[pr[:, 1]]
    pr = pr[np.sqrt(np.sum(d * d, axis=1)) < h_p]
    order = np.lexsort((pr[:, 1], pr[:, 0]))
    return pr[order]


def _pair_sums(p, h_p, c_rep, i, j, kernel):
    """sigma and force from directed contributions j -> i (i receives from j)."""
    K = get_kernel(kernel)
    n = p.shape[0]
    d = p[i] - p[j]
    r = np.sqrt(np.sum(d * d, axis=1))
    sigma = np.full(n, c_rep * K.W0(h_p))                       # self term (N-REF-2)
    sigma += c_rep * np.bincount(i, weights=K.W(r, h_p), minlength=n)
    g = K.grad(d, h_p)                                          # 0 at r = 0
    force = np.zeros((n, 3))
    for k in range(3):
        force[:, k] = -c_rep * np.bincount(i, weights=g[:, k], minlength=n)
    return force, sigma


def repulsion_density(p, h_p, c_rep, kernel="spiky"):
    """Eq 45-46 over all particle pairs within h_p (brute force, exact):

        sigma_i = c_rep W(0, h') + c_rep sum_{j != i, r_ij < h'} W(r_ij, h')   Eq 45
        f_i     = -c_rep sum_{j != i} grad W(p_i - p_j, h')                   Eq 46

    with W = W_spiky (N-REF-2) and grad W(0) = 0 (coincident particles add to sigma but
    exert no force). The self term is what Eq 48's k = c W(0, h') assumes (ERRATA).
    Returns (force (n,3), sigma (n,))."""
    p = _as_points(p, "p")
    pr = true_pairs(p, h_p)
    i = np.concatenate([pr[:, 0], pr[:, 1]])
    j = np.concatenate([pr[:, 1], pr[:, 0]])
    return _pair_sums(p, float(h_p), float(c_rep), i, j, kernel)


def repulsion_density_pairs(p, h_p, c_rep, pairs, kernel="spiky", directed=False):
    """Eq 45-46 summed only over the given pairs (to compare with a search that misses
    some, such as the image-space search of 3.6.4).

    pairs (k, 2) int. directed=False: each row is an unordered pair {i, j} and acts on
    both particles; rows are deduplicated (as unordered) and rows with i == j dropped.
    directed=True: row (i, j) means particle i receives the contribution of j (the
    image-space search finds i in its pixel inside j's disc); duplicate rows are
    dropped, i == j rows dropped. Pairs with r >= h_p contribute 0 (the kernel's
    support). The self term c_rep W(0, h') is always in sigma. Given all pairs of
    true_pairs (undirected) the result equals repulsion_density."""
    p = _as_points(p, "p")
    n = p.shape[0]
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n):
        raise ValueError("pair index out of range")
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if directed:
        pairs = np.unique(pairs, axis=0) if pairs.size else pairs
        i, j = pairs[:, 0], pairs[:, 1]
    else:
        pairs = np.unique(np.sort(pairs, axis=1), axis=0) if pairs.size else pairs
        i = np.concatenate([pairs[:, 0], pairs[:, 1]])
        j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    return _pair_sums(p, float(h_p), float(c_rep), i, j, kernel)


FP16_UNIT = 2.0 ** -11    # unit roundoff of IEEE half precision (11-bit significand, round to nearest)


def accumulation_bound(p, h_p, c_rep, unit=FP16_UNIT, kernel="spiky"):
    """The worst-case error of Eq 45-46 summed by additive blending into a
    target that rounds (3.6.4's pass 2; the faithful target is RGBA16F, the
    only float format a GeForce 6 blended): each of particle i's k_i
    contributions is rounded to the target format and added to the stored
    sum, and the sum is rounded again, so to first order in `unit`

        |error_i| <= 2 k_i unit sum_j |term_ij|

    per force component and for the density without its self term (added in
    fp32 after the read). A bound derived from the arithmetic, not fitted.
    Returns (force (n, 3), sigma (n,))."""
    p = _as_points(p, "p")
    pr = true_pairs(p, h_p)
    i = np.concatenate([pr[:, 0], pr[:, 1]])
    j = np.concatenate([pr[:, 1], pr[:, 0]])
    K = get_kernel(kernel)
    n = p.shape[0]
    d = p[i] - p[j]
    r = np.sqrt(np.sum(d * d, axis=1))
    k = np.bincount(i, minlength=n).astype(np.float64)
    w = c_rep * np.bincount(i, weights=K.W(r, h_p), minlength=n)
    g = np.abs(c_rep * K.grad(d, h_p))
    f = np.stack([np.bincount(i, weights=g[:, c], minlength=n) for c in range(3)], axis=1)
    return 2.0 * k[:, None] * unit * f, 2.0 * k * unit * w


def repulsion_velocity_step(P_rep, force, dt, damping=0.0):
    """Eq 47 with optional damping (3.3.2: "this desired velocity can be dampened"):

        P_new = (P_old + f dt) * max(0, 1 - damping dt)

    damping in 1/s; damping = 0 is Eq 47 exactly. The factor is clamped at 0 so a large
    damping * dt stops the particle instead of reversing it (N-REF-5)."""
    P_rep = _f64(P_rep)
    force = _f64(force)
    factor = max(0.0, 1.0 - float(damping) * float(dt))
    return (P_rep + force * float(dt)) * factor


def tangential(P, normal):
    """P with its component along the surface normal removed: P - (P . n) n with
    n = normal / |normal| (pass gradF itself). Rows whose normal is zero (or not
    finite) are returned unchanged. The ERRATA remedy for Eq 47's normal part that keeps
    accumulating in P_repulsion (N-REF-6)."""
    P = _f64(P)
    nrm = _f64(normal)
    P, nrm = np.broadcast_arrays(P, nrm)
    ln = np.sqrt(np.sum(nrm * nrm, axis=-1, keepdims=True))
    good = np.isfinite(ln) & (ln > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(good, nrm / np.where(good, ln, 1.0), 0.0)
    return P - np.sum(P * u, axis=-1, keepdims=True) * u


def dispersion_moves(sigma_i, sigma_j, factor=1.0, c_rep=1.0, h_p=1.0, kernel="spiky"):
    """Eq 48: True where sigma_i - sigma_j > factor * c_rep * W(0, h_p) (W = W_spiky).

    factor = 1 is Eq 48 as derived (the move lowers (sigma_x - sigma_y)^2, Eq 42);
    a factor > 1 demands a margin."""
    k = float(factor) * float(c_rep) * get_kernel(kernel).W0(float(h_p))
    return (_f64(sigma_i) - _f64(sigma_j)) > k
