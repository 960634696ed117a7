"""`bench distribution`: particle distribution at every particle count
. scenes/default.toml (the 3.7.1 rest blob) with [effects.repulsion]
added, at 4096, 16384, 65536 and 262144 particles, two ways side by side
in one run:

  thesis  the fixed sizes: sprite radius 0.35, h' = 2 x 0.35 = 0.7, a
          512-pixel position image, strength 1 (the project's sizes before
          tuned for no particle count in particular)
  auto    the sizes of surfpart.sizing's rule, multiples of the even
          spacing d of the particles on the iso-surface (DEVIATIONS N-SIZE-2)
  auto+dispersion  the same with the thesis' global distribution (3.3.3,
          Eq 48: every 0.5 s, factor 0.5) on top

and, for reference, the constraint alone (no repulsion); then the sweep of
h' / d against the strength number at 4096 that chose the rule's
multiples. For each: the
nearest-neighbour coefficient of variation (surfpart.quality.nn_stats;
random points on a plane about 0.52) after the scene's 150 settle steps
(repulsion acting during them, as `run` does) and along 300 frames of one
step each, the coverage of the visible iso-surface pixels by the rendered
discs at 512 x 512 (surfpart.quality, against the iso-surface ray cast),
the residual, and the milliseconds per frame (the Pipeline run report,
passes fenced by glFinish, render included, readback of the PNG excluded).

Targets: with repulsion and auto sizes the cv after 300 frames
<= 0.25 at every count and never worse than after settling; coverage >=
0.99 at every count once spread. The cv and the coverage are not timings:
they hold on a loaded machine too; the frame times do not.
"""
import time

import numpy as np

from . import common as C
from .pipeline import summarise
from .common import markdown_table
from surfpart import paths, quality, sizing
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene

COUNTS = (4096, 16384, 65536, 262144)
QUICK_COUNTS = (1024, 4096)
CHECKPOINTS = (0, 25, 50, 100, 200, 300)
QUICK_CHECKPOINTS = (0, 5, 10)
# the test suite's smoke run: fewer settle steps, a small image
QUICK_SCENE = {"scene.settle_steps": 20, "camera.width": 128, "camera.height": 128}
CV_TARGET = 0.25
COVERAGE_TARGET = 0.99
CONFIGS = {
    "thesis": {"camera.sprite_radius": 0.35, "effects.repulsion.radius": 0.0,
               "effects.repulsion.resolution": 512, "effects.repulsion.strength": 1.0},
    "auto": {"camera.sprite_radius": "auto", "effects.repulsion.radius": "auto",
             "effects.repulsion.resolution": "auto", "effects.repulsion.strength": "auto"},
}
# the thesis' global distribution (3.3.3, Eq 48) on top: every 0.5 s, factor 0.5
CONFIGS["auto+dispersion"] = {**CONFIGS["auto"], "effects.dispersion.enabled": True}


def scene_for(n, config, **extra):
    """scenes/default.toml at n particles, with [effects.repulsion] and the
    sizes of `config` ("thesis", "auto" or "constraint": no repulsion)."""
    ov = {"surface.particle_count": n}
    if config != "constraint":
        ov.update({"effects.repulsion.enabled": True, **CONFIGS[config]})
    ov.update(extra)
    return load_scene(paths.SCENES / "default.toml", overrides=ov)


def _stored_fraction(pipe):
    """The fraction of particles front-most in their pass-1 pixel (3.6.4):
    one extra neighbour step, its image read back."""
    nb = pipe.neighbours
    nb.step()
    idx = nb.read()["image"][..., 3].ravel()
    st = pipe.surface.read(("position",))
    ok = st["status"] != 1
    stored = np.zeros(len(ok), bool)
    stored[idx[idx >= 0].astype(np.int64)] = True
    return float(stored[ok].mean())


SPRITE_MULTIPLES = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2)


