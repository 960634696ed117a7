"""The approximations of thesis 3.8 in the library (csrc/approx.c): per-cell
records built beside a method-B hash, and the constraint pass switched to
the Adaptive Monopole Approximation (3.8.4) or to multipole moments
(3.8.1-3.8.3). Their float64 references live in the study package
(surfpart_study.reference.approx).

    enable_cells(spatial_hash)           # the next build() builds the records
    set_approx(surface, "ama")           # then surface.set_hash(spatial_hash)
"""
import ctypes as C

import numpy as np

from . import _lib
from .errors import InvalidArgumentError

RECORD_TEXELS = 6          # texels per cell record (csrc/surfpart.h SP_CELL_RECORD_TEXELS)
MODES = {"exact": 0, "ama": 1, "multipole": 2, "inverse_exact": 3}
F32 = np.float32
F64 = np.float64


def enable_cells(spatial_hash, merge=False, sphere_radius=None):
    """sp_hash_set_cells: the next build() of this (method B) SpatialHash also builds
    the per-cell records; merge=True: one record per bucket (3.8.3's problem)."""
    d = _lib.HashCellsDesc(1, int(bool(merge)), float(sphere_radius or 0.0))
    _lib.call("sp_hash_set_cells", spatial_hash._h(), C.byref(d))


def cell_stats(spatial_hash):
    st = _lib.HashCellsStats()
    _lib.call("sp_hash_get_cells_stats", spatial_hash._h(), C.byref(st))
    return _lib.struct_dict(st)


def cell_textures(spatial_hash):
    """(cell table (H, W, 4), records (n, 6, 4)): float32 arrays as uploaded."""
    st = cell_stats(spatial_hash)
    table = np.zeros((st["table_height"], st["table_width"], 4), F32)
    rec = np.zeros((st["record_height"], st["record_width"], 4), F32)
    _lib.call("sp_hash_get_cell_textures", spatial_hash._h(), _lib.fptr(table), _lib.fptr(rec))
    n = int(st["records"])
    return table, rec.reshape(-1, 4)[:n * RECORD_TEXELS].reshape(n, RECORD_TEXELS, 4)


KERNEL_IDS = {"centre": 0, "lens": 1}


def set_approx(surface, mode="ama", order=2, fallback=True, ama_kernel="centre", fixed_atom=False,
               count_lookups=False, min_distance=0.0):
    """sp_surface_set_approx on a surfpart.surface.Surface (hash_method "B"); call
    surface.set_hash(...) afterwards (the records are uploaded with the hash)."""
    if mode not in MODES:
        raise InvalidArgumentError(f"mode = {mode!r}: must be one of {list(MODES)}")
    if ama_kernel not in KERNEL_IDS:
        raise InvalidArgumentError(f"ama_kernel = {ama_kernel!r}: must be one of {list(KERNEL_IDS)}")
    d = _lib.ApproxDesc(MODES[mode], int(order), int(not fallback), KERNEL_IDS[ama_kernel], int(bool(fixed_atom)),
                        int(bool(count_lookups)), float(min_distance))
    _lib.call("sp_surface_set_approx", surface.handle, C.byref(d))


def get_approx(surface):
    d = _lib.ApproxDesc()
    _lib.call("sp_surface_get_approx", surface.handle, C.byref(d))
    return _lib.struct_dict(d)


def evaluate_gpu(surface, points, repulsion=None):
    """F and F^x of the surface's constraint pass at `points` (one step from them;
    the pass writes F at the old position into velocity.w and -F^x / |F^x|,
    |F^x| into the normal). Returns (F, grad, state) float64; with
    count_lookups on, state["lookups"] is the (n, 4) texel count instead and
    grad is NaN."""
    p = np.asarray(points, F32).reshape(-1, 3)
    surface.write(p, repulsion if repulsion is not None else np.zeros_like(p))
    surface.step(1)
    st = surface.read(("position", "velocity", "normal"))
    F = st["F"].astype(F64)
    if get_approx(surface)["count_lookups"]:
        st["lookups"] = np.concatenate([st["normal"], st["grad_norm"][:, None]], 1)
        return F, np.full((len(p), 3), np.nan), st
    G = -st["normal"].astype(F64) * st["grad_norm"].astype(F64)[:, None]
    return F, G, st
