"""Figures 44 and 45 (thesis 3.8.4) for `repro figures`: the default
scene's surface with the Adaptive Monopole Approximation (the scene option
[effects.monopole], hash method B) and without it (method B, exact),
repulsion off, particles as point sprites. Each panel's note gives the
float64 residual |F - T| / T of the particles against the exact F (Eq 43),
which the picture alone does not show."""
import numpy as np

from surfpart.image import write_png
from surfpart_study import measures

from . import static_measures as sm
from .figure import Figure, pipe as _pipe, scene as _scene


def _panel(ctx, out, quick, ama):
    n = 16384 if quick else 65536
    ov = {"hash.method": "B", "hash.hash_size": 2029, "hash.cell_size": 6.0, "surface.particle_count": n,
          "camera.sprite_radius": 0.35 * (2.0 if quick else 1.0)}
    if quick:
        ov["scene.settle_steps"] = 60
    if ama:
        ov["effects.monopole.enabled"] = True
    sc = _scene("default.toml", **ov)
    with _pipe(ctx, sc) as p:
        p.settle()
        img, _ = p.frame()
        r = measures.surface_residual(p.surface.positions(), p.atom_positions.astype(np.float64))
        per = sm.residuals(p.surface.positions(), p.atom_positions, sm.surface_params(p))
    name = "fig44_ama.png" if ama else "fig45_exact.png"
    write_png(out / name, img)
    note = (f"residual |F - T| / T against the exact F: mean {r['mean']:.3g}, p99 {r['p99']:.3g}, "
            f"lost {r['lost_frac']:.3f}")
    return name, note, sc, per


def fig44_45(ctx, out, quick):
    f44 = Figure("44", "Image produced by the fluid surface visualisation with the Adaptive Monopole "
                       "Approximation. Repulsion forces are disabled, and the surface particles are rendered "
                       "as point sprites.")
    f45 = Figure("45", "Image produced by the fluid surface visualisation without Adaptive Monopole "
                       "Approximation. Repulsion forces are disabled, and the surface particles are rendered "
                       "as point sprites.")
    per = {}
    for fig, ama in ((f44, True), (f45, False)):
        name, note, sc, per[ama] = _panel(ctx, out, quick, ama)
        fig.images.append((name, "AMA (3.8.4)" if ama else "exact, hash method B"))
        fig.config = (f"scenes/default.toml, hash method B (cell 6 = 2 x radius, 2029 buckets), "
                      f"{sc.surface['particle_count']} particles, {sc.settle_steps} steps from the seeds"
                      + (", [effects.monopole]" if ama else ""))
        fig.notes = note + (" (bench approx measures the errors by density and over time)" if ama else "")
    row = sm.fig44_45_row(per[True], per[False])
    f45.rows.append(row)
    f44.measures.append(row["ours"]["corrected"])
    return [f44, f45]
