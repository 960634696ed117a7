"""bench splashsurf on SPH files (`--frames FILE...`): each file as a
first frame and as a played frame, beside splashsurf on the same atoms.

The frames the report was made on come from the splashsurf repository's
test data (github.com/InteractiveComputerGraphics/splashsurf, data/:
hilbert2_18856_particles.vtk, sailors_knot_19539_particles.vtk,
dam_break_frame_23_24389_particles.bgeo, SPlisHSPlasH frames of particle
radius 0.025 m); they are fetched, never committed (docs/SPH_SPEED.md).

Per file, interleaved in one process (ours, then splashsurf at 0.5 r and
0.75 r, REPEATS times):

* first frame: sequence_scene (the count rule's area, N-COUNT-AREA), the
  Pipeline (sizes, hash build and upload, the seeds on the surface,
  N-SEED-MESH), its settle steps and frame 0 without the render, wall
  clock; no quality measure;
* played frame: the same file played as a sequence of PLAYED + 1 frames
  (copies: the atoms are rebuilt into the hash and uploaded every frame, as
  a moving fluid's are); median of frames 1..PLAYED as the run report
  times them (frame_total, no render);
* agreement after frame 0: each particle's distance to splashsurf's 0.5 r
  mesh in r (median, 95th percentile) and the mesh area with a particle
  within r (surfpart_study.mesh_measures).
"""
import math
import os
import shutil
import tempfile
import time

import numpy as np

from surfpart import droplets, seeding, sizing, sph_scale
from surfpart.sequence import sequence_scene, surface_counts
from surfpart.io import read_points, write_points
from surfpart.pipeline import Pipeline
from surfpart_study.mesh_measures import area_within, point_mesh_distances

PLAYED = 3
REPEATS = 3     # the median of 3 (a small file's first-frame ratio varies by half between single runs)


def first_frame(ctx, path, r, overrides=None):
    """(ms, pipeline profile, particles (M, 3) in use) of a first frame,
    cold: the mesh of F = T kept from an earlier run is forgotten."""
    sizing.clear_mesh_cache()
    t0 = time.perf_counter()
    sc = sequence_scene(path, r, overrides={"scene.frames": 1, **(overrides or {})})
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        pipe.frame(render=False)
        ctx.finish()
        ms = (time.perf_counter() - t0) * 1e3
        st = pipe.surface.read(("position",))
        return ms, pipe.summary()["first_frame"], st["position"][st["status"] != 1], pipe.surface.count


# the copies' drift per frame (units of r): every played frame's atoms differ
# from the last, as a simulation's do, so each frame pays for the droplet
# rule and the hash (a pipeline keeps both for a frame whose atoms did not change)
PLAYED_DRIFT = 1e-3


