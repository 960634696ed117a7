"""`surfpart golden mutants --out DIR`: how sensitive the goldens are,
measured. Each deliberate bug of mutants.toml (one text replacement in a
shader of glsl/ or a C file of csrc/) is applied to a temporary copy of the
shaders / C sources; a C mutant rebuilds the library into the copy (the
Makefile's flags). Then, in fresh processes pointed at the copy by
$SURFPART_GLSL_DIR and $SURFPART_LIB:

* `surfpart golden check` (every golden, or --kind ...): which goldens fail;
* pytest on a named list of fast test files (--tests): which files fail.

A first run without a mutation ("none") must pass everywhere, else the
table means nothing (and the command exits 1). Writes DIR/mutants.md (the
table: mutant x golden kind / tests) and DIR/mutants.json; prints the table.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from surfpart import paths

MUTANTS_FILE = Path(__file__).with_name("mutants.toml")
# fast test files run per mutant (about a minute together on llvmpipe)
DEFAULT_TESTS = ("tests/study/test_surface.py", "tests/lib/test_render_target.py")
CFLAGS = ["-std=c11", "-D_GNU_SOURCE", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off", "-O2",
          "-Icsrc", "-shared"]
LDLIBS = ["-Wl,--no-undefined", "-ldl", "-lm", "-lpthread"]
KINDS = ("image", "render", "pipeline")


def load_mutants(path=MUTANTS_FILE) -> list[dict]:
    with open(path, "rb") as f:
        ms = tomllib.load(f)["mutant"]
    ids = [m["id"] for m in ms]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: duplicate mutant ids")
    for m in ms:
        src = (paths.ROOT / m["file"]).read_text()
        n = src.count(m["find"])
        if n != 1:
            raise ValueError(f"mutant {m['id']}: 'find' occurs {n} times in {m['file']} (need 1)")
    return ms


def add_parser(sub):
    mp = sub.add_parser("mutants", help="apply deliberate bugs, report which goldens/tests catch each")
    mp.add_argument("--out", dest="mutants_out", required=True, help="folder for the table and the runs")
    mp.add_argument("--only", action="append", help="mutant id (repeatable; default all)")
    mp.add_argument("--tests", action="append", help=f"test file (repeatable; default {', '.join(DEFAULT_TESTS)})")
    mp.add_argument("--no-tests", action="store_true", help="run the golden checks only")
    mp.add_argument("--kind", action="append", choices=KINDS, help="golden kinds to check (default all)")
    mp.add_argument("--jobs", type=int, default=1, help="mutants run side by side (default 1)")
    mp.add_argument("--file", default=str(MUTANTS_FILE), help="the mutants data file")


def prepare(m, work: Path) -> dict:
    """The mutated copy in `work`; returns the environment that points at it."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    shutil.copytree(paths.GLSL, work / "glsl")
    env = dict(os.environ, SURFPART_GLSL_DIR=str(work / "glsl"),
               PYTHONPATH=str(paths.ROOT / "harness") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if m is None:
        return env
    if m["file"].startswith("glsl/"):
        target = work / m["file"]
    else:
        shutil.copytree(paths.ROOT / "csrc", work / "csrc")
        target = work / m["file"]
    src = target.read_text()
    target.write_text(src.replace(m["find"], m["replace"], 1))
    if not m["file"].startswith("glsl/"):
        (work / "build").mkdir()
        lib = work / "build" / "libsurfpart.so"
        cmd = [os.environ.get("CC", "cc"), *CFLAGS, "-o", str(lib),
               *sorted(str(p) for p in (work / "csrc").glob("*.c")), *LDLIBS]
        r = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"mutant {m['id']}: build failed:\n{r.stderr[-2000:]}")
        env["SURFPART_LIB"] = str(lib)
    return env


