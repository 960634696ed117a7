"""Figures 36 and 37 (thesis 3.7.4) for `repro figures`: global dispersion
(Eq 48) on top of repulsion, from the clustered start (the seeds settled by
the constraint alone, figures_repulsion.settle_constraint), for 2 s.

Figure 36: dispersion off, threshold c W(0, h') and 0.5 c W(0, h'), the
particles coloured by their Eq 45 density (the thesis' picture), density cv
over time. Figure 37: the new place on the comparison particle's influence
boundary (the default) against exactly onto it (dispersion placement
"exact"): Delta sigma(x, y) before and after each move (float64,
measures.dispersion_change) and the restlessness. Both variants; the
events are driven here (every INTERVAL s) so that each can be measured."""
import numpy as np

from surfpart.image import write_png

from surfpart_study import measures
from surfpart_study.reference import W_spiky

from . import series, verdicts
from .figure import VARIANTS, Figure, pipe as _pipe
from .figures_repulsion import clustered_scene, settle_constraint

INTERVAL = 0.25     # s between dispersion events (8 in the 2 s of Figure 36)
SECONDS = 2.0       # "after two seconds of distribution" (Figure 36)
SAMPLE = 2          # steps between samples (0.1 s)
RUNS = (("off", None, "boundary"), ("1.0", 1.0, "boundary"), ("0.5", 0.5, "boundary"),
        ("0.5_exact", 0.5, "exact"))


def _n(quick):
    return 1024 if quick else 4096


def _run(ctx, out, n, variant, factor, placement, tag, dens_ref):
    extra = {}
    if factor is not None:
        extra = {"effects.dispersion.enabled": True, "effects.dispersion.factor": factor,
                 "effects.dispersion.interval": INTERVAL, "effects.dispersion.placement": placement}
    sc = clustered_scene(n, variant, **extra)
    label = ("off" if factor is None else f"threshold {factor:g}") + (" exact" if placement == "exact" else "")
    changes = []
    with _pipe(ctx, sc) as p:
        settle_constraint(p)
        p.disperse_every = None                   # driven here, measured one by one
        nb = p.neighbours
        h_p, c = nb.desc["radius"], nb.desc["strength"]
        every = max(1, int(round(INTERVAL / p.dt)))
        rec = series.Recorder(p, f"{label} ({variant})")
        rec.advance(0.0, lambda: p.dt, coverage=False)
        steps = int(round(SECONDS / p.dt))
        for k in range(1, steps + 1):
            def step(k=k):
                p.step_particles(1)
                if factor is not None and k % every == 0:
                    before = p.surface.positions()
                    nb.disperse()
                    changes.append(measures.dispersion_change(before, p.surface.positions(), h_p, c))
                return p.dt
            if k % SAMPLE == 0 or k == steps:
                rec.advance(k * p.dt, step, coverage=(k == steps))
            else:
                step()
        if dens_ref[0] is None:   # red at twice the median sigma of the first run (off), for all panels
            sigma = p.surface.read(("repulsion",))["sigma"]
            known = sigma[sigma >= 0]
            dens_ref[0] = float(2.0 * np.median(known)) if known.size else float(c * W_spiky(0.0, h_p))
        cam = p.camera()
        cam.mode = "density"
        cam.density_ref = dens_ref[0]
        name = f"fig36_{variant}_{tag}.png"
        write_png(out / name, p.surface.render(cam, p.scene.camera["width"], p.scene.camera["height"]))
    moved = [ch for ch in changes if ch["moved"]]
    def avg(key):   # over the events that moved a particle with Delta sigma before > 0
        v = [ch[key] for ch in moved if np.isfinite(ch[key])]
        return float(np.mean(v)) if v else float("nan")
    summary = {"moves": int(sum(ch["moved"] for ch in changes)),
               **{k: avg(k) for k in ("ratio", "worse", "before", "after")}}
    return rec, name, summary


