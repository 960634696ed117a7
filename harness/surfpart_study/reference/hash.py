"""Independent references of Eq 52-53 (3.6.2): the exact hash in integer
arithmetic, the library's float pipeline re-done in NumPy float32 operation
by operation, and the uint32 option's hash in NumPy int64 reduced mod 2^32.
The library computes them in C (csrc/hash.c) and GLSL (glsl/hash.glsl);
these are what those are tested against.
"""
import numpy as np

from surfpart.spatial_hash import FLOAT_EXACT_INT, P1, P2, P3, points_array


def hash_from_cells_uint32(cells, hash_size):
    """The uint32 option's Eq 53, independently in NumPy int64: each cell
    clamped to +-2^24, taken mod 2^32 (two's complement), the sum of the
    products mod 2^32, then mod h. int64 (N,)."""
    b = np.clip(np.asarray(cells, dtype=np.float64).reshape(-1, 3), -FLOAT_EXACT_INT,
                FLOAT_EXACT_INT)
    b = np.where(np.isnan(b), 0.0, b).astype(np.int64) % (1 << 32)
    s = (b[:, 0] * P1 + b[:, 1] * P2 + b[:, 2] * P3) % (1 << 32)   # < 2^32 * 4e4: fits int64
    return s % np.int64(hash_size)


def cells_exact(points, cell_size, offset):
    """Eq 52 B = floor((x + c) / s) in float64 from the float32 inputs
    (exact to double rounding): int64 (N, 3)."""
    p = points_array(points).astype(np.float64)
    s = np.float64(np.float32(cell_size))
    c = np.float64(np.float32(offset))
    return np.floor((p + c) / s).astype(np.int64)


def hash_from_cells_exact(cells, hash_size):
    """Eq 53 in exact integer arithmetic: (Bx p1 + By p2 + Bz p3) mod h,
    the mathematical mod in [0, h). int64 (N,)."""
    b = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    s = b[:, 0] * P1 + b[:, 1] * P2 + b[:, 2] * P3
    return np.mod(s, np.int64(hash_size))


def hash_indices_exact(points, cell_size, offset, hash_size):
    """The exact reference of Eq 52-53: floor in float64, sum and mod in
    int64. int64 (N,)."""
    return hash_from_cells_exact(cells_exact(points, cell_size, offset), hash_size)


def exact_range_margin(cells, hash_size):
    """|Bx| p1 + |By| p2 + |Bz| p3 + h for each cell: the float hash equals
    the exact one where this is <= 2^24 (the contract in csrc/hash.c)."""
    b = np.abs(np.asarray(cells, dtype=np.int64).reshape(-1, 3))
    return b[:, 0] * P1 + b[:, 1] * P2 + b[:, 2] * P3 + int(hash_size)


def hash_cells_float32(cells, hash_size):
    """Eq 53 operation by operation in NumPy float32 (IEEE single, no fused
    multiply-add): what csrc/hash.c and glsl/hash.glsl compute."""
    f = np.float32
    b = np.asarray(cells, dtype=np.float32).reshape(-1, 3)
    h = f(hash_size)
    with np.errstate(over="ignore", invalid="ignore"):
        a = b[:, 0] * f(P1)
        bb = b[:, 1] * f(P2)
        d = b[:, 2] * f(P3)
        s = a + bb
        s = s + d
        q = s / h
        fq = np.floor(q)
        hq = h * fq
        m = s - hq
        m = np.where(m >= h, m - h, m)
        m = np.where(m < f(0), m + h, m)
        m = np.where(np.isnan(m), f(0), m)
        m = np.minimum(np.maximum(m, f(0)), h - f(1))
    return m.astype(np.float32)


def hash_indices_float32(points, cell_size, offset, hash_size):
    """Eq 52-53 operation by operation in NumPy float32."""
    p = points_array(points)
    with np.errstate(over="ignore", invalid="ignore"):
        t = p + np.float32(offset)
        q = t / np.float32(cell_size)
        b = np.floor(q)
    return hash_cells_float32(b, hash_size)