def run_one(m, out: Path, tests, kinds) -> dict:
    mid = m["id"] if m else "none"
    work = out / "runs" / mid
    t0 = time.monotonic()
    rec = {"id": mid, "breaks": m["breaks"] if m else "(no mutation)", "path": m["path"] if m else "",
           "file": m["file"] if m else ""}
    try:
        env = prepare(m, work)
    except (RuntimeError, OSError) as exc:
        rec["error"] = str(exc)
        return rec
    gout = work / "golden-out"
    cmd = [sys.executable, "-m", "surfpart", "golden", "--out", str(gout), "check"]
    for k in kinds or ():
        cmd += ["--kind", k]
    r = subprocess.run(cmd, cwd=paths.ROOT, env=env, capture_output=True, text=True, timeout=1800)
    (work / "golden-check.txt").write_text(r.stdout + r.stderr)
    try:
        res = json.loads((gout / "results.json").read_text())
    except (OSError, ValueError):
        res = {}
        rec["error"] = f"golden check wrote no results (rc {r.returncode}): {r.stderr[-500:]}"
    rec["goldens"] = {n: v["kind"] for n, v in res.items() if not v["passed"]}
    rec["goldens_run"] = {n: v["kind"] for n, v in res.items()}
    rec["tests_failed"] = {}
    if tests:
        junit = work / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={junit}",
               *tests]
        r = subprocess.run(cmd, cwd=paths.ROOT, env=env, capture_output=True, text=True, timeout=1800)
        (work / "pytest.txt").write_text(r.stdout + r.stderr)
        rec["tests_failed"] = failed_tests(junit)
        if not junit.is_file():
            rec["error"] = f"pytest wrote no junit file (rc {r.returncode})"
    rec["seconds"] = round(time.monotonic() - t0, 1)
    return rec


def failed_tests(junit: Path) -> dict:
    """{test file: [failed test names]} from a junit xml."""
    out: dict = {}
    if not junit.is_file():
        return out
    for tc in ET.parse(junit).getroot().iter("testcase"):
        if tc.find("failure") is not None or tc.find("error") is not None:
            f = tc.get("classname", "").split(".")
            mod = "/".join(f[:-1] if f and f[-1][:1].isupper() else f) + ".py"
            out.setdefault(mod, []).append(tc.get("name"))
    return out


def table(records, tests) -> str:
    lines = ["| mutant | breaks | image (end to end) | render | pipeline | caught by goldens: before / after |"
             " tests failing |",
             "|---|---|---|---|---|---|---|"]
    for r in records:
        if "error" in r and not r.get("goldens_run"):
            lines.append(f"| {r['id']} | {r['breaks']} | error: {r['error'][:80]} | | | | |")
            continue
        by = {k: sorted(n for n, kk in r["goldens"].items() if kk == k) for k in KINDS}
        ran = {k: sum(1 for kk in r["goldens_run"].values() if kk == k) for k in KINDS}
        cell = {k: (f"{len(by[k])}/{ran[k]}" + (f" ({', '.join(by[k])})" if 0 < len(by[k]) <= 3 else ""))
                for k in KINDS}
        before = "yes" if by["image"] else "no"
        after = "yes" if r["goldens"] else "no"
        tf = ", ".join(f"{Path(f).name} ({len(v)})" for f, v in sorted(r["tests_failed"].items())) or "-"
        lines.append(f"| {r['id']} | {r['breaks']} | {cell['image']} | {cell['render']} | {cell['pipeline']}"
                     f" | {before} / {after} | {tf} |")
    return "\n".join(lines)


def run(args, stdout=None, stderr=None) -> int:
    stdout = stdout or sys.stdout
    out = Path(args.mutants_out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        ms = load_mutants(args.file)
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=stderr or sys.stderr)
        return 2
    if args.only:
        unknown = set(args.only) - {m["id"] for m in ms}
        if unknown:
            print(f"error: unknown mutant(s) {sorted(unknown)}", file=stderr or sys.stderr)
            return 2
        ms = [m for m in ms if m["id"] in args.only]
    tests = [] if args.no_tests else list(args.tests or DEFAULT_TESTS)
    t0 = time.monotonic()
    base = run_one(None, out, tests, args.kind)
    records = [base]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        records += list(pool.map(lambda m: run_one(m, out, tests, args.kind), ms))
    total = round(time.monotonic() - t0, 1)
    text = table(records, tests)
    caught_before = sum(1 for r in records[1:] if any(k == "image" for k in r.get("goldens", {}).values()))
    caught_after = sum(1 for r in records[1:] if r.get("goldens"))
    caught_any = sum(1 for r in records[1:] if r.get("goldens") or r.get("tests_failed"))
    summary = (f"{len(ms)} mutants; caught by the end-to-end image goldens (main's): {caught_before}; "
               f"by any golden: {caught_after}; by goldens or tests: {caught_any}; "
               f"tests: {', '.join(tests) or 'none'}; {total} s")
    (out / "mutants.md").write_text(f"{text}\n\n{summary}\n")
    (out / "mutants.json").write_text(json.dumps({"records": records, "summary": summary}, indent=1))
    print(text, file=stdout)
    print(summary, file=stdout)
    clean = not base.get("goldens") and not base.get("tests_failed") and "error" not in base
    if not clean:
        print("the unmutated baseline does not pass: the table means nothing", file=stdout)
    return 0 if clean else 1
