"""Atom files: a single file, a {frame} pattern or a folder as a sequence;
reading a file for the scene (AtomFileError as SceneError), the frames of a
sequence, and the check every atom set passes before any pass reads it:
the range the library's spatial hash accepts (csrc/hash.c), applied here so
that the Python passes before it (hash sizing, the sizes' area, camera
framing, seeding) never see atoms the library would refuse."""
import os
import re
import string

import numpy as np

from .. import errors, io
from ..spatial_hash import check_positions
from .messages import Ctx, SceneError, fmt
from .specs import MAX_COUNT

__all__ = ["is_pattern", "frame_path", "read_atoms", "resolve_pattern", "folder_frames", "translate",
           "check_atom_range", "atom_frame", "atom_frame_data"]


def is_pattern(s):
    return "{" in s and "}" in s


def frame_path(pattern, frame):
    return pattern.format(frame=frame)


def read_atoms(ctx, key, path):
    try:
        return io.read_points(path)
    except io.AtomFileError as exc:
        raise ctx.error(key, f"{key}: {exc}") from exc


def check_atom_range(ctx, key, positions, hash_table, surface_radius, source):
    """The atoms `positions` (as the hash gets them: translated, float32)
    checked as sp_hash_build checks them (spatial_hash.check_positions,
    with the scene's hash.method, cell_size, offset and surface.radius);
    a SceneError naming `key`, `source` (the file, or what built them), the
    value and the bound."""
    try:
        check_positions(positions, method=hash_table["method"], cell_size=hash_table["cell_size"],
                        radius=surface_radius, offset=hash_table["offset"],
                        what="positions", names=_HASH_KEYS)
    except (errors.InvalidArgumentError, errors.OutOfRangeError, errors.LimitError) as exc:
        raise ctx.error(key, f"{key}: {source}: {exc} (hash.method = \"{hash_table['method']}\")") from None


_HASH_KEYS = {"radius": "surface.radius", "offset": "hash.offset", "cell_size": "hash.cell_size"}


def resolve_pattern(ctx, res, a, f, full):
    """A single file or a {frame} pattern; returns frame 0's path."""
    seq = is_pattern(f)
    if seq:
        try:
            fields = [fn for _, fn, _, _ in string.Formatter().parse(f) if fn is not None]
            if any(fn != "frame" for fn in fields):
                raise ValueError(f"only the field {{frame}} is allowed, found "
                                 f"{', '.join('{' + fn + '}' for fn in fields if fn != 'frame')}")
            frame_path(f, 0)
        except (ValueError, KeyError, IndexError) as exc:
            raise ctx.bad("atoms.file", f, f"not a valid frame pattern ({exc}); "
                                           f"e.g. \"frames/atoms_{{frame:04d}}.ply\"") from None
    ext = os.path.splitext(frame_path(f, 0) if seq else f)[1].lower()
    if ext not in io.SUFFIXES:
        raise ctx.bad("atoms.file", f, f"extension {ext or '(none)'!r}: must be one of {', '.join(io.SUFFIXES)}")
    a["path"], a["sequence"] = full, seq
    first = frame_path(full, 0) if seq else full
    if not os.path.isfile(first):
        raise ctx.bad("atoms.file", f, f"atom file {first} not found" + (" (frame 0)" if seq else ""))
    if seq:
        frames = res["scene"]["frames"]
        a["paths"] = [frame_path(full, i) for i in range(frames)]
        missing = [i for i, q in enumerate(a["paths"]) if not os.path.isfile(q)]
        if missing:
            raise ctx.bad("atoms.file", f, f"atom file {a['paths'][missing[0]]} not found "
                                           f"(frame {missing[0]}; {len(missing)} of scene.frames = "
                                           f"{frames} missing)")
    return first


def frame_number(name):
    """The last integer in a file's stem (frame_0012.vtk -> 12), else None."""
    m = re.findall(r"\d+", os.path.splitext(name)[0])
    return int(m[-1]) if m else None


def folder_frames(ctx, f, full):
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
    nums = [frame_number(n) for n in files]
    if None in nums:
        raise ctx.bad("atoms.file", f, f"{files[nums.index(None)]} in {full} has no frame number in its name")
    order = sorted(range(len(files)), key=lambda i: nums[i])
    for i, j in zip(order, order[1:]):
        if nums[i] == nums[j]:
            raise ctx.bad("atoms.file", f, f"{files[i]} and {files[j]} in {full} have the same frame number "
                                           f"{nums[i]}")
    return [os.path.join(full, files[i]) for i in order]



def translate(x, center):
    if any(center):
        x = (x.astype(np.float64) + np.asarray(center, np.float64)).astype(np.float32)
    return x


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
    paths = a["paths"]
    p = paths[frame] if paths and frame < len(paths) else frame_path(a["path"], int(frame))
    if not os.path.isfile(p):
        raise SceneError(f"{scene.path}: atoms.file = {fmt(a['file'])}: atom file {p} not found "
                         f"(frame {frame})", scene.path, "atoms.file")
    ctx = Ctx(scene.path)
    d = read_atoms(ctx, "atoms.file", p)
    n = len(d["positions"])
    if not 1 <= n <= MAX_COUNT:
        raise SceneError(f"{scene.path}: atoms.file: {p} holds {n} atoms: must be in [1, {MAX_COUNT}] "
                         f"(frame {frame})", scene.path, "atoms.file")
    x = translate(d["positions"], a["center"])
    check_atom_range(ctx, "atoms.file", x, scene.hash, scene.surface["radius"], f"{p} (frame {frame})")
    return {"positions": x, "velocities": d["velocities"], "ids": d["ids"], "path": p}

