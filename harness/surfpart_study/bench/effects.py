"""`bench effects`: what each effect costs. The default scene
(scenes/default.toml: constraint only) with effects added one at a time -
+ repulsion (passes 1-2, Eq 47), + dispersion (Eq 48), + SPH atoms moving
(an SPH step on the CPU and the hash rebuilt and uploaded every frame) -
and the milliseconds per stage, draw calls and bytes uploaded per frame
from the Pipeline run report.
"""
import numpy as np

from . import common as C
from .pipeline import default_scene, summarise
from .common import markdown_table
from surfpart.pipeline import Pipeline

VARIANTS = [
    ("constraint", {}),
    ("+ repulsion", {"effects.repulsion": True}),
    ("+ dispersion", {"effects.repulsion": True, "effects.dispersion": True}),
    ("+ sph atoms moving", {"effects.repulsion": True, "effects.dispersion": True,
                            "effects.sph": True, "scene.atom_steps_per_frame": 1}),
]
OWN = {"constraint": ("constraint", "render"), "+ repulsion": ("repulsion_search", "repulsion_integrate"),
       "+ dispersion": ("dispersion",), "+ sph atoms moving": ("atoms_cpu", "hash_build_and_upload")}
STAGE_KEYS = ("atoms_cpu", "hash_build_and_upload", "constraint", "repulsion_search",
              "repulsion_integrate", "dispersion", "render")


def run(out, backend=None, quick=False, repeats=None):
    reps = C.repeats_for(quick, repeats, full=20, fast=10)   # a multiple of the dispersion interval
    n = 4096 if quick else 65536
    settle = 10 if quick else 40
    base = {"surface.particle_count": n, "scene.settle_steps": settle}

    def measure(ctx):
        rows = []
        pipes = []
        for name, ov in VARIANTS:
            pipes.append(Pipeline(ctx, default_scene(**base, **ov)))
            pipes[-1].settle()
            pipes[-1].frame()
        recs = [[] for _ in pipes]
        for _ in range(reps):           # round-robin: a drifting load falls on all alike
            for p, rr in zip(pipes, recs):
                rr.append(p.frame()[1])
        for (name, _), p, rr in zip(VARIANTS, pipes, recs):
            r = summarise(p, rr)
            r["objects"] = ", ".join(k for k, v in p.summary()["objects"].items() if v) or "-"
            rows.append({"variant": name, "effects": "+".join(p.effects), **r})
            print(f"{name}: {r['passes_ms']:.1f} ms", flush=True)
            p.release()
        return rows

    return C.report(out, backend, "What each effect costs",
                    f"scenes/default.toml (100 rest atoms, method A, cell 1.5, hash 6067, "
                    f"{n} particles, 512x512 render) with effects added one at a time by "
                    f"load_scene overrides; repulsion: resolution 512, h' = 0.7; dispersion "
                    f"every 0.5 s (10 steps); sph: 1 atom step per frame; {settle} settle "
                    f"steps and 1 warm-up frame each, then {reps} frames of each variant timed "
                    "round-robin (Pipeline run report, GPU passes fenced by glFinish in C)",
                    measure, _write, lambda rows: [(_plot(rows, n), "effects.png", 100)])


def _write(rows):
    prev = 0.0
    for r in rows:
        r["added_ms"] = r["passes_ms"] - prev
        r["own_stages_ms"] = sum(r[f"{k}_ms"] for k in OWN[r["variant"]])
        prev = r["passes_ms"]
    keys = ["variant"] + [f"{k}_ms" for k in STAGE_KEYS] + [
        "passes_ms", "added_ms", "own_stages_ms", "fps", "dispersion_ms_per_event", "draw_calls_per_frame", "bytes_uploaded_per_frame",
        "passes_per_frame"]
    L = ["## Milliseconds per frame per stage", "",
         markdown_table(rows, keys), "",
         "Median over frames per stage (dispersion: mean per frame; it runs every 10th step). "
         "passes_ms: the stages summed per frame (the Pipeline frame less the 8-bit image "
         "readback); added_ms: what this effect adds to the previous row; fps = 1000 / "
         "passes_ms; own_stages_ms: the stages the effect brings (repulsion: search + integrate; "
         "dispersion: dispersion; sph: atom step + hash build and upload), less noisy than "
         "added_ms, which also carries the drift of the shared machine "
         f"(frame IQR per row: " + ", ".join(f"{r['passes_q3_ms'] - r['passes_q1_ms']:.1f}" for r in rows) +
         " ms).", "", "## Findings", ""]
    for a, b in zip(rows, rows[1:]):
        d = {k: b[f"{k}_ms"] - a[f"{k}_ms"] for k in STAGE_KEYS}
        top = max(d, key=lambda k: abs(d[k]))
        L.append(f"- {b['variant']}: its own stages {b['own_stages_ms']:.2f} ms per frame "
                 f"({100 * b['own_stages_ms'] / max(a['passes_ms'], 1e-9):.0f} % of the previous row's "
                 f"frame); the whole frame changed by {b['added_ms']:+.1f} ms, the largest change in {top} "
                 f"({d[top]:+.1f} ms); {b['draw_calls_per_frame']:.1f} draw calls and "
                 f"{b['bytes_uploaded_per_frame'] / 1024:.0f} KiB uploaded per frame "
                 f"(previous {a['draw_calls_per_frame']:.1f}, {a['bytes_uploaded_per_frame'] / 1024:.0f} KiB).")
    L.append("")
    return {"effects.csv": rows}, L


def _plot(rows, n):
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    bottom = np.zeros(len(rows))
    for k in STAGE_KEYS:
        v = np.array([r[f"{k}_ms"] for r in rows])
        ax.bar([r["variant"] for r in rows], v, bottom=bottom, label=k)
        bottom += v
    ax.set_ylabel("ms per frame")
    ax.set_title(f"Effects added one at a time ({n} particles)")
    ax.legend(fontsize=7)
    return fig