def played_frame(ctx, path, r, overrides=None):
    """Median ms of frames 1..PLAYED of the file played as a sequence of
    copies, copy f moved by f PLAYED_DRIFT r along x (the file's format,
    velocities and ids)."""
    sizing.clear_mesh_cache()
    tmp = tempfile.mkdtemp(prefix="surfpart-played-")
    try:
        ext = os.path.splitext(path)[1]
        pts = read_points(path)
        x = np.asarray(pts["positions"], np.float64)
        for f in range(PLAYED + 1):
            moved = (x + [f * PLAYED_DRIFT * float(r), 0.0, 0.0]).astype(np.float32)
            write_points(os.path.join(tmp, f"frame_{f:04d}{ext}"), moved, pts["velocities"], pts["ids"])
        sc = sequence_scene(tmp, r, overrides={"scene.quality_every": 0, **(overrides or {})})
        with Pipeline(ctx, sc) as pipe:
            pipe.settle()
            recs = [pipe.frame(render=False)[1] for _ in range(PLAYED + 1)]
        return float(np.median([x["ms"]["frame_total"] for x in recs[1:]])), recs[1]["ms"]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def frame_rows(ctx, paths, r, mesh_fn, cubes, overrides=None, repeats=REPEATS):
    """One row per file: first and played frame against splashsurf (mesh_fn
    (x, r, cube) -> (seconds, vertices, triangles)), and the agreement."""
    rows = []
    for path in paths:
        x = read_points(path)["positions"]
        firsts, played, ss = [], [], {c: [] for c in cubes}
        for k in range(repeats):
            ms, prof, p, n = first_frame(ctx, str(path), r, overrides)
            firsts.append(ms)
            played_ms, played_rec = played_frame(ctx, str(path), r, overrides)
            played.append(played_ms)
            for c in cubes:
                dt, v, t = mesh_fn(x, r, c)
                ss[c].append(dt * 1e3)
                if c == cubes[0] and k == 0:
                    mesh = (v, t)
        d = point_mesh_distances(p, *mesh) / r
        s0 = float(np.median(ss[cubes[0]]))
        row = {"file": os.path.basename(str(path)), "atoms": len(x), "particles": n,
               "first_ms": float(np.median(firsts)), "played_ms": float(np.median(played)),
               **{f"splashsurf_{c}_ms": float(np.median(ss[c])) for c in cubes}}
        row.update(first_ratio=row["first_ms"] / s0, played_ratio=row["played_ms"] / s0,
                   dist_median_r=float(np.median(d)), dist_p95_r=float(np.percentile(d, 95)),
                   area_within_r=area_within(*mesh, p, r),
                   profile={k: v for k, v in prof.items() if k != "frame0_ms"}, played_record=played_rec)
        print(f"{row['file']}: first {row['first_ms']:.0f} ms ({row['first_ratio']:.2f} x splashsurf "
              f"{s0:.0f} ms), played {row['played_ms']:.0f} ms ({row['played_ratio']:.2f} x), median "
              f"{row['dist_median_r']:.3f} r, p95 {row['dist_p95_r']:.3f} r, area within r "
              f"{100 * row['area_within_r']:.1f} %", flush=True)
        rows.append(row)
    return rows


def report_lines(rows, cubes, targets):
    """Markdown lines of the per-file table and the targets met."""
    first_t, played_t, med_t, p95_t, area_t = targets
    cols = ["file", "atoms", "particles", "first_ms", "played_ms"] + [f"splashsurf_{c}_ms" for c in cubes] + \
        ["first_ratio", "played_ratio", "dist_median_r", "dist_p95_r", "area_within_r"]
    L = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for x in rows:
        L.append("| " + " | ".join(f"{x[c]:.3g}" if isinstance(x[c], float) else str(x[c]) for c in cols) + " |")
    L.append("")
    for x in rows:
        L.append(f"- {x['file']}: first frame {x['first_ratio']:.2f} x splashsurf's 0.5 r frame (target <= "
                 f"{first_t:g}: **{'met' if x['first_ratio'] <= first_t else 'missed'}**), played frame "
                 f"{x['played_ratio']:.2f} x (target <= {played_t:g}: "
                 f"**{'met' if x['played_ratio'] <= played_t else 'missed'}**); agreement "
                 f"{'met' if x['dist_median_r'] <= med_t and x['dist_p95_r'] <= p95_t and x['area_within_r'] >= area_t else 'missed'}"
                 f"; first-frame profile (ms): " + ", ".join(
                     f"{k} {v:.0f}" for k, v in x["profile"].items() if isinstance(v, float)))
    return L


SWEEP = (1.0, 1.25, 1.5, 2.0, 2.5)     # d / r