def fig36_37(ctx, out, q):
    n = _n(q)
    f36 = Figure("36", "Density of the fluid with the global distribution algorithm turned off, after two seconds "
                       "of distribution. / The global distribution algorithm on with a threshold of $cW(\\theta, h')$, "
                       "after two seconds of distribution. / The global distribution algorithm on with a "
                       "threshold of $0.5 * cW(\\theta, h')$. The image was taken after two seconds of "
                       "distribution.")
    f37 = Figure("37", "The same situation as in [Figure 13], with the neighbour particles' influence spheres "
                       "omitted. This time, the particle is moved to a position on the boundary of the "
                       "comparison particle. It causes less of a change in density difference between "
                       "position x and y than the original method of moving the particle at x to position y .")
    res = {}
    for variant in VARIANTS:
        ref = [None]
        for tag, factor, placement in RUNS:
            rec, name, summ = _run(ctx, out, n, variant, factor, placement, tag, ref)
            res[variant, tag] = (rec, summ)
            r = rec.rows[-1]
            lab = (f"{variant}, {rec.label.rsplit(' (', 1)[0]}: density cv {rec.rows[0]['density_cv']:.3f} -> "
                   f"{r['density_cv']:.3f}, restless {rec.mean('restless', 0.5):.3g}/s")
            (f37 if placement == "exact" else f36).images.append((name, lab))
            if tag == "0.5":
                f37.images.append((name, lab + " (boundary)"))
    files = series.write(out, "fig36_37_series", [res[k][0] for k in res], keys=("density_cv", "nn_cv", "restless"),
                         title="Figures 36-37: dispersion from the clustered start (3.7.4)")
    o36, c36, o37, c37 = {}, {}, {}, {}
    for v in VARIANTS:
        cv = {t: res[v, t][0].rows[-1]["density_cv"] for t, _, _ in RUNS}
        rest = {t: res[v, t][0].mean("restless", 0.5) for t, _, _ in RUNS}
        o36[v] = (f"density cv at 2 s: off {cv['off']:.3f}, 1.0 {cv['1.0']:.3f}, 0.5 {cv['0.5']:.3f} (start "
                  f"{res[v, 'off'][0].rows[0]['density_cv']:.3f}); restless off {rest['off']:.3g}/s, 0.5 "
                  f"{rest['0.5']:.3g}/s; moves at 1.0: {res[v, '1.0'][1]['moves']}, at 0.5: "
                  f"{res[v, '0.5'][1]['moves']}")
        # c W(0, h') "too high; the density is not distributed much better than
        # without": in full, cv(1.0) stays above 0.8 cv(off); in direction, above cv(0.5)
        near_off = max(1.0, 0.8 * cv["off"] / cv["0.5"]) if cv["0.5"] > 0 else 1.0
        c36[v] = [("density cv off / at 0.5", cv["off"], cv["0.5"], 1.25),
                  ("density cv at 1.0 / at 0.5 (1.0 near off: 0.8 cv off)", cv["1.0"], cv["0.5"], near_off),
                  ("restlessness at 0.5 / off", rest["0.5"], rest["off"], 1.0)]
        b, e = res[v, "0.5"][1], res[v, "0.5_exact"][1]
        o37[v] = (f"|Delta sigma after| / Delta sigma before, mean over the moves: boundary {b['ratio']:.3f} "
                  f"({b['moves']} moves, {b['worse']:.2f} worse after), exact {e['ratio']:.3f} ({e['moves']} "
                  f"moves, {e['worse']:.2f} worse); restless boundary {rest['0.5']:.3g}/s, exact "
                  f"{rest['0.5_exact']:.3g}/s")
        c37[v] = [("Delta sigma change exact / boundary", e["ratio"], b["ratio"], 1.25),
                  ("restlessness exact / boundary", rest["0.5_exact"], rest["0.5"], 1.0)]
    cause36 = ("from the seeded clusters the threshold c W(0, h') already moves many particles (the moves "
               "at 1.0 above): the clusters' density differences exceed c W(0, h'), so 1.0 is not 'too high' "
               "here")
    f36.rows.append(verdicts.row(
        "Figure 36", "3.7.4", "The threshold c W(0, h') is too high (hardly better than no dispersion); half of it "
        "distributes the particles much better, with a more restless surface", False,
        "density cv (Eq 45, float64) after 2 s from the clustered seeds: off, c W(0, h'), 0.5 c W(0, h'); "
        "restlessness (mean tangential speed) after 0.5 s", o36, c36, cause=cause36))
    f37.rows.append(verdicts.row(
        "Figure 37", "3.7.4", "It causes less of a change in density difference between position x and y than "
        "the original method of moving the particle at x to position y", True,
        "per moved particle |Delta sigma(x, y) after| / Delta sigma(x, y) before (float64 Eq 45 at the "
        "old and new place), boundary placement against exact; restlessness", o37, c37))
    for f, o in ((f36, o36), (f37, o37)):
        f.measures += [f"{v}: {t}" for v, t in o.items()]
        f.series.append(files)
        f.config = (f"scenes/default.toml + repulsion (sizes from the surface), {n} particles, from the "
                    f"constraint-settled seeds (clustered); dispersion every {INTERVAL:g} s for {SECONDS:g} s; "
                    f"colour: sigma from 0 (blue) to twice the median sigma without dispersion (red), grey: "
                    f"hidden in pass 1")
    return [f36, f37]
