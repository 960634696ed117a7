"""`surfpart golden {list,check,update,state,mutants}`: the golden store from
the command line (docs/GOLDENS.md).

    list     every golden (and every registered producer without one) with
             kind, renderer, size, tolerance and the renderers it passes on
    update   regenerate NAMES (default all registered) on a fresh GL context
             and print the measured change of each (for the commit message)
    check    render NAMES (default all registered; --kind picks image,
             render or pipeline) and check them; writes the report page
             OUT/report.html and prints its path; --record adds the
             renderer to the known_renderers of each golden that passed
    state    capture the render goldens' particle states (golden/states/)
    mutants  the sensitivity study (mutants.py)
Exit status: 0 ok, 1 a check or producer failed, 2 usage or setup error.
"""
from __future__ import annotations

import sys
from typing import Callable

from surfpart.cli import build_parser
from surfpart.gl import Context

from . import cases  # noqa: F401  (importing registers the shipped producers)
from . import mutants, pipeline_cases, render_cases, report
from . import store as _store
from .store import (KIND_HANDLERS, GoldenError, GoldenUpdateError, check, format_changes,
                    list_goldens, producers, record_pass, renderer_info_from, renderer_label,
                    tolerance_text, update_all)

KINDS = ("image", "render", "pipeline")


def register(subparsers):
    """Adds `golden` to the surfpart command line (entry point)."""
    ap = subparsers.add_parser("golden", help="golden images: list, check, update (explicit)",
                               description="the golden-image store (golden/)")
    ap.add_argument("--root", default=None, help="golden folder (default golden/)")
    ap.add_argument("--out", default=None, help="folder for failure images (default test-output/golden/)")
    sub = ap.add_subparsers(dest="golden_cmd", required=True)
    sub.add_parser("list", help="list goldens with renderer and tolerance")
    up = sub.add_parser("update", help="regenerate goldens with their producers")
    up.add_argument("names", nargs="*")
    up.add_argument("--note", default="", help="note stored in the json")
    ck = sub.add_parser("check", help="render and check goldens")
    ck.add_argument("names", nargs="*")
    ck.add_argument("--kind", choices=KINDS, action="append", help="only goldens of this kind")
    ck.add_argument("--record", action="store_true",
                    help="add this renderer to known_renderers of every golden that passes")
    sub.add_parser("state", help="capture the render goldens' particle states (golden/states/)")
    mutants.add_parser(sub)
    ap.set_defaults(fn=run)


class _ctx_scope:
    """Enter a context object if it is a context manager, else close() it at the end."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.entered = None

    def __enter__(self):
        if hasattr(self.ctx, "__enter__"):
            self.entered = self.ctx.__enter__()
            return self.entered if self.entered is not None else self.ctx
        return self.ctx

    def __exit__(self, *exc):
        if hasattr(self.ctx, "__exit__"):
            return self.ctx.__exit__(*exc)
        close = getattr(self.ctx, "close", None)
        if callable(close):
            close()
        return False


def main(argv=None, make_context: Callable | None = None, *, root=None, out_dir=None, stdout=None,
         stderr=None) -> int:
    """`surfpart golden ARGV...` in this process (the tests' entry)."""
    try:
        args = build_parser().parse_args(["golden", *(argv or [])])
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) else 2
    return run(args, make_context, root=root, out_dir=out_dir, stdout=stdout, stderr=stderr)