def spacing_sweep(ctx, path, r, mesh_fn, cube, ratios=SWEEP):
    """The count rule's spacing d against agreement and time on one file:
    per d / r, n = 2 A / (sqrt(3) d^2) particles (A: frame 0's area, as
    sequence.surface_counts measures it), first and played frame and the
    agreement with splashsurf's mesh at `cube`."""
    x = read_points(path)["positions"]
    dt, v, t = mesh_fn(x, r, cube)
    area = surface_counts(sequence_scene(path, r, overrides={"surface.particle_count": 256}))["areas"][0]
    rows = []
    for q in ratios:
        n = int(math.ceil(2.0 * area / (math.sqrt(3.0) * (q * r) ** 2)))
        ov = {"surface.particle_count": n}
        ms, _, p, _ = first_frame(ctx, path, r, ov)
        played, _ = played_frame(ctx, path, r, ov)
        d = point_mesh_distances(p, v, t) / r
        rows.append({"file": os.path.basename(path), "d_per_r": q, "particles": n, "first_ms": ms,
                     "played_ms": played, "splashsurf_ms": dt * 1e3, "dist_median_r": float(np.median(d)),
                     "dist_p95_r": float(np.percentile(d, 95)), "area_within_r": area_within(v, t, p, r)})
        print(" ".join(f"{k}={val:.4g}" if isinstance(val, float) else f"{k}={val}" for k, val in rows[-1].items()),
              flush=True)
    return rows


# (label, seeds on the mesh?, settle steps, steps that also run the repulsion, search)
SEEDING_ROWS = (("surface atoms (N-SEED-SURFACE), 60 scatter steps (the former default)", False, 60, 60, "scatter"),
                ("surface atoms, 8 gather steps", False, 8, 8, "gather"),
                ("mesh (N-SEED-MESH), no settle step", True, 0, 0, "scatter"),
                ("mesh, 3 constraint steps (the default)", True, 3, 0, "scatter"),
                ("mesh, 3 steps with the scatter repulsion", True, 3, 3, "scatter"),
                ("mesh, 3 steps with the gather repulsion", True, 3, 3, "gather"))


def seeding_table(ctx, path, r, rows=SEEDING_ROWS):
    """First-frame time against evenness (nearest-neighbour cv), coverage
    and residual for the seeding and settle choices of SEEDING_ROWS, at
    the count rule's count. The surface-atom seeds are had by switching the
    mesh seeds off (surfpart.seeding.mesh_seeds answering None)."""
    out = []
    keep = seeding.mesh_seeds
    try:
        for label, mesh, steps, dist, search in rows:
            seeding.mesh_seeds = keep if mesh else (lambda *a, **k: None)
            t0 = time.perf_counter()
            sc = sequence_scene(path, r, overrides={"scene.frames": 1, "scene.settle_steps": steps,
                                                    "effects.repulsion.search": search})
            with Pipeline(ctx, sc) as pipe:
                pipe.settle(distribute=dist)
                ctx.finish()
                ms = (time.perf_counter() - t0) * 1e3
                q = pipe.quality()
            out.append({"file": os.path.basename(path), "seeds and settle": label, "particles": sc.surface[
                "particle_count"], "first_ms": ms, "settle_ms": pipe.settle_record["wall_ms"],
                "nn_cv": q["evenness"]["cv"], "coverage": q["coverage"]["coverage"],
                "within_1pct_T": q["residual"]["within"] if steps else float("nan")})
            print(out[-1], flush=True)
    finally:
        seeding.mesh_seeds = keep
    return out


STEPS_SWEEP = (3, 4, 6)     # constraint steps per frame (the first DISTRIBUTION of them also spread)


