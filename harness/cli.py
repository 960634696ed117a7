"""The command line: `python -m harness COMMAND ...`.

Exit codes: 0 success; 2 invalid input (the message names the problem);
1 a runtime failure (with the message). A user error never prints a
traceback; set SURFPART_TRACEBACK=1 to see one anyway.
"""
import argparse
import json
import os
import sys

from . import errors


class UsageError(Exception):
    """Invalid input from the user: exit code 2."""


def _input_errors():
    """Exceptions that mean bad user input (exit code 2)."""
    from .io import AtomFileError
    from .scene import SceneError
    return (UsageError, SceneError, AtomFileError, errors.InvalidArgumentError,
            errors.OutOfRangeError, errors.LimitError, errors.IOFailure, FileNotFoundError)


def _cmd_info(args):
    from .gl import Context
    with Context(backend=args.backend) as ctx:
        print(json.dumps(ctx.info(), indent=2))
    return 0


def _cmd_run(args):
    from . import runner
    return runner.main(args)


def _cmd_golden(args):
    from . import golden
    return golden.main_golden(args.rest)


def _cmd_repro(args):
    from . import repro
    if args.what == "tables":
        repro.repro_tables(args.out, seed=args.seed)
        print(f"wrote {args.out}/report.md")
        return 0
    if args.what == "figures":
        from . import figures
        figures.repro_figures(args.out, backend=args.backend, quick=args.quick)
        print(f"wrote {args.out}/report.md")
        return 0
    raise UsageError(f"repro {args.what!r}: must be 'tables' or 'figures'")


def _cmd_bench(args):
    from . import bench
    return bench.main(args)


def build_parser():
    p = argparse.ArgumentParser(prog="python -m harness",
                                description="Surface-particle fluid visualisation (van Kooten 2006) on GL 3.3 core")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("info", help="print the GL context's facts as JSON")
    s.add_argument("--backend", default=None, help="egl, osmesa or auto ($SURFPART_BACKEND)")
    s.set_defaults(fn=_cmd_info)

    s = sub.add_parser("run", help="run a scene, write PNG frames and stats.json")
    s.add_argument("scene")
    s.add_argument("--frames", type=int, default=None)
    s.add_argument("--out", default="out")
    s.add_argument("--backend", default=None)
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--dump", action="store_true", help="write particle and atom arrays as .npy per frame")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--mp4", action="store_true", help="also write frames.mp4")
    s.set_defaults(fn=_cmd_run)

    s = sub.add_parser("golden", help="golden images: list, check, update (explicit)")
    s.add_argument("rest", nargs=argparse.REMAINDER)
    s.set_defaults(fn=_cmd_golden)

    s = sub.add_parser("repro", help="reproduce the thesis' tables or figures")
    s.add_argument("what", choices=["tables", "figures"])
    s.add_argument("--out", required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--backend", default=None)
    s.add_argument("--quick", action="store_true", help="small sizes (the test suite's smoke run)")
    s.set_defaults(fn=_cmd_repro)

    s = sub.add_parser("bench", help="benchmarks (timings live here, never in tests)")
    s.add_argument("what", choices=["constraint", "pipeline", "tables", "accuracy", "lookups", "scaling", "effects", "approx"])
    s.add_argument("--out", required=True)
    s.add_argument("--backend", default=None)
    s.add_argument("--quick", action="store_true", help="small sizes (the test suite's smoke run)")
    s.add_argument("--repeats", type=int, default=None)
    s.set_defaults(fn=_cmd_bench)
    return p


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed the usage error
        return 2 if exc.code else 0
    try:
        return int(args.fn(args) or 0)
    except _input_errors() as exc:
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
