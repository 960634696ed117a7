"""`bench components`: the parts of the iso-surface that no particle has found
(van Kooten 2006, 4.2, on disconnected components and new holes),
with and without the probes of effects.probes (surfpart.probes, DEVIATIONS
N-PROBE-1), side by side in one run:

  fixed   the thesis' method: particles reach only what they are on
  probes  effects.probes on (16 probes per step, occupancy cells of 2 d): a
          probe lands only where no particle is
  probes+fill  the same with fill 0.5: also where the 27 cells around hold
          fewer than half the fewest particles an even cover puts there (7.3)
  adapt   probes and the adaptive count (N-ADAPT-1): twice the scene's count
          as the budget, the scene's count alive at the start and its d kept;
          fission below 0.8, death above 1.5 x the even density, rate 0.2

on the scenes built for it (scenes/pinch.toml: a blob that pinches into two;
scenes/hole.toml: a cavity opens inside a blob) and the bullet scene
(scenes/bullet.toml, whose bullet flings a droplet off; at 16384 particles
here), and the issue's targets: bullet and drop for 300 frames at 4096
particles, the fixed count against the adaptive one (bullet_300,
drop_300). Every frame the components of F = T are labelled by the float64
reference (surfpart_study.reference.components: a flood fill of F on a grid,
never the GPU's state) and the particles (read back: this is a measurement)
assigned to them: `present` counts the components with an area above
4 d^2 (the issue's bound, d the even spacing of the sizing rule), `found`
those of them that hold a particle. Every EVERY frames also the coverage of
the visible iso-surface pixels and the nearest-neighbour cv
(surfpart.quality).

Measured: the longest run of consecutive frames in which some component
above 4 d^2 holds no particle (`longest_miss`; target <= 30 frames, an
upper bound on each component's delay), the frames with every component
found, the frame time side by side (the probes' occupancy pass and probe
loops count in the constraint stage). Counts and coverage are not timings;
the frame times are (loaded machine: compare the two configs' ratio only).
"""
import math

import numpy as np

from surfpart import io, paths
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart_study.reference import SurfaceParams
from surfpart_study.reference import components as rc

from . import common as C
from .common import markdown_table
from .pipeline import summarise

EMITTER_FRAMES, EMITTER_APPEARS = 60, 10
EMITTER_SCENE = f"""# written by surfpart_study.bench.components: a blob at rest and,
# from frame {EMITTER_APPEARS} on, a droplet that an emitter adds beside it (the atom
# files change their count, as SPH output with inflow does)
[scene]
name = "emitter"
seed = 1
frames = {EMITTER_FRAMES}
steps_per_frame = 2
settle_steps = 100
atom_steps_per_frame = 0

[atoms]
shape = "file"
file = "atoms_{{frame:04d}}.npz"

[hash]
method = "A"
hash_size = 6067
cell_size = 1.5

[surface]
particle_count = 4096
radius = 3.0

[camera]
eye = [0.0, 0.0, 60.0]
target = [0.0, 0.0, 0.0]
sprite_radius = "auto"
auto_frame = false         # framed on frame 0's blob, the droplet would be out of view

[effects.constraint]

[effects.repulsion]
damping = 1.0

[effects.dispersion]
interval = 0.5
factor = 0.5
"""


