"""The study's commands on the `surfpart` command line (entry points of the
group "surfpart.commands", see pyproject.toml): repro, bench, longrun; the
golden store's command is surfpart_study.golden.cli."""
from surfpart.cli import add_backend, out_dir
from surfpart.errors import UsageError

from . import longrun
from .bench import (accuracy, approx, components, constraint, distribution, effects, hash_scale, lookups, pipeline,
                    scaling, splashsurf, tables, tangential)
from .bench import compute_pass2, vertex_order
from .bench import table_frames
from .repro import figures, run_all
from .repro import tables as repro_tables

REPORTS = {"constraint": constraint, "pipeline": pipeline, "effects": effects, "tables": tables,
           "accuracy": accuracy, "lookups": lookups, "scaling": scaling, "approx": approx,
           "distribution": distribution, "splashsurf": splashsurf, "tangential": tangential,
           "components": components, "hash_scale": hash_scale, "vertex_order": vertex_order,
           "compute_pass2": compute_pass2}
# the reports that take --frames (SPH frames of particle radius --particle-radius)
FRAME_REPORTS = ("splashsurf", "hash_scale")


def _repro(args):
    out_dir(args.out)
    if args.what == "all":
        rows = run_all.repro_all(args.out, backend=args.backend, quick=args.quick, docs=args.docs,
                                 seed=args.seed, figures=() if args.no_figures else None)
        c = run_all.counts(rows)
        print(f"wrote {args.out}/REPRODUCTION.md: " + ", ".join(f"{v} {k}" for k, v in c.items()))
        return 0
    if args.what == "tables":
        fps = None if args.no_fps else table_frames.measure(backend=args.backend, quick=args.quick)
        repro_tables.repro_tables(args.out, seed=args.seed, fps=fps)
    else:
        figures.repro_figures(args.out, backend=args.backend, quick=args.quick)
    print(f"wrote {args.out}/report.md")
    return 0


def register_repro(subparsers):
    s = subparsers.add_parser("repro", help="reproduce the thesis' tables or figures; all: the scorecard")
    s.add_argument("what", choices=["tables", "figures", "all"])
    s.add_argument("--out", required=True)
    s.add_argument("--seed", type=int, default=0)
    add_backend(s)
    s.add_argument("--quick", action="store_true", help="small sizes (the test suite's smoke run)")
    s.add_argument("--no-fps", action="store_true",
                   help="tables: the structural columns only (no timing; deterministic output)")
    s.add_argument("--no-figures", action="store_true",
                   help="all: leave the figures out (their rows read 'not measured')")
    s.add_argument("--docs", action="store_true",
                   help="all: also write docs/REPRODUCTION.md in the repository")
    s.set_defaults(fn=_repro)


def _bench(args):
    out_dir(args.out)
    kw = {}
    if args.frames:
        if args.what not in FRAME_REPORTS:
            raise UsageError(f"--frames: only for bench {' / '.join(FRAME_REPORTS)}, not {args.what}")
        kw = {"frames": args.frames, "r": args.particle_radius}
    return REPORTS[args.what].run(out=args.out, backend=args.backend, quick=args.quick,
                                  repeats=args.repeats, **kw) or 0


def register_bench(subparsers):
    s = subparsers.add_parser("bench", help="benchmarks (timings live here, never in tests)")
    s.add_argument("what", choices=list(REPORTS))
    s.add_argument("--out", required=True)
    add_backend(s)
    s.add_argument("--quick", action="store_true", help="small sizes (the test suite's smoke run)")
    s.add_argument("--repeats", type=int, default=None)
    s.add_argument("--frames", nargs="+", default=None, metavar="FILE",
                   help="splashsurf, hash_scale: SPH particle files to run on (e.g. the splashsurf "
                        "repository's data/*.vtk), beside the dam break")
    s.add_argument("--particle-radius", type=float, default=0.025,
                   help="the --frames' particle radius r (default 0.025, the splashsurf test frames')")
    s.set_defaults(fn=_bench)


def register_longrun(subparsers):
    s = subparsers.add_parser("longrun", help="long runs of the hard-case catalogue, invariants checked")
    longrun.add_arguments(s)
    s.set_defaults(fn=longrun.main)
