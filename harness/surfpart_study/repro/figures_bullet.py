"""Figures 31-32 (3.7.3) and 38-39 (3.7.4) for `repro figures`: a bullet
hits the rest blob (scenes/bullet.toml). One run with global dispersion off
(Figures 31, 32, 38) and one with it on (Figure 39) per variant; every frame
from before the impact to 3.5 s after it gives the uncovered share, the
evenness, the restlessness and the blob's displacement (repro.series).

The bullet (an override of scenes/bullet.toml, BULLET): radius 4 at 30
units/s. The scene's own bullet (radius 2, 40 units/s, smaller than the
atom spacing) pushes a few atoms aside and moves the blob by about one unit
in 3 s; this one moves the blob away from the viewer and its atoms apart
(RMS radius about 1.3-1.8x within 2.5 s of the impact), as 3.7.3 describes.
The sizes are the size rule's at the settled blob, then held (the thesis'
particles keep their size; the scene's "auto" sizes would follow the
growing surface, N-SIZE-3), the discs drawn at COVER_PER_D d."""
import numpy as np

from surfpart.image import write_png

from . import series, verdicts
from .figure import VARIANTS, Figure, pipe as _pipe, scene as _scene
from .figures_repulsion import COVER_PER_D

BULLET = {"effects.bullet.radius": 4.0, "effects.bullet.velocity": [0.0, 0.0, -30.0]}
IMPACT_SPEED = 1.0      # units/s: the first frame an atom moves this fast is the impact
AFTER = {"31": 0.25, "38a": 1.0, "38b": 2.5, "32": 3.5}   # s after the impact (captions)


def sizes(quick):
    """(particles, settle steps, sample every k frames; the uncovered share
    every second sample)."""
    return (512, 40, 4) if quick else (4096, 150, 2)


def _run(ctx, out, n, settle, every, variant, dispersion):
    ov = {"surface.particle_count": n, "scene.settle_steps": settle, "scene.variant": variant, **BULLET}
    if not dispersion:
        ov["effects.dispersion.enabled"] = False
    sc = _scene("bullet.toml", **ov)
    label = f"dispersion {'on' if dispersion else 'off'} ({variant})"
    shots = {}
    with _pipe(ctx, sc) as p:
        p.settle()
        p._auto = set()                          # hold the settled sizes (see the module note)
        p.sprite_radius = COVER_PER_D * p.spacing()
        rec = series.Recorder(p, label)
        frame_dt = p.dt * sc.steps_per_frame
        impact, k = None, 0
        while impact is None or k * frame_dt < impact + AFTER["32"] + 1e-9:
            k += 1
            if k % every == 0 or (impact is None and k > 1):
                rec.advance(k * frame_dt, series.frame_step(p), coverage=(k % (2 * every) == 0 or impact is None))
            else:
                p.frame(render=False)
            if impact is None and np.abs(p.atom_positions - p.atom_positions0).max() > IMPACT_SPEED * frame_dt:
                impact = k * frame_dt
            if impact is not None:
                for key, dt in AFTER.items():
                    if key not in shots and k * frame_dt >= impact + dt - 1e-9:
                        name = f"fig_bullet_{variant}_{'on' if dispersion else 'off'}_{dt:g}s.png"
                        write_png(out / name, p.render())
                        shots[key] = (name, dt)
            if k > 400:
                break
        info = dict(sprite=p.sprite_radius, h_p=p.neighbours.desc["radius"], frame_dt=frame_dt)
    for r in rec.rows:                            # time from the impact
        r["t_impact"] = r["t"] - (impact if impact is not None else np.nan)
    return rec, shots, impact, info


def _window(rec, a, b, key):
    v = [r[key] for r in rec.rows if a - 1e-9 <= r["t_impact"] <= b + 1e-9 and np.isfinite(r[key])]
    return float(np.mean(v)) if v else float("nan")


def _before(rec, key):
    v = [r[key] for r in rec.rows if r["t_impact"] < 0 and np.isfinite(r[key])]
    return float(v[-1]) if v else float("nan")


def _label(rec, dt, shot_name, what):
    r = min(rec.rows, key=lambda r: abs(r["t_impact"] - dt))
    return (shot_name, f"{what}, {dt:g} s after impact: uncovered {r['uncovered']:.3f}, nn cv {r['nn_cv']:.3f}, "
                       f"density cv {r['density_cv']:.3f}, blob dz {r['blob_dz']:.2f}")