def coverage_by_multiple(pipe, multiples=SPRITE_MULTIPLES):
    """{k: coverage} of the current state drawn with sprite radius k d (the
    choice of sizing.SPRITE_PER_D): one ray cast, one render per k."""
    d = pipe.sizes.spacing
    cam = pipe.camera()
    w, h = pipe.scene.camera["width"], pipe.scene.camera["height"]
    if pipe.raycaster is None:
        pipe.raycaster = quality.Raycaster(pipe.surface)
    centre, radius = quality.atoms_bound(pipe.atom_positions, pipe.surface.params()["radius"])
    hit, _ = pipe.raycaster.render(cam, w, h, centre, radius)
    out = {}
    for k in multiples:
        cam.sprite_radius = k * d
        alpha = pipe.surface.render_texture(cam, w, h).read()[..., 3]
        out[k] = quality.coverage_fraction(alpha, hit[..., 0])["coverage"]
    return out


def run_one(ctx, n, config, checkpoints, log=print, **extra):
    """One count and configuration: the quality at each checkpoint (frames
    after settling) and the frame times."""
    sc = scene_for(n, config, **extra)
    row = {"particles": n, "config": config}
    series = []
    with Pipeline(ctx, sc) as pipe:
        sz = pipe.size_report()
        row.update(sprite_radius=sz["sprite_radius"], repulsion_radius=sz.get("repulsion_radius", ""),
                   resolution=sz.get("resolution", ""), strength=sz.get("strength", ""),
                   spacing_d=sz["rule"]["spacing"] if "rule" in sz else "",
                   area=sz["rule"]["area"] if "rule" in sz else "")
        t0 = time.perf_counter()
        pipe.settle()
        row["settle_s"] = time.perf_counter() - t0
        recs = []
        for f in range(max(checkpoints) + 1):
            if f > 0:
                recs.append(pipe.frame(render=True)[1])
            if f in checkpoints:
                q = pipe.quality()
                series.append({"particles": n, "config": config, "frame": f, "cv": q["evenness"]["cv"],
                               "nn_mean": q["evenness"]["mean"], "coverage": q["coverage"]["coverage"],
                               "spill": q["coverage"]["spill"], "within_1pct": q["residual"]["within"],
                               "lost": q["residual"]["lost"]})
                log(f"  {n} {config} frame {f}: cv {q['evenness']['cv']:.3f} (nn mean "
                    f"{q['evenness']['mean']:.4f}), coverage {q['coverage']['coverage']:.4f}, "
                    f"within 1 % of T {q['residual']['within']:.3f}", flush=True)
        if recs:
            row.update(summarise(pipe, recs[1:] if len(recs) > 2 else recs))
        if pipe.neighbours is not None:
            row["stored_fraction"] = _stored_fraction(pipe)
            px = pipe.neighbours.stats()["point_size"]
            row["splat_point_size_px"] = px
            row["splat_mfragments_per_step"] = n * px * px / 1e6
        if config == "auto":
            row.update({f"coverage_{k:g}d": v for k, v in coverage_by_multiple(pipe).items()})
    first, last = series[0], series[-1]
    row.update(cv_settled=first["cv"], cv_last=last["cv"], nn_mean_settled=first["nn_mean"],
               nn_mean_last=last["nn_mean"], coverage_settled=first["coverage"], coverage_last=last["coverage"],
               within_1pct_last=last["within_1pct"], frames=max(checkpoints))
    for s in series:
        if s["frame"] == 100:
            row["cv_100"] = s["cv"]
    return row, series


# The sweep that chose sizing.REPULSION_PER_D and STRENGTH_NUMBER (N-SIZE-2):
# h' / d against the strength number at one count, 300 frames, no render.
SWEEP_COUNT, SWEEP_HD, SWEEP_STRENGTH = 4096, (1.2, 1.5, 1.8, 2.2), (0.0005, 0.0015, 0.005, 0.0149)
QUICK_SWEEP = (1024, (1.8,), (0.0015,))


