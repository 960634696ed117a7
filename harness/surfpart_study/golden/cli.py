"""`surfpart golden {list,check,update} [NAMES...]`: the golden store from
the command line.

    list    every golden (and every registered producer without one) with
            renderer, backend, size and tolerance
    update  regenerate NAMES (default all registered) on a fresh GL context
            and print the measured change of each (for the commit message)
    check   render NAMES (default all registered) and check them
Exit status: 0 ok, 1 a check or producer failed, 2 usage or setup error.
"""
from __future__ import annotations

import sys
from typing import Callable

from surfpart.cli import build_parser
from surfpart.gl import Context

from . import cases  # noqa: F401  (importing registers the shipped producers)
from .store import (GoldenError, GoldenUpdateError, check, format_changes, list_goldens, producers,
                    renderer_info_from, update_all)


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
            size_s = f"{size[0]}x{size[1]}" if isinstance(size, list) and len(size) == 2 else "?"
            line = (f"{g['name']:<28} {size_s:>9}  tol max_diff={t.get('max_diff', '?')} "
                    f"max_pixels={t.get('max_pixels', '?')}  renderer={g.get('renderer', '?')!r}"
                    f"  backend={g.get('backend', '?')}  created={g.get('created', '?')}")
            if g["name"] not in regs:
                line += "  (no producer)"
            if "error" in g:
                line += f"  ERROR: {g['error']}"
            print(line, file=stdout)
        for n in sorted(set(regs) - seen):
            t = regs[n].tolerance or {}
            print(f"{n:<28} {'-':>9}  tol max_diff={t.get('max_diff', '?')} "
                  f"max_pixels={t.get('max_pixels', '?')}  (no golden yet)", file=stdout)
        return 0

    regs = producers()
    names = args.names or sorted(regs)
    unknown = [n for n in names if n not in regs]
    if unknown:
        print(f"error: no golden producer for {', '.join(unknown)}; registered: "
              f"{', '.join(sorted(regs)) or '(none)'}", file=stderr)
        return 2
    if not names:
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
        for n in names:
            try:
                img = regs[n].fn(ctx)
                res = check(n, img, info, out_dir=out_dir, root=root)
            except GoldenError as exc:
                failed += 1
                print(f"FAIL {n}: {exc}", file=stdout)
                continue
            except Exception as exc:  # noqa: BLE001
                failed += 1
                print(f"FAIL {n}: producer raised {type(exc).__name__}: {exc}", file=stdout)
                continue
            if res.passed:
                print(f"PASS {n}: {res.message}", file=stdout)
            else:
                failed += 1
                print(f"FAIL {res.message}", file=stdout)
        print(f"{len(names) - failed} passed, {failed} failed", file=stdout)
        return 1 if failed else 0
