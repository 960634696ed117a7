"""The particles' storage order (csrc/vertex_order.c; docs/COMPUTE.md,
"Vertex order"): seeded (the default: as seeding leaves them), Morton order
of their positions, or Morton order with batches shuffled (Schuetz, Kerbl
and Wimmer 2021). Beyond the thesis, inside the Shader Model 3.0 profile (a
CPU re-sort of the float state textures every `reorder_every` steps).

    set_vertex_order(surface, "morton", reorder_every=16, bounds=(lo, hi))
    perm = reorder(surface)        # now: the old index at each index
    ids = particle_ids(surface)    # the seeded index at each index

A re-sort changes the particles' indices: the seeded per-texel draws, the
equal-depth tie of pass 1 (lowest index) and dumps follow the new indices;
`particle_ids` maps them back to the seeded ones.
"""
import ctypes as C

import numpy as np

from . import _lib
from .errors import InvalidArgumentError

__all__ = ["ORDERS", "set_vertex_order", "get_vertex_order", "reorder", "particle_ids", "scene_bounds",
           "for_scene", "report", "morton_permutation"]

ORDERS = ("seeded", "morton", "morton_shuffled")


def _desc(order, reorder_every, batch, bounds, seed):
    if order not in ORDERS:
        raise InvalidArgumentError(f"vertex_order = {order!r}: must be one of {', '.join(ORDERS)}")
    d = _lib.VertexOrderDesc()
    d.order = ORDERS.index(order)
    d.reorder_every = int(reorder_every)
    d.batch = int(batch)
    if bounds is not None:
        lo, hi = (np.asarray(b, np.float64).reshape(3) for b in bounds)
        d.bounds_min[:] = [float(x) for x in lo]
        d.bounds_max[:] = [float(x) for x in hi]
    d.seed = int(seed) & 0xFFFFFFFF
    return d


def set_vertex_order(surface, order="morton", reorder_every=0, batch=0, bounds=None, seed=0):
    """order: one of ORDERS; reorder_every 0 and batch 0: the library's
    defaults (surfpart.params: sp_vertex_order_desc); bounds: (min xyz,
    max xyz) of the Morton grid, None: the particles' own box at each
    re-sort; seed 0: the surface's."""
    _lib.call("sp_surface_set_vertex_order", surface.handle, C.byref(_desc(order, reorder_every, batch, bounds, seed)))


def morton_permutation(points, order="morton_shuffled", batch=0, bounds=None, seed=0):
    """The order of `order` for points (M, 3) of one's own, as a surface's
    re-sort would store them (sp_morton_permutation): points[perm] is that
    order. bounds None: the points' own box; shuffled: the batches as a
    first re-sort with `seed` shuffles them."""
    p = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 3))
    perm = np.empty(len(p), np.int32)
    _lib.call("sp_morton_permutation", C.byref(_desc(order, 0, batch, bounds, seed)),
              p.ctypes.data_as(C.POINTER(C.c_float)), len(p), perm.ctypes.data_as(_lib.c_int32_p))
    return perm


def get_vertex_order(surface):
    """(desc dict with "order" as its name, stats dict: reorders, reorder_ms, moved)."""
    d, st = _lib.VertexOrderDesc(), _lib.VertexOrderStats()
    _lib.call("sp_surface_get_vertex_order", surface.handle, C.byref(d), C.byref(st))
    out = _lib.struct_dict(d)
    out["order"] = ORDERS[out["order"]]
    return out, _lib.struct_dict(st)


def reorder(surface):
    """Re-sorts now in the set order; the old index of the particle at each
    index (the identity in seeded order)."""
    perm = np.empty(surface.count, np.int32)
    _lib.call("sp_surface_reorder", surface.handle, perm.ctypes.data_as(_lib.c_int32_p))
    return perm


def particle_ids(surface):
    """The seeded index of the particle at each index."""
    ids = np.empty(surface.count, np.int32)
    _lib.call("sp_surface_particle_ids", surface.handle, ids.ctypes.data_as(_lib.c_int32_p))
    return ids


def scene_bounds(atom_positions, radius):
    """The Morton grid's box for a scene: the atoms' bounding box grown by
    the surface radius h (a particle on F = T lies within h of an atom)."""
    p = np.asarray(atom_positions, np.float64).reshape(-1, 3)
    return p.min(axis=0) - radius, p.max(axis=0) + radius


def for_scene(surface, section, atom_positions, seed):
    """Sets the order of a scene's [surface] section (vertex_order,
    reorder_every) over the atoms' box; nothing in seeded order."""
    if section["vertex_order"] == "seeded":
        return
    set_vertex_order(surface, section["vertex_order"], reorder_every=section["reorder_every"],
                     bounds=scene_bounds(atom_positions, float(section["radius"])), seed=seed)


def report(surface):
    """The order in use (an option inside the Shader Model 3.0 profile) and
    its re-sorts so far, for stats.json."""
    desc, st = get_vertex_order(surface)
    out = {"order": desc["order"], "sm3_profile": "inside (a CPU re-sort of float textures)"}
    if desc["order"] != "seeded":
        out.update(reorder_every=desc["reorder_every"], batch=desc["batch"], bounds_min=desc["bounds_min"],
                   bounds_max=desc["bounds_max"], **st)
    return out
