"""`surfpart repro figures --out DIR`: regenerates the thesis
figures the project can reproduce, and writes report.md that puts each image
beside the thesis' caption, the configuration that made it and, for the
figures of a moving or distributing surface (3.7.3-3.7.4), its measures, a
time series (CSV + plot) and scorecard rows (also DIR/scorecard_rows.json,
for `repro all`; repro.verdicts).

Sizes: the constraint-only figures use the thesis' 65536 particles; the
measured dynamic figures 4096 (Figures 26-28, 31-32, 36-39: each runs in
both variants and samples its measures while it runs, the image-space
search costs ~0.1 s a step at 4096 particles on a loaded 2-core llvmpipe),
Figure 29 4096, Figures 33-35 the level-of-detail scenes' own 65536 / 16384
/ 4096. --quick shrinks all of them for the test suite's smoke run.
"""
import json
import time
from pathlib import Path

import numpy as np

from surfpart.gl import Context
from surfpart.image import write_png
from surfpart_study import measures
from surfpart_study import reference as ref
from surfpart_study.bench.common import load_average, machine_line

from . import static_measures as sm
from . import verdicts
from .figure import Figure, pipe as _pipe, run_for as _run_for, scene as _scene
from .figures_approx import fig44_45
from .figures_bullet import fig31_32_38_39
from .figures_dispersion import fig36_37
from .figures_lod import fig33_35
from .figures_repulsion import fig26_28


def fig22(ctx, out, q):
    f = Figure("22", "Three choices for the radius used at visualisation of the atoms: 0.7, 1.5 and "
                     "3.0 units (3.7.1); the default is 3.0.")
    n = 8192 if q else 65536
    by_radius = {}
    for r in (0.7, 1.5, 3.0):
        sc = _scene("default.toml", **{"surface.radius": r, "surface.particle_count": n,
                                       "camera.sprite_radius": 0.35 * min(1.0, r / 3.0) ** 0.5})
        with _pipe(ctx, sc) as p:
            p.settle()
            img, _ = p.frame()
            res, _ = sm.residuals(p.surface.positions(), p.atom_positions, sm.surface_params(p))
            by_radius[r] = (sm.components(p), float(res.mean()))
        name = f"fig22_radius_{r}.png"
        write_png(out / name, img)
        f.images.append((name, f"radius {r}"))
    f.config = f"scenes/default.toml, surface.radius 0.7 / 1.5 / 3.0, {n} particles, constraint only"
    f.rows.append(sm.fig22_row(by_radius))
    f.measures += [f"radius {k:g}: {c} components of F = T, mean residual {m:.2g}" for k, (c, m) in by_radius.items()]
    return f


def _repulsion_scene(q, **extra):
    """scenes/default.toml with repulsion at the size rule's sizes
    (surfpart.sizing: sprite, h', image and strength follow the even
    spacing d of the count; the thesis' 0.35 / 0.7 at 4096 particles would
    splat pass-2 discs 16x the area of 65536's)."""
    n = 1024 if q else 4096
    ov = {"surface.particle_count": n, "surface.reseed_lost": True, "camera.sprite_radius": "auto"}
    ov.update(extra)
    sc = _scene("default.toml", **ov)
    # damping stays the scene's (1/s corrected, 0 in the thesis variant)
    return _with_effects(sc, {"repulsion": {"strength": "auto", "radius": "auto", "resolution": "auto"}})


def _evenness(p):
    """'cv of sigma x, lost y': the density evenness (Eq 45, float64 brute
    force over the particles not lost) and the lost fraction, for labels."""
    st = p.surface.read(("position",))
    ok = st["status"] != 1
    _, sigma = ref.repulsion_density(st["position"][ok], p.neighbours.desc["radius"], 1.0)
    return f"cv of sigma {measures.density_evenness(sigma)['cv']:.3f}, lost {1 - ok.mean():.3f}"


