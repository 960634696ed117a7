"""How well the particles show the surface: the measures `run`
reports in stats.json when a scene asks for them (scene.quality_every),
computed only then (one readback each, nothing in the frame loop
otherwise).

  coverage   the fraction of the visible iso-surface's pixels that the
             rendered discs cover: the surface F = T (Eq 43, Eq 24) ray-cast
             on the GPU at the render's camera (glsl/raycast.frag, through
             the spatial hash) against the sprites' alpha (3.7.3: sizes
             "such that a good coverage of the fluid surface is achieved")
  evenness   the nearest-neighbour distances of the particles: their
             coefficient of variation (std / mean; random points on a plane
             about 0.52, a hexagonal lattice 0) and mean, a k-d tree on the
             positions read back
  residual   |F - T| / T at the particles (F from the last constraint
             pass, at the position before it): the fraction within 1 %,
             mean, 99th percentile

The float64 references these are tested against live in the study
package (surfpart_study.measures, surfpart_study.reference.surface).
"""
import ctypes as C

import numpy as np
from scipy.spatial import cKDTree

from . import _lib
from ._lib import call
from .surface import Camera

__all__ = ["Raycaster", "nn_stats", "residual_stats", "coverage_fraction", "atoms_bound", "measure"]


class Raycaster(_lib.Releasable):
    """The iso-surface ray cast of a Surface (sp_raycaster): its program is
    compiled here, once. render() gives per pixel (hit, t, F, steps), row 0
    at the bottom as the render target's."""

    def __init__(self, surface):
        self.surface = surface
        self._h = C.c_void_p()
        call("sp_raycaster_create", surface.handle, C.byref(self._h))
        self._target = None
        self.info = None
        surface.ctx._objects.append(self)

    def render(self, camera, width, height, centre, radius, step=None):
        """(float32 (height, width, 4) array, info dict) for the sphere
        (centre, radius) that holds F > 0; step: the march step (default
        h / 8)."""
        if self._target is None or (self._target.width, self._target.height) != (width, height):
            if self._target is not None:
                self._target.release()
            self._target = self.surface.ctx.texture(width, height)
        d = _lib.RaycastDesc()
        d.centre[:] = [float(x) for x in centre]
        d.radius = float(radius)
        d.step = float(step or 0.0)
        info = _lib.RaycastInfo()
        cam = camera.to_c() if isinstance(camera, Camera) else camera
        call("sp_raycaster_render", self._h, C.byref(cam), C.byref(d), self._target.handle, C.byref(info))
        self.info = _lib.struct_dict(info)
        self.surface.image_bytes_read += width * height * 16
        return self._target.read(), dict(self.info)

    def release(self):
        if self._target is not None:
            self._target.release()
            self._target = None
        if self._h:
            _lib.fn("sp_raycaster_destroy")(self._h)
            self._h = C.c_void_p()


def atoms_bound(atom_positions, radius):
    """A sphere that holds every point with F > 0: the atoms' bounding box's
    sphere grown by h (and a hair, so the ray enters where F = 0)."""
    a = np.asarray(atom_positions, np.float64).reshape(-1, 3)
    lo, hi = a.min(axis=0), a.max(axis=0)
    return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2 + 1.01 * float(radius))


def nn_stats(positions, status=None):
    """dict(cv, mean, n) of the distance from each particle to its nearest
    other particle (3D, float64 k-d tree), lost particles (status 1) left
    out. cv = std / mean (population std); NaN with fewer than 2."""
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    if status is not None:
        p = p[np.asarray(status) != 1]
    n = len(p)
    if n < 2:
        return {"cv": float("nan"), "mean": float("nan"), "n": n}
    d, _ = cKDTree(p).query(p, k=2)
    d = d[:, 1]
    m = float(d.mean())
    return {"cv": float(d.std() / m) if m > 0 else float("inf"), "mean": m, "n": n}


def residual_stats(F, status, threshold, tol=0.01):
    """dict(within, within_1e-3, mean, median, p95, p99, max, lost) of
    |F - T| / T over the particles not lost (status 1): within = the
    fraction below tol (default 1 %), within_1e-3 the fraction below 1e-3."""
    F = np.asarray(F, np.float64)
    keep = np.asarray(status) != 1
    r = np.abs(F[keep] - threshold) / threshold
    out = {"lost": float(1.0 - keep.mean()) if keep.size else float("nan"), "tol": tol}
    if r.size:
        q = np.percentile(r, [50, 95, 99])
        out.update(within=float(np.mean(r < tol)), **{"within_1e-3": float(np.mean(r < 1e-3))},
                   mean=float(r.mean()), median=float(q[0]), p95=float(q[1]), p99=float(q[2]), max=float(r.max()))
    else:
        out.update({k: float("nan") for k in ("within", "within_1e-3", "mean", "median", "p95", "p99", "max")})
    return out


def coverage_fraction(sprite_alpha, hit):
    """dict(coverage, iso_pixels, covered, spill) of two same-sized masks:
    the pixels where the iso-surface is visible (hit > 0.5), those of them a
    disc covers (sprite_alpha > 0), and the disc pixels outside the surface
    over the surface's pixels (spill)."""
    iso = np.asarray(hit) > 0.5
    disc = np.asarray(sprite_alpha) > 0.0
    n = int(iso.sum())
    cov = int((iso & disc).sum())
    return {"coverage": cov / n if n else float("nan"), "iso_pixels": n, "covered": cov,
            "spill": int((disc & ~iso).sum()) / n if n else float("nan")}


def measure(surface, raycaster, camera, width, height, atom_positions, want=("coverage", "evenness",
                                                                            "residual")):
    """The measures named in `want` for the surface's current state at the
    render camera (a Camera); atom_positions bound the ray cast."""
    out = {}
    if "coverage" in want:
        alpha = surface.render_texture(camera, width, height).read()[..., 3]
        surface.image_bytes_read += width * height * 16
        centre, radius = atoms_bound(atom_positions, surface.params()["radius"])
        hit, info = raycaster.render(camera, width, height, centre, radius)
        out["coverage"] = {**coverage_fraction(alpha, hit[..., 0]), "raycast_step": info["step"],
                           "raycast_ms": info["ms"]}
    if "evenness" in want or "residual" in want:
        st = surface.read(("position", "velocity"))
        # the particles neither lost nor dead (the adaptive count, N-ADAPT-1, kills into status 1)
        out["alive"] = int((st["status"] != 1).sum())
        if "evenness" in want:
            out["evenness"] = nn_stats(st["position"], st["status"])
        if "residual" in want:
            out["residual"] = residual_stats(st["F"], st["status"], surface.params()["threshold"])
    return out
