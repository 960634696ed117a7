"""The scene's small type system: a Spec per key (its type, default and
range) that checks a value and returns it normalised, or raises through
the Ctx naming the key and the bound. The C* specs read their default and
bounds from the library's parameter table (surfpart.params, csrc/params.c),
so the scene and the library cannot disagree; the row is read on first
use, so importing this module does not load the library."""
import copy
import difflib
import json
import math

from .. import params
from ..spatial_hash import FLOAT_EXACT_INT
from .messages import bnum, typename, unknown_key

__all__ = ["AUTO", "MAX_COUNT", "Spec", "Int", "Float", "OptFloat", "FromC", "CFloat", "COptFloat", "CInt",
           "OptInt", "Auto", "AutoFloat", "CAutoFloat", "CAutoInt", "Bool", "Str", "OptStr", "Choice", "Vec3",
           "CVec3", "Points", "Tables", "vec3", "check_table"]

AUTO = "auto"                      # a size derived from the surface (surfpart.sizing)
MAX_COUNT = FLOAT_EXACT_INT - 1    # float-exact indices (csrc: SP_FLOAT_EXACT_INT - 1)


class Spec:
    """A key's type, default and range. check() returns the normalised
    value or raises through ctx."""
    doc = ""

    def __init__(self, default, doc=""):
        self.default = default
        self.doc = doc

    def bound(self):
        return ""


class Int(Spec):
    def __init__(self, default, lo=None, hi=None, doc=""):
        super().__init__(default, doc)
        self.lo, self.hi = lo, hi

    def bound(self):
        if self.lo is not None and self.hi is not None:
            return f"must be in [{self.lo}, {self.hi}]"
        if self.lo is not None:
            return f"must be >= {self.lo}"
        if self.hi is not None:
            return f"must be <= {self.hi}"
        return ""

    def check(self, ctx, key, v):
        if isinstance(v, bool):
            raise ctx.bad(key, v, "must be an integer, not a boolean")
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ctx.bad(key, v, "must be a finite integer")
            if not v.is_integer():
                raise ctx.bad(key, v, "must be an integer")
            v = int(v)
        if not isinstance(v, int):
            raise ctx.bad(key, v, f"must be an integer, not {typename(v)}")
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ctx.bad(key, v, self.bound())
        return v


