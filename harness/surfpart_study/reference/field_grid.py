"""The NumPy form of the sizing grid's field (Eq 43 on surfpart.sizing's grid),
as it was before csrc/field_grid.c: the reference the C sum is tested
against bit for bit (np.array_equal, tests/study/test_field_grid.py). The
C form computes the same float64 operations in the same order, so the
sizes, the mesh seeds and every golden that seeds from the mesh are the
same as this form gives.
"""
import math

import numpy as np

from surfpart import sizing

__all__ = ["field_grid_numpy"]


def field_grid_numpy(atoms, radius=3.0, scale=None, kernel="poly6", spacing=None, max_voxels=sizing.MAX_VOXELS):
    """F of Eq 43 (float64) on a regular grid around the atoms, padded by
    h + 2 spacings so F = 0 on its border (the surface is closed inside).
    spacing: default h / sizing.VOXELS_PER_RADIUS, coarsened so the grid holds at
    most max_voxels. Returns (F (nx, ny, nz), origin (3,), spacing)."""
    a, h, c, s, lo, shape, O, base = sizing.field_grid_layout(atoms, radius, scale, kernel, spacing, max_voxels)
    F = np.zeros(int(np.prod(shape)))
    # |voxel - atom|^2 = |e|^2 + 2 s e.o + s^2 |o|^2 with e = the nearest voxel's offset from the atom; flat
    # indices as the base voxel's plus the offset's (the padding keeps them inside)
    strides = np.array([shape[1] * shape[2], shape[2], 1], np.int64)
    o_flat = O @ strides
    o2 = (s * s) * (O * O).sum(axis=1)
    Of = (2.0 * s) * O.T.astype(np.float64)
    per = max(1, (1 << 21) // len(O))
    for i in range(0, len(a), per):
        e = lo + base[i:i + per] * s - a[i:i + per]
        # r2 = (|e|^2 + e.O) + s^2 |o|^2 and w = c W(r2), the same operations
        # in the same order as the expressions, in place (two chunk arrays)
        r2 = e @ Of
        r2 += (e * e).sum(axis=1)[:, None]
        r2 += o2[None, :]
        # only the pairs within h: the others add W = +0 (F unchanged bit for bit)
        near = r2 < h * h
        w = _kernel_w_inplace(kernel, r2[near], h)
        w *= c
        flat = ((base[i:i + per] @ strides)[:, None] + o_flat[None, :])[near]
        F += np.bincount(flat, weights=w, minlength=F.size)
    return F.reshape(tuple(shape)), lo, s


def _kernel_w_inplace(kernel, r2, h):
    """sizing._kernel_w(kernel, r2, h) bit for bit, overwriting r2; returns W."""
    if kernel == "spiky":
        return sizing._kernel_w(kernel, r2, h)
    q = np.subtract(h * h, r2, out=r2)
    np.maximum(q, 0.0, out=q)
    w = q * (315.0 / (64.0 * math.pi * h ** 9))     # (K q) q q, as _kernel_w multiplies
    w *= q
    w *= q
    return w
