"""The library's parameter table (csrc/params.c, sp_param_*) in Python:
every number a descriptor holds, with its bounds and the default an
all-zero descriptor resolves to. The C library checks descriptors against
the same table, so the scene schema (surfpart.scene) and the library cannot
disagree about a default or a bound.

    p = param("sp_surface_desc", "radius")
    p.default, p.bound_text()        # 3.0, "must be in [0.001, 10000]"
    p.check(5e5, "surface.radius")   # raises OutOfRangeError naming the key and the bound
"""
import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _lib
from .errors import InvalidArgumentError, OutOfRangeError

TYPES = {0: "int", 1: "float", 2: "uint", 3: "float3"}


def _num(x):
    """A bound as the C messages print it (%.10g)."""
    return f"{x:.10g}"


def _f32(x):
    """A float the C struct held as float32, at its shortest decimal (0.05, not 0.0500000007)."""
    return float(str(np.float32(x)))


@dataclass(frozen=True)
class Param:
    desc: str             # "sp_surface_desc", ...
    name: str             # the field
    type: str             # "int", "float", "uint", "float3"
    min: float
    max: float
    min_open: bool
    max_open: bool
    default: object       # int, float, or a 3-tuple
    derived: bool         # the default depends on other fields (see doc)
    zero_bit: int         # nonzero: the zero_is_value bit that makes 0 a value
    doc: str

    def contains(self, v):
        """Whether the (scalar or component) value v lies within the bounds."""
        if math.isnan(v):
            return False
        lo_ok = v > self.min if self.min_open else v >= self.min
        hi_ok = v < self.max if self.max_open else v <= self.max
        return lo_ok and hi_ok

    def bound_text(self):
        lo, hi = math.isfinite(self.min), math.isfinite(self.max)
        if lo and hi:
            return (f"must be in {'(' if self.min_open else '['}{_num(self.min)}, "
                    f"{_num(self.max)}{')' if self.max_open else ']'}")
        if lo:
            return f"must be {'>' if self.min_open else '>='} {_num(self.min)}"
        if hi:
            return f"must be {'<' if self.max_open else '<='} {_num(self.max)}"
        return "must be finite"

    def check(self, value, key=None):
        """Raises InvalidArgumentError (not finite) or OutOfRangeError (out of
        bounds) naming `key` (default the field) and the bound."""
        key = key or self.name
        for v in (value if self.type == "float3" else (value,)):
            if not math.isfinite(v):
                raise InvalidArgumentError(f"{key} = {value!r}: must be finite")
            if not self.contains(v):
                raise OutOfRangeError(f"{key} = {value!r}: {self.bound_text()}")
        return value


def _from_c(info):
    t = TYPES[info.type]
    if t == "float3":
        d = tuple(_f32(x) for x in info.default_value)
    elif t in ("int", "uint"):
        d = int(info.default_value[0])
    else:
        d = _f32(info.default_value[0])
    return Param(desc=info.desc.decode(), name=info.name.decode(), type=t, min=info.min, max=info.max,
                 min_open=bool(info.min_open), max_open=bool(info.max_open), default=d,
                 derived=bool(info.derived), zero_bit=int(info.zero_bit), doc=info.doc.decode())


@functools.lru_cache(maxsize=1)
def table():
    """{(desc, name): Param} for every row of the library's table."""
    fn = _lib.fn("sp_param_at")
    out = {}
    for i in range(_lib.fn("sp_param_count")()):
        p = _from_c(fn(i).contents)
        out[(p.desc, p.name)] = p
    return out


def param(desc, name):
    """The row of field `name` of struct `desc`; KeyError naming both if absent."""
    try:
        return table()[(desc, name)]
    except KeyError:
        raise KeyError(f"{desc}.{name} is not in the library's parameter table") from None


def set_field(struct, desc, name, value):
    """Sets a descriptor field to a value the caller asked for, zero included:
    where 0 would select the default and the row has a zero_is_value bit,
    the bit is set so that 0 is kept; where it has none, 0 is out of bounds
    (OutOfRangeError naming the field and the bound). Other values are set
    as given and checked by the library."""
    p = param(desc, name)
    is_zero = (not any(value)) if p.type == "float3" else value == 0
    if is_zero:
        if p.zero_bit:
            struct.zero_is_value |= p.zero_bit
        elif not p.contains(0.0):
            raise OutOfRangeError(f"{name} = 0: {p.bound_text()} (0 would select the default; leave it "
                                  f"out to mean the default)")
    if p.type == "float3":
        getattr(struct, name)[:] = [float(x) for x in value]
    elif p.type in ("int", "uint"):
        setattr(struct, name, int(value))
    else:
        setattr(struct, name, float(value))


__all__ = ["Param", "param", "set_field", "table"]
