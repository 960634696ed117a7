"""`bench accuracy`'s rows for what the Shader Model 3.0 setting
and the corrections of the thesis cost and buy.

  accumulation   pass 2's blend target: RGBA16F (the faithful one, a GeForce
                 6 blended FP16 only) against RGBA32F (the option outside the
                 profile). On a plane facing the projection (the
                 configuration of tests/study/test_distribution.py, where the
                 search finds every pair) the forces and densities against
                 the float64 brute force (Eq 45-46) and the derived rounding
                 bound; on the default blob the evenness, surface error and
                 the search's time, the two timed round-robin.
  variant        the thesis as printed (scene.variant = "thesis") against the
                 corrected default, the default scene with repulsion and
                 dispersion on; the full run adds each correction reverted
                 alone (the corrected method with one thesis setting), so
                 that each correction's worth is a row.
"""
import numpy as np

from surfpart import paths
from surfpart.neighbours import Neighbours
from surfpart.pipeline import Pipeline
from surfpart.scene import VARIANTS, load_scene
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
from surfpart_study import measures
from surfpart_study import reference as ref

from . import common as C
from .pipeline import search_quality

ACCUMULATE = ("fp16", "fp32")
H_P = 2 * C.SPRITE


def distribution_steps(quick):
    """(constraint-only settling steps, distribution steps) of the rows with
    repulsion, as the position-image rows take them."""
    return (20, 10) if quick else (60, 100)


# ---------------------------------------------------------------- accumulation

def accumulation_plane(ctx):
    """Eq 45-46 through the two passes on the plane, each target against the
    float64 brute force: relative errors of sigma and of the force, and the
    fraction of particles within ref.accumulation_bound (fp16's derived
    bound; for fp32 the same bound at fp32's unit roundoff 2^-24)."""
    p = measures.plane_particles()
    force_ref, sigma_ref = ref.repulsion_density(p, H_P, 1.0)
    fmax = np.linalg.norm(force_ref, axis=1).max()
    rows = []
    with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as h:
        h.build(np.zeros((1, 3), np.float32))
        for acc in ACCUMULATE:
            surf = Surface(ctx, particle_count=len(p), hash_method="A")
            surf.set_hash(h)
            surf.write(p)
            nb = Neighbours(surf, resolution=512, radius=H_P, damping=0.0, tangential=False,
                            rotate_projection=False, accumulate=acc)
            nb.set_bounds((0, 0, 0), float(np.abs(p).max() * 1.8 + 1))
            nb.step()
            st = surf.read(("repulsion",))
            force = st["repulsion"].astype(np.float64) / surf.params()["dt"]
            sigma = st["sigma"].astype(np.float64)
            unit = ref.FP16_UNIT if acc == "fp16" else 2.0 ** -24
            fb, sb = ref.accumulation_bound(p, H_P, 1.0, unit=unit)
            ds = np.abs(sigma - sigma_ref) / sigma_ref
            df = np.linalg.norm(force - force_ref, axis=1) / fmax
            within = np.all(np.abs(force - force_ref) <= fb + 1e-4 * fmax, axis=1) & \
                (np.abs(sigma - sigma_ref) <= sb + 1e-4 * sigma_ref)
            rows.append({"accumulate": acc, "particles": len(p),
                         "sigma_rel_err_mean": float(ds.mean()), "sigma_rel_err_max": float(ds.max()),
                         "force_err_mean_over_max_force": float(df.mean()),
                         "force_err_max_over_max_force": float(df.max()),
                         "within_derived_bound": float(within.mean()),
                         "bound_sigma_rel_max": float((sb / sigma_ref).max())})
            nb.release()
            surf.release()
    return rows


