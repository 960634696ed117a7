"""Atom building: the atom keys resolved at load (the count of every
shape, the file or sequence, the warnings about keys and velocities that do
nothing), the atoms of frame 0 (initial_atoms) and the scripted motion's
formula (scripted_motion)."""
import math
import os

import numpy as np

from ..atoms import default_rest_atoms
from .atom_files import check_atom_range, folder_frames, read_atoms, resolve_pattern, translate
from .lattice import JITTER, lattice, lattice_count
from .messages import Ctx, SceneError, bnum, fmt
from .schema import SHAPE_KEYS, SPH_EFFECTS
from .specs import MAX_COUNT

__all__ = ["resolve_atoms", "initial_atoms", "scripted_motion", "REST_BLOB_SLOW"]

REST_BLOB_SLOW = 5000              # rest_blob relaxes with SPH: slow beyond this many atoms


def resolve_atoms(ctx, res, given, effects, base_dir, warnings, scene_given=()):
    """Resolves atoms.count, .path, .sequence and .paths in res["atoms"] for
    its shape, reading the (first) atom file. Returns the atoms it read,
    (key, source, positions translated by atoms.center), for the range check
    once the hash keys are resolved; None for the shapes built later."""
    a = res["atoms"]
    shape = a["shape"]
    for k, shapes in SHAPE_KEYS.items():
        if k in given and shape not in shapes:
            warnings.append(f"atoms.{k} is ignored for atoms.shape = \"{shape}\" "
                            f"(it is for {' / '.join(shapes)})")
    a["path"] = None
    a["sequence"] = False
    a["paths"] = None
    count_given = "count" in given
    file_velocities = False
    loaded = None

    def derived(n, why):
        if count_given and a["count"] != n:
            raise ctx.error("atoms.count", f"atoms.count = {a['count']}: {why} holds {n} atoms "
                                           f"(leave count out, or make them agree)")
        if n < 1:
            key = {"file": "atoms.file", "inline": "atoms.positions"}.get(shape, "atoms.count")
            raise ctx.error(key, f"{why} holds no atoms" + ("" if why.startswith(key) else
                                                             f" ({key}: at least 1 atom)"))
        if n > MAX_COUNT:
            raise ctx.error("atoms.count", f"{why} holds {n} atoms: at most {MAX_COUNT}")
        a["count"] = n

    if shape == "rest_blob":
        if a["count"] > REST_BLOB_SLOW:
            warnings.append(f"atoms.count = {a['count']}: rest_blob relaxes every atom with SPH before "
                            f"frame 0, which is slow beyond {REST_BLOB_SLOW} atoms")
    elif shape in ("cube", "sphere", "box"):
        what = f"size {bnum(a['size'])}" if shape != "box" else f"extent {fmt(a['extent'])}"
        derived(lattice_count(ctx, a), f"a {shape} of {what} at spacing {bnum(a['spacing'])}")
    elif shape == "blobs":
        if not a["blobs"]:
            raise ctx.error("atoms.blobs", "atoms.shape = \"blobs\" needs atoms.blobs = "
                                           "[{center = [x, y, z], count = n, radius = r}, ...]")
        for i, b in enumerate(a["blobs"]):
            if b["inner_radius"] >= b["radius"]:
                raise ctx.bad(f"atoms.blobs[{i}].inner_radius", b["inner_radius"],
                              f"must be < atoms.blobs[{i}].radius = {bnum(b['radius'])}")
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
        loaded = ("atoms.positions", "atoms.positions",
                  translate(np.asarray(a["positions"], np.float32).reshape(-1, 3), a["center"]))
    elif shape == "file":
        f = a["file"]
        if not f:
            raise ctx.error("atoms.file", "atoms.shape = \"file\" needs atoms.file = \"path.ply\" "
                                          "(.npy .npz .ply .vtk .vtu .bgeo .xyz; {frame} for one file per frame)")
        full = f if os.path.isabs(f) else os.path.normpath(os.path.join(base_dir, f))
        if os.path.isdir(full):
            a["paths"] = folder_frames(ctx, f, full)
            frames = res["scene"]["frames"]
            if "frames" not in scene_given:
                res["scene"]["frames"] = frames = len(a["paths"])
            elif frames > len(a["paths"]):
                raise ctx.bad("scene.frames", frames, f"must be <= {len(a['paths'])}, the atom files in "
                                                      f"atoms.file = {fmt(f)}")
            a["path"], a["sequence"] = full, True
            first = a["paths"][0]
        else:
            first = resolve_pattern(ctx, res, a, f, full)
        d = read_atoms(ctx, "atoms.file", first)
        derived(len(d["positions"]), f"atom file {first}")
        if d["velocities"] is not None and "initial_velocity" in given:
            warnings.append(f"atoms.initial_velocity is ignored: {first} holds velocities")
        file_velocities = d["velocities"] is not None and bool(np.any(d["velocities"]))
        loaded = ("atoms.file", first, translate(d["positions"], a["center"]))
    _static_velocity_warnings(res, given, effects, file_velocities, warnings)
    return loaded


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
    stepped = sc["atom_steps_per_frame"] > 0 and any(e in effects for e in SPH_EFFECTS)
    if stepped:
        return
    why = ("effects.scripted_motion gives the atoms' velocities"
           if "scripted_motion" in effects and sc["atom_steps_per_frame"] > 0 else
           "the atoms are static (no sph, gravity, walls or bullet steps them), so the velocities of "
           "Eq 37 and Eq 36's F^q q' are zero")
    warnings.append(f"{' and '.join(loaded)} {'is' if len(loaded) == 1 else 'are'} ignored: {why}")


def initial_atoms(scene):
    """(positions, velocities) of frame 0, float32 (N, 3) each, N =
    scene.atoms["count"]; deterministic for scene.seed."""
    a = scene.atoms
    shape, n = a["shape"], a["count"]
    v = None
    rng = np.random.default_rng(scene.seed)
    if shape == "rest_blob":
        x = np.asarray(default_rest_atoms(seed=scene.seed, count=n), dtype=np.float32)
        x = translate(x, a["center"])
    elif shape in ("cube", "sphere", "box"):
        g = lattice(shape, a["size"], a["spacing"], a["extent"])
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
        x = translate(np.asarray(a["positions"], dtype=np.float32).reshape(-1, 3), a["center"])
        if a["velocities"] is not None:
            v = np.asarray(a["velocities"], dtype=np.float32).reshape(-1, 3)
    elif shape == "file":
        first = a["paths"][0] if a["sequence"] else a["path"]
        d = read_atoms(Ctx(scene.path), "atoms.file", first)
        x = translate(d["positions"], a["center"])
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
    key, source = {"file": ("atoms.file", a["path"] if not a["sequence"] else a["paths"][0]),
                   "inline": ("atoms.positions", "atoms.positions")}.get(
        shape, ("atoms.center", f"the atoms of atoms.shape = \"{shape}\""))
    check_atom_range(Ctx(scene.path), key, x, scene.hash, scene.surface["radius"], source)
    return x, v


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