VARIANT_NOTE = ("Thesis variant (scene.variant = \"thesis\", docs/DEVIATIONS.md): the method as printed "
                "where it runs as printed: Eq 47 undamped, raw and unclamped, one projection direction, the "
                "front particle's sums, dispersion onto the tangent plane, colliding cells read, the "
                "correction unbounded; E-1 and E-2 stay fixed. cv: std / mean of sigma over the particles "
                "not lost (lower is more even).")


def _with_effects(scene, add, drop=()):
    """A copy of `scene` with effects added (name -> params) or switched off,
    through the scene loader's overrides, so defaults and validation apply."""
    ov = {}
    for name, params in add.items():
        ov[f"effects.{name}.enabled"] = True
        for k, v in params.items():
            ov[f"effects.{name}.{k}"] = v
    for name in drop:
        ov[f"effects.{name}.enabled"] = False
    return scene.with_overrides(ov)


def _density_cv(p):
    st = p.surface.read(("position",))
    return measures.density_cv(st["position"], p.neighbours.desc["radius"], status=st["status"])[0]


def _back_camera(p):
    """Figure 30's camera: the same distance from the target, behind it; the
    light moves with the camera."""
    cam = p.camera()
    c = np.asarray(cam.target)
    cam.eye = tuple(c - (np.asarray(cam.eye) - c))
    cam.light_dir = tuple(-np.asarray(cam.light_dir))
    return cam


def _front_back_uncovered(p):
    return sm.uncovered(p, p.camera()), sm.uncovered(p, _back_camera(p))