def accumulation_timing(ctx, count, reps):
    """The search (passes 1, 2 and Eq 47) with each target on one settled
    surface, timed round-robin so that the ratio holds on a loaded machine."""
    x = C.rest_atoms()
    surf, h = C.settled(ctx, x, count, steps=40)
    nbs = {acc: Neighbours(surf, resolution=512, radius=H_P, accumulate=acc) for acc in ACCUMULATE}
    for nb in nbs.values():
        nb.set_bounds_from_atoms(x, margin=C.RADIUS + 1.0)
    t = C.time_interleaved(ctx, {acc: nb.step for acc, nb in nbs.items()}, reps, warmup=1)
    row = {"count": count, "resolution": 512, "repeats": reps,
           **{f"{acc}_search_ms": t[acc].median for acc in ACCUMULATE},
           **{f"{acc}_search_q1_ms": t[acc].q1 for acc in ACCUMULATE},
           **{f"{acc}_search_q3_ms": t[acc].q3 for acc in ACCUMULATE}}
    row["ratio_fp32_over_fp16"] = row["fp32_search_ms"] / row["fp16_search_ms"]
    for o in (*nbs.values(), surf, h):
        o.release()
    return row


# ---------------------------------------------------------------- variants

def variant_cases(quick):
    """(label, scene overrides): the two variants, and in the full run each
    correction reverted alone."""
    cases = [("corrected", {}), ("thesis", {"scene.variant": "thesis"})]
    if not quick:
        cases += [(f"corrected, {key.split('.')[-1]} as printed", {key: value})
                  for key, value in VARIANTS["thesis"].items()]
    return cases


def _variant_state(R, label, overrides, count, quick):
    """Builds and runs one variant: the default scene with repulsion and
    dispersion at `count` particles (sprite radius 0.35, h' = 0.7), settled
    by the constraint alone, then at least `steps` distribution steps with
    dispersion on its schedule, ending half a dispersion interval after an
    event (right after one, the particles it just moved sit off the surface
    until the constraint brings them back). Returns (pipeline, row of
    errors, frame parts)."""
    settle, steps = distribution_steps(quick)
    scene = load_scene(paths.SCENES / "default.toml", {
        "scene.seed": 0, "surface.particle_count": count, "scene.settle_steps": 0,
        "camera.sprite_radius": C.SPRITE, "effects.repulsion.enabled": True,
        "effects.dispersion.enabled": True, **overrides})
    pipe = Pipeline(R.ctx, scene, timing=False)
    x = pipe.atom_positions
    if not np.array_equal(x, R.x):
        pipe.release()
        raise RuntimeError("the variant rows' atoms differ from the other rows' (scene.seed 0)")
    surf, nb, h = pipe.surface, pipe.neighbours, pipe.hash
    surf.step(settle)
    every = pipe.disperse_every
    half = every // 2
    pipe.step_particles(-(-(steps - half) // every) * every + half)
    recall, _, _, stored = search_quality(nb, surf)
    err = R._errors(surf, x, C.SPRITE)
    cam = C.camera_for(x, sprite_radius=C.SPRITE)
    parts = {"build": lambda: h.build(x), "upload": lambda: surf.set_hash(h), "search": nb.step,
             "constraint": lambda: surf.step(1), "dispersion": nb.disperse,
             "render": lambda: surf.render_texture(cam, 512, 512)}
    row = {"knob": "variant", "label": label, "count": count, "variant": scene.variant,
           "overrides": " ".join(f"{k}={v}" for k, v in overrides.items()) or "-",
           "res": scene.effects["repulsion"]["resolution"], "sprite": C.SPRITE,
           **err, "recall": recall, "stored_fraction": stored,
           "splat_point_size_px": nb.stats()["point_size"], "dispersion_every_steps": every}
    return pipe, row, parts


def variant_rows(R, quick, count):
    """The variant rows: each variant built, run and measured, then their
    frames (hash build and upload, search, constraint, dispersion's share
    of a frame, render) timed round-robin (C.time_frames_interleaved), so
    that the ratios between variants hold on a loaded machine."""
    states = [_variant_state(R, label, ov, count, quick) for label, ov in variant_cases(quick)]
    try:
        t = C.time_frames_interleaved(R.ctx, {i: parts for i, (_, _, parts) in enumerate(states)},
                                      R.reps, warmup=1)
        rows = []
        for i, (_, row, parts) in enumerate(states):
            w = {"dispersion": 1.0 / row["dispersion_every_steps"]}
            ms = {f"{k}_ms": t[i][k].median * w.get(k, 1.0) for k in parts}
            frame = sum(ms.values())
            rows.append({**row, **ms, "frame_ms": frame, "fps": 1e3 / frame, "repeats": R.reps,
                         "timing": "round-robin over the variant rows"})
    finally:
        for pipe, _, _ in states:
            pipe.release()
    return rows
