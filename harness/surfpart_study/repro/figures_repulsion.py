"""Figures 26-28 (thesis 3.7.3) for `repro figures`: the repulsion force
too strong, about right and too weak, over 15 s from the seeded surface
(constraint-only settle: the particles on F = T, clustered as seeded, no
repulsion yet), each in both variants. Beside the pictures at 5 s and 15 s:
restlessness, uncovered share and evenness over time (repro.series).

The strengths are multiples of the size rule's c = STRENGTH_NUMBER h'^5 /
dt^2 (surfpart.sizing): 10x (about the thesis' own c = 1 at h' = 0.7,
which the rule's note calls restless), 1x and 0.1x."""
import numpy as np

from surfpart.image import write_png

from . import series, verdicts
from .scorecard import claims
from .figure import AUTO_SIZES, VARIANTS, Figure, pipe as _pipe, scene as _scene

LEVELS = (("26", 10.0, "strong"), ("27", 1.0, "right"), ("28", 0.1, "weak"))
CAPTIONS = {
    "26": "One out of three different situations with different repulsion forces for non-moving fluid atoms. "
          "The first situation shows a high repulsion force causing a restless fluid surface, with particles "
          "moving quickly.",
    "27": "One out of three different situations with different repulsion forces for non-moving fluid atoms. "
          "This is the second situation, showing a lower repulsion force than the first. The first image is "
          "taken after five seconds, while the second one is taken after fifteen seconds.",
    "28": "One out of three different situations with different repulsion forces for non-moving fluid atoms. "
          "This is the third situation, showing the lowest repulsion force from all three. The first image is "
          "taken after five seconds, while the second one is taken after fifteen seconds."}


def sizes(quick):
    """(particles, the two picture times, the sampling interval in s)."""
    return (1024, (1.5, 4.5), 0.5) if quick else (4096, (5.0, 15.0), 1.0)


def clustered_scene(n, variant, **extra):
    """scenes/default.toml with repulsion at the size rule's sizes, n
    particles, reseeding on, in `variant`."""
    ov = {"surface.particle_count": n, "surface.reseed_lost": True, "scene.variant": variant,
          "effects.repulsion.enabled": True, **AUTO_SIZES, **extra}
    return _scene("default.toml", **ov)


# The drawn disc's radius for the pictures and the uncovered share, in
# units of the even spacing d: hexagonally even particles cover the surface
# from d / sqrt(3) = 0.577 d on, so at 0.6 d the distribution decides
# whether gaps show (the thesis sized its particles "such that a good
# coverage of the fluid surface is achieved when the particles are
# distributed evenly", 3.7.3). The size rule's own 0.9 d covers even a
# random distribution (0.9 % uncovered at the seeds), hiding the gaps.
COVER_PER_D = 0.6


def settle_constraint(p):
    """The seeds onto F = T by the constraint alone (no repulsion): the
    clustered start of Figures 26-28 and 36; the drawn disc set to
    COVER_PER_D x d (h' keeps the size rule's 2 x 0.9 d)."""
    p.surface.step(p.scene.settle_steps)
    p.sprite_radius = COVER_PER_D * p.spacing()


def _run(ctx, out, n, variant, num, factor, label, times, every):
    sc = clustered_scene(n, variant)
    images = []
    with _pipe(ctx, sc) as p:
        settle_constraint(p)
        c = factor * p.neighbours.desc["strength"]
        p.neighbours.set_sizes(strength=c)
        rec = series.Recorder(p, f"{label} ({variant})")
        rec.advance(0.0, lambda: p.dt)      # the start (no motion yet: restlessness 0)
        per = max(1, int(round(every / p.dt)))
        total = int(round(times[-1] / p.dt))
        for k in range(1, total + 1):
            if k % per == 0:
                rec.advance(k * p.dt, series.frame_step(p))
            else:
                p.frame(render=False)
            for when in times:
                if abs(k * p.dt - when) < 0.5 * p.dt:
                    name = f"fig{num}_{variant}_{when:g}s.png"
                    write_png(out / name, p.render())
                    r = rec.rows[-1]
                    images.append((name, f"{variant}, {when:g} s: restless {r['restless']:.3g}/s, "
                                         f"uncovered {r['uncovered']:.3f}, nn cv {r['nn_cv']:.3f}"))
        info = dict(strength=c, h_p=p.neighbours.desc["radius"], sprite=p.sprite_radius)
    return rec, images, info


def _text(rec, times):
    t1, t2 = times
    return (f"restless {rec.mean('restless', t2 / 3.0, t2):.3g}/s, uncovered {rec.at(t1)['uncovered']:.3f} "
            f"-> {rec.at(t2)['uncovered']:.3f}, nn cv {rec.at(t1)['nn_cv']:.3f} -> {rec.at(t2)['nn_cv']:.3f} "
            f"(at {t1:g} s -> {t2:g} s)")