class Float(Spec):
    """lo/hi with open (exclusive) or closed ends; None: unbounded."""

    def __init__(self, default, lo=None, hi=None, lo_open=False, hi_open=False, sanity_hi=False, doc=""):
        super().__init__(default, doc)
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.sanity_hi = sanity_hi      # hi is only a sanity bound: name the side a value breaks

    def bound(self, v=None):
        lo, hi = self.lo, self.hi
        if self.sanity_hi and v is not None:
            if hi is not None and (v >= hi if self.hi_open else v > hi):
                lo = None
            else:
                hi = None
        if lo is not None and hi is not None:
            return f"must be in {'(' if self.lo_open else '['}{bnum(lo)}, {bnum(hi)}{')' if self.hi_open else ']'}"
        if lo is not None:
            return f"must be {'>' if self.lo_open else '>='} {bnum(lo)}"
        if hi is not None:
            return f"must be {'<' if self.hi_open else '<='} {bnum(hi)}"
        return ""

    def ok(self, v):
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        if self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi):
            return False
        return True

    def check(self, ctx, key, v):
        if isinstance(v, bool):
            raise ctx.bad(key, v, "must be a number, not a boolean")
        if not isinstance(v, (int, float)):
            raise ctx.bad(key, v, f"must be a number, not {typename(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise ctx.bad(key, v, "must be finite")
        if not self.ok(v):
            raise ctx.bad(key, v, self.bound(v))
        return v


class OptFloat(Float):
    """A Float whose default None means "resolved from other keys"."""


class FromC:
    """A spec whose default and bounds are a row of the library's parameter
    table (surfpart.params, csrc/params.c): the library checks the same
    bounds, so the scene and the library cannot disagree. The row is read on
    first use, so importing this module does not load the library."""

    def __init__(self, c_desc, c_name, doc=""):
        self.c_desc, self.c_name, self.doc = c_desc, c_name, doc

    def _row(self):
        return params.param(self.c_desc, self.c_name)

    @property
    def default(self):
        return self._row().default


def _finite_or_none(x):
    return x if math.isfinite(x) else None


class CFloat(FromC, Float):
    sanity_hi = False
    lo = property(lambda s: _finite_or_none(s._row().min))
    hi = property(lambda s: _finite_or_none(s._row().max))
    lo_open = property(lambda s: s._row().min_open)
    hi_open = property(lambda s: s._row().max_open)


class COptFloat(CFloat):
    """A CFloat whose default None means "resolved from other keys"."""
    default = None


class CInt(FromC, Int):
    lo = property(lambda s: int(s._row().min))
    hi = property(lambda s: int(s._row().max))


class OptInt(Int):
    """An Int whose default None means "resolved from other keys"."""


class Auto:
    """A number, or "auto" (a size derived from the surface at run
    time, surfpart.sizing; the pipeline resolves it). Mixed in before a
    number spec."""
    default = AUTO

    def bound(self, v=None):
        base = Float.bound(self, v) if isinstance(self, Float) else Int.bound(self)
        return base + ' or "auto"'

    def check(self, ctx, key, v):
        if v == AUTO:
            return v
        if isinstance(v, str):
            raise ctx.bad(key, v, f'must be {"a number" if isinstance(self, Float) else "an integer"} or "auto"')
        return super().check(ctx, key, v)


class AutoFloat(Auto, Float):
    """A Float, or "auto"."""

    def __init__(self, lo=None, hi=None, lo_open=False, hi_open=False, doc=""):
        Float.__init__(self, AUTO, lo, hi, lo_open=lo_open, hi_open=hi_open, doc=doc)


class CAutoFloat(Auto, CFloat):
    """A CFloat (the library's bounds), or "auto"."""
    default = AUTO


class CAutoInt(Auto, CInt):
    """A CInt (the library's bounds), or "auto"."""
    default = AUTO


class Bool(Spec):
    def check(self, ctx, key, v):
        if not isinstance(v, bool):
            raise ctx.bad(key, v, f"must be true or false, not {typename(v)}")
        return v


class Str(Spec):
    def check(self, ctx, key, v):
        if not isinstance(v, str):
            raise ctx.bad(key, v, f"must be a string, not {typename(v)}")
        return v


class OptStr(Str):
    pass


class Choice(Spec):
    def __init__(self, default, options, doc=""):
        super().__init__(default, doc)
        self.options = tuple(options)

    def bound(self):
        return "must be one of " + ", ".join(json.dumps(o) for o in self.options)

    def check(self, ctx, key, v):
        if not isinstance(v, str):
            raise ctx.bad(key, v, f"must be a string, one of {', '.join(json.dumps(o) for o in self.options)}")
        if v not in self.options:
            m = [o for o in self.options if o.lower() == v.lower()] or \
                difflib.get_close_matches(v, self.options, n=1, cutoff=0.5)
            raise ctx.bad(key, v, self.bound() + (f" (did you mean {json.dumps(m[0])}?)" if m else ""))
        return v


def vec3(ctx, key, v, comp=None):
    if not isinstance(v, list) or len(v) != 3:
        what = f"{len(v)} items" if isinstance(v, list) else typename(v)
        raise ctx.bad(key, v, f"must be an array of 3 numbers, not {what}")
    out = []
    for i, x in enumerate(v):
        k = f"{key}[{i}]"
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ctx.bad(k, x, f"must be a number, not {typename(x)}")
        x = float(x)
        if not math.isfinite(x):
            raise ctx.bad(k, x, "must be finite")
        if comp is not None and not comp.ok(x):
            raise ctx.bad(k, x, comp.bound())
        out.append(x)
    return out


class Vec3(Spec):
    def __init__(self, default, comp=None, nonzero=False, doc=""):
        super().__init__(default, doc)
        self.comp = comp            # a Float giving each component's range
        self.nonzero = nonzero

    def bound(self):
        return "must be an array of 3 finite numbers" + (f" (each {self.comp.bound()[5:]})" if self.comp else "")

    def check(self, ctx, key, v):
        out = vec3(ctx, key, v, self.comp)
        if self.nonzero and not any(out):
            raise ctx.bad(key, v, "must not be the zero vector")
        return out


class CVec3(FromC, Vec3):
    """A Vec3 whose default and component bounds are the library's."""

    def __init__(self, c_desc, c_name, nonzero=False, doc=""):
        super().__init__(c_desc, c_name, doc)
        self.nonzero = nonzero

    @property
    def default(self):
        return list(self._row().default)

    @property
    def comp(self):
        r = self._row()
        if not (math.isfinite(r.min) or math.isfinite(r.max)):
            return None
        return Float(0.0, _finite_or_none(r.min), _finite_or_none(r.max), lo_open=r.min_open, hi_open=r.max_open)


class Points(Spec):
    """An array of [x, y, z] (inline atoms); default None."""

    def check(self, ctx, key, v):
        if not isinstance(v, list):
            raise ctx.bad(key, v, f"must be an array of [x, y, z] arrays, not {typename(v)}")
        if len(v) > MAX_COUNT:
            raise ctx.bad(key, v, f"holds {len(v)} points: at most {MAX_COUNT}")
        return [vec3(ctx, f"{key}[{i}]", p) for i, p in enumerate(v)]


class Tables(Spec):
    """An array of inline tables with their own schema."""

    def __init__(self, schema, doc=""):
        super().__init__([], doc)
        self.schema = schema

    def check(self, ctx, key, v):
        if not isinstance(v, list):
            raise ctx.bad(key, v, f"must be an array of tables, not {typename(v)}")
        out = []
        for i, t in enumerate(v):
            k = f"{key}[{i}]"
            if not isinstance(t, dict):
                raise ctx.bad(k, t, f"must be a table, not {typename(t)}")
            out.append(check_table(ctx, k, t, self.schema))
        return out



def check_table(ctx, prefix, table, schema):
    """The table's values checked by `schema` ({key: Spec}), every key of the
    schema present (defaults filled); an unknown key raises."""
    out = {}
    for k, v in table.items():
        if k not in schema:
            raise unknown_key(ctx, f"{prefix}.{k}", list(schema))
    for k, spec in schema.items():
        key = f"{prefix}.{k}"
        if k in table:
            out[k] = spec.check(ctx, key, table[k])
        else:
            out[k] = copy.deepcopy(spec.default)
    return out