def sweep(ctx, n, hds, numbers, frames, log=print, **extra):
    """Rows (h'/d, strength number, cv after settling and after `frames`,
    fraction within 1 % of T): the rule's image and sprite, h' = hd d and c
    = number h'^5 / dt^2 given as numbers."""
    with Pipeline(ctx, scene_for(n, "auto", **extra)) as pipe:
        d, dt = pipe.sizes.spacing, pipe.dt
    rows = []
    for hd in hds:
        for num in numbers:
            h_p = hd * d
            sc = scene_for(n, "auto", **{"effects.repulsion.radius": h_p,
                                         "effects.repulsion.strength": num * h_p ** 5 / dt ** 2,
                                         **extra})
            with Pipeline(ctx, sc) as pipe:
                pipe.settle()
                q0 = pipe.quality(("evenness",))
                for _ in range(frames):
                    pipe.frame(render=False)
                q = pipe.quality(("evenness", "residual"))
            rows.append({"particles": n, "hp_over_d": hd, "strength_number": num,
                         "cv_settled": q0["evenness"]["cv"], "cv_last": q["evenness"]["cv"],
                         "within_1pct_last": q["residual"]["within"], "frames": frames})
            log(f"  sweep h'/d {hd:g}, strength number {num:g}: cv {q0['evenness']['cv']:.3f} -> "
                f"{q['evenness']['cv']:.3f}, within 1 % {q['residual']['within']:.3f}", flush=True)
    return rows


