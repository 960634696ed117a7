"""What every benchmark report shares: the timing rules, the set-up of the
thesis' test program (3.7.1-3.7.2: the default rest atoms, the auto-framed
camera, a settled surface), the report header and the CSV / Markdown
writers.

Timing rules:

- On llvmpipe (and any software renderer) GL timer queries do not cover the
  deferred rasterisation and report near-zero times: a stage is timed with
  glFinish before and after it and a monotonic clock (time.perf_counter).
- On a hardware GPU GL_TIME_ELAPSED queries are the right clock: time_gpu
  and time_interleaved use them there (timer_method: not on a software
  renderer; $SURFPART_TIMER = "query" or "finish" overrides), and every
  Timing and report header names the method that made its numbers. The
  passes' own stats (the Pipeline run report) stay glFinish-fenced.
- Several repetitions after a warm-up; median and spread (IQR) are reported.
  Configurations are compared side by side in one run, as ratios.
"""
import datetime
import os
import platform
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surfpart.atoms import default_rest_atoms
from surfpart.camera_framing import frame_camera
from surfpart.gl import Context
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
from surfpart_study import plots
from surfpart_study.tabular import markdown_table, write_csv  # noqa: F401 (the reports' writers)


@dataclass
class Timing:
    label: str
    samples_ms: list = field(default_factory=list)
    method: str = "glFinish + perf_counter"

    @property
    def median(self):
        return statistics.median(self.samples_ms)

    @property
    def q1(self):
        return _quantile(self.samples_ms, 0.25)

    @property
    def q3(self):
        return _quantile(self.samples_ms, 0.75)

    @property
    def fps(self):
        return 1e3 / self.median if self.median > 0 else float("inf")

    def row(self):
        return {"label": self.label, "median_ms": round(self.median, 4), "q1_ms": round(self.q1, 4),
                "q3_ms": round(self.q3, 4), "fps": round(self.fps, 2), "n": len(self.samples_ms),
                "method": self.method}


def _quantile(xs, q):
    s = sorted(xs)
    if not s:
        return float("nan")
    k = (len(s) - 1) * q
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "lavapipe")
QUERY, FINISH = "GL_TIME_ELAPSED query", "glFinish + perf_counter"


def timer_method(ctx):
    """The clock for GPU work: GL_TIME_ELAPSED queries on a hardware GPU,
    glFinish + perf_counter on a software renderer (its queries miss the
    deferred rasterisation); $SURFPART_TIMER = "query" / "finish" forces one."""
    forced = os.environ.get("SURFPART_TIMER", "")
    if forced in ("query", "finish"):
        return QUERY if forced == "query" else FINISH
    soft = any(s in ctx.renderer.lower() for s in SOFTWARE_RENDERERS)
    return FINISH if soft else QUERY


def _timed(ctx, fn, method):
    """Milliseconds of fn()'s GL work by `method`."""
    ctx.finish()
    if method == QUERY:
        ctx.timer_begin()
        fn()
        return ctx.timer_end()
    t0 = time.perf_counter()
    fn()
    ctx.finish()
    return (time.perf_counter() - t0) * 1e3


def time_gpu(ctx, fn, label, repeats=7, warmup=2):
    """Median time of fn(): glFinish-fenced wall time, or GL_TIME_ELAPSED on a GPU."""
    for _ in range(warmup):
        fn()
    ctx.finish()
    method = timer_method(ctx)
    t = Timing(label, method=method)
    for _ in range(repeats):
        t.samples_ms.append(_timed(ctx, fn, method))
    return t


def time_cpu(fn, label, repeats=7, warmup=1):
    for _ in range(warmup):
        fn()
    t = Timing(label, method="perf_counter (CPU)")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.samples_ms.append((time.perf_counter() - t0) * 1e3)
    return t


def renderer_line(ctx):
    i = ctx.info()
    return f"{i['gl_renderer']} ({i['backend']}, {i['gl_version']})"


def load_average():
    """The (1, 5, 15 min) load average, rounded, or None where the OS has none."""
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


def machine_line():
    import platform
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


# ---------------------------------------------------------------- the thesis' test program

