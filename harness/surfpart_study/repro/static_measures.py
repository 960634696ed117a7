"""Measures behind the still figures of `repro figures` (22, 29-30, 44-45):
numbers for what their captions and text say, each against an independent
float64 reference, and the scorecard rows judged from them (repro.verdicts).

- Figure 22 (3.7.1): the visualisation radius must be big enough for a
  plausible fluid surface: the components of F = T (the float64 labelling,
  reference.components) and the particles' residual per radius.
- Figures 29-30 (3.7.3): repulsion distributes the particles evenly, random
  motion does not, and the distribution holds from the back: the density cv
  (Eq 45, float64 brute force) and the uncovered share at both cameras.
- Figures 44-45 (3.8.4): the Adaptive Monopole Approximation works in dense
  areas and falls apart in areas of lower density: the float64 residual
  |F - T| / T against the exact F (Eq 43), split by the local atom count."""
import numpy as np
from scipy.spatial import cKDTree

from surfpart import quality
from surfpart_study import reference as ref
from surfpart_study.reference.components import label_surfaces

from . import verdicts
from .scorecard import claims


def surface_params(pipe):
    """The float64 reference's parameters of a pipeline's surface."""
    p = pipe.surface.params()
    return ref.SurfaceParams(h=float(p["radius"]), c=float(p["scale"]), T=float(p["threshold"]),
                             kernel=ref.KERNELS_BY_ID[int(p["kernel"])].name)


def residuals(positions, atoms, params):
    """Per particle |F - T| / T (float64, Eq 43) and the number of atoms
    within h; particles where F = 0 (lost) are dropped."""
    x = np.asarray(positions, np.float64).reshape(-1, 3)
    a = np.asarray(atoms, np.float64).reshape(-1, 3)
    F, _ = ref.field(x, a, params.h, params.c, params.kernel)
    keep = F > 0.0
    near = np.array([len(n) for n in cKDTree(a).query_ball_point(x[keep], params.h)])
    return np.abs(F[keep] - params.T) / params.T, near


def components(pipe):
    """The number of connected components of F = T for the pipeline's atoms."""
    return label_surfaces(pipe.atom_positions.astype(np.float64), surface_params(pipe)).count


def uncovered(pipe, camera, size=256):
    """1 - coverage of the visible iso-surface at `camera` (the rendered discs
    against the GPU ray cast of F = T)."""
    rc = quality.Raycaster(pipe.surface)
    try:
        q = quality.measure(pipe.surface, rc, camera, size, size, pipe.atom_positions, ("coverage",))
    finally:
        rc.release()
    return 1.0 - q["coverage"]["coverage"]


def fig22_row(by_radius):
    """by_radius: radius -> (components, mean residual)."""
    r = sorted(by_radius)
    comp = [by_radius[k][0] for k in r]
    ours = {"corrected": "; ".join(f"radius {k:g}: {v[0]} components of F = T, residual {v[1]:.2g}"
                                   for k, v in sorted(by_radius.items()))}
    checks = {"corrected": [(f"components at {a:g} / at {b:g}", ca, cb, 2.0)
                            for a, b, ca, cb in zip(r, r[1:], comp, comp[1:])]}
    return verdicts.row("Figure 22", "3.7.1", "A visualisation radius too small for the atoms' spacing "
                        "breaks the fluid into separate parts; the larger radius joins them into a "
                        "plausible surface", False,
                        "connected components of F = T per radius (float64 labelling of the field), the "
                        "particles' mean residual |F - T| / T", ours, checks)


def fig29_30_rows(cv, unc):
    """cv: label -> density cv ('random', 'corrected', 'thesis');
    unc: variant -> (uncovered front, uncovered back)."""
    ours, chk = {}, {}
    for v in ("corrected", "thesis"):
        if v not in cv:
            continue
        ours[v] = f"density cv: random motion {cv['random']:.3f}, repulsion {cv[v]:.3f}"
        chk[v] = [("density cv random / repulsion", cv["random"], cv[v], 1.5)]
    text = claims()["fig29_text"]["text"]
    r29 = verdicts.row("Figure 29", "3.7.3", text, True, "density cv (Eq 45, float64 brute force) after the "
                       "same time of random motion and of repulsion, atoms at rest", ours, chk)
    ours, chk = {}, {}
    for v, (front, back) in unc.items():
        ours[v] = f"uncovered share: front {front:.4f}, back at once {back:.4f}"
        chk[v] = [("covered share from the back / 0.95", 1.0 - back, 0.95, 1.0)]
    r30 = verdicts.row("Figure 30", "3.7.3", "The even distribution holds when the camera moves to the back "
                       "at once, without time for the particles to distribute further", False,
                       "uncovered share of the visible iso-surface (the discs against the GPU ray cast of "
                       "F = T) at the front camera and at once from the back", ours, chk)
    return r29, r30


def fig44_45_row(ama, exact):
    """ama, exact: (residuals, atoms within h) of the two panels' particles."""
    res, near = ama
    dense = near >= np.median(near)
    rd, rs = float(res[dense].mean()), float(res[~dense].mean())
    rx = float(exact[0].mean())
    ours = {"corrected": f"AMA residual: dense half {rd:.3g}, sparse half {rs:.3g} (by atoms within h); "
                         f"exact {rx:.3g}"}
    checks = {"corrected": [("AMA residual sparse / dense", rs, rd, 1.5),
                            ("AMA residual / exact", float(res.mean()), rx, 2.0)]}
    return verdicts.row("Figures 44-45", "3.8.4", claims()["ama_dense"]["text"], True,
                        "float64 residual |F - T| / T against the exact F (Eq 43), particles split at the "
                        "median number of atoms within h", ours, checks)