def emitter_scene(folder):
    """The emitter scene in `folder`: EMITTER_FRAMES atom files (ids kept,
    seeded balls: 60 atoms of radius 6 at x = -8; from frame EMITTER_APPEARS
    15 more of radius 3 at x = 10, 9 units from the blob's atoms, more than 2 h:
    a separate component that appears where no particle is)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)

    def ball(n, radius, centre):
        d = rng.normal(size=(n, 3))
        return d / np.linalg.norm(d, axis=1, keepdims=True) * radius * rng.random((n, 1)) ** (1 / 3) + centre

    blob, drop = ball(60, 6.0, (-8.0, 0.0, 0.0)), ball(15, 3.0, (10.0, 0.0, 0.0))
    for f in range(EMITTER_FRAMES + 1):
        x = blob if f < EMITTER_APPEARS else np.vstack([blob, drop])
        io.write_npz(folder / f"atoms_{f:04d}.npz", x, np.zeros_like(x), np.arange(len(x)))
    path = folder / "emitter.toml"
    path.write_text(EMITTER_SCENE)
    return path


# name -> (scene file, or a function writing one into a folder; overrides of
# the full run; the configs it runs, None: all)
LONG = {"surface.particle_count": 4096, "scene.frames": 300}
SCENES = {"emitter": (emitter_scene, {}, None), "pinch": ("pinch.toml", {}, None), "hole": ("hole.toml", {}, None),
          "bullet": ("bullet.toml", {"surface.particle_count": 16384}, None),
          # the targets: bullet and drop, 300 frames, the fixed count against the adaptive one
          "bullet_300": ("bullet.toml", LONG, ("fixed", "adapt")), "drop_300": ("drop.toml", LONG, ("fixed", "adapt"))}
CONFIGS = {"fixed": {}, "probes": {"effects.probes.enabled": True},
           "probes+fill": {"effects.probes.enabled": True, "effects.probes.fill": 0.5},
           # the adaptive count: the scene's count alive at the start, twice it the budget
           "adapt": {"effects.probes.enabled": True, "effects.probes.adapt": True}}
BUDGET_FACTOR = 2
EVERY = 5
MISS_TARGET = 30
SPREAD_FRAMES = 10
COVERAGE_TARGET, CV_TARGET = 0.99, 0.25
AREA_PER_D2 = 4.0
QUICK = {"scene.frames": 6, "scene.settle_steps": 20, "surface.particle_count": 1024,
         "camera.width": 96, "camera.height": 96}
QUICK_SCENES = ("hole",)
QUICK_CONFIGS = ("fixed", "probes")


def longest_miss(found, present):
    """The longest run of consecutive frames with found < present."""
    best = run = 0
    for f, p in zip(found, present):
        run = run + 1 if f < p else 0
        best = max(best, run)
    return best


def frame_measure(pipe, params):
    """(present, found, missing_area, components, least, alive, even) of the
    current frame: least is the fewest particles on a component above 4 d^2,
    alive the particles neither lost nor dead, even the count that covers
    the reference's area A at the spacing d (A = n (sqrt(3) / 2) d^2)."""
    comp = rc.label_surfaces(pipe.atom_positions, params)
    st = pipe.surface.read(("position",))
    p = st["position"][st["status"] != 1, :3]        # lost and dead particles apart
    d = pipe.spacing()
    f = rc.components_found(comp, p, min_area=AREA_PER_D2 * d * d)
    counts, _ = rc.particles_per_component(comp, p)
    big = counts[comp.areas > AREA_PER_D2 * d * d]
    even = int(round(comp.areas.sum() / (math.sqrt(3.0) / 2.0 * d * d)))
    return (f["present"], f["found"], f["missing_area"], comp.count, int(big.min()) if big.size else 0,
            len(p), even)


def run_one(ctx, name, config, overrides, every=EVERY, log=print, folder=None):
    file, ov, _ = SCENES[name]
    path = file(folder / name) if callable(file) else paths.SCENES / file
    extra = {}
    if config == "adapt":
        n = load_scene(path, overrides={**ov, **overrides}).surface["particle_count"]
        extra = {"surface.particle_count": BUDGET_FACTOR * n, "effects.probes.initial_count": n}
    sc = load_scene(path, overrides={**ov, **CONFIGS[config], **overrides, **extra})
    series, recs = [], []
    with Pipeline(ctx, sc) as pipe:
        params = SurfaceParams.for_radius(sc.surface["radius"], T=sc.surface["threshold"])
        pipe.settle()
        for f in range(sc.frames + 1):
            if f > 0:
                recs.append(pipe.frame(render=True)[1])
            present, found, missing, total, least, alive, even = frame_measure(pipe, params)
            row = {"scene": name, "config": config, "frame": f, "particles": pipe.surface.count,
                   "alive": alive, "even_count": even, "d": pipe.spacing(), "components": total,
                   "present": present, "found": found, "missing_area": missing, "least": least}
            if f % every == 0 or f == sc.frames:
                q = pipe.quality(("coverage", "evenness"))
                row.update(coverage=q["coverage"]["coverage"], cv=q["evenness"]["cv"])
            series.append(row)
        summary = {"scene": name, "config": config, "particles": pipe.surface.count, "frames": sc.frames,
                   "longest_miss": longest_miss([r["found"] for r in series], [r["present"] for r in series]),
                   "frames_all_found": sum(r["found"] == r["present"] for r in series),
                   "max_present": max(r["present"] for r in series),
                   "missing_area_last": series[-1]["missing_area"],
                   "unfound_last": series[-1]["present"] - series[-1]["found"],
                   "least_last": series[-1]["least"], "alive_first": series[0]["alive"],
                   "alive_last": series[-1]["alive"], "even_first": series[0]["even_count"],
                   "even_last": series[-1]["even_count"]}
        first = min(SPREAD_FRAMES, sc.frames)     # the targets hold after the first 10 frames
        cov = [r["coverage"] for r in series if "coverage" in r and r["frame"] >= first]
        cv = [r["cv"] for r in series if "cv" in r and r["frame"] >= first]
        summary.update(coverage_min=min(cov) if cov else float("nan"), cv_max=max(cv) if cv else float("nan"))
        if recs:
            s = summarise(pipe, recs[1:] if len(recs) > 2 else recs)
            summary.update(constraint_ms=s["constraint_ms"], passes_ms=s["passes_ms"], fps=s["fps"])
    log(f"  {name} {config}: longest miss {summary['longest_miss']} frames, all found in "
        f"{summary['frames_all_found']}/{sc.frames + 1} frames, coverage min {summary['coverage_min']:.4f}",
        flush=True)
    return summary, series