RADIUS = 3.0                # visualisation radius (3.7.1)
SPRITE = 0.35               # scenes/default.toml camera.sprite_radius
SETTLE = 150                # scenes/default.toml scene.settle_steps
TIMING_METHOD = ("glFinish before and after each timed stage, time.perf_counter (GL timer "
                 "queries do not cover llvmpipe's deferred rasterisation); median of the "
                 "repeats after warm-up, IQR (q1-q3) in the CSV")


QUERY_METHOD = ("GL_TIME_ELAPSED queries around each timed stage (a hardware GPU: time_gpu and "
                "time_interleaved; the passes' own stats in the Pipeline run report stay glFinish-fenced); "
                "median of the repeats after warm-up, IQR (q1-q3) in the CSV")

_START = {}


def open_context(backend=None):
    """A context without KHR_debug (error callbacks cost time per call)."""
    _START["load"] = os.getloadavg()
    return Context(backend=backend, debug=False)


def rest_atoms(seed=0):
    return default_rest_atoms(seed)


def camera_for(atoms, sprite_radius=SPRITE, radius=RADIUS, fov=40.0, view=(0.0, 0.0, 1.0)):
    """The default scene's auto-framed camera (Pipeline.camera): the atoms'
    bounding sphere grown by the radius fills the view."""
    return frame_camera(atoms, radius, view=view, fov_y_degrees=fov, sprite_radius=sprite_radius)


def make_hash(method="A", hash_size=6067, cell=1.5, hash_function="float"):
    return SpatialHash(method=method, hash_size=int(hash_size), cell_size=float(cell), radius=RADIUS,
                       hash_function=hash_function)


def settled(ctx, atoms, count=65536, method="A", hash_size=6067, cell=1.5, steps=SETTLE, seed=1,
            hash_function="float", **surface_kw):
    """(surface, hash): a surface seeded on the atoms and stepped `steps`
    times with the hash built once (static atoms)."""
    h = make_hash(method, hash_size, cell, hash_function)
    h.build(atoms)
    s = Surface(ctx, particle_count=count, hash_method=method, seed=seed, hash_function=hash_function,
                **surface_kw)
    s.set_hash(h)
    s.seed(atoms, seed=seed)
    if steps:
        s.step(steps)
    ctx.finish()
    return s, h


def repeats_for(quick, repeats, full=11, fast=3):
    return int(repeats) if repeats else (fast if quick else full)


def time_frame(ctx, parts, repeats=7, warmup=2, whole=True):
    """Times a frame made of named parts, each fenced by glFinish: returns
    {name: Timing} plus "sum" (the parts' total per repeat) and, with
    whole, "frame" (the same parts run back to back, fenced only at the
    ends)."""
    names = list(parts)
    for _ in range(warmup):
        for n in names:
            parts[n]()
    ctx.finish()
    out = {n: Timing(n) for n in names}
    out["sum"] = Timing("sum of parts")
    if whole:
        out["frame"] = Timing("frame")
    for _ in range(repeats):
        tot = 0.0
        for n in names:
            ctx.finish()
            t0 = time.perf_counter()
            parts[n]()
            ctx.finish()
            dt = (time.perf_counter() - t0) * 1e3
            out[n].samples_ms.append(dt)
            tot += dt
        out["sum"].samples_ms.append(tot)
        if not whole:
            continue
        ctx.finish()
        t0 = time.perf_counter()
        for n in names:
            parts[n]()
        ctx.finish()
        out["frame"].samples_ms.append((time.perf_counter() - t0) * 1e3)
    return out


def time_frames_interleaved(ctx, configs, repeats=7, warmup=2):
    """time_frame for several configurations side by side: each round runs
    one frame of every configuration (its parts fenced one by one, then
    the same parts back to back), so that a drifting machine load falls on
    all of them alike. configs: {key: {part name: fn}}; returns {key:
    {part name: Timing, "sum": Timing, "frame": Timing}}."""
    for _ in range(warmup):
        for parts in configs.values():
            for f in parts.values():
                f()
    ctx.finish()
    out = {k: {**{n: Timing(n) for n in parts}, "sum": Timing("sum of parts"),
               "frame": Timing("frame")} for k, parts in configs.items()}
    for _ in range(repeats):
        for k, parts in configs.items():
            tot = 0.0
            for n, f in parts.items():
                ctx.finish()
                t0 = time.perf_counter()
                f()
                ctx.finish()
                dt = (time.perf_counter() - t0) * 1e3
                out[k][n].samples_ms.append(dt)
                tot += dt
            out[k]["sum"].samples_ms.append(tot)
            ctx.finish()
            t0 = time.perf_counter()
            for f in parts.values():
                f()
            ctx.finish()
            out[k]["frame"].samples_ms.append((time.perf_counter() - t0) * 1e3)
    return out


