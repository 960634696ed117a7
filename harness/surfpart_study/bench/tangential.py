"""`bench tangential`: the corrected default of DEVIATIONS N-REF-6 against
Eq 47 as printed, with the auto sizes (surfpart.sizing).

scenes/default.toml (the 3.7.1 rest blob) with [effects.repulsion] at the
rule's sizes, the speed limit of N-NEIGH-3 on, with and without the
thesis' dispersion (3.3.3, Eq 48), two settings side by side in one run:

  tangential  the corrected default: the normal part removed from the
              stored P_repulsion each step (SP_TANGENTIAL 1)
  raw         Eq 47 as printed: the raw force integrated
              (`effects.repulsion.tangential = false`)

The two pipelines step frame by frame in turn (one step a frame, the
render included), so a drifting machine load falls on both alike; at
checkpoints each reads its mean residual |F - T| / T, the fraction within
1 % of T, the nearest-neighbour cv and the coverage of the visible
iso-surface (surfpart.quality). ms per step: the constraint, passes 1 and
2, Eq 47 and dispersion of the run report (glFinish-fenced in C), median
over the frames; the render is left out (it is the same for both).
"""
import numpy as np

from . import common as C
from .common import markdown_table
from .distribution import scene_for
from surfpart.pipeline import Pipeline

COUNTS = (4096, 65536)
QUICK_COUNTS = (1024,)
CHECKPOINTS = (0, 100, 300)
QUICK_CHECKPOINTS = (0, 5)
QUICK_SCENE = {"scene.settle_steps": 20, "camera.width": 128, "camera.height": 128}
SETTINGS = {"tangential": {"effects.repulsion.tangential": True},
            "raw": {"effects.repulsion.tangential": False}}
STEP_STAGES = ("constraint", "repulsion_search", "repulsion_integrate", "dispersion")


def _quality(pipe):
    q = pipe.quality()
    return {"residual_mean": q["residual"]["mean"], "residual_p99": q["residual"]["p99"],
            "within_1pct": q["residual"]["within"], "lost": q["residual"]["lost"],
            "nn_cv": q["evenness"]["cv"], "coverage": q["coverage"]["coverage"]}


def run_pair(ctx, n, dispersion, checkpoints, log=print, **extra):
    """Both settings at n particles, stepped in turn; rows per setting
    (last checkpoint, ms per step) and the series of checkpoints."""
    ov = {"effects.dispersion.enabled": bool(dispersion), **extra}
    pipes = {k: Pipeline(ctx, scene_for(n, "auto", **ov, **s)) for k, s in SETTINGS.items()}
    series, recs = [], {k: [] for k in pipes}
    try:
        for p in pipes.values():
            p.settle()
        for f in range(max(checkpoints) + 1):
            for k, p in pipes.items():
                if f > 0:
                    recs[k].append(p.frame(render=True)[1])
                if f in checkpoints:
                    q = _quality(p)
                    series.append({"particles": n, "dispersion": dispersion, "setting": k, "frame": f, **q})
                    log(f"  {n} dispersion={dispersion} {k} frame {f}: residual {q['residual_mean']:.2e}, "
                        f"nn cv {q['nn_cv']:.3f}, coverage {q['coverage']:.4f}", flush=True)
        rows = []
        for k, p in pipes.items():
            rs = recs[k][1:] if len(recs[k]) > 2 else recs[k]
            step = [sum(r["ms"][s] for s in STEP_STAGES) for r in rs]
            last = [s for s in series if s["setting"] == k][-1]
            first = [s for s in series if s["setting"] == k][0]
            sz = p.size_report()
            rows.append({"particles": n, "dispersion": dispersion, "setting": k, "frames": max(checkpoints),
                         "h_p": sz.get("repulsion_radius", ""), "resolution": sz.get("resolution", ""),
                         "sprite_radius": sz["sprite_radius"],
                         **{f"{m}_settled": first[m] for m in ("residual_mean", "nn_cv")},
                         **{m: last[m] for m in ("residual_mean", "residual_p99", "within_1pct", "lost",
                                                 "nn_cv", "coverage")},
                         "ms_per_step": float(np.median(step)) if step else float("nan"),
                         "render_ms": float(np.median([r["ms"]["render"] for r in rs])) if rs else float("nan")})
        return rows, series
    finally:
        for p in pipes.values():
            p.release()


def run(out, backend=None, quick=False, repeats=None, counts=None):
    counts = tuple(counts or (QUICK_COUNTS if quick else COUNTS))
    cps = QUICK_CHECKPOINTS if quick else CHECKPOINTS
    extra = QUICK_SCENE if quick else {}

    def measure(ctx):
        return C.grid(ctx, counts, (False, True), lambda ctx, n, disp: run_pair(ctx, n, disp, cps, **extra),
                      label="{} particles, dispersion {}")

    def write(results):
        rows, series = results
        keys = ["particles", "dispersion", "setting", "h_p", "resolution", "residual_mean_settled",
                "residual_mean", "residual_p99", "within_1pct", "nn_cv_settled", "nn_cv", "coverage", "lost",
                "ms_per_step"]
        L = [f"## After {max(cps)} frames", "", markdown_table(rows, keys), "",
             "residual: |F - T| / T at the particles (mean, p99; within_1pct the fraction below 1 %); nn_cv: "
             "std / mean of the nearest-neighbour distances; coverage of the visible iso-surface pixels; "
             "ms_per_step: constraint + passes 1-2 + Eq 47 + dispersion (median; the render left out).", "",
             "## Side by side (raw / tangential)", ""]
        for n in counts:
            for disp in (False, True):
                t, r = ([x for x in rows if x["particles"] == n and x["dispersion"] == disp and x["setting"] == k][0]
                        for k in ("tangential", "raw"))
                L.append(f"- {n} particles, dispersion {'on' if disp else 'off'}: residual {t['residual_mean']:.3g} "
                         f"-> {r['residual_mean']:.3g} (x{r['residual_mean'] / max(t['residual_mean'], 1e-30):.2f}), "
                         f"nn cv {t['nn_cv']:.3f} -> {r['nn_cv']:.3f}, coverage {t['coverage']:.4f} -> "
                         f"{r['coverage']:.4f}, ms per step {t['ms_per_step']:.2f} -> {r['ms_per_step']:.2f}")
        L.append("")
        return {"tangential.csv": rows, "series.csv": series}, L

    return C.report(out, backend, "N-REF-6: tangential P_repulsion against the raw force of Eq 47 (auto sizes)",
                    f"scenes/default.toml (100 rest atoms) with [effects.repulsion] at the sizes of "
                    f"surfpart.sizing (speed limit on), dispersion off / on (every 0.5 s, factor 0.5); "
                    f"the two settings stepped in turn, {max(cps)} frames of one step after the settle "
                    f"steps, rendered at the scene's camera", measure, write)