def fig31_32_38_39(ctx, out, q):
    n, settle, every = sizes(q)
    f = {k: Figure(k, c) for k, c in (
        ("31", "The fluid surface after a bullet has hit the fluid"),
        ("32", "The fluid surface moving away from the viewer"),
        ("38", "The situation of a bullet hitting the surface, depicted one second after the moment of impact "
               "(left images) and 2.5 seconds after the moment of impact (right images). These images show "
               "what happens when global distribution is turned off."),
        ("39", "The situation of a bullet hitting the surface, depicted one second after the moment of impact "
               "(left images) and 2.5 seconds after the moment of impact (right images). These images show "
               "what happens when global distribution is turned on."))}
    runs = {}
    for variant in VARIANTS:
        for disp in (False, True):
            runs[variant, disp] = _run(ctx, out, n, settle, every, variant, disp)
    recs = [r[0] for r in runs.values()]
    for r in recs:
        r.rows = [{**row, "t": row["t_impact"]} for row in r.rows]   # plotted from the impact
    files = series.write(out, "fig31_39_series", recs, keys=("uncovered", "nn_cv", "density_cv", "restless",
                                                               "blob_dz"),
                         title="Figures 31-32, 38-39: the bullet, dispersion off / on (3.7.3-3.7.4)",
                         marks=(0.0, 1.0, 2.5), xlabel="time after the impact (s)")
    ours = {k: {} for k in f}
    chk = {k: {} for k in f}
    for variant in VARIANTS:
        off, shots_off, imp, info = runs[variant, False]
        on, shots_on, _, _ = runs[variant, True]
        f["31"].images.append(_label(off, AFTER["31"], shots_off["31"][0], f"{variant}, dispersion off"))
        f["32"].images.append(_label(off, AFTER["32"], shots_off["32"][0], f"{variant}, dispersion off"))
        for key in ("38a", "38b"):
            f["38"].images.append(_label(off, AFTER[key], shots_off[key][0], f"{variant}, off"))
            f["39"].images.append(_label(on, AFTER[key], shots_on[key][0], f"{variant}, on"))
        u0, u1 = _before(off, "uncovered"), _window(off, 0.0, 0.5, "uncovered")
        ours["31"][variant] = f"uncovered {u0:.3f} before the impact -> {u1:.3f} (mean of the first 0.5 s)"
        chk["31"][variant] = [("uncovered after / before the impact", u1, u0, 1.5)]
        dz = _window(off, AFTER["32"] - 0.25, AFTER["32"], "blob_dz")
        c0, cpk = _before(off, "nn_cv"), max(r["nn_cv"] for r in off.rows if r["t_impact"] >= 0)
        cend = _window(off, AFTER["32"] - 0.5, AFTER["32"], "nn_cv")
        ours["32"][variant] = (f"blob dz {dz:.2f} at {AFTER['32']:g} s (away from the viewer: < 0), nn cv "
                               f"{c0:.3f} before -> peak {cpk:.3f} -> {cend:.3f} at the end")
        chk["32"][variant] = [("blob moved away (-dz, units)", -dz, 1.0, 3.0),
                              ("nn cv peak / end (evens out again)", cpk, cend, 1.05),
                              ("1.25 x nn cv before / end (back near even)", 1.25 * c0, cend, 1.0)]
        d_off, d_on = _window(off, 0.0, AFTER["38b"], "density_cv"), _window(on, 0.0, AFTER["38b"], "density_cv")
        r_off, r_on = _window(off, 0.0, AFTER["38b"], "restless"), _window(on, 0.0, AFTER["38b"], "restless")
        ours["38"][variant] = f"density cv, mean over 0-2.5 s after the impact: off {d_off:.3f}, on {d_on:.3f}"
        chk["38"][variant] = [("density cv off / on", d_off, d_on, 1.25)]
        ours["39"][variant] = (f"restless off {r_off:.3g}/s, on {r_on:.3g}/s; density cv off {d_off:.3f}, "
                               f"on {d_on:.3f} (means over 0-2.5 s after the impact)")
        chk["39"][variant] = [("restlessness on / off", r_on, r_off, 1.1), ("density cv off / on", d_off, d_on, 1.0)]
        for k in f:
            f[k].config = (f"scenes/bullet.toml, {n} particles, bullet radius {BULLET['effects.bullet.radius']:g} "
                           f"at {-BULLET['effects.bullet.velocity'][2]:g} units/s (override), impact at "
                           f"t = {imp:.2f} s (first atom moving {IMPACT_SPEED:g} unit/s), sizes held after the "
                           f"settle (h' {info['h_p']:.3g}, discs {info['sprite']:.3g})")
    claims = {
        "31": ("gaps will form in the fluid surface immediately after the collision", True,
               "uncovered share of the visible iso-surface, dispersion off: the frame before the impact "
               "against the mean of the first 0.5 s"),
        "32": ("after a while, the surface particles are evenly distributed again", True,
               "the atoms' mean displacement along the view (z) and the nn cv: its peak after the impact "
               "against the last 0.5 s"),
        "38": ("the distribution of particles is far better than in a situation without", True,
               "density cv (Eq 45) per frame, mean over 0-2.5 s after the impact, dispersion off against on"),
        "39": ("while the global distribution still creates a more restless surface, the distribution of "
               "particles is far better than in a situation without", True,
               "mean tangential speed (the atoms' mean motion removed) and density cv, 0-2.5 s after the "
               "impact, dispersion on against off")}
    sect = {"31": "3.7.3", "32": "3.7.3", "38": "3.7.4", "39": "3.7.4"}
    for k, fig in f.items():
        claim, quoted, measure = claims[k]
        fig.rows.append(verdicts.row(f"Figure {k}", sect[k], claim, quoted, measure, ours[k], chk[k]))
        fig.measures += [f"{v}: {t}" for v, t in ours[k].items()]
        fig.series.append(files)
    return [f["31"], f["32"], f["38"], f["39"]]
