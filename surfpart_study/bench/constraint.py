"""`bench constraint`: the Table 1 set-up (3.7.2) - method A, cell 1.5,
hash 6067, 65536 particles, distribution off, the default rest atoms,
settled - timed as the constraint pass alone, rendering alone and the two
together at 512x512, beside the thesis' best frame rate (Table 3, 46.38
fps). The render is split into a fixed per-frame part (a one-particle
surface), the per-point part (65536 sprites of a tiny radius) and the
fill part (the default radius minus the tiny one).

The first half of this module holds the set-up the other reports share
(context, camera, settled surface, the frame timer, report header).
"""
import datetime
import dataclasses
import math
import platform
import time
from pathlib import Path

import numpy as np

from .timing import Timing, machine_line, markdown_table, renderer_line, write_csv
from surfpart_study import plots
from surfpart.surface import Surface
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Camera
from surfpart.atoms import default_rest_atoms
from surfpart.gl import Context

THESIS_BEST_FPS = 46.38     # Table 3, cell 1.5, hash 6067, culling on
RADIUS = 3.0                # visualisation radius (3.7.1)
SPRITE = 0.35               # scenes/default.toml camera.sprite_radius
SETTLE = 150                # scenes/default.toml scene.settle_steps
TIMING_METHOD = ("glFinish before and after each timed stage, time.perf_counter (GL timer "
                 "queries do not cover llvmpipe's deferred rasterisation); median of the "
                 "repeats after warm-up, IQR (q1-q3) in the CSV")


# ---------------------------------------------------------------- shared set-up

_START = {}


def open_context(backend=None):
    """A context without KHR_debug (error callbacks cost time per call)."""
    import os
    _START["load"] = os.getloadavg()
    return Context(backend=backend, debug=False)


def rest_atoms(seed=0):
    return default_rest_atoms(seed)