def fig26_28(ctx, out, q):
    n, times, every = sizes(q)
    t1, t2 = times
    figs = {num: Figure(num, CAPTIONS[num]) for num, _, _ in LEVELS}
    recs = {}
    for variant in VARIANTS:
        for num, factor, label in LEVELS:
            rec, images, info = _run(ctx, out, n, variant, num, factor, label, times, every)
            recs[variant, label] = rec
            figs[num].images += images
            figs[num].config = (f"scenes/default.toml + repulsion, {n} particles, sizes from the surface "
                                f"(h' {info['h_p']:.3g}; discs drawn at {COVER_PER_D:g} d = {info['sprite']:.3g}), strength {factor:g} x "
                                f"the size rule's c ({info['strength']:.3g} in the corrected run), from the "
                                f"constraint-settled seeds; sampled every {every:g} s")
    files = series.write(out, "fig26_28_series", list(recs.values()),
                         title="Figures 26-28: repulsion strong / right / weak (3.7.3)", marks=times)
    late = (t2 / 3.0, t2)
    ours, chk = {k: {} for k in ("26", "27", "28")}, {k: {} for k in ("26", "27", "28")}
    for v in VARIANTS:
        s, r, w = (recs[v, x] for x in ("strong", "right", "weak"))
        rs, rr = s.mean("restless", *late), r.mean("restless", *late)
        ours["26"][v] = f"strong: {_text(s, times)}; right: {_text(r, times)}"
        chk["26"][v] = [("restlessness strong / right", rs, rr, 1.5)]
        ours["27"][v] = f"right: {_text(r, times)}"
        chk["27"][v] = [("nn cv early / late (evens out)", r.at(t1)["nn_cv"], r.at(t2)["nn_cv"], 1.05),
                        ("restlessness strong / right", rs, rr, 1.0)]
        ours["28"][v] = f"weak: {_text(w, times)}; right: {_text(r, times)}"
        chk["28"][v] = [("uncovered late weak / right", w.at(t2)["uncovered"], r.at(t2)["uncovered"], 1.5),
                        ("nn cv late weak / right", w.at(t2)["nn_cv"], r.at(t2)["nn_cv"], 1.05)]
    claims = {
        "26": ("a high repulsion factor makes particles restless and the surface of the fluid instable", True,
               "mean tangential speed of the particles (per second, atoms at rest), mean over the last 2/3 "
               "of the run, strong against right"),
        "27": ("The right force evens the particles out over time: more even after fifteen seconds than "
               "after five, and calmer than the strong force", False,
               "nearest-neighbour cv at 5 s and 15 s; restlessness against the strong force"),
        "28": ("surface particles may never reach an even distribution and gaps may remain", True,
               "uncovered share of the visible iso-surface (sprites against the GPU ray cast of F = T) and "
               "nn cv at 15 s, weak against right")}
    figs["27"].rows.append(_ten_seconds_row(recs, t2))
    for num, f in figs.items():
        f.series.append(files)
        claim, quoted, measure = claims[num]
        f.rows.append(verdicts.row(f"Figure {num}", "3.7.3", claim, quoted, measure, ours[num], chk[num]))
        f.measures += [f"{v}: {t}" for v, t in ours[num].items()]
        f.notes = ("restless: mean tangential speed over one step; uncovered: 1 - coverage of the visible "
                   "iso-surface at 256x256; nn cv: std / mean of nearest-neighbour distances. Thesis variant: "
                   "Eq 47 undamped, raw and unclamped (docs/DEVIATIONS.md, The two variants).")
    return [figs[k] for k in ("26", "27", "28")]


def time_to_even(rec, t_end, share=0.1):
    """The first sampled time at which the run's nn cv has come within
    `share` of its whole fall (from the first sample to t_end): when the
    particles are distributed evenly in the sense of 3.7.4's opening."""
    rows = [r for r in rec.rows if r["t"] <= t_end + 1e-9 and np.isfinite(r["nn_cv"])]
    start, end = rows[0]["nn_cv"], rec.at(t_end)["nn_cv"]
    goal = end + share * (start - end)
    return next(r["t"] for r in rows if r["nn_cv"] <= goal)


def _ten_seconds_row(recs, t_end):
    """3.7.4's "about ten seconds" for the right force of Figure 27: a
    considerable time (more than a third of the run) but within it."""
    ours, chk = {}, {}
    for v in VARIANTS:
        te = time_to_even(recs[v, "right"], t_end)
        ours[v] = f"cv within 10 % of its fall after {te:g} s of {t_end:g} s"
        chk[v] = [("time to even out / a third of the run", te, t_end / 3.0, 1.0),
                  ("the run / time to even out", t_end, te, 1.0)]
    text = claims()["ten_seconds"]["text"]
    return verdicts.row("about ten seconds to distribute evenly", "3.7.4", text, True,
                        "time until the right force's nearest-neighbour cv is within 10 % of its fall "
                        "over the run (Figure 27's series)", ours, chk)
