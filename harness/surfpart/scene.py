"""Scene files: what is in the world and which effects act on it.

A scene is a TOML file (scenes/*.toml). The user's rule: simulate only the
effects a scene calls for. An effect is on when its table is present under
[effects] and its `enabled` is not false; everything else stays off.

    scene = load_scene("scenes/bullet.toml", overrides={"scene.frames": 2})
    x, v = initial_atoms(scene)               # float32 (N, 3) each
    if scene.enabled("repulsion"):
        params = scene.effects["repulsion"]   # every key present, defaults filled
    json.dump(scene.to_dict(), f)

Sections (all optional except [atoms]): [scene], [atoms], [hash], [surface],
[camera], [effects.<name>] for name in EFFECTS. Every key has a default and
a range (SCHEMA below; for every key the C library also takes, both come
from the library's parameter table, surfpart.params, so the two cannot
disagree). Validation is strict:
an unknown key, a wrong type (a string or a boolean where a number goes, a
non-integral float where an integer goes), NaN / inf, an array of the wrong
length, a value out of range, or an inconsistent combination raises
SceneError naming the file, the dotted key and the bound:

    scenes/x.toml: surface.radius = -1.0: must be > 0
    scenes/x.toml: unknown key 'surface.raduis' (did you mean 'surface.radius'?)

so a scene never starts with an invalid value. Things that are legal but
probably not meant (no constraint effect, so the particles never move) go
into Scene.warnings.

Resolved values (filled in at load, so the pipeline need not repeat the
rules): atoms.count is the number of atoms for every shape; atoms.path is
the absolute atom file (or pattern) for shape "file", atoms.sequence whether
it is one file per frame; hash.cell_size is 1.5 (A, A_culled) or
2 * surface.radius (B) when not given; effects.repulsion.radius is
2 * camera.sprite_radius when given as 0 (and the sprite radius is a
number). A 0 given for surface.feedback, effects.repulsion.damping or
camera.background is that value (no feedback, Eq 47 undamped, black), not
"the default".

Sizes that follow the surface: camera.sprite_radius and
effects.repulsion.radius, .resolution and .strength default to "auto", a
documented multiple of the particles' even spacing on the iso-surface
(surfpart.sizing, DEVIATIONS N-SIZE-2), which the pipeline resolves (and
re-evaluates when the surface grows or shrinks); a number keeps working
as before. The thesis presets (scenes/default.toml, the reproductions)
give numbers.
"""
import copy
import datetime
import difflib
import json
import math
import os
import re
import string
import tomllib
from dataclasses import dataclass, field

import numpy as np

from . import io, params, scale
from .atoms import default_rest_atoms
from .atoms import max_dt as atom_max_dt
from .spatial_hash import resolved_desc as hash_desc

__all__ = ["SceneError", "Scene", "load_scene", "parse_scene", "initial_atoms", "atom_frame", "atom_frame_data",
           "parse_overrides", "scripted_motion", "SCHEMA", "EFFECTS", "SHAPES", "camera_kwargs",
           "VARIANTS", "OUTSIDE_SM3_PROFILE", "sm3_departures"]

MAX_COUNT = (1 << 24) - 1          # float-exact indices (csrc: SP_FLOAT_EXACT_INT - 1)
MAX_SEED = (1 << 32) - 1           # sp_surface_seed / sp_neighbours_desc take a uint32
JITTER = 0.01                      # lattice jitter, in units of atoms.spacing
REST_BLOB_SLOW = 5000              # rest_blob relaxes with SPH: slow beyond this many atoms
AUTO = "auto"                      # a size derived from the surface (surfpart.sizing)



class SceneError(ValueError):
    """An invalid scene. str(exc) names the file, the dotted key and what
    is wrong; `path` and `key` (None when not about one key) are kept."""

    def __init__(self, message, path=None, key=None):
        super().__init__(message)
        self.path = path
        self.key = key


# ---------------------------------------------------------------- value specs

