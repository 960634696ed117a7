"""The command line: `surfpart COMMAND ...` (or `python -m surfpart`).

The library's own commands are `run` and `info`. Other installed packages
add commands through the entry-point group "surfpart.commands" (the study
package adds repro, bench, golden and longrun): each entry point names a
function `register(subparsers)` that adds its subparser with
`set_defaults(fn=...)`. The library never imports them by name, so the
dependency stays one-way (study -> library).

Exit codes: 0 success; 2 invalid input (the message names the parameter and
the bound); 1 a runtime failure. A user error never prints a traceback; set
SURFPART_TRACEBACK=1 to see one anyway.
"""
import argparse
import json
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

from . import errors
from .gl import Context
from .export import FORMATS
from .sequence import write_atom_frames
from .io import WRITABLE, AtomFileError
from .run import main as run_main
from .scene import SceneError, load_scene, parse_overrides

PLUGIN_GROUP = "surfpart.commands"

# Exceptions that mean bad user input (exit code 2).
INPUT_ERRORS = (errors.UsageError, SceneError, AtomFileError, errors.InvalidArgumentError,
                errors.OutOfRangeError, errors.LimitError, errors.IOFailure, FileNotFoundError)


def positive_int(text):
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v}: must be >= 1")
    return v


def out_dir(path):
    """Checks an --out folder: it may exist as a folder or not at all, but a
    file of that name is an input error (nothing there is overwritten)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise errors.UsageError(f"--out {path}: is a file, not a folder (nothing was written)")
    return p


def add_backend(parser):
    parser.add_argument("--backend", default=None, help="egl, osmesa or auto (default $SURFPART_BACKEND, else auto)")


def _cmd_info(args):
    with Context(backend=args.backend) as ctx:
        print(json.dumps(ctx.info(), indent=2))
    return 0


def positive_float(text):
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{v}: must be a finite number > 0")
    return v


def _cmd_run(args):
    out_dir(args.out)
    overrides = parse_overrides(args.set)
    if args.seed is not None:
        overrides["scene.seed"] = args.seed
    if args.particle_radius is not None:
        overrides["atoms.particle_radius"] = args.particle_radius
    return run_main(args.scene, args.out, overrides=overrides, backend=args.backend, frames=args.frames,
                    dump=args.dump or args.dump_format is not None, quiet=args.quiet, mp4=args.mp4,
                    dump_format=args.dump_format or "npy")


def _cmd_atoms(args):
    out_dir(args.out)
    scene = load_scene(args.scene, overrides=parse_overrides(args.set) or None)
    for w in scene.warnings:
        print(f"warning: {w}", file=sys.stderr)
    paths = write_atom_frames(scene, args.out, fmt=args.format, frames=args.frames, progress=not args.quiet)
    print(f"wrote {len(paths)} atom frame(s) of {scene.atoms['count']} atoms to {args.out}/ "
          f"({paths[0].name} ... {paths[-1].name})")
    return 0


def build_parser(plugins=True):
    p = argparse.ArgumentParser(prog="surfpart",
                                description="Surface-particle fluid visualisation (van Kooten 2006) on GL 3.3 core")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("info", help="print the GL context's facts as JSON")
    add_backend(s)
    s.set_defaults(fn=_cmd_info)

    s = sub.add_parser("run", help="run a scene, or play a folder of atom files: PNG frames, stats.json")
    s.add_argument("scene", help="a scene file (scenes/*.toml), or a folder of atom files (one per frame), "
                                 "a {frame} pattern or one atom file, played with the defaults of "
                                 "surfpart.sequence.SEQUENCE_SCENE")
    s.add_argument("--particle-radius", type=positive_float, default=None, metavar="R",
                   help="the simulation's particle radius (atoms.particle_radius): derives the sizes")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted scene key, e.g. --set surface.particle_count=4096 (repeatable)")
    s.add_argument("--frames", type=positive_int, default=None, help="frames to run (default scene.frames)")
    s.add_argument("--out", default="out", help="output folder (default out/)")
    add_backend(s)
    s.add_argument("--seed", type=int, default=None, help="scene.seed")
    s.add_argument("--dump", action="store_true", help="write particle and atom arrays as .npy per frame")
    s.add_argument("--dump-format", choices=FORMATS, default=None,
                   help="the particles' file format (implies --dump): npy (position, status), ply or vtk "
                        "(position, outward normal, density; ParaView, Blender, MeshLab)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--mp4", action="store_true", help="also write frames.mp4")
    s.set_defaults(fn=_cmd_run)

    s = sub.add_parser("atoms", help="run only a scene's SPH atoms and write one atom file per frame")
    s.add_argument("scene", help="a scene file with SPH atom effects (e.g. scenes/dam_break.toml)")
    s.add_argument("--out", required=True, help="output folder (atoms_0000.vtk, ...)")
    s.add_argument("--format", default=".vtk", choices=list(WRITABLE) + [w[1:] for w in WRITABLE],
                   help="file format (default .vtk: legacy VTK, binary, with velocities and ids)")
    s.add_argument("--frames", type=positive_int, default=None, help="frames to write (default scene.frames)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene key")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(fn=_cmd_atoms)

    if plugins:
        for ep in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
            ep.load()(sub)
    return p


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed the usage error
        return 2 if exc.code else 0
    try:
        return int(args.fn(args) or 0)
    except INPUT_ERRORS as exc:
        if os.environ.get("SURFPART_TRACEBACK"):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except errors.BackendUnavailableError as exc:
        print(f"error: backend unavailable: {exc}", file=sys.stderr)
        return 1
    except (errors.SurfpartError, RuntimeError, OSError) as exc:
        if os.environ.get("SURFPART_TRACEBACK"):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
