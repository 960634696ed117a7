"""The spatial hash of the fluid atoms (thesis 3.6.2-3.6.3) on surfpart._lib.

    with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as sh:
        stats = sh.build(positions)
        tex = sh.textures()          # table, position_pool, velocity_pool
        idx = sh.query((0, 0, 0))    # atom indices a particle there reads

`hash_indices` is the library's float Eq 52-53 (the same operations as
glsl/hash.glsl); its independent references (exact integer arithmetic, and
NumPy float32 operation by operation) are in surfpart_study.reference.hash.

hash_function="uint32" (SpatialHash, Surface, `hash_buckets`) selects the
modern option beside the thesis' float Eq 53: the bucket in 32-bit unsigned
arithmetic (DEVIATIONS N-HASH-UINT).
"""
import ctypes as C

import numpy as np

from . import _lib
from . import errors
from .params import set_field

METHODS = {"a": 0, "a_culled": 1, "b": 2}
P1, P2, P3 = 11113, 12979, 13513
FLOAT_EXACT_INT = 1 << 24          # csrc SP_FLOAT_EXACT_INT: cells, elements and indices stay float-exact
SCAN_LIMIT = 1 << 28               # csrc/hash.c SP_HASH_SCAN_LIMIT: cells A_culled may scan
HASH_FUNCTIONS = {"float": 0, "uint32": 1}


def hash_function_code(name):
    """"float" (the thesis' Eq 53, default) or "uint32" -> sp_hash_function."""
    if name is None:
        return 0
    try:
        return HASH_FUNCTIONS[str(name).lower()]
    except KeyError:
        raise errors.InvalidArgumentError(
            f"hash_function = {name!r}: must be one of {list(HASH_FUNCTIONS)}") from None


def _method(m):
    if isinstance(m, int):
        return m
    try:
        return METHODS[str(m).lower()]
    except KeyError:
        raise ValueError(f"method: {m!r}, expected one of 'A', 'A_culled', 'B'") from None


def points_array(points):
    p = np.ascontiguousarray(points, dtype=np.float32)
    if p.ndim == 1:
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points: shape {p.shape}, expected (N, 3)")
    return p


def check_positions(points, method="A", cell_size=1.5, radius=3.0, offset=0.0, what="positions", names=None):
    """The checks sp_hash_build makes of the atoms before it builds (pass 1
    of csrc/hash.c), in the same float32 arithmetic, for the Python passes
    that read the atoms before the library does (hash sizing, the area of
    the sizes, camera framing, seeding): every position finite; on every
    axis the cells of [x - radius, x + radius] (method B: the cell of x),
    floor((x +- radius + offset) / cell_size), within +-2^24; the elements
    (cells summed over the atoms) < 2^24 for A and B, the scanned cells
    <= 2^28 for A_culled. Raises InvalidArgumentError (not finite),
    OutOfRangeError (a cell out of range) or LimitError naming `what`, the
    first bad atom and the bound (names: what to call radius, offset and
    cell_size in it, e.g. the scene keys); returns the element (scanned
    cell) count."""
    n = {"radius": "radius", "offset": "offset", "cell_size": "cell_size", **(names or {})}
    x = points_array(points)
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise errors.InvalidArgumentError(f"{what}[{i}] = {tuple(float(c) for c in x[i])}: must be finite")
    if not len(x):
        return 0
    m = _method(method)
    f32 = np.float32
    cell, off, r = f32(cell_size), f32(offset), f32(radius)
    with np.errstate(over="ignore", invalid="ignore"):
        if m == METHODS["b"]:
            lo = hi = np.floor((x + off) / cell)
        else:
            lo, hi = np.floor(((x - r) + off) / cell), np.floor(((x + r) + off) / cell)
        out = ~((np.abs(lo) < f32(FLOAT_EXACT_INT)) & (np.abs(hi) < f32(FLOAT_EXACT_INT)))
    if out.any():
        i, k = (int(j) for j in np.argwhere(out)[0])
        raise errors.OutOfRangeError(
            f"{what}[{i}][{k}] = {float(x[i, k]):g}: its cells must lie within +-2^24 of the origin "
            f"(|(x +- {n['radius']} + {n['offset']}) / {n['cell_size']}| < {FLOAT_EXACT_INT} with "
            f"{n['radius']} = {float(r):g}, {n['offset']} = {float(off):g}, {n['cell_size']} = {float(cell):g})")
    cells = float(np.prod(hi.astype(np.float64) - lo + 1.0, axis=1).sum())
    if m == METHODS["a_culled"]:
        if cells > SCAN_LIMIT:
            raise errors.LimitError(f"{what}: culled insertion would scan {cells:.0f} cells: must be <= "
                                    f"{SCAN_LIMIT} (raise {n['cell_size']})")
    elif cells >= FLOAT_EXACT_INT:
        raise errors.LimitError(f"{what}: added elements = {cells:.0f}: must be < {FLOAT_EXACT_INT} (pool "
                                f"offsets are floats; {len(x)} atoms, {n['cell_size']} = {float(cell):g}, "
                                f"{n['radius']} = {float(r):g})")
    return cells


