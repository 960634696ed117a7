"""Lattice atom shapes (atoms.shape = "cube", "sphere", "box"): their
points, and their count made before anything is built (SLOW-LATTICE: a
too large lattice is refused without allocating it)."""
import math

import numpy as np

from .messages import fmt
from .specs import MAX_COUNT

__all__ = ["lattice", "lattice_size", "lattice_count", "JITTER"]

JITTER = 0.01                      # lattice jitter, in units of atoms.spacing


def _cube_axis(size, spacing):
    n = int(math.floor(size / spacing * (1 + 1e-9))) + 1
    return (np.arange(n) - (n - 1) / 2.0) * spacing


def _sphere_axis(size, spacing):
    m = int(math.floor(size / 2 / spacing * (1 + 1e-9)))
    return np.arange(-m, m + 1) * spacing


def _box_axes(extent, spacing):
    """A box's axes: round(e / spacing) (at least 1) cell-centred points along
    each edge, so that the atoms' cubes of edge `spacing` fill the block."""
    out = []
    for e in extent:
        n = max(1, int(round(e / spacing)))
        out.append((np.arange(n) - (n - 1) / 2.0) * spacing)
    return out


def lattice(shape, size, spacing, extent=None):
    """Lattice points (float64, centred at 0) of a cube of edge `size`, a
    ball of diameter `size` or a box of edges `extent`."""
    if shape == "box":
        ax, ay, az = _box_axes(extent, spacing)
        return np.stack(np.meshgrid(ax, ay, az, indexing="ij"), axis=-1).reshape(-1, 3)
    ax = _cube_axis(size, spacing) if shape == "cube" else _sphere_axis(size, spacing)
    g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    if shape == "sphere":
        r = size / 2 * (1 + 1e-9)
        g = g[(g * g).sum(1) <= r * r]
    return g


def lattice_size(shape, size, spacing):
    """len(lattice(shape, size, spacing)) without building it: the cube's
    n^3; for the ball, the same test as lattice ((x^2 + y^2) + z^2 <= r^2
    in float64, summed in that order) one x-plane at a time (n^2 values
    in memory, not 3 n^3)."""
    if shape == "cube":
        return len(_cube_axis(size, spacing)) ** 3
    ax = _sphere_axis(size, spacing)
    r = size / 2 * (1 + 1e-9)
    rr = r * r
    a2 = ax * ax
    n = 0
    for x2 in a2:
        n += int(np.count_nonzero((x2 + a2[:, None]) + a2[None, :] <= rr))
    return n


def lattice_count(ctx, atoms):
    shape, size, spacing = atoms["shape"], atoms["size"], atoms["spacing"]
    if shape == "box":
        if max(atoms["extent"]) / spacing >= 1e6:
            raise ctx.error("atoms.spacing", f"atoms.extent = {fmt(atoms['extent'])} with atoms.spacing = "
                                             f"{fmt(spacing)}: more than {MAX_COUNT} atoms")
        n = math.prod(len(a) for a in _box_axes(atoms["extent"], spacing))
        if n > MAX_COUNT:
            raise ctx.error("atoms.spacing", f"atoms.extent = {fmt(atoms['extent'])} with atoms.spacing = "
                                             f"{fmt(spacing)}: {n} atoms, at most {MAX_COUNT}")
        return n
    n_axis = (len(_cube_axis(size, spacing)) if shape == "cube" else len(_sphere_axis(size, spacing))) \
        if size / spacing < 1e6 else None
    if n_axis is None or n_axis ** 3 > 8 * MAX_COUNT:
        raise ctx.error("atoms.spacing", f"atoms.size = {fmt(size)} with atoms.spacing = {fmt(spacing)}: "
                                         f"the lattice would hold more than {MAX_COUNT} atoms")
    # counted before anything is built (was SLOW-LATTICE: 1.3 GB and 10 s to reject 1.8e7 points)
    n = lattice_size(shape, size, spacing)
    if n > MAX_COUNT:
        raise ctx.error("atoms.spacing", f"atoms.size = {fmt(size)} with atoms.spacing = {fmt(spacing)}: "
                                         f"{n} atoms, at most {MAX_COUNT}")
    return n