def run(out, backend=None, quick=False, repeats=None, scenes=None):
    names = tuple(scenes or (QUICK_SCENES if quick else SCENES))
    folder = C.out_dir(out) / "scenes"

    def measure(ctx):
        return C.grid(ctx, names, lambda name: QUICK_CONFIGS if quick else SCENES[name][2] or CONFIGS,
                      lambda ctx, name, config: run_one(ctx, name, config, QUICK if quick else {},
                                                        every=1 if quick else EVERY, folder=folder),
                      label="{}, {}")

    def write(results):
        rows, series = results
        for r in rows:        # the probes' frame time against the fixed count's, same scene, same run
            base = next(b for b in rows if b["scene"] == r["scene"] and b["config"] == "fixed")
            if "passes_ms" in r and "passes_ms" in base:
                r["passes_ratio"] = r["passes_ms"] / base["passes_ms"]
        keys = ["scene", "config", "particles", "frames", "alive_first", "even_first", "alive_last", "even_last",
                "max_present", "longest_miss", "frames_all_found", "unfound_last", "least_last", "missing_area_last", "coverage_min", "cv_max", "constraint_ms", "passes_ms", "passes_ratio"]
        L = ["## Components found", "", markdown_table(rows, keys), "",
              f"present: components with an area above {AREA_PER_D2:g} d^2; longest_miss: the longest run of "
              "frames with one of them holding no particle; frames_all_found: frames (of frames + 1, frame 0 "
              "after settling) with every one found; unfound_last: components without particles at the last "
              "frame; least_last: the fewest particles on a present component then; coverage_min, cv_max over "
              "the frames from 10 on (quick: the last), every "
              f"{EVERY} frames; particles: the budget (adapt: {BUDGET_FACTOR} x the scene's count, which is "
              "alive at the start); alive: neither lost nor dead, at frame 0 and the last; even: the count "
              "that covers the reference's area at the spacing d; passes_ms: the frame's passes, median; "
              "passes_ratio: against fixed, the same scene in the same run.", "", "## Targets", ""]
        for r in rows:
            ok = r["longest_miss"] <= MISS_TARGET and r["unfound_last"] == 0
            ok_q = r["coverage_min"] >= COVERAGE_TARGET and r["cv_max"] <= CV_TARGET
            L.append(f"- {r['scene']}, {r['config']}: longest miss {r['longest_miss']} frames, "
                     f"{r['unfound_last']} component(s) without particles at the last frame "
                     f"({'met' if ok else 'missed'}: every one found within {MISS_TARGET} frames); coverage "
                     f"min {r['coverage_min']:.4f}, cv max {r['cv_max']:.3f} from frame {SPREAD_FRAMES} on "
                     f"({'met' if ok_q else 'missed'}: >= {COVERAGE_TARGET}, <= {CV_TARGET})")
        L.append("")
        return {"components.csv": rows, "series.csv": series}, L

    def plot(results):
        rows, series = results
        plt = C.plt()
        fig, axes = plt.subplots(2, len(names), figsize=(4.5 * len(names), 7.0), squeeze=False)
        for ax, name in zip(axes[1], names):      # the count against the one that covers the area at d
            for config, ls in (("fixed", "--"), ("probes", "-"), ("probes+fill", ":"), ("adapt", "-.")):
                s = [x for x in series if x["scene"] == name and x["config"] == config]
                if s:
                    ax.plot([x["frame"] for x in s], [x["alive"] for x in s], ls, label=f"{config} alive")
            s = [x for x in series if x["scene"] == name and x["config"] == "fixed"]
            if s:
                ax.plot([x["frame"] for x in s], [x["even_count"] for x in s], "k", lw=0.8, label="even count at d")
            ax.set_xlabel("frame")
            ax.set_ylabel("particles")
            ax.legend(fontsize=7)
        for ax, name in zip(axes[0], names):
            for config, ls in (("fixed", "--"), ("probes", "-"), ("probes+fill", ":"), ("adapt", "-.")):
                s = [x for x in series if x["scene"] == name and x["config"] == config]
                if not s:
                    continue
                ax.plot([x["frame"] for x in s], [x["present"] - x["found"] for x in s], ls, label=config)
            ax.set_title(name)
            ax.set_xlabel("frame")
            ax.set_ylabel("components without particles")
            ax.legend()
        return [(fig, "components.png", 110)]

    C.report(out, backend, "Surfaces no particle has found",
             "scenes " + ", ".join(names) + ", each without (fixed) and with effects.probes; "
             "components of F = T labelled by the float64 reference on a grid of h / 6 every frame",
             measure, write, plot)
    print(f"wrote {C.out_dir(out)}/report.md")
    return 0