def _fmt(v, limit=8):
    """A value as TOML would write it (for messages)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        items = [_fmt(x, limit) for x in v[:limit]]
        if len(v) > limit:
            items.append(f"... ({len(v)} items)")
        return "[" + ", ".join(items) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_fmt(x, limit)}" for k, x in list(v.items())[:limit]) + "}"
    return str(v)


def _typename(v):
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, (datetime.date, datetime.time, datetime.datetime)):
        return "a date/time"
    return type(v).__name__


def _bnum(x):
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


class _Ctx:
    """Where a value came from, for messages."""

    def __init__(self, path, override_keys=()):
        self.path = path
        self.override_keys = set(override_keys)

    def error(self, key, message):
        suffix = ""
        if key is not None and any(key == k or key.startswith(k + ".") or key.startswith(k + "[")
                                   or k.startswith(key + ".") for k in self.override_keys):
            suffix = " (set by an override)"
        return SceneError(f"{self.path}: {message}{suffix}", self.path, key)

    def bad(self, key, value, problem):
        return self.error(key, f"{key} = {_fmt(value)}: {problem}")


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
            raise ctx.bad(key, v, f"must be an integer, not {_typename(v)}")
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
            return f"must be in {'(' if self.lo_open else '['}{_bnum(lo)}, {_bnum(hi)}{')' if self.hi_open else ']'}"
        if lo is not None:
            return f"must be {'>' if self.lo_open else '>='} {_bnum(lo)}"
        if hi is not None:
            return f"must be {'<' if self.hi_open else '<='} {_bnum(hi)}"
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
            raise ctx.bad(key, v, f"must be a number, not {_typename(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise ctx.bad(key, v, "must be finite")
        if not self.ok(v):
            raise ctx.bad(key, v, self.bound(v))
        return v


class OptFloat(Float):
    """A Float whose default None means "resolved from other keys"."""


class _FromC:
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


class CFloat(_FromC, Float):
    sanity_hi = False
    lo = property(lambda s: _finite_or_none(s._row().min))
    hi = property(lambda s: _finite_or_none(s._row().max))
    lo_open = property(lambda s: s._row().min_open)
    hi_open = property(lambda s: s._row().max_open)


class COptFloat(CFloat):
    """A CFloat whose default None means "resolved from other keys"."""
    default = None


class CInt(_FromC, Int):
    lo = property(lambda s: int(s._row().min))
    hi = property(lambda s: int(s._row().max))


class OptInt(Int):
    """An Int whose default None means "resolved from other keys"."""


class _Auto:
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


class AutoFloat(_Auto, Float):
    """A Float, or "auto"."""

    def __init__(self, lo=None, hi=None, lo_open=False, hi_open=False, doc=""):
        Float.__init__(self, AUTO, lo, hi, lo_open=lo_open, hi_open=hi_open, doc=doc)


class CAutoFloat(_Auto, CFloat):
    """A CFloat (the library's bounds), or "auto"."""
    default = AUTO


class CAutoInt(_Auto, CInt):
    """A CInt (the library's bounds), or "auto"."""
    default = AUTO


class Bool(Spec):
    def check(self, ctx, key, v):
        if not isinstance(v, bool):
            raise ctx.bad(key, v, f"must be true or false, not {_typename(v)}")
        return v


class Str(Spec):
    def check(self, ctx, key, v):
        if not isinstance(v, str):
            raise ctx.bad(key, v, f"must be a string, not {_typename(v)}")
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


def _vec3(ctx, key, v, comp=None):
    if not isinstance(v, list) or len(v) != 3:
        what = f"{len(v)} items" if isinstance(v, list) else _typename(v)
        raise ctx.bad(key, v, f"must be an array of 3 numbers, not {what}")
    out = []
    for i, x in enumerate(v):
        k = f"{key}[{i}]"
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ctx.bad(k, x, f"must be a number, not {_typename(x)}")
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
        out = _vec3(ctx, key, v, self.comp)
        if self.nonzero and not any(out):
            raise ctx.bad(key, v, "must not be the zero vector")
        return out


class CVec3(_FromC, Vec3):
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
            raise ctx.bad(key, v, f"must be an array of [x, y, z] arrays, not {_typename(v)}")
        if len(v) > MAX_COUNT:
            raise ctx.bad(key, v, f"holds {len(v)} points: at most {MAX_COUNT}")
        return [_vec3(ctx, f"{key}[{i}]", p) for i, p in enumerate(v)]


class Tables(Spec):
    """An array of inline tables with their own schema."""

    def __init__(self, schema, doc=""):
        super().__init__([], doc)
        self.schema = schema

    def check(self, ctx, key, v):
        if not isinstance(v, list):
            raise ctx.bad(key, v, f"must be an array of tables, not {_typename(v)}")
        out = []
        for i, t in enumerate(v):
            k = f"{key}[{i}]"
            if not isinstance(t, dict):
                raise ctx.bad(k, t, f"must be a table, not {_typename(t)}")
            out.append(_check_table(ctx, k, t, self.schema))
        return out


# ---------------------------------------------------------------- the variant switch

# [scene] variant: the corrected method (the default) or the thesis as
# printed, where it runs as printed (docs/DEVIATIONS.md, column "thesis
# variant"). The thesis variant sets its keys over the scene file's values
# (the shipped scenes spell the corrected ones out), an override (--set)
# still wins, and effect keys apply only to the effects the scene switches
# on. What the printed text cannot run stays corrected in both: Eq 36's
# feedback phi (F - T) (E-1) and Eq 37's velocities (E-2), the guards where
# Eq 36 divides by zero (N-REF-3, lost particles), the corner cells of
# method B read once (N-HASH-B). The printed constants (h = 3, the threshold
# 0.5 c W(0, h'), h' = the drawn particle's diameter) are the defaults
# already.
VARIANTS = {
    "corrected": {},
    "thesis": {
        "surface.collision_filter": False,              # N-HASH-FILTER: colliding cells read
        "surface.max_step": 1e6,                         # N-REF-4: the correction unbounded
        "effects.repulsion.damping": 0.0,                # N-REF-5: Eq 47 undamped
        "effects.repulsion.tangential": False,           # N-REF-6: the raw force integrated
        "effects.repulsion.speed_limit": False,          # N-NEIGH-3: |P_repulsion| unclamped
        "effects.repulsion.rotate_projection": False,    # N-NEIGH-2: one projection direction
        "effects.repulsion.own_pixel": False,            # N-NEIGH-1: the projected pixel's sums
        "effects.dispersion.tilt_inward": False,         # N-DISP-1: Figure 37's tangent plane
    },
}

# Scene values that leave the Shader Model 3.0 profile of the faithful path
# (docs/SM3_PROFILE.md; surfpart_study.sm3_profile.OPTIONS checks them).
OUTSIDE_SM3_PROFILE = {"hash.function": "uint32", "surface.format": "rgba16f",
                       "effects.repulsion.accumulate": "fp32"}


def _apply_variant(raw, overrides):
    """Sets the chosen variant's values in `raw` (the file with the
    overrides applied), except where an override sets the key. Returns the
    variant and notes on the file values it replaced."""
    sc = raw.get("scene")
    variant = sc.get("variant", "corrected") if isinstance(sc, dict) else "corrected"
    notes = []
    if not isinstance(variant, str) or variant not in VARIANTS:
        return variant, notes               # reported by the validation
    for key, value in VARIANTS[variant].items():
        if key in overrides:
            continue
        parts = key.split(".")
        if parts[0] == "effects":
            fx = raw.get("effects")
            t = fx.get(parts[1]) if isinstance(fx, dict) else None
            if t is True:
                t = fx[parts[1]] = {"enabled": True}
            if not isinstance(t, dict) or t.get("enabled") is False:
                continue                    # the effect is not on in the scene
            d, leaf = t, parts[2]
        else:
            d, leaf = raw.setdefault(parts[0], {}), parts[1]
        if not isinstance(d, dict):
            continue                        # reported by the validation
        if leaf in d and d[leaf] != value:
            notes.append(f"scene.variant = \"{variant}\" sets {key} = {_fmt(value)} "
                         f"(the file gives {_fmt(d[leaf])})")
        d[leaf] = value
    return variant, notes


def sm3_departures(scene):
    """The scene's values outside the Shader Model 3.0 profile, as
    "key = value" (empty: the scene stays inside)."""
    out = []
    for key, value in OUTSIDE_SM3_PROFILE.items():
        sec, _, k = key.rpartition(".")
        table = scene.effects.get(sec.split(".")[1], {}) if sec.startswith("effects.") \
            else getattr(scene, sec)
        if table.get(k) == value:
            out.append(f"{key} = {json.dumps(value)}")
    return out


# ---------------------------------------------------------------- the schema

_POS = dict(lo=0.0, lo_open=True)
BLOB = {
    "center": Vec3([0.0, 0.0, 0.0], doc="the ball's centre (added to atoms.center)"),
    "count": Int(50, 1, MAX_COUNT, doc="atoms in this ball"),
    "radius": Float(8.0, **_POS, doc="the ball's radius"),
    "inner_radius": Float(0.0, lo=0.0, doc="a hollow ball: no atom closer to the centre (< radius)"),
    "velocity": Vec3([0.0, 0.0, 0.0], doc="added to atoms.initial_velocity for this ball's atoms"),
}
KEYFRAME = {
    "time": Float(0.0, doc="seconds of scripted time"),
    "offset": Vec3([0.0, 0.0, 0.0], doc="rigid translation of every atom at this time"),
}

SHAPES = ("rest_blob", "cube", "sphere", "box", "blobs", "file", "inline")

# keys that only mean something for some shapes (a warning if given for another)
_SHAPE_KEYS = {
    "size": ("cube", "sphere"), "spacing": ("cube", "sphere", "box"), "blobs": ("blobs",), "extent": ("box",),
    "file": ("file",), "positions": ("inline",), "velocities": ("inline",),
}

SCHEMA = {
    "scene": {
        "name": OptStr(None, doc="default: the file's stem"),
        "description": Str(""),
        "seed": Int(1, 0, MAX_SEED, doc="every random draw of the scene"),
        "frames": Int(1, 1, 100000),
        "steps_per_frame": Int(1, 1, 10000, doc="surface steps per frame"),
        "settle_steps": Int(0, 0, 100000, doc="surface steps before frame 0"),
        "atom_steps_per_frame": Int(1, 0, 10000, doc="SPH steps per frame (0: atoms static)"),
        "variant": Choice("corrected", tuple(VARIANTS),
                          doc="corrected (the default) or thesis: the printed method where it runs "
                              "as printed (VARIANTS; docs/DEVIATIONS.md)"),
        "quality_every": Int(0, 0, 100000, doc="measure coverage, evenness and residual every this many "
                                               "frames and at the last one, into stats.json (0: never)"),
    },
    "atoms": {
        "shape": Choice("rest_blob", SHAPES),
        "count": Int(100, 1, MAX_COUNT, doc="rest_blob: atoms to relax; other shapes: must match if given"),
        "center": Vec3([0.0, 0.0, 0.0], doc="translation of the whole atom set"),
        "size": Float(20.0, **_POS, doc="cube edge / sphere diameter"),
        "spacing": Float(4.8, **_POS, doc="lattice spacing for cube / sphere (4.8: 3.7.1)"),
        "blobs": Tables(BLOB),
        "file": OptStr(None, doc=".npy .npz .ply .vtk .vtu .bgeo .xyz, relative to the scene file; {frame} pattern: one per frame"),
        "positions": Points(None),
        "velocities": Points(None),
        "initial_velocity": Vec3([0.0, 0.0, 0.0], doc="velocity of atoms that come without one"),
        "kernel_radius": CFloat("sp_atoms_desc", "kernel_radius", doc="SPH h (3.7.1)"),
        "rest_density": CFloat("sp_atoms_desc", "rest_density", doc="rho0 (3.7.1)"),
        "mass": CFloat("sp_atoms_desc", "mass", doc="per atom (DEVIATIONS N-ATOMS-1)"),
        "stiffness": CFloat("sp_atoms_desc", "stiffness", doc="k of Eq 4"),
        "viscosity": CFloat("sp_atoms_desc", "viscosity", doc="mu of Eq 17"),
        "dt": CFloat("sp_atoms_desc", "dt", doc="SPH step; <= min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu)"),
        "integrator": Choice("euler", ("euler", "semi_implicit")),
    },
    "hash": {
        "method": Choice("A", ("A", "A_culled", "B")),
        "hash_size": CInt("sp_hash_desc", "hash_size", doc="buckets of Eq 53 (Table 1)"),
        "cell_size": COptFloat("sp_hash_desc", "cell_size", doc="default 1.5; method B: 2 * surface.radius"),
        "offset": CFloat("sp_hash_desc", "offset", doc="c of Eq 52"),
        "function": Choice("float", ("float", "uint32"),
                           doc="Eq 53's arithmetic: float (the thesis') or uint32 (DEVIATIONS N-HASH-UINT; "
                               "outside the Shader Model 3.0 profile)"),
    },
    "surface": {
        "particle_count": CInt("sp_surface_desc", "particle_count"),
        "radius": CFloat("sp_surface_desc", "radius", doc="h of Eq 43 (3.7.1, Figure 22)"),
        "threshold": CFloat("sp_surface_desc", "threshold", doc="T of Eq 24"),
        "feedback": CFloat("sp_surface_desc", "feedback", doc="phi of Eq 36; phi * dt < 2; 0: no feedback"),
        "dt": CFloat("sp_surface_desc", "dt"),
        "max_step": CFloat("sp_surface_desc", "max_step", doc="DEVIATIONS N-REF-4"),
        "kernel": Choice("poly6", ("poly6", "spiky")),
        "format": Choice("rgba32f", ("rgba32f", "rgba16f"),
                         doc="state textures; rgba16f is outside the Shader Model 3.0 profile (the "
                             "GeForce 6 fetched 32-bit float textures only in the vertex stage)"),
        "collision_filter": Bool(True),
        "reseed_lost": Bool(False),
    },
    "camera": {
        "eye": Vec3([0.0, 0.0, 60.0]),
        "target": Vec3([0.0, 0.0, 0.0]),
        "up": Vec3([0.0, 1.0, 0.0], nonzero=True),
        "fov_y_degrees": CFloat("sp_camera", "fov_y_degrees"),
        "width": Int(512, 1, 16384),
        "height": Int(512, 1, 16384),
        "sprite_radius": CAutoFloat("sp_camera", "sprite_radius", doc="world units; auto: SPRITE_PER_D x the "
                                                                      "even spacing d (surfpart.sizing, N-SIZE-2)"),
        "mode": Choice("shaded", ("shaded", "residual", "density"),
                       doc="density: the repulsion density sigma (Eq 45, Figure 36); needs effects.repulsion"),
        "density_ref": CFloat("sp_camera", "density_ref", doc="mode density: the sigma drawn red"),
        "background": CVec3("sp_camera", "background", doc="RGB; [0, 0, 0] is black"),
        "auto_frame": Bool(True, doc="point the camera at the atoms' bounding sphere"),
    },
}

_ON = {"enabled": Bool(True)}
EFFECTS = {
    "sph": dict(_ON),
    "gravity": {**_ON, "g": CVec3("sp_atoms_desc", "gravity", nonzero=True)},
    "walls": {**_ON, "box_min": Vec3([-20.0, -20.0, -20.0]), "box_max": Vec3([20.0, 20.0, 20.0]),
              "stiffness": CFloat("sp_atoms_desc", "wall_stiffness")},
    "bullet": {**_ON, "position": Vec3([-40.0, 0.0, 0.0]), "velocity": Vec3([40.0, 0.0, 0.0]),
               "radius": CFloat("sp_atoms_desc", "bullet_radius"),
               "start_frame": Int(0, 0, doc="the frame at whose start the bullet is at `position`")},
    "scripted_motion": {**_ON, "kind": Choice("velocity", ("velocity", "orbit", "keyframes")),
                        "velocity": Vec3([0.0, 0.0, 0.0]), "axis": Vec3([0.0, 1.0, 0.0], nonzero=True),
                        "center": Vec3([0.0, 0.0, 0.0]), "angular_speed": Float(0.5),
                        "keyframes": Tables(KEYFRAME), "dt": Float(0.05, **_POS)},
    "constraint": {**_ON, "environment": Bool(True, doc="P_env of Eq 37 (off: P = P_repulsion, Figure 12)")},
    "repulsion": {**_ON, "strength": CAutoFloat("sp_neighbours_desc", "strength",
                                                doc="c of Eq 45-46; auto: STRENGTH_NUMBER h'^5 / dt^2"),
                  "radius": AutoFloat(0.0, doc="h' of Eq 45-46; 0: 2 x camera.sprite_radius; auto: "
                                               "REPULSION_PER_D x d"),
                  "damping": CFloat("sp_neighbours_desc", "damping", doc="per second (N-REF-5); 0: Eq 47 exactly"),
                  "resolution": CAutoInt("sp_neighbours_desc", "resolution",
                                         doc="pass-1 image side; auto: PIXELS_PER_D pixels per d"),
                  "tangential": Bool(True, doc="only the tangential part of P_repulsion (N-REF-6)"),
                  "rotate_projection": Bool(True, doc="a new projection direction each step (N-NEIGH-2)"),
                  "speed_limit": Bool(True, doc="|P_repulsion| <= h'/4 per step (N-NEIGH-3)"),
                  "own_pixel": Bool(True, doc="a particle reads only its own pass-2 sums (N-NEIGH-1); "
                                              "false: its projected pixel's, 3.6.4 as printed"),
                  "accumulate": Choice("fp16", ("fp16", "fp32"),
                                       doc="pass 2's blend target: fp16 (RGBA16F, the faithful one) or "
                                           "fp32 (outside the Shader Model 3.0 profile)"),
                  "layers": CInt("sp_neighbours_desc", "layers",
                                 doc="depth-peeled pass-1 layers K (N-NEIGH-PEEL): the K front-most particles "
                                     "of every pixel found"),
                  "search": Choice("scatter", ("scatter", "gather"),
                                   doc="pass 2: scatter (3.6.4's blended sprites, the faithful one) or "
                                       "gather (each particle sums its neighbours in the pass-1 image "
                                       "itself, Eq 47 in the same pass; N-NEIGH-GATHER)")},
    "dispersion": {**_ON, "interval": Float(0.5, **_POS),
                   "factor": CFloat("sp_neighbours_desc", "dispersion_factor", doc="Eq 48 (Figure 36)"),
                   "tilt_inward": Bool(True, doc="the new place tilted into the surface (N-DISP-1); "
                                                 "false: j's tangent plane, Figure 37 as printed"),
                   "placement": Choice("boundary", ("boundary", "exact"),
                                       doc="the new place: on the comparison particle's influence boundary "
                                           "(Figure 37, the default) or exactly onto it (3.3.3's original "
                                           "placement that Figure 37 improves on)")},
    "monopole": dict(_ON),
    # 4.2, beyond the thesis: probes for the parts of the surface
    # no particle has found (surfpart.probes, csrc/adapt.c, N-PROBE-1)
    "probes": {**_ON, "per_step": Int(16, 1, doc="expected probes per constraint step"),
               "cell_per_d": Float(2.0, **_POS, doc="the occupancy cell in units of the even spacing d"),
               "newton_steps": Int(8, 1, 64, doc="Newton steps of a probe onto F = T"),
               "fill": Float(0.0, lo=0.0, hi=1.0, doc="0: a probe lands only where no particle is; f > 0: "
                                                       "also where fewer than f x the even count are "
                                                       "(surfpart.probes.accept_below)"),
               # the adaptive count (N-ADAPT-1): surface.particle_count is the budget
               "adapt": Bool(False, doc="fission and death: the count follows the surface at the spacing d "
                                        "of initial_count particles (needs effects.repulsion)"),
               "initial_count": Int(0, 0, doc="adapt: the particles alive at the start, whose even spacing d "
                                              "the sizes keep; 0: half the budget"),
               "fission": Float(0.8, **_POS, doc="adapt: split where sigma < this x the even density"),
               "death": Float(1.5, **_POS, doc="adapt: die where sigma > this x the even density"),
               "rate": Float(0.2, lo=0.0, hi=1.0, lo_open=True, doc="adapt: probability per step of a "
                                                                    "fission or death")},
}
# effects that move the atoms (they need atom steps)
ATOM_EFFECTS = ("sph", "gravity", "walls", "bullet", "scripted_motion")
_SCRIPT_KEYS = {"velocity": ("velocity",), "orbit": ("axis", "center", "angular_speed"),
                "keyframes": ("keyframes",)}

# ---------------------------------------------------------------- atoms at a simulation's own scale
# A simulation's own scale, box lattices and atom-file sequences: the keys
# this block adds (resolved by _resolve_scale and _resolve_sequence).
SCHEMA["atoms"].update({
    "particle_radius": OptFloat(None, **_POS, doc="the simulation's particle radius r: derives atoms.spacing, "
                                                 "kernel_radius, mass, surface.radius, threshold, max_step and "
                                                 "hash.cell_size (surfpart.scale); each can still be set"),
    "extent": Vec3([1.0, 1.0, 1.0], comp=Float(1.0, **_POS),
                   doc="box: the block's edges; round(extent / spacing) atoms along each, cell-centred"),
    "frame_time": Float(0.0, 0.0, doc="sequences: simulation seconds between two files (0: unknown); "
                                      "converts the files' velocities to the surface clock"),
    "velocities_from": Choice("auto", ("auto", "files", "differences", "none"),
                              doc="sequences: the files' velocities (needs frame_time) or differences of "
                                  "positions between frames, matched by id; auto: files when they carry "
                                  "velocities and frame_time > 0"),
})
SCHEMA["surface"]["atoms_at_rest"] = Bool(False, doc="the atoms rest during the surface steps (they jump once "
                                                     "a frame): Eq 36 without F^q q' (always so for a file "
                                                     "sequence; DEVIATIONS N-SEQ-VELOCITY)")
SCHEMA["scene"]["distribution_steps_per_frame"] = OptInt(None, 0, 10000, doc="of a frame's steps, the first this "
                                                       "many also run the distribution passes (repulsion, "
                                                       "dispersion); default: all")

ALL_KEYS = [f"{s}.{k}" for s, sch in SCHEMA.items() for k in sch] + \
           [f"effects.{e}.{k}" for e, sch in EFFECTS.items() for k in sch]


# ---------------------------------------------------------------- the scene

@dataclass(frozen=True)
class Scene:
    """A validated scene. Treat it as read-only: `with_overrides` gives a
    changed copy. effects holds only the enabled effects, each with every
    key (defaults filled)."""
    path: str
    name: str
    description: str
    variant: str
    seed: int
    frames: int
    steps_per_frame: int
    settle_steps: int
    atom_steps_per_frame: int
    atoms: dict
    hash: dict
    surface: dict
    camera: dict
    effects: dict
    warnings: list
    overrides: dict = field(default_factory=dict)
    base_dir: str = field(default=".", repr=False)
    distribution_steps_per_frame: int = None
    _raw: dict = field(default_factory=dict, repr=False, compare=False)
    quality_every: int = 0

    def enabled(self, name):
        """Whether effect `name` is on. An unknown name is a programming
        error (KeyError naming the known effects)."""
        if name not in EFFECTS:
            raise KeyError(f"unknown effect {name!r}; known: {', '.join(EFFECTS)}")
        return name in self.effects

    def to_dict(self):
        """Plain JSON-ready data (for stats.json)."""
        return {
            "path": self.path, "name": self.name, "description": self.description,
            "variant": self.variant, "sm3_profile_departures": sm3_departures(self), "seed": self.seed, "frames": self.frames, "steps_per_frame": self.steps_per_frame,
            "settle_steps": self.settle_steps, "atom_steps_per_frame": self.atom_steps_per_frame,
            "quality_every": self.quality_every, "distribution_steps_per_frame": self.distribution_steps_per_frame,
            "atoms": copy.deepcopy(self.atoms), "hash": dict(self.hash), "surface": dict(self.surface),
            "camera": copy.deepcopy(self.camera), "effects": copy.deepcopy(self.effects),
            "warnings": list(self.warnings), "overrides": dict(self.overrides),
        }

    def with_overrides(self, overrides):
        """A new Scene: this one's file contents with more overrides on top
        (validated again)."""
        merged = {**self.overrides, **dict(overrides or {})}
        raw = copy.deepcopy(self._raw)
        return _build(raw, self.path, merged, self.base_dir)

    @property
    def seconds_per_frame(self):
        """Surface time per frame (steps_per_frame * surface.dt)."""
        return self.steps_per_frame * self.surface["dt"]

    @property
    def atom_dt(self):
        """The time of one atom step: atoms.dt, or scripted_motion.dt for
        scripted atoms without SPH."""
        if "scripted_motion" in self.effects and "sph" not in self.effects:
            return self.effects["scripted_motion"]["dt"]
        return self.atoms["dt"]


def load_scene(path, overrides=None):
    """Reads and validates a scene file. overrides: {"scene.seed": 3,
    "effects.dispersion.enabled": False, ...} applied before validation
    (an effect name with a bool, e.g. {"effects.sph": False}, switches it).
    Raises SceneError."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise SceneError(f"{path}: no such scene file", path) from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc.strerror or exc}", path) from exc
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start})", path) from None
    return parse_scene(text, path=path, overrides=overrides)


def parse_scene(text, path="<string>", overrides=None, base_dir=None):
    """Validates scene text. path names it in messages; atom files are
    relative to base_dir (default: path's folder, or the working directory
    for "<string>")."""
    path = os.fspath(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _syntax_error(path, text, exc) from None
    if base_dir is None:
        base_dir = os.path.dirname(os.path.abspath(path)) if not path.startswith("<") else os.getcwd()
    return _build(raw, path, dict(overrides or {}), base_dir)


def _syntax_error(path, text, exc):
    msg = str(exc)
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
    lines = text.splitlines()
    if m:
        line, col = int(m.group(1)), int(m.group(2))
        msg = msg[:m.start()]
        where = f"line {line}, column {col}"
    elif msg.endswith("(at end of document)"):
        line = max(1, len(lines))
        msg = msg[:-len("(at end of document)")].rstrip()
        where = f"line {line} (end of file)"
    else:
        line, where = None, "somewhere"
    shown = f"\n    {lines[line - 1].strip()}" if line and 0 < line <= len(lines) else ""
    return SceneError(f"{path}: {where}: TOML syntax error: {msg}{shown}", path)


def parse_overrides(items):
    """["scene.seed=3", "surface.kernel=spiky", "camera.eye=[0, 0, 90]"]
    -> {"scene.seed": 3, ...}: each value is read as a TOML value, or as a
    plain string when it is not one (for command lines)."""
    out = {}
    for item in items:
        if "=" not in item:
            raise SceneError(f"override {item!r}: expected KEY=VALUE, e.g. scene.frames=2")
        k, v = item.split("=", 1)
        k, v = k.strip(), v.strip()
        try:
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except tomllib.TOMLDecodeError:
            out[k] = v
    return out


def _apply_overrides(ctx, raw, overrides):
    for key, value in overrides.items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ctx.error(None, f"override key {key!r}: expected a dotted key such as 'scene.frames'")
        parts = key.split(".")
        d = raw
        for i, p in enumerate(parts[:-1]):
            nxt = d.get(p)
            if nxt is None:
                nxt = d[p] = {}
            elif isinstance(nxt, bool) and parts[:i + 1][0] == "effects" and i == 1:
                nxt = d[p] = {"enabled": nxt}       # effects.x = true, then effects.x.key
            elif not isinstance(nxt, dict):
                where = ".".join(parts[:i + 1])
                raise ctx.error(key, f"override {key!r}: '{where}' is {_typename(nxt)}, not a table")
            d = nxt
        d[parts[-1]] = copy.deepcopy(value)


def _unknown(ctx, key, known, section=None):
    """SceneError for an unknown key, with the closest known one."""
    leaf = key.split(".")[-1]
    cand = difflib.get_close_matches(leaf, known, n=1, cutoff=0.6)
    if cand:
        prefix = key[:len(key) - len(leaf)]
        sugg = prefix + cand[0]
    else:
        same = [k for k in ALL_KEYS if k.split(".")[-1] == leaf]
        if not same:
            same = difflib.get_close_matches(key, ALL_KEYS, n=1, cutoff=0.75)
        sugg = same[0] if same else None
    what = section or "key"
    return ctx.error(key, f"unknown {what} '{key}'" + (f" (did you mean '{sugg}'?)" if sugg else
                                                       f" (known: {', '.join(known)})"))


def _check_table(ctx, prefix, table, schema):
    out = {}
    for k, v in table.items():
        if k not in schema:
            raise _unknown(ctx, f"{prefix}.{k}", list(schema))
    for k, spec in schema.items():
        key = f"{prefix}.{k}"
        if k in table:
            out[k] = spec.check(ctx, key, table[k])
        else:
            out[k] = copy.deepcopy(spec.default)
    return out


def _build(raw, path, overrides, base_dir):
    ctx = _Ctx(path, overrides.keys())
    raw = copy.deepcopy(raw)
    file_raw = copy.deepcopy(raw)
    _apply_overrides(ctx, raw, overrides)
    variant, variant_notes = _apply_variant(raw, overrides)

    sections = list(SCHEMA) + ["effects"]
    for k, v in raw.items():
        if k not in sections:
            if isinstance(v, dict):
                m = difflib.get_close_matches(k, sections, n=1, cutoff=0.6)
                raise ctx.error(k, f"unknown section '[{k}]'" + (f" (did you mean '[{m[0]}]'?)" if m else
                                                                f" (known: {', '.join(sections)})"))
            raise _unknown(ctx, k, sections)
        if not isinstance(v, dict):
            raise ctx.bad(k, v, f"must be a table ([{k}]), not {_typename(v)}")
    if "atoms" not in raw:
        raise ctx.error("atoms", "missing section [atoms]: a scene must say what is in the world "
                                 "(e.g. [atoms] shape = \"rest_blob\")")

    given = {s: set(raw.get(s, {})) for s in SCHEMA}
    res = {s: _check_table(ctx, s, raw.get(s, {}), sch) for s, sch in SCHEMA.items()}

    # effects: tables (or the shorthand `name = true / false`)
    effects_raw = raw.get("effects", {})
    effects, effects_given = {}, {}
    for name, t in effects_raw.items():
        key = f"effects.{name}"
        if name not in EFFECTS:
            m = difflib.get_close_matches(name, list(EFFECTS), n=1, cutoff=0.6)
            raise ctx.error(key, f"unknown effect '{key}'" + (f" (did you mean 'effects.{m[0]}'?)" if m else
                                                             f" (known: {', '.join(EFFECTS)})"))
        if isinstance(t, bool):
            t = {"enabled": t}
        if not isinstance(t, dict):
            raise ctx.bad(key, t, f"must be a table ([{key}]) or true / false, not {_typename(t)}")
        params = _check_table(ctx, key, t, EFFECTS[name])
        if params["enabled"]:
            effects[name] = params
            effects_given[name] = set(t)
    # canonical order, independent of the file's
    effects = {n: effects[n] for n in EFFECTS if n in effects}

    warnings = list(variant_notes)
    sc = res["scene"]
    if sc["name"] is None:
        sc["name"] = os.path.splitext(os.path.basename(path))[0] if not path.startswith("<") else "scene"

    _resolve_scale(ctx, res, given, warnings)
    _resolve_atoms(ctx, res, given["atoms"], effects, base_dir, warnings, given["scene"])
    _cross_checks(ctx, res, given, effects, effects_given, warnings)

    return Scene(path=path, name=sc["name"], description=sc["description"], variant=variant, seed=sc["seed"],
                 frames=sc["frames"], steps_per_frame=sc["steps_per_frame"],
                 settle_steps=sc["settle_steps"], atom_steps_per_frame=sc["atom_steps_per_frame"],
                 quality_every=sc["quality_every"],
                 atoms=res["atoms"], hash=res["hash"], surface=res["surface"], camera=res["camera"],
                 effects=effects, warnings=warnings, overrides=dict(overrides), base_dir=base_dir,
                 _raw=file_raw,
                 distribution_steps_per_frame=sc["distribution_steps_per_frame"])


# ---------------------------------------------------------------- atoms

def _is_pattern(s):
    return "{" in s and "}" in s


def _frame_path(pattern, frame):
    return pattern.format(frame=frame)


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


def _lattice(shape, size, spacing, extent=None):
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


def _lattice_size(shape, size, spacing):
    """len(_lattice(shape, size, spacing)) without building it: the cube's
    n^3; for the ball, the same test as _lattice ((x^2 + y^2) + z^2 <= r^2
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


def _lattice_count(ctx, atoms):
    shape, size, spacing = atoms["shape"], atoms["size"], atoms["spacing"]
    if shape == "box":
        if max(atoms["extent"]) / spacing >= 1e6:
            raise ctx.error("atoms.spacing", f"atoms.extent = {_fmt(atoms['extent'])} with atoms.spacing = "
                                             f"{_fmt(spacing)}: more than {MAX_COUNT} atoms")
        n = math.prod(len(a) for a in _box_axes(atoms["extent"], spacing))
        if n > MAX_COUNT:
            raise ctx.error("atoms.spacing", f"atoms.extent = {_fmt(atoms['extent'])} with atoms.spacing = "
                                             f"{_fmt(spacing)}: {n} atoms, at most {MAX_COUNT}")
        return n
    n_axis = (len(_cube_axis(size, spacing)) if shape == "cube" else len(_sphere_axis(size, spacing))) \
        if size / spacing < 1e6 else None
    if n_axis is None or n_axis ** 3 > 8 * MAX_COUNT:
        raise ctx.error("atoms.spacing", f"atoms.size = {_fmt(size)} with atoms.spacing = {_fmt(spacing)}: "
                                         f"the lattice would hold more than {MAX_COUNT} atoms")
    # counted before anything is built (was SLOW-LATTICE: 1.3 GB and 10 s to reject 1.8e7 points)
    n = _lattice_size(shape, size, spacing)
    if n > MAX_COUNT:
        raise ctx.error("atoms.spacing", f"atoms.size = {_fmt(size)} with atoms.spacing = {_fmt(spacing)}: "
                                         f"{n} atoms, at most {MAX_COUNT}")
    return n


def _read_atoms(ctx, key, path):
    try:
        return io.read_points(path)
    except io.AtomFileError as exc:
        raise ctx.error(key, f"{key}: {exc}") from exc


def _resolve_atoms(ctx, res, given, effects, base_dir, warnings, scene_given=()):
    a = res["atoms"]
    shape = a["shape"]
    for k, shapes in _SHAPE_KEYS.items():
        if k in given and shape not in shapes:
            warnings.append(f"atoms.{k} is ignored for atoms.shape = \"{shape}\" "
                            f"(it is for {' / '.join(shapes)})")
    a["path"] = None
    a["sequence"] = False
    a["paths"] = None
    count_given = "count" in given
    file_velocities = False

    def derived(n, why):
        if count_given and a["count"] != n:
            raise ctx.error("atoms.count", f"atoms.count = {a['count']}: {why} holds {n} atoms "
                                           f"(leave count out, or make them agree)")
        if n < 1:
            raise ctx.error("atoms.count", f"{why} holds no atoms")
        if n > MAX_COUNT:
            raise ctx.error("atoms.count", f"{why} holds {n} atoms: at most {MAX_COUNT}")
        a["count"] = n

    if shape == "rest_blob":
        if a["count"] > REST_BLOB_SLOW:
            warnings.append(f"atoms.count = {a['count']}: rest_blob relaxes every atom with SPH before "
                            f"frame 0, which is slow beyond {REST_BLOB_SLOW} atoms")
    elif shape in ("cube", "sphere", "box"):
        what = f"size {_bnum(a['size'])}" if shape != "box" else f"extent {_fmt(a['extent'])}"
        derived(_lattice_count(ctx, a), f"a {shape} of {what} at spacing {_bnum(a['spacing'])}")
    elif shape == "blobs":
        if not a["blobs"]:
            raise ctx.error("atoms.blobs", "atoms.shape = \"blobs\" needs atoms.blobs = "
                                           "[{center = [x, y, z], count = n, radius = r}, ...]")
        for i, b in enumerate(a["blobs"]):
            if b["inner_radius"] >= b["radius"]:
                raise ctx.bad(f"atoms.blobs[{i}].inner_radius", b["inner_radius"],
                              f"must be < atoms.blobs[{i}].radius = {_bnum(b['radius'])}")
        derived(sum(b["count"] for b in a["blobs"]), f"atoms.blobs ({len(a['blobs'])} blobs)")
    elif shape == "inline":
        if a["positions"] is None:
            raise ctx.error("atoms.positions", "atoms.shape = \"inline\" needs atoms.positions = "
                                               "[[x, y, z], ...]")
        derived(len(a["positions"]), "atoms.positions")
        if a["velocities"] is not None and len(a["velocities"]) != len(a["positions"]):
            raise ctx.error("atoms.velocities", f"atoms.velocities holds {len(a['velocities'])} vectors, "
                                                f"atoms.positions {len(a['positions'])}")
        if a["velocities"] is not None and "initial_velocity" in given:
            warnings.append("atoms.initial_velocity is ignored: atoms.velocities gives every atom's velocity")
    elif shape == "file":
        f = a["file"]
        if not f:
            raise ctx.error("atoms.file", "atoms.shape = \"file\" needs atoms.file = \"path.ply\" "
                                          "(.npy .npz .ply .vtk .vtu .bgeo .xyz; {frame} for one file per frame)")
        full = f if os.path.isabs(f) else os.path.normpath(os.path.join(base_dir, f))
        if os.path.isdir(full):
            a["paths"] = _folder_frames(ctx, f, full)
            frames = res["scene"]["frames"]
            if "frames" not in scene_given:
                res["scene"]["frames"] = frames = len(a["paths"])
            elif frames > len(a["paths"]):
                raise ctx.bad("scene.frames", frames, f"must be <= {len(a['paths'])}, the atom files in "
                                                      f"atoms.file = {_fmt(f)}")
            a["path"], a["sequence"] = full, True
            first = a["paths"][0]
        else:
            first = _resolve_pattern(ctx, res, a, f, full)
        d = _read_atoms(ctx, "atoms.file", first)
        derived(len(d["positions"]), f"atom file {first}")
        if d["velocities"] is not None and "initial_velocity" in given:
            warnings.append(f"atoms.initial_velocity is ignored: {first} holds velocities")
        file_velocities = d["velocities"] is not None and bool(np.any(d["velocities"]))
    _static_velocity_warnings(res, given, effects, file_velocities, warnings)


# effects under which the SPH object steps the atoms with their velocities
_STEPPED = ("sph", "gravity", "walls", "bullet")


def _static_velocity_warnings(res, given, effects, file_velocities, warnings):
    """Velocities the scene loads but the atoms never move with (DEVIATIONS
    N-VEL-1): the velocities of Eq 37 and of Eq 36's F^q q' are the atoms'
    actual motion, zero for static atoms, the script's under scripted
    motion, the files' for a sequence."""
    a, sc = res["atoms"], res["scene"]
    loaded = []
    if "initial_velocity" in given and any(a["initial_velocity"]):
        loaded.append("atoms.initial_velocity")
    if a["shape"] == "inline" and a["velocities"] is not None and np.any(a["velocities"]):
        loaded.append("atoms.velocities")
    if file_velocities and not a["sequence"]:
        loaded.append(f"the velocities in {a['path']}")
    if not loaded:
        return
    if a["sequence"]:
        if "atoms.initial_velocity" in loaded:
            warnings.append("atoms.initial_velocity is ignored: a sequence of files gives the atoms' motion "
                            "(the files' velocities, else the positions' finite differences)")
        return
    stepped = sc["atom_steps_per_frame"] > 0 and any(e in effects for e in _STEPPED)
    if stepped:
        return
    why = ("effects.scripted_motion gives the atoms' velocities"
           if "scripted_motion" in effects and sc["atom_steps_per_frame"] > 0 else
           "the atoms are static (no sph, gravity, walls or bullet steps them), so the velocities of "
           "Eq 37 and Eq 36's F^q q' are zero")
    warnings.append(f"{' and '.join(loaded)} {'is' if len(loaded) == 1 else 'are'} ignored: {why}")


def _resolve_pattern(ctx, res, a, f, full):
    """A single file or a {frame} pattern; returns frame 0's path."""
    seq = _is_pattern(f)
    if seq:
        try:
            fields = [fn for _, fn, _, _ in string.Formatter().parse(f) if fn is not None]
            if any(fn != "frame" for fn in fields):
                raise ValueError(f"only the field {{frame}} is allowed, found "
                                 f"{', '.join('{' + fn + '}' for fn in fields if fn != 'frame')}")
            _frame_path(f, 0)
        except (ValueError, KeyError, IndexError) as exc:
            raise ctx.bad("atoms.file", f, f"not a valid frame pattern ({exc}); "
                                           f"e.g. \"frames/atoms_{{frame:04d}}.ply\"") from None
    ext = os.path.splitext(_frame_path(f, 0) if seq else f)[1].lower()
    if ext not in io.SUFFIXES:
        raise ctx.bad("atoms.file", f, f"extension {ext or '(none)'!r}: must be one of {', '.join(io.SUFFIXES)}")
    a["path"], a["sequence"] = full, seq
    first = _frame_path(full, 0) if seq else full
    if not os.path.isfile(first):
        raise ctx.bad("atoms.file", f, f"atom file {first} not found" + (" (frame 0)" if seq else ""))
    if seq:
        frames = res["scene"]["frames"]
        a["paths"] = [_frame_path(full, i) for i in range(frames)]
        missing = [i for i, q in enumerate(a["paths"]) if not os.path.isfile(q)]
        if missing:
            raise ctx.bad("atoms.file", f, f"atom file {a['paths'][missing[0]]} not found "
                                           f"(frame {missing[0]}; {len(missing)} of scene.frames = "
                                           f"{frames} missing)")
    return first


def _frame_number(name):
    """The last integer in a file's stem (frame_0012.vtk -> 12), else None."""
    m = re.findall(r"\d+", os.path.splitext(name)[0])
    return int(m[-1]) if m else None


def _folder_frames(ctx, f, full):
    """A folder of atom files as one sequence: the files of the readable
    suffixes, ordered by the last number in their names (frame_2 before
    frame_10); one suffix only, and no two files with the same number."""
    files = sorted(n for n in os.listdir(full) if os.path.isfile(os.path.join(full, n))
                   and os.path.splitext(n)[1].lower() in io.SUFFIXES)
    if not files:
        raise ctx.bad("atoms.file", f, f"the folder {full} holds no atom files ({', '.join(io.SUFFIXES)})")
    exts = sorted({os.path.splitext(n)[1].lower() for n in files})
    if len(exts) > 1:
        raise ctx.bad("atoms.file", f, f"the folder {full} holds atom files of {len(exts)} kinds "
                                       f"({', '.join(exts)}): one sequence has one format")
    nums = [_frame_number(n) for n in files]
    if None in nums:
        raise ctx.bad("atoms.file", f, f"{files[nums.index(None)]} in {full} has no frame number in its name")
    order = sorted(range(len(files)), key=lambda i: nums[i])
    for i, j in zip(order, order[1:]):
        if nums[i] == nums[j]:
            raise ctx.bad("atoms.file", f, f"{files[i]} and {files[j]} in {full} have the same frame number "
                                           f"{nums[i]}")
    return [os.path.join(full, files[i]) for i in order]


def _resolve_scale(ctx, res, given, warnings):
    """atoms.particle_radius r: the sizes surfpart.scale derives from it,
    for every key the scene does not set itself."""
    a, s, h = res["atoms"], res["surface"], res["hash"]
    r = a["particle_radius"]
    if r is None:
        return
    ga, gs, gh = given["atoms"], given["surface"], given["hash"]
    if "spacing" not in ga:
        a["spacing"] = scale.SPACING * r
    if "kernel_radius" not in ga:
        a["kernel_radius"] = scale.KERNEL_RADIUS * r
    if "mass" not in ga:
        a["mass"] = a["rest_density"] * (scale.SPACING * r) ** 3
    try:
        d = scale.derived(r, surface_radius=s["radius"] if "radius" in gs else None, kernel=s["kernel"],
                          method=h["method"])
    except ValueError as exc:
        raise ctx.error("atoms.particle_radius", f"atoms.particle_radius = {_fmt(r)}: {exc}") from None
    for key, sec, g, name in (("surface_radius", s, gs, "radius"), ("threshold", s, gs, "threshold"),
                              ("max_step", s, gs, "max_step"), ("cell_size", h, gh, "cell_size")):
        if name not in g:
            sec[name] = d[key]
    if "hash_size" not in gh:
        h["hash_size"] = None          # sized from the atoms by the pipeline (surfpart.frames)


def _translate(x, center):
    if any(center):
        x = (x.astype(np.float64) + np.asarray(center, np.float64)).astype(np.float32)
    return x


def initial_atoms(scene):
    """(positions, velocities) of frame 0, float32 (N, 3) each, N =
    scene.atoms["count"]; deterministic for scene.seed."""
    a = scene.atoms
    shape, n = a["shape"], a["count"]
    v = None
    rng = np.random.default_rng(scene.seed)
    if shape == "rest_blob":
        x = np.asarray(default_rest_atoms(seed=scene.seed, count=n), dtype=np.float32)
        x = _translate(x, a["center"])
    elif shape in ("cube", "sphere", "box"):
        g = _lattice(shape, a["size"], a["spacing"], a["extent"])
        # jitter so that no atom lies on a hash cell boundary by accident
        g = g + rng.uniform(-JITTER, JITTER, g.shape) * a["spacing"]
        x = (g + np.asarray(a["center"])).astype(np.float32)
    elif shape == "blobs":
        parts = []
        for b in a["blobs"]:
            d = rng.normal(size=(b["count"], 3))
            norm = np.linalg.norm(d, axis=1, keepdims=True)
            norm[norm == 0] = 1.0
            u = rng.random((b["count"], 1))
            if b["inner_radius"] > 0.0:    # uniform in volume between inner_radius and radius
                r0, r1 = b["inner_radius"] ** 3, b["radius"] ** 3
                r = (r0 + (r1 - r0) * u) ** (1.0 / 3.0)
            else:
                r = b["radius"] * u ** (1.0 / 3.0)
            parts.append(d / norm * r + np.asarray(b["center"]))
        x = (np.concatenate(parts) + np.asarray(a["center"])).astype(np.float32)
        v = np.concatenate([np.broadcast_to(np.asarray(b["velocity"], np.float64), (b["count"], 3))
                            for b in a["blobs"]]) + np.asarray(a["initial_velocity"], np.float64)
    elif shape == "inline":
        x = _translate(np.asarray(a["positions"], dtype=np.float32).reshape(-1, 3), a["center"])
        if a["velocities"] is not None:
            v = np.asarray(a["velocities"], dtype=np.float32).reshape(-1, 3)
    elif shape == "file":
        first = a["paths"][0] if a["sequence"] else a["path"]
        d = _read_atoms(_Ctx(scene.path), "atoms.file", first)
        x = _translate(d["positions"], a["center"])
        v = d["velocities"]
    else:   # pragma: no cover - validated at load
        raise SceneError(f"{scene.path}: atoms.shape = {shape!r}")
    if len(x) != n:
        raise SceneError(f"{scene.path}: atoms: built {len(x)} atoms, atoms.count = {n}", scene.path,
                         "atoms.count")
    if v is None:
        v = np.broadcast_to(np.asarray(a["initial_velocity"], np.float32), x.shape)
    x = np.ascontiguousarray(x, dtype=np.float32)
    v = np.array(v, dtype=np.float32, copy=True)
    if not (np.isfinite(x).all() and np.isfinite(v).all()):
        raise SceneError(f"{scene.path}: atoms: non-finite positions or velocities after translation "
                         f"by atoms.center", scene.path, "atoms.center")
    return x, v


def atom_frame(scene, frame, velocities=False):
    """The atoms of `frame` for a file sequence (atoms.file with {frame}, or
    a folder): positions float32 (N, 3), or (positions, velocities or None)
    with velocities=True. None when the scene is not a sequence. The atom
    count may change from frame to frame (emitters, deleted particles).
    Raises SceneError naming a missing or malformed frame file."""
    d = atom_frame_data(scene, frame)
    if d is None:
        return None
    return (d["positions"], d["velocities"]) if velocities else d["positions"]


def atom_frame_data(scene, frame):
    """{"positions", "velocities", "ids"} of `frame` of a sequence (positions
    translated by atoms.center; velocities and ids as the file holds them,
    or None); None when the scene is not a sequence."""
    a = scene.atoms
    if a["shape"] != "file" or not a["sequence"]:
        return None
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or frame < 0:
        raise SceneError(f"{scene.path}: atom_frame: frame = {frame!r}: must be an integer >= 0",
                         scene.path, "atoms.file")
    paths = a.get("paths")
    p = paths[frame] if paths and frame < len(paths) else _frame_path(a["path"], int(frame))
    if not os.path.isfile(p):
        raise SceneError(f"{scene.path}: atoms.file = {_fmt(a['file'])}: atom file {p} not found "
                         f"(frame {frame})", scene.path, "atoms.file")
    d = _read_atoms(_Ctx(scene.path), "atoms.file", p)
    if len(d["positions"]) > MAX_COUNT:
        raise SceneError(f"{scene.path}: atoms.file: {p} holds {len(d['positions'])} atoms: at most "
                         f"{MAX_COUNT} (frame {frame})", scene.path, "atoms.file")
    return {"positions": _translate(d["positions"], a["center"]), "velocities": d["velocities"],
            "ids": d["ids"], "path": p}


def scripted_motion(scene, x0, t):
    """Positions and velocities (float32) of the atoms x0 under
    effects.scripted_motion at scripted time t (seconds; t = steps * dt):
    velocity: x0 + v t; orbit: x0 rotated about `axis` through `center` by
    angular_speed t (right-handed); keyframes: x0 + the offset interpolated
    linearly between keyframes (held before the first and after the last).
    x0 unchanged when the effect is off."""
    x0 = np.asarray(x0, dtype=np.float64)
    if "scripted_motion" not in scene.effects:
        return x0.astype(np.float32), np.zeros_like(x0, dtype=np.float32)
    p = scene.effects["scripted_motion"]
    kind = p["kind"]
    if kind == "velocity":
        vel = np.asarray(p["velocity"], np.float64)
        x, v = x0 + vel * t, np.broadcast_to(vel, x0.shape)
    elif kind == "orbit":
        k = np.asarray(p["axis"], np.float64)
        k = k / np.linalg.norm(k)
        c = np.asarray(p["center"], np.float64)
        w = p["angular_speed"]
        th = w * t
        r = x0 - c
        cos, sin = math.cos(th), math.sin(th)
        rot = r * cos + np.cross(k, r) * sin + np.outer(r @ k, k) * (1 - cos)   # Rodrigues
        x = c + rot
        v = w * np.cross(k, rot)
    else:
        kf = p["keyframes"]
        times = np.array([f["time"] for f in kf])
        offs = np.array([f["offset"] for f in kf])
        off = np.array([np.interp(t, times, offs[:, i]) for i in range(3)])
        if len(kf) > 1 and times[0] <= t < times[-1]:
            j = int(np.searchsorted(times, t, side="right")) - 1
            vel = (offs[j + 1] - offs[j]) / (times[j + 1] - times[j])
        else:
            vel = np.zeros(3)
        x, v = x0 + off, np.broadcast_to(vel, x0.shape)
    return x.astype(np.float32), np.array(v, dtype=np.float32)


def camera_kwargs(scene):
    """The [camera] keys that surfpart.surface.Camera takes."""
    c = scene.camera
    return {k: (tuple(c[k]) if isinstance(c[k], list) else c[k])
            for k in ("eye", "target", "up", "fov_y_degrees", "sprite_radius", "mode", "background",
                      "density_ref")}


# ---------------------------------------------------------------- cross checks

def _cross_checks(ctx, res, given, effects, effects_given, warnings):
    sc, a, h, s, cam = res["scene"], res["atoms"], res["hash"], res["surface"], res["camera"]

    # hash: the cell size default depends on the method (the library's rule)
    if h["cell_size"] is None:
        h["cell_size"] = hash_desc(h["method"], radius=s["radius"])["cell_size"]
    elif h["method"] == "B" and h["cell_size"] < 2.0 * s["radius"]:
        raise ctx.bad("hash.cell_size", h["cell_size"],
                      f"must be >= 2 * surface.radius = {_bnum(2.0 * s['radius'])} for hash.method = \"B\" "
                      f"(8 corner queries, 3.7.2)")

    # surface: Euler stability of Eq 33 (csrc/surface.c)
    if s["feedback"] * s["dt"] >= 2.0:
        raise ctx.bad("surface.feedback", s["feedback"],
                      f"surface.feedback * surface.dt = {_bnum(s['feedback'] * s['dt'])}: must be < 2 "
                      f"(Euler stability of Eq 33)")
    # A threshold the slab rule derived (atoms.particle_radius) is above 1 by
    # design (isolated atoms, droplets, have no surface: DEVIATIONS N-SCALE-T,
    # measured by bench splashsurf); one set by hand is probably a mistake.
    if s["threshold"] >= 1.0 and (a["particle_radius"] is None or "threshold" in given["surface"]):
        warnings.append(f"surface.threshold = {_fmt(s['threshold'])}: with c = 1 / W(0, h) a lone atom "
                        f"peaks at F = 1, so only overlapping atoms have a surface")

    # camera
    eye, tgt, up = (np.asarray(cam[k]) for k in ("eye", "target", "up"))
    view = tgt - eye
    if not np.any(view):
        raise ctx.bad("camera.target", cam["target"], "must differ from camera.eye")
    if np.linalg.norm(np.cross(view, up)) <= 1e-6 * np.linalg.norm(view) * np.linalg.norm(up):
        raise ctx.bad("camera.up", cam["up"], "must not be parallel to camera.target - camera.eye")

    # effects and what they need
    if "dispersion" in effects and "repulsion" not in effects:
        raise ctx.error("effects.dispersion", "effects.dispersion needs effects.repulsion (the densities of "
                                              "Eq 48 come from its neighbour search): add [effects.repulsion] "
                                              "or disable effects.dispersion")
    if "probes" in effects and "constraint" not in effects:
        raise ctx.error("effects.probes", "effects.probes needs effects.constraint (a probe runs inside the "
                                          "constraint pass): add [effects.constraint] or disable effects.probes")
    if "probes" in effects and effects["probes"]["per_step"] > s["particle_count"]:
        raise ctx.bad("effects.probes.per_step", effects["probes"]["per_step"],
                      f"must be in [1, surface.particle_count = {s['particle_count']}]")
    if "probes" in effects and effects["probes"]["adapt"]:
        pr = effects["probes"]
        if "repulsion" not in effects:
            raise ctx.error("effects.probes.adapt", "effects.probes.adapt needs effects.repulsion (fission and "
                                                    "death read the densities of Eq 45)")
        if pr["initial_count"] > s["particle_count"]:
            raise ctx.bad("effects.probes.initial_count", pr["initial_count"],
                          f"must be in [0, surface.particle_count = {s['particle_count']}] (the budget)")
        if not pr["fission"] < pr["death"]:
            raise ctx.bad("effects.probes.fission", pr["fission"],
                          f"must be < effects.probes.death = {_bnum(pr['death'])}")
    if "monopole" in effects and h["method"] != "B":
        raise ctx.error("effects.monopole", f"effects.monopole needs hash.method = \"B\" (the Adaptive "
                                            f"Monopole Approximation, 3.8.4, works on cells of "
                                            f"2 * radius); hash.method = \"{h['method']}\"")
    if cam["mode"] == "density" and "repulsion" not in effects:
        raise ctx.error("camera.mode", "camera.mode = \"density\" draws the particle densities of the "
                                       "repulsion pass (Eq 45): it needs effects.repulsion")
    if "walls" in effects:
        w = effects["walls"]
        for i in range(3):
            if not w["box_min"][i] < w["box_max"][i]:
                raise ctx.bad(f"effects.walls.box_min[{i}]", w["box_min"][i],
                              f"must be < effects.walls.box_max[{i}] = {_fmt(w['box_max'][i])}")
    if "repulsion" in effects:
        r = effects["repulsion"]
        if r["layers"] > 1 and r["own_pixel"] is False:
            raise ctx.bad("effects.repulsion.own_pixel", False,
                          f"needs layers = 1 (a peeled image stores each particle once; layers = {r['layers']})")
        if r["search"] == "gather":
            # the gather pass has no pass-2 target and every particle sums its own terms
            for key, bad in (("accumulate", "fp32"), ("own_pixel", False)):
                if r[key] == bad:
                    raise ctx.bad(f"effects.repulsion.{key}", bad,
                                  "only applies to search = \"scatter\" (the gather pass has no pass-2 "
                                  "target to blend or read back)")
        if r["radius"] == AUTO or cam["sprite_radius"] == AUTO:
            pass    # 0 with an auto sprite radius: resolved by the pipeline (surfpart.sizing)
        elif r["radius"] == 0.0:
            r["radius"] = 2.0 * cam["sprite_radius"]
        elif r["radius"] < 2.0 * cam["sprite_radius"]:
            warnings.append(f"effects.repulsion.radius = {_fmt(r['radius'])} is smaller than the drawn disc "
                            f"(2 * camera.sprite_radius = {_bnum(2.0 * cam['sprite_radius'])}): particles may "
                            f"overlap when rendered (3.7.3)")
    if "scripted_motion" in effects:
        m = effects["scripted_motion"]
        kind, gk = m["kind"], effects_given["scripted_motion"]
        for k in ("velocity", "axis", "center", "angular_speed", "keyframes"):
            if k in gk and k not in _SCRIPT_KEYS[kind]:
                warnings.append(f"effects.scripted_motion.{k} is ignored for kind = \"{kind}\"")
        if kind == "keyframes":
            kf = m["keyframes"]
            if not kf:
                raise ctx.error("effects.scripted_motion.keyframes",
                                "effects.scripted_motion.kind = \"keyframes\" needs keyframes = "
                                "[{time = 0.0, offset = [0, 0, 0]}, {time = 1.0, offset = [...]}, ...]")
            for i in range(1, len(kf)):
                if not kf[i]["time"] > kf[i - 1]["time"]:
                    raise ctx.bad(f"effects.scripted_motion.keyframes[{i}].time", kf[i]["time"],
                                  f"must be > keyframes[{i - 1}].time = {_fmt(kf[i - 1]['time'])} "
                                  f"(times strictly increasing)")
        elif kind == "velocity" and not any(m["velocity"]):
            warnings.append("effects.scripted_motion: kind = \"velocity\" with velocity = [0, 0, 0] "
                            "moves nothing")
        elif kind == "orbit" and m["angular_speed"] == 0.0:
            warnings.append("effects.scripted_motion: kind = \"orbit\" with angular_speed = 0 moves nothing")
        if "sph" in effects:
            warnings.append("effects.scripted_motion with effects.sph: the script and the fluid dynamics "
                            "both move the atoms (metaball animation is scripted motion without sph)")
    if "bullet" in effects:
        b = effects["bullet"]
        if b["start_frame"] >= sc["frames"]:
            warnings.append(f"effects.bullet.start_frame = {b['start_frame']} >= scene.frames = "
                            f"{sc['frames']}: the bullet never fires")
        if not any(b["velocity"]):
            warnings.append("effects.bullet.velocity = [0, 0, 0]: the bullet stands still")

    moving = [e for e in ATOM_EFFECTS if e in effects]
    if a["sequence"]:
        if moving:
            raise ctx.error(f"effects.{moving[0]}",
                            f"atoms.file is one file per frame, so the atoms' motion comes from the files: "
                            f"effects.{moving[0]} cannot act on them (disable it, or use a single file)")
    elif sc["atom_steps_per_frame"] == 0:
        if moving:
            warnings.append(f"scene.atom_steps_per_frame = 0: the atoms are static, so "
                            f"{', '.join('effects.' + e for e in moving)} never act")
    else:
        if not moving:
            # a velocity alone moves nothing: the atoms move only under an effect (N-VEL-1)
            warnings.append(f"scene.atom_steps_per_frame = {sc['atom_steps_per_frame']} but nothing moves "
                            f"the atoms (no sph, gravity, walls, bullet or scripted_motion): set it to 0 "
                            f"to skip the atom steps")
        # the SPH time-step bound (csrc/atoms.c sp_atoms_max_dt)
        k, mu, dt, hk = a["stiffness"], a["viscosity"], a["dt"], a["kernel_radius"]
        max_dt = atom_max_dt(count=1, kernel_radius=hk, rest_density=a["rest_density"], mass=a["mass"],
                             stiffness=k, viscosity=mu, dt=dt)   # the library's bound (csrc/atoms.c)
        if dt > max_dt * (1 + 1e-6):
            raise ctx.bad("atoms.dt", dt, f"{'(the default) ' if 'dt' not in given['atoms'] else ''}must be "
                          f"<= {max_dt:.6g} = min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu) for h = {_bnum(hk)}, "
                          f"k = {_bnum(k)}, rho0 = {_bnum(a['rest_density'])}, mu = {_bnum(mu)}")
        if moving:
            atom_dt = effects["scripted_motion"]["dt"] if ("scripted_motion" in effects and
                                                           "sph" not in effects) else dt
            t_atoms = sc["atom_steps_per_frame"] * atom_dt
            t_surf = sc["steps_per_frame"] * s["dt"]
            if abs(t_atoms - t_surf) > 1e-9 * max(t_atoms, t_surf):
                warnings.append(f"time per frame differs: atoms {t_atoms:g} s (scene.atom_steps_per_frame "
                                f"* {atom_dt:g}), surface {t_surf:g} s (scene.steps_per_frame * surface.dt): "
                                f"the surface lags or leads the atoms")

    if "constraint" not in effects:
        warnings.append("no [effects.constraint]: the surface particles are not constrained (Eq 36) and "
                        "do not move to the surface")
        if "repulsion" in effects:
            warnings.append("effects.repulsion without effects.constraint: the particles drift off the surface")
    if "dispersion" in effects:
        if effects["dispersion"]["interval"] < s["dt"]:
            warnings.append(f"effects.dispersion.interval = {_fmt(effects['dispersion']['interval'])} s is "
                            f"shorter than one surface step ({_fmt(s['dt'])} s): dispersion every step")