def camera_for(atoms, sprite_radius=SPRITE, radius=RADIUS, fov=40.0, view=(0.0, 0.0, 1.0)):
    """The default scene's auto-framed camera (Pipeline.camera): the atoms'
    bounding sphere grown by the radius fills the view."""
    a = np.asarray(atoms, np.float64)
    lo, hi = a.min(0), a.max(0)
    centre = (lo + hi) / 2
    rad = np.linalg.norm(hi - lo) / 2 + radius
    v = np.asarray(view, np.float64) / np.linalg.norm(view)
    dist = rad / math.tan(math.radians(fov) / 2) * 1.05
    return Camera(eye=tuple(centre + v * dist), target=tuple(centre), fov_y_degrees=fov,
                  sprite_radius=sprite_radius)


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
    out = {k: Timing(k) for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            ctx.finish()
            t0 = time.perf_counter()
            f()
            ctx.finish()
            out[k].samples_ms.append((time.perf_counter() - t0) * 1e3)
    return out


def load_line():
    import os
    now = "load average (1, 5, 15 min) %.2f %.2f %.2f at the end" % os.getloadavg()
    if "load" in _START:
        now += ", %.2f %.2f %.2f at the start" % _START["load"]
    return now


def header(ctx, title, what):
    """The first lines of every report.md: renderer, clock, machine."""
    import os
    import numpy
    return [f"# {title}", "",
            f"- Renderer: {renderer_line(ctx)}",
            f"- Timing method: {TIMING_METHOD}.",
            f"- Machine: {machine_line()}; Python {platform.python_version()}, NumPy {numpy.__version__}; "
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

def run(out, backend=None, quick=False, repeats=None):
    out = out_dir(out)
    n = 16384 if quick else 65536
    reps = repeats_for(quick, repeats)
    x = rest_atoms()
    with open_context(backend) as ctx:
        surf, h = settled(ctx, x, count=n, steps=40 if quick else SETTLE)
        cam, tiny = camera_for(x), camera_for(x, sprite_radius=0.01)
        # the same eye looking the other way: every point is shaded, then clipped
        # (the vertex stage alone, no point set-up or fill)
        away = dataclasses.replace(cam, target=tuple(2 * np.asarray(cam.eye) - np.asarray(cam.target)))
        one, _ = settled(ctx, x, count=1, steps=1)
        render = lambda c, s=surf: s.render_texture(c, 512, 512)
        fns = {"constraint": lambda: surf.step(1),
               "render": lambda: render(cam),
               "both": lambda: (surf.step(1), render(cam)),
               "thesis_frame": lambda: (h.build(x), surf.set_hash(h), surf.step(1), render(cam)),
               "render_tiny": lambda: render(tiny),
               "render_away": lambda: render(away),
               "render_one": lambda: render(cam, one)}
        labels = {"constraint": "constraint pass", "render": "render 512x512",
                  "both": "constraint + render",
                  "thesis_frame": "hash build + upload + constraint + render",
                  "render_tiny": "render, sprite radius 0.01",
                  "render_away": "render, camera turned away (all clipped)",
                  "render_one": "render, 1 particle"}
        rows = time_interleaved(ctx, fns, reps)
        for k, v in rows.items():
            v.label = labels[k]
        renderer = renderer_line(ctx)
        L = header(ctx, "Constraint pass and rendering (Table 1 set-up)",
                   f"{n} particles, method A, cell 1.5, hash 6067, radius 3, distribution off, "
                   f"default rest atoms (seed 0), {SETTLE if not quick else 40} settle steps, "
                   f"512x512 render, sprite radius {SPRITE}; {reps} repeats")
        st = surf.read(("position",))["status"]

    t = {k: v.median for k, v in rows.items()}
    csv_rows = []
    for k, v in rows.items():
        r = v.row()
        r.update(key=k, min_ms=round(min(v.samples_ms), 4), particles=n if k != "render_one" else 1, hash_method="A", cell_size=1.5,
                 hash_size=6067, width=512, height=512,
                 thesis_target_fps=THESIS_BEST_FPS if k in ("both", "thesis_frame") else "")
        csv_rows.append(r)
    write_csv(out / "constraint.csv", csv_rows)

    fixed = t["render_one"]
    per_point = max(t["render_tiny"] - fixed, 0.0)
    vertex = max(t["render_away"] - fixed, 0.0)
    setup = max(t["render_tiny"] - t["render_away"], 0.0)
    fill = max(t["render"] - t["render_tiny"], 0.0)
    both = t["both"]
    L += ["## Milliseconds per frame", "",
          markdown_table([{"what": v.label, "median ms": v.median, "q1": v.q1, "q3": v.q3,
                           "min": min(v.samples_ms), "fps": v.fps} for v in rows.values()]), "",
          "(min: the fastest repeat, less sensitive to other processes on the shared machine.)", "",
          f"Thesis target (Table 3 best: cell 1.5, hash 6067, culled, GeForce 6800GT): "
          f"{THESIS_BEST_FPS} fps = {1e3 / THESIS_BEST_FPS:.2f} ms per frame. Ours, constraint + "
          f"render: {1e3 / both:.2f} fps ({'met' if 1e3 / both >= THESIS_BEST_FPS else 'missed'}); "
          f"the thesis' frame with the hash rebuilt and sent: {rows['thesis_frame'].fps:.2f} fps.", "",
          "## Where the time goes", "",
          f"- constraint pass: {t['constraint']:.2f} ms ({100 * t['constraint'] / both:.0f} % of "
          f"constraint + render)",
          f"- render: {t['render']:.2f} ms ({100 * t['render'] / both:.0f} %), of which",
          f"  - fixed per frame (clear, draw call, one particle): {fixed:.2f} ms",
          f"  - per point, independent of sprite size ({n} sprites of radius 0.01 minus the fixed "
          f"part): {per_point:.2f} ms = {1e6 * per_point / n:.0f} ns per point, of which",
          f"    - the vertex stage (three vertex texture fetches, the projection; camera turned "
          f"away so that every point is clipped, minus the fixed part): {vertex:.2f} ms = "
          f"{1e6 * vertex / n:.0f} ns per point",
          f"    - point set-up and binning (radius 0.01 minus camera turned away): {setup:.2f} ms = "
          f"{1e6 * setup / n:.0f} ns per point",
          f"  - fill (radius {SPRITE} minus radius 0.01): {fill:.2f} ms",
          f"- hash build + upload (the thesis' per-frame CPU work, 3.7.2): "
          f"{t['thesis_frame'] - both:.2f} ms (difference of the two frames)", "",
          f"Particle status after settling: {np.bincount(st, minlength=4).tolist()} "
          "(ok, lost, degenerate, clipped).", "",
          "On llvmpipe the GPU is two CPU cores. The per-point cost is mostly the set-up of each "
          "point sprite, which llvmpipe does on the CPU, not the vertex shader (see DEVIATIONS "
          "N-RENDER-1 for quads instead of points). The constraint pass is a fragment shader "
          "over a 256x256 state texture.", ""]
    (out / "report.md").write_text("\n".join(L))

    p = plt()
    fig, ax = p.subplots(figsize=(6, 3.5))
    parts = [("constraint", t["constraint"]), ("render fixed", fixed), ("render vertex stage", vertex),
             ("render point set-up", setup),
             ("render fill", fill), ("hash build+upload", max(t["thesis_frame"] - both, 0.0))]
    left = 0.0
    for name, v in parts:
        ax.barh([0], [v], left=left, label=f"{name} {v:.1f} ms")
        left += v
    ax.axvline(1e3 / THESIS_BEST_FPS, color="k", ls="--", label=f"thesis {THESIS_BEST_FPS} fps")
    ax.set_yticks([])
    ax.set_xlabel("ms per frame")
    ax.set_title(f"{n} particles, 512x512, {renderer.split(' (')[0]}")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "constraint.png", dpi=100)
    p.close(fig)
    return 0