def steps_sweep(ctx, path, r, mesh_fn, cube, steps=STEPS_SWEEP):
    """The sequence scene's steps per frame against time and agreement on
    one file: per count, the first frame and the played frame (median of
    frames 1..PLAYED of copies), the agreement with splashsurf's mesh at
    `cube` after frame 0 and after the last played frame, and the mean
    residual |F - T| / T there."""
    x = read_points(path)["positions"]
    dt, v, t = mesh_fn(x, r, cube)
    rows = []
    for s in steps:
        ov = {"scene.steps_per_frame": s}
        ms, _, p, _ = first_frame(ctx, path, r, ov)
        d0 = point_mesh_distances(p, v, t) / r
        sizing.clear_mesh_cache()
        tmp = tempfile.mkdtemp(prefix="surfpart-steps-")
        try:
            ext = os.path.splitext(path)[1]
            for f in range(PLAYED + 1):
                shutil.copyfile(path, os.path.join(tmp, f"frame_{f:04d}{ext}"))
            sc = sequence_scene(tmp, r, overrides={"scene.quality_every": 0, **ov})
            with Pipeline(ctx, sc) as pipe:
                pipe.settle()
                recs = [pipe.frame(render=False)[1] for _ in range(PLAYED + 1)]
                res = pipe.quality(("residual",))["residual"]["mean"]
                st = pipe.surface.read(("position",))
                q = st["position"][st["status"] != 1]
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        d1 = point_mesh_distances(q, v, t) / r
        rows.append({"file": os.path.basename(path), "steps": s, "first_ms": ms,
                     "played_ms": float(np.median([x["ms"]["frame_total"] for x in recs[1:]])),
                     "splashsurf_ms": dt * 1e3,
                     "frame0_median_r": float(np.median(d0)), "frame0_p95_r": float(np.percentile(d0, 95)),
                     "frame0_area": area_within(v, t, p, r),
                     "played_median_r": float(np.median(d1)), "played_p95_r": float(np.percentile(d1, 95)),
                     "played_area": area_within(v, t, q, r), "played_mean_residual": res})
        print(" ".join(f"{k}={val:.4g}" if isinstance(val, float) else f"{k}={val}" for k, val in rows[-1].items()),
              flush=True)
    return rows


DROPLET_SWEEP = (0.0, 0.75, 1.0, 1.25, 1.5)     # alpha / droplets.lone_weight (0: the rule off)


def droplet_sweep(ctx, paths, r, mesh_fn, cube, ratios=DROPLET_SWEEP, repeats=1):
    """The droplet rule's alpha (DEVIATIONS N-DROPLET) against agreement
    and time: per file (splashsurf's mesh at `cube` once) and per alpha /
    lone_weight, the count rule's particles, the droplet copies, first and
    played frame (and its atoms_cpu part: file, velocities, the rule) and
    the three agreement measures; the ratios interleaved per file, in
    turn forwards and backwards, `repeats` times (medians of the times)."""
    alpha0 = droplets.lone_weight()
    rows = []
    for path in paths:
        path = str(path)
        x = read_points(path)["positions"]
        ss_s, v, t = mesh_fn(x, r, cube)
        per = {q: {"first": [], "played": [], "atoms_cpu": []} for q in ratios}
        for rep in range(repeats):
            for q in (ratios if rep % 2 == 0 else ratios[::-1]):     # ABBA: no ratio always runs first
                ov = {"surface.droplet_weight": q * alpha0}
                ms, _, p, n = first_frame(ctx, path, r, ov)
                played, rec_ms = played_frame(ctx, path, r, ov)
                per[q]["first"].append(ms)
                per[q]["played"].append(played)
                per[q]["atoms_cpu"].append(rec_ms["atoms_cpu"])
                k = droplets.multiplicity(x, sph_scale.SURFACE_RADIUS * r, q * alpha0)
                per[q].update(p=p, n=n, copies=int(k.sum() - len(k)))
        for q in ratios:
            d = point_mesh_distances(per[q]["p"], v, t) / r
            rows.append({"file": os.path.basename(path), "alpha_per_lone": q, "alpha": q * alpha0,
                         "droplet_copies": per[q]["copies"], "particles": per[q]["n"],
                         "first_ms": float(np.median(per[q]["first"])),
                         "played_ms": float(np.median(per[q]["played"])),
                         "played_atoms_cpu_ms": float(np.median(per[q]["atoms_cpu"])), "splashsurf_ms": ss_s * 1e3,
                         "dist_median_r": float(np.median(d)), "dist_p95_r": float(np.percentile(d, 95)),
                         "area_within_r": area_within(v, t, per[q]["p"], r)})
            print(" ".join(f"{k}={val:.4g}" if isinstance(val, float) else f"{k}={val}"
                           for k, val in rows[-1].items()), flush=True)
    return rows
