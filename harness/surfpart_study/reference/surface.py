"""Float64 references for the iso-surface F = T itself: its area
and the pixels where a camera sees it, independent of the library (the
field of equations.field, brute-force over the atoms within h; no hash, no
grid, no GPU).

* ``axisymmetric_area``: the area of the outer surface of atoms on one axis
  (one atom, two overlapping atoms, a chain), by quadrature of the surface
  of revolution of its meridian, the meridian found ray by ray from the
  atoms' centroid (root of F = T by bisection to 1e-12): the reference for
  surfpart.sizing.surface_area where no closed form exists.
* ``sphere_area``: the closed form for one atom, 4 pi (h sqrt(1 - T^(1/3)))^2
  (poly6 with c = 1 / W(0, h), N-REF-1).
* ``camera_rays`` and ``raycast``: the view rays of surfpart's camera
  (gluLookAt / gluPerspective, the pixel centres, row 0 at the bottom as a
  render target's) and the first crossing F = T on each, marched in steps
  of h / 32 and bisected: the reference of surfpart.quality's GPU ray cast
  and of its coverage measure.
"""
from __future__ import annotations

import math

import numpy as np

from .equations import SurfaceParams, field

__all__ = ["sphere_area", "axisymmetric_area", "camera_rays", "raycast"]


def sphere_area(params: SurfaceParams = SurfaceParams()):
    """4 pi r^2 with r = h sqrt(1 - (T / (c W(0, h)))^(1/3)): a lone atom's
    poly6 surface (N-REF-1; c W(0, h) = 1 by default)."""
    w0 = 315.0 / (64.0 * math.pi * params.h ** 9) * params.h ** 6
    r = params.h * math.sqrt(1.0 - (params.T / (params.c * w0)) ** (1.0 / 3.0))
    return 4.0 * math.pi * r * r


def _outer_crossing(atoms, params, origin, dirs, r_max, iters=60):
    """Per unit direction, the largest s in (0, r_max) with F(origin + s d) =
    T: stepped inwards from r_max (F = 0 there) in 400 steps to the first
    sample >= T, then bisected."""
    n = len(dirs)
    s_hi = np.full(n, float(r_max))
    s_lo = np.full(n, np.nan)
    ds = r_max / 400.0
    s = np.full(n, float(r_max))
    todo = np.ones(n, bool)
    for _ in range(400):
        s = s - ds
        idx = np.nonzero(todo)[0]
        if idx.size == 0:
            break
        F, _ = field(origin + s[idx, None] * dirs[idx], atoms, params.h, params.c, params.kernel)
        hit = F >= params.T
        s_lo[idx[hit]] = s[idx[hit]]
        s_hi[idx[hit]] = s[idx[hit]] + ds
        todo[idx[hit]] = False
    if np.isnan(s_lo).any():
        raise ValueError("a ray from the centroid meets no surface: not star-shaped about it")
    for _ in range(iters):
        mid = 0.5 * (s_lo + s_hi)
        F, _ = field(origin + mid[:, None] * dirs, atoms, params.h, params.c, params.kernel)
        inside = F >= params.T
        s_lo = np.where(inside, mid, s_lo)
        s_hi = np.where(inside, s_hi, mid)
    return 0.5 * (s_lo + s_hi)


def axisymmetric_area(x_positions, params: SurfaceParams = SurfaceParams(), n=4001):
    """The area of the outer iso-surface of atoms at (x, 0, 0) for x in
    x_positions, which must be star-shaped about the atoms' centroid (one
    atom; two atoms closer than about 1.6 h): the meridian r(theta) in the
    x-y half plane at n angles, the surface of revolution as the sum of its
    frusta, pi (y_i + y_i+1) |c_i+1 - c_i| (second order in 1 / n)."""
    xs = np.asarray(x_positions, np.float64).ravel()
    atoms = np.c_[xs, np.zeros_like(xs), np.zeros_like(xs)]
    origin = np.array([xs.mean(), 0.0, 0.0])
    theta = np.linspace(0.0, math.pi, int(n))
    dirs = np.c_[np.cos(theta), np.sin(theta), np.zeros_like(theta)]
    r_max = float(np.abs(xs - xs.mean()).max() + params.h)
    r = _outer_crossing(atoms, params, origin, dirs, r_max)
    cx, cy = r * np.cos(theta), r * np.sin(theta)
    seg = np.hypot(np.diff(cx), np.diff(cy))
    return float(np.sum(math.pi * (cy[1:] + cy[:-1]) * seg))


def camera_rays(eye, target, up, fov_y_degrees, width, height):
    """(origin (3,), unit directions (height, width, 3)) through the pixel
    centres of surfpart's perspective camera (csrc/render.c: gluLookAt,
    gluPerspective, aspect width / height); row 0 is the bottom row."""
    eye = np.asarray(eye, np.float64)
    f = np.asarray(target, np.float64) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, np.asarray(up, np.float64))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    t = math.tan(math.radians(fov_y_degrees) / 2.0)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    nx = (xs + 0.5) / width * 2.0 - 1.0
    ny = (ys + 0.5) / height * 2.0 - 1.0
    d = f + (nx * t * width / height)[..., None] * s + (ny * t)[..., None] * u
    return eye, d / np.linalg.norm(d, axis=-1, keepdims=True)


def raycast(atoms, params: SurfaceParams, eye, target, up=(0.0, 1.0, 0.0), fov_y_degrees=40.0,
            width=64, height=64, step=None, iters=40):
    """(hit (height, width) bool, t (height, width), NaN where no hit): the
    first point with F >= T along each view ray (F of Eq 43 in float64),
    marched in steps of h / 32 (default) from where the ray enters the
    atoms' bounding sphere grown by h, then bisected `iters` times."""
    atoms = np.asarray(atoms, np.float64).reshape(-1, 3)
    step = params.h / 32.0 if step is None else float(step)
    eye, dirs = camera_rays(eye, target, up, fov_y_degrees, width, height)
    d = dirs.reshape(-1, 3)
    lo, hi = atoms.min(axis=0), atoms.max(axis=0)
    c = (lo + hi) / 2
    R = np.linalg.norm(hi - lo) / 2 + params.h
    oc = eye - c
    b = d @ oc
    disc = b * b - (oc @ oc - R * R)
    ok = disc > 0
    root = np.sqrt(np.where(ok, disc, 0.0))
    t = np.maximum(-b - root, 0.0)
    t_end = -b + root
    n = len(d)
    t_hit = np.full(n, np.nan)
    active = np.nonzero(ok)[0]
    tt = t.copy()
    while active.size:
        F, _ = field(eye + tt[active, None] * d[active], atoms, params.h, params.c, params.kernel)
        hit = F >= params.T
        t_hit[active[hit]] = tt[active[hit]]
        tt[active] += step
        active = active[~hit & (tt[active] <= t_end[active])]
    found = np.nonzero(~np.isnan(t_hit))[0]
    a_lo = np.maximum(t_hit[found] - step, t[found])
    a_hi = t_hit[found]
    for _ in range(iters):
        mid = 0.5 * (a_lo + a_hi)
        F, _ = field(eye + mid[:, None] * d[found], atoms, params.h, params.c, params.kernel)
        inside = F >= params.T
        a_hi = np.where(inside, mid, a_hi)
        a_lo = np.where(inside, a_lo, mid)
    t_hit[found] = a_hi
    return ~np.isnan(t_hit).reshape(height, width), t_hit.reshape(height, width)