def fig29_30(ctx, out, q):
    f29 = Figure("29", "Left: particles moving at random speed across the surface. Right: particles "
                       "distributed evenly by repulsion. The fluid atoms do not move.")
    f30 = Figure("30", "The same fluid as Figure 29, the camera switched to the back.")
    secs = 2.0 if q else 10.0
    # left: random motion at a fixed speed (P_repulsion set to random vectors;
    # the constraint keeps the particles on the surface)
    sc = _repulsion_scene(q)
    sc_rand = _with_effects(sc, {}, drop=("repulsion",))
    with _pipe(ctx, sc_rand) as p:
        p.settle()
        rng = np.random.default_rng(29)
        for _ in range(int(secs / p.dt) // 10):
            v = rng.normal(size=(p.surface.count, 3)).astype(np.float32)
            v *= 1.0 / np.linalg.norm(v, axis=1, keepdims=True)
            p.surface.write(p.surface.positions(), v)
            p.step_particles(10)
        write_png(out / "fig29_random.png", p.render())
        st = p.surface.read(("position",))
        random_state = (st["position"], st["status"])
    with _pipe(ctx, _repulsion_scene(q, **{"scene.variant": "thesis"})) as p:
        p.settle()
        _run_for(p, secs)
        write_png(out / "fig29_repulsion_thesis.png", p.render())
        thesis_label = f"thesis variant, {secs:g} s: {_evenness(p)}"
        cv = {"thesis": _density_cv(p)}
        unc = {"thesis": _front_back_uncovered(p)}
    with _pipe(ctx, sc) as p:
        p.settle()
        _run_for(p, secs)
        write_png(out / "fig29_repulsion.png", p.render())
        corrected_label = f"repulsion, {secs:g} s: {_evenness(p)}"
        cv["corrected"] = _density_cv(p)
        cv["random"] = measures.density_cv(random_state[0], p.neighbours.desc["radius"], status=random_state[1])[0]
        unc["corrected"] = _front_back_uncovered(p)
        cam = _back_camera(p)
        write_png(out / "fig30_back.png", p.surface.render(cam, p.scene.camera["width"], p.scene.camera["height"]))
    r29, r30 = sm.fig29_30_rows(cv, unc)
    f29.rows.append(r29)
    f30.rows.append(r30)
    f29.measures += [r29["ours"][v] for v in ("corrected", "thesis")]
    f30.measures += [f"{v}: {r30['ours'][v]}" for v in ("corrected", "thesis")]
    f29.images = [("fig29_random.png", "random motion, 1 unit/s"), ("fig29_repulsion.png", corrected_label),
                  ("fig29_repulsion_thesis.png", thesis_label)]
    f29.notes = VARIANT_NOTE
    f30.images = [("fig30_back.png", "from the back")]
    f29.config = f30.config = "default scene, reseeding on; left: P_repulsion random unit vectors re-drawn every 10 steps"
    return [f29, f30]


FIGURES = (fig22, fig26_28, fig29_30, fig31_32_38_39, fig33_35, fig36_37, fig44_45)


# The corrections (docs/DEVIATIONS.md, "The two variants") that bound the
# motion each dynamic figure shows: where the thesis variant reproduces a
# claim better than the corrected default, the report names them.
CORRECTIONS = {
    "Figure 26": "N-NEIGH-3 (|P_repulsion| clamped to 0.25 h' / dt), N-REF-5 (damping 1/s), N-REF-6 (tangential part)",
    "Figure 27": "N-NEIGH-3, N-REF-5, N-REF-6", "Figure 28": "N-NEIGH-3, N-REF-5, N-REF-6",
    "Figure 31": "N-REF-4 (the correction bounded to 0.5 units a step), N-NEIGH-3",
    "Figure 32": "N-REF-4, N-NEIGH-3", "Figure 36": "N-DISP-1 (the new place tilted into the surface), N-NEIGH-3",
    "Figure 37": "N-DISP-1, N-NEIGH-3", "Figure 38": "N-DISP-1, N-NEIGH-3, N-REF-5",
    "Figure 39": "N-DISP-1, N-NEIGH-3, N-REF-5"}


def variant_note(row):
    """A line for a row whose thesis variant reproduces more than the
    corrected default (from the row's per-variant verdicts)."""
    by = dict(x.split(": ", 1) for x in row["ours"].get("verdicts", "").split(", ") if ": " in x)
    order = verdicts.VERDICTS
    if "thesis" in by and "corrected" in by and order.index(by["thesis"]) < order.index(by["corrected"]):
        return (f"The thesis variant shows this ({by['thesis']}; corrected: {by['corrected']}): the corrections "
                f"that bound it are {CORRECTIONS.get(row['result'], 'those of docs/DEVIATIONS.md')}.")
    return ""


def repro_figures(out, backend=None, quick=False, only=None):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs, took = [], {}
    with Context(backend=backend) as ctx:
        for fn in FIGURES:
            if only and fn.__name__ not in only:
                continue
            t0 = time.perf_counter()
            r = fn(ctx, out, quick)
            figs.extend(r if isinstance(r, list) else [r])
            took[fn.__name__] = time.perf_counter() - t0
            print(f"{fn.__name__}: {took[fn.__name__]:.0f} s", flush=True)
        renderer = ctx.renderer
    lines = ["# Thesis figures, reproduced", "",
             f"Renderer: {renderer}. {'Quick (reduced) sizes.' if quick else ''}", "",
             "Run time: " + ", ".join(f"{k} {v:.0f} s" for k, v in took.items())
             + f" (total {sum(took.values()):.0f} s; {machine_line()}, load average {load_average()} at the end)", ""]
    rows = []
    for f in sorted(figs, key=lambda f: int(f.number)):
        lines += [f"## Figure {f.number}", "", f"> {f.caption}", "",
                  " ".join(f"![{lab}]({name})" for name, lab in f.images), "",
                  " | ".join(lab for _, lab in f.images), "", f"Configuration: {f.config}", ""]
        if f.measures:
            lines += ["Measured:", ""] + [f"- {m}" for m in f.measures] + [""]
        for csv_name, png in f.series:
            lines += [f"Time series: [{csv_name}]({csv_name}), ![{png}]({png})", ""]
        for r in f.rows:
            lines += [f"Scorecard ({r['result']}, {r['section']}): **{r['verdict']}**"
                      + (f"; {r['cause']}" if r["cause"] else ""), ""]
            note = variant_note(r)
            if note:
                lines += [note, ""]
        rows += f.rows
        if f.notes:
            lines += [f.notes, ""]
    (out / "report.md").write_text("\n".join(lines))
    (out / "scorecard_rows.json").write_text(json.dumps(rows, indent=1))
    return figs