def run(out, backend=None, quick=False, repeats=None, counts=None,
        configs=("constraint", "thesis", "auto", "auto+dispersion")):
    counts = tuple(counts or (QUICK_COUNTS if quick else COUNTS))
    cps = QUICK_CHECKPOINTS if quick else CHECKPOINTS
    extra = QUICK_SCENE if quick else {}
    sn, shd, snum = QUICK_SWEEP if quick else (SWEEP_COUNT, SWEEP_HD, SWEEP_STRENGTH)

    def measure(ctx):
        rows, series = C.grid(ctx, counts, configs, lambda ctx, n, config: run_one(ctx, n, config, cps, **extra))
        print(f"sweep at {sn} particles", flush=True)
        return rows, series, sweep(ctx, sn, shd, snum, max(cps), **extra)

    def write(results):
        rows, series, swept = results
        last = max(cps)
        keys = ["particles", "config", "sprite_radius", "repulsion_radius", "resolution", "strength",
                "cv_settled", "cv_100", "cv_last", "nn_mean_settled", "nn_mean_last", "coverage_last",
                "within_1pct_last", "stored_fraction", "splat_point_size_px", "passes_ms", "fps"]
        L = [f"## Evenness, coverage and frame time after {last} frames", "",
              markdown_table(rows, keys), "",
              f"cv_settled: after the settle steps; cv_100, cv_last: after 100 and {last} frames. "
              "passes_ms / fps: the frame's passes (constraint, passes 1 and 2, Eq 47, render) as the run "
              "report times them, median over the frames after the first; stored_fraction: particles "
              "front-most in their pass-1 pixel; splat_point_size_px: pass 2's sprite side.", ""]
        auto_rows = [r for r in rows if r["config"] == "auto"]
        if auto_rows:
            ck = [f"coverage_{k:g}d" for k in SPRITE_MULTIPLES]
            L += [f"## Coverage against the sprite multiple (auto sizes, after {last} frames)", "",
                  "The sprite radius k d for each k, the same particles (the run's, drawn with h' and "
                  "the image of the rule); this chooses sizing.SPRITE_PER_D.", "",
                  markdown_table(auto_rows, ["particles", "spacing_d"] + ck), ""]
            ok = [k for k in SPRITE_MULTIPLES if all(r[f"coverage_{k:g}d"] >= COVERAGE_TARGET for r in auto_rows)]
            L += [f"Smallest multiple with coverage >= {COVERAGE_TARGET} at every count: "
                  f"{ok[0] if ok else 'none'}; the rule uses {sizing.SPRITE_PER_D:g}.", ""]
        L += [f"## h' / d against the strength number ({sn} particles, {max(cps)} frames, no render)", "",
              f"c = number x h'^5 / dt^2 with h' = (h'/d) d, the rule's image and sprite; this chose "
              f"sizing.REPULSION_PER_D = {sizing.REPULSION_PER_D:g} and STRENGTH_NUMBER = "
              f"{sizing.STRENGTH_NUMBER:g} (the thesis' own c = 1 at h' = 0.7, dt = 0.05 is 0.0149): an even "
              "distribution (cv) with the particles kept on the surface (within 1 % of T).", "",
              markdown_table(swept, ["hp_over_d", "strength_number", "cv_settled", "cv_last", "within_1pct_last"]), ""]
        L += ["## Targets", ""]
        auto = [r for r in rows if r["config"].startswith("auto")]
        for r in auto:
            ok_cv = r["cv_last"] <= CV_TARGET and r["cv_last"] <= r["cv_settled"]
            ok_cov = r["coverage_last"] >= COVERAGE_TARGET
            L.append(f"- {r['particles']} particles, {r['config']} (d = {r['spacing_d']:.4g}): cv {r['cv_settled']:.3f} "
                     f"-> {r['cv_last']:.3f} ({'met' if ok_cv else 'missed'}: <= {CV_TARGET} and not worse than "
                     f"after settling); coverage {r['coverage_last']:.4f} ({'met' if ok_cov else 'missed'}: >= "
                     f"{COVERAGE_TARGET}); {r.get('fps', float('nan')):.2f} fps")
        for r in rows:
            if r["config"] == "thesis" and r["cv_last"] > r["cv_settled"]:
                L.append(f"- thesis sizes at {r['particles']}: repulsion makes the distribution worse "
                         f"({r['cv_settled']:.3f} -> {r['cv_last']:.3f}, mean nearest distance "
                         f"{r['nn_mean_settled']:.4f} -> {r['nn_mean_last']:.4f}: the particles clump)")
        L.append("")
        L += [f"The rule (surfpart.sizing): sprite radius {sizing.SPRITE_PER_D:g} d, h' {sizing.REPULSION_PER_D:g} d, "
              f"{sizing.PIXELS_PER_D:g} pixels per d across the pass-1 box, strength "
              f"{sizing.STRENGTH_NUMBER:.4g} h'^5 / dt^2; d from the iso-surface's area (marching cubes "
              f"of F on a grid of h / {sizing.VOXELS_PER_RADIUS}).", ""]
        return {"distribution.csv": rows, "series.csv": series, "sweep.csv": swept}, L

    def plot(results):
        rows, series, swept = results
        plt = C.plt()
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for n in counts:
            for config, ls in (("thesis", "--"), ("auto", "-"), ("auto+dispersion", "-."), ("constraint", ":")):
                s = [x for x in series if x["particles"] == n and x["config"] == config]
                if not s:
                    continue
                f = [x["frame"] for x in s]
                ax[0].plot(f, [x["cv"] for x in s], ls, marker="o", ms=3, label=f"{n} {config}")
                ax[1].plot(f, [x["coverage"] for x in s], ls, marker="o", ms=3, label=f"{n} {config}")
        ax[0].axhline(CV_TARGET, color="k", lw=0.8)
        ax[1].axhline(COVERAGE_TARGET, color="k", lw=0.8)
        ax[0].set_xlabel("frames after settling")
        ax[0].set_ylabel("nearest-neighbour cv")
        ax[1].set_xlabel("frames after settling")
        ax[1].set_ylabel("coverage of visible iso-surface pixels")
        ax[0].legend(fontsize=6)
        return [(fig, "distribution.png", 100)]

    return C.report(out, backend, "Particle distribution at every count",
                    f"scenes/default.toml (100 rest atoms, 150 settle steps) with [effects.repulsion] "
                    f"(damping 1, the sizes of each row); {max(cps)} frames of one step, rendered at "
                    f"512x512; cv = std / mean of the nearest-neighbour distances (3D, lost particles "
                    f"out); coverage of the visible iso-surface pixels (GPU ray cast of F = T)",
                    measure, write, plot)
