"""Loading a scene: the TOML text read, the overrides and the variant
applied, every section checked against the schema, the sizes that
atoms.particle_radius derives filled in, the atoms resolved and the checks
across keys run; the result is a Scene."""
import copy
import difflib
import os
import re
import tomllib
from dataclasses import dataclass, field

from .. import sph_scale
from .build_atoms import resolve_atoms
from .checks import run_checks
from .messages import Ctx, SceneError, fmt, typename, unknown_key
from .schema import ALL_KEYS, EFFECTS, SCHEMA, atom_dt
from .specs import check_table
from .variants import apply_variant, sm3_departures

__all__ = ["Scene", "load_scene", "parse_scene", "parse_overrides", "camera_kwargs"]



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
        scripted atoms without SPH (schema.atom_dt)."""
        return atom_dt(self.atoms, self.effects)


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
                raise ctx.error(key, f"override {key!r}: '{where}' is {typename(nxt)}, not a table")
            d = nxt
        d[parts[-1]] = copy.deepcopy(value)



def _build(raw, path, overrides, base_dir):
    ctx = Ctx(path, overrides.keys(), ALL_KEYS)
    raw = copy.deepcopy(raw)
    file_raw = copy.deepcopy(raw)
    _apply_overrides(ctx, raw, overrides)
    variant, variant_notes = apply_variant(raw, overrides)

    sections = list(SCHEMA) + ["effects"]
    for k, v in raw.items():
        if k not in sections:
            if isinstance(v, dict):
                m = difflib.get_close_matches(k, sections, n=1, cutoff=0.6)
                raise ctx.error(k, f"unknown section '[{k}]'" + (f" (did you mean '[{m[0]}]'?)" if m else
                                                                f" (known: {', '.join(sections)})"))
            raise unknown_key(ctx, k, sections)
        if not isinstance(v, dict):
            raise ctx.bad(k, v, f"must be a table ([{k}]), not {typename(v)}")
    if "atoms" not in raw:
        raise ctx.error("atoms", "missing section [atoms]: a scene must say what is in the world "
                                 "(e.g. [atoms] shape = \"rest_blob\")")

    given = {s: set(raw.get(s, {})) for s in SCHEMA}
    res = {s: check_table(ctx, s, raw.get(s, {}), sch) for s, sch in SCHEMA.items()}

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
            raise ctx.bad(key, t, f"must be a table ([{key}]) or true / false, not {typename(t)}")
        params = check_table(ctx, key, t, EFFECTS[name])
        if params["enabled"]:
            effects[name] = params
            effects_given[name] = set(t)
    # canonical order, independent of the file's
    effects = {n: effects[n] for n in EFFECTS if n in effects}

    warnings = list(variant_notes)
    sc = res["scene"]
    if sc["name"] is None:
        sc["name"] = os.path.splitext(os.path.basename(path))[0] if not path.startswith("<") else "scene"

    _resolve_scale(ctx, res, given)
    loaded = resolve_atoms(ctx, res, given["atoms"], effects, base_dir, warnings, given["scene"])
    run_checks(ctx, res, given, effects, effects_given, warnings, loaded)

    return Scene(path=path, name=sc["name"], description=sc["description"], variant=variant, seed=sc["seed"],
                 frames=sc["frames"], steps_per_frame=sc["steps_per_frame"],
                 settle_steps=sc["settle_steps"], atom_steps_per_frame=sc["atom_steps_per_frame"],
                 quality_every=sc["quality_every"],
                 atoms=res["atoms"], hash=res["hash"], surface=res["surface"], camera=res["camera"],
                 effects=effects, warnings=warnings, overrides=dict(overrides), base_dir=base_dir,
                 _raw=file_raw,
                 distribution_steps_per_frame=sc["distribution_steps_per_frame"])


def _resolve_scale(ctx, res, given):
    """atoms.particle_radius r: the sizes surfpart.sph_scale derives from
    it, for every key the scene does not set itself, each within its key's
    bounds (the library's: surfpart.params) or refused naming r."""
    a, s, h = res["atoms"], res["surface"], res["hash"]
    r = a["particle_radius"]
    if r is None:
        return
    gs = given["surface"]
    try:
        d = sph_scale.derived(r, surface_radius=s["radius"] if "radius" in gs else None, kernel=s["kernel"],
                              method=h["method"], rest_density=a["rest_density"])
    except ValueError as exc:
        raise ctx.error("atoms.particle_radius", f"atoms.particle_radius = {fmt(r)}: {exc}") from None
    for key, sec, name in (("spacing", "atoms", "spacing"), ("kernel_radius", "atoms", "kernel_radius"),
                           ("mass", "atoms", "mass"), ("surface_radius", "surface", "radius"),
                           ("threshold", "surface", "threshold"), ("max_step", "surface", "max_step"),
                           ("cell_size", "hash", "cell_size")):
        if name in given[sec]:
            continue
        spec, v = SCHEMA[sec][name], d[key]
        if not spec.ok(v):
            raise ctx.error("atoms.particle_radius", f"atoms.particle_radius = {fmt(r)}: derives {sec}.{name} = "
                                                     f"{fmt(v)}, which {spec.bound(v)}")
        res[sec][name] = v
    if "hash_size" not in given["hash"]:
        h["hash_size"] = None          # sized from the atoms by the pipeline (surfpart.sequence)


def camera_kwargs(scene):
    """The [camera] keys that surfpart.surface.Camera takes."""
    c = scene.camera
    return {k: (tuple(c[k]) if isinstance(c[k], list) else c[k])
            for k in ("eye", "target", "up", "fov_y_degrees", "sprite_radius", "mode", "background",
                      "density_ref")}