def run(args, make_context: Callable | None = None, *, root=None, out_dir=None, stdout=None,
        stderr=None) -> int:
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    args.cmd = args.golden_cmd
    root = args.root or root
    out_dir = args.out or out_dir

    if args.cmd == "list":
        regs = producers()
        seen = set()
        for g in list_goldens(root):
            seen.add(g["name"])
            t = g.get("tolerance") or {}
            size = g.get("size")
            size_s = f"{size[0]}x{size[1]}" if isinstance(size, list) and len(size) == 2 else "-"
            tol = ("bounds " + ", ".join(f"{k}={v:g}" for k, v in t["bounds"].items())
                   if "bounds" in t else
                   tolerance_text(t) if t else "?")
            line = (f"{g['name']:<30} {g.get('kind', 'image'):<8} {size_s:>9}  tol {tol}"
                    f"  renderer={g.get('renderer', '?')!r}  backend={g.get('backend', '?')}"
                    f"  created={g.get('created', '?')}"
                    f"  passes on {len(g.get('known_renderers') or [])} renderer(s)")
            if g["name"] not in regs:
                line += "  (no producer)"
            if "error" in g:
                line += f"  ERROR: {g['error']}"
            print(line, file=stdout)
        for n in sorted(set(regs) - seen):
            print(f"{n:<30} {regs[n].kind:<8} (no golden yet)", file=stdout)
        return 0
    if args.cmd == "mutants":
        return mutants.run(args, stdout=stdout, stderr=stderr)

    regs = producers()
    kinds = getattr(args, "kind", None)
    names = getattr(args, "names", None) or sorted(n for n in regs if not kinds or regs[n].kind in kinds)
    unknown = [n for n in names if n not in regs]
    if unknown:
        print(f"error: no golden producer for {', '.join(unknown)}; registered: "
              f"{', '.join(sorted(regs)) or '(none)'}", file=stderr)
        return 2
    if not names and args.cmd != "state":
        print("no golden producers registered", file=stdout)
        return 0
    try:
        ctx_obj = (make_context or Context)()
    except Exception as exc:  # noqa: BLE001
        print(f"error: cannot create a GL context: {type(exc).__name__}: {exc}", file=stderr)
        return 2

    with _ctx_scope(ctx_obj) as ctx:
        info = renderer_info_from(ctx)
        print(f"renderer {info['renderer']!r}, backend {info['backend']}, "
              f"GL {info['gl_version']}", file=stdout)
        if args.cmd == "state":
            for p in render_cases.capture_all(ctx):
                print(f"wrote {p}", file=stdout)
            return 0
        if args.cmd == "update":
            try:
                changes = update_all(ctx, names, info, root=root, note=args.note)
            except GoldenUpdateError as exc:
                print(format_changes(exc.changes), file=stdout)
                for n, e in exc.errors.items():
                    print(f"{n}: FAILED: {type(e).__name__}: {e}", file=stderr)
                return 1
            print(format_changes(changes), file=stdout)
            return 0

        failed = 0
        results = []
        for n in names:
            kind = regs[n].kind
            try:
                out = regs[n].fn(ctx)
                if kind in KIND_HANDLERS:
                    res = KIND_HANDLERS[kind][0](n, out, info, root=root)
                else:
                    res = check(n, out, info, out_dir=out_dir, root=root)
            except GoldenError as exc:
                failed += 1
                results.append((n, kind, None, str(exc)))
                print(f"FAIL {n}: {exc}", file=stdout)
                continue
            except Exception as exc:  # noqa: BLE001
                failed += 1
                results.append((n, kind, None, f"producer raised {type(exc).__name__}: {exc}"))
                print(f"FAIL {n}: producer raised {type(exc).__name__}: {exc}", file=stdout)
                continue
            results.append((n, kind, res, None))
            if res.passed:
                print(f"PASS {n}: {res.message}", file=stdout)
                if args.record and record_pass(n, info, root=root):
                    print(f"  recorded {renderer_label(info)!r} in {n}.json known_renderers", file=stdout)
            else:
                failed += 1
                print(f"FAIL {res.message}", file=stdout)
        page = report.write(out_dir or _store.OUT_DIR, results, renderer_label(info),
                            "surfpart golden check " + " ".join(getattr(args, "names", None) or []))
        print(f"{len(names) - failed} passed, {failed} failed; report: {page}", file=stdout)
        return 1 if failed else 0