def resolved_desc(method="A", **fields):
    """The hash desc with the library's defaults filled in (sp_hash_desc_defaults),
    as a dict: e.g. the cell size a method takes by default."""
    d = _lib.HashDesc()
    d.method = _method(method)
    for name, v in fields.items():
        if v is not None:
            set_field(d, "sp_hash_desc", name, v)
    _lib.fn("sp_hash_desc_defaults")(C.byref(d))
    return _lib.struct_dict(d)


class SpatialHash(_lib.Owned):
    """sp_hash: build the cell table and attribute pools, read them back,
    query them. Arguments left None take the library's defaults
    (surfpart.params: hash size 6067, cell 1.5 or 2 radius for B, radius 3,
    width 4096, threads 0 = the machine's cores: the same hash bit for bit
    at any number); a 0 that would select a default is refused by name."""

    DESTROY = "sp_hash_destroy"

    def __init__(self, method="A", hash_size=None, cell_size=None, offset=None, radius=None,
                 texture_width=None, max_texture_size=None, hash_function="float", threads=None):
        self._handle = None
        d = _lib.HashDesc()
        d.method = _method(method)
        for name, v in (("hash_size", hash_size), ("cell_size", cell_size), ("offset", offset),
                        ("radius", radius), ("texture_width", texture_width),
                        ("max_texture_size", max_texture_size), ("threads", threads)):
            if v is not None:
                set_field(d, "sp_hash_desc", name, v)
        d.hash_function = hash_function_code(hash_function)
        h = C.c_void_p()
        _lib.call("sp_hash_create", C.byref(d), C.byref(h))
        self._handle = h
        _lib.fn("sp_hash_desc_defaults")(C.byref(d))
        self.desc = _lib.struct_dict(d)
        self.hash_function = str(hash_function).lower()
        self.stats = None

    def build(self, positions, velocities=None):
        """Builds the table and pools for the atoms; returns the stats dict
        (sp_hash_stats: added_elements, unique_grid_cells, ...)."""
        x = points_array(positions)
        v = None
        if velocities is not None:
            v = points_array(velocities)
            if v.shape != x.shape:
                raise ValueError(f"velocities: shape {v.shape}, expected {x.shape}")
        _lib.call("sp_hash_build", self._h(), _lib.fptr(x),
                  None if v is None else _lib.fptr(v), len(x))
        st = _lib.HashStats()
        _lib.call("sp_hash_get_stats", self._h(), C.byref(st))
        self.stats = _lib.struct_dict(st)
        return dict(self.stats)

    def textures(self):
        """{"table", "position_pool", "velocity_pool"}: float32 (H, W, 4)
        arrays, as uploaded (row 0 first)."""
        if self.stats is None:
            raise errors.StateError("SP_ERR_STATE: build() first", code=10, name="SP_ERR_STATE")
        s = self.stats
        table = np.zeros((s["table_height"], s["table_width"], 4), np.float32)
        pp = np.zeros((s["pool_height"], s["pool_width"], 4), np.float32)
        vp = np.zeros_like(pp)
        _lib.call("sp_hash_get_textures", self._h(), _lib.fptr(table), _lib.fptr(pp),
                  _lib.fptr(vp))
        return {"table": table, "position_pool": pp, "velocity_pool": vp}

    def query(self, point):
        """The atom indices a surface particle at `point` reads: its bucket
        (A, A_culled) or the 8 corner buckets (B), duplicates kept."""
        p = np.ascontiguousarray(point, dtype=np.float32).reshape(3)
        found = C.c_int()
        _lib.call("sp_hash_query", self._h(), _lib.fptr(p), None, 0, C.byref(found))
        out = np.zeros(max(found.value, 1), np.int32)
        _lib.call("sp_hash_query", self._h(), _lib.fptr(p),
                  out.ctypes.data_as(_lib.c_int32_p), len(out), C.byref(found))
        return out[:found.value].copy()


def hash_indices(points, cell_size, offset, hash_size):
    """Eq 52-53 in the library's float arithmetic: float32 (N,)."""
    p = points_array(points)
    out = np.zeros(len(p), np.float32)
    _lib.call("sp_hash_indices", _lib.fptr(p), len(p), float(cell_size), float(offset),
              int(hash_size), _lib.fptr(out))
    return out


def hash_buckets(points, cell_size, offset, hash_size, hash_function="float"):
    """Eq 52-53 with the library's arithmetic of `hash_function` ("float":
    as hash_indices; "uint32": the integer option): float32 (N,)."""
    p = points_array(points)
    d = _lib.HashDesc()
    for name, v in (("hash_size", hash_size), ("cell_size", cell_size), ("offset", offset)):
        set_field(d, "sp_hash_desc", name, v)
    d.hash_function = hash_function_code(hash_function)
    out = np.zeros(len(p), np.float32)
    _lib.call("sp_hash_buckets", C.byref(d), _lib.fptr(p), len(p), _lib.fptr(out))
    return out