def time_interleaved(ctx, fns, repeats=7, warmup=2):
    """{key: Timing} of several configurations timed round-robin (one
    sample of each per round), so that a drifting machine load falls on all
    of them alike and their ratios hold."""
    for _ in range(warmup):
        for f in fns.values():
            f()
    method = timer_method(ctx)
    out = {k: Timing(k, method=method) for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            out[k].samples_ms.append(_timed(ctx, f, method))
    return out


def pipeline_frames_interleaved(pipes, repeats, warmup=2):
    """Frames of several Pipelines side by side, one of each per round
    after `warmup` rounds: ({key: the search's stats before the timed
    rounds}, {key: [frame record, ...]})."""
    for _ in range(warmup):
        for p in pipes.values():
            p.frame()
    before = {k: p.neighbours.stats() for k, p in pipes.items()}
    recs = {k: [] for k in pipes}
    for _ in range(repeats):
        for k, p in pipes.items():
            recs[k].append(p.frame()[1])
    return before, recs


def load_line():
    now = "load average (1, 5, 15 min) %.2f %.2f %.2f at the end" % os.getloadavg()
    if "load" in _START:
        now += ", %.2f %.2f %.2f at the start" % _START["load"]
    return now


def header(ctx, title, what):
    """The first lines of every report.md: renderer, clock, machine."""
    return [f"# {title}", "",
            f"- Renderer: {renderer_line(ctx)}",
            f"- Timing method: {TIMING_METHOD if timer_method(ctx) == FINISH else QUERY_METHOD}.",
            f"- Machine: {machine_line()}; Python {platform.python_version()}, NumPy {np.__version__}; "
            f"{load_line()} of the run (the machine is shared with other processes: a load above "
            f"{os.cpu_count()} means they competed for the cores and the times are inflated)",
            f"- Run: {datetime.datetime.now().isoformat(timespec='seconds')}; {what}",
            ""]


def plt():
    pyplot = plots.plt
    return pyplot


def out_dir(out):
    p = Path(out)
    p.mkdir(parents=True, exist_ok=True)
    return p


# ---------------------------------------------------------------- the report


def grid(ctx, keys, settings, one, label="{} particles, {}"):
    """The counts x settings loop of a report: one(ctx, key, setting) ->
    (a row or a list of rows, a list of series rows) for every key (a
    particle count, a scene) and setting in turn, progress printed by
    `label`. settings: a sequence, or a function of the key giving one.
    Returns (rows, series)."""
    rows, series = [], []
    for k in keys:
        for s in (settings(k) if callable(settings) else settings):
            print(label.format(k, s), flush=True)
            r, ser = one(ctx, k, s)
            rows += r if isinstance(r, list) else [r]
            series += ser
    return rows, series


def report(out, backend, title, what, measure, write, plot=None):
    """The skeleton of a benchmark report, in order: a context
    (open_context), results = measure(ctx), the header (while the context is
    open and after the measurement, so it carries the renderer and the load
    at the end); then write(results) -> ({CSV file name: rows}, the
    Markdown lines after the header), each CSV and report.md written; then
    plot(results) -> [(figure, PNG file name, dpi)], each saved with
    plots.save. Returns 0 (the command's exit code)."""
    out = out_dir(out)
    with open_context(backend) as ctx:
        results = measure(ctx)
        lines = header(ctx, title, what)
    csvs, body = write(results)
    for name, rows in csvs.items():
        write_csv(out / name, rows)
    (out / "report.md").write_text("\n".join(lines + body))
    for fig, name, dpi in (plot(results) if plot else ()):
        plots.save(fig, out / name, dpi=dpi)
    return 0
