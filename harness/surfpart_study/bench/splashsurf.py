"""`bench splashsurf`: surface particles against splashsurf, the
marching-cubes reconstruction a user of SPH data would otherwise pick, on
the same atom frames in one run.

The frames: scenes/dam_break.toml (20,000 SPH atoms of radius r = 2.5 cm,
100 frames) written by surfpart.sequence.write_atom_frames and cached under
out/cache/ (regenerated deterministically when the scene changes; --quick:
a 288-atom block, 8 frames). Both tools read the same files:

* splashsurf (pysplashsurf.reconstruct_surface, multithreaded, as its
  documentation recommends: smoothing length 2 r, iso value 0.6, cube size
  0.5 r and 0.75 r; its parameters in multiples of r) reconstructs every
  frame from scratch.
* surface particles play the frames as one run with the sequence scene's
  own settings (surfpart.sequence.sequence_scene: the count rule's
  particles, constraint and repulsion in each of its steps, the sizes from
  r). Beside it, a sweep over STEPS steps per frame, the first
  DISTRIBUTION_STEPS of them spreading, finds the fewest that hold the mean
  residual |F - T| / T below 1e-3 over the first frames (a tangential push
  on a curved surface leaves a residual floor of about 3e-3 T that more
  constraint steps do not lower while it acts).

The frames are interleaved (ours, splashsurf 0.5 r, splashsurf 0.75 r, then
the next frame), so a drifting load falls on both. Ours is timed per frame
as the Pipeline run report gives it (atom file read, hash build and upload,
the steps; passes fenced by glFinish), without the render; splashsurf's
time is the reconstruction call's wall clock. Agreement on every
AGREE_EVERY-th frame: each particle's distance to splashsurf's 0.5 r mesh
(exact point-triangle distances, surfpart_study.mesh_measures) in units of
r, and the fraction of the mesh's area with a particle within r. Images:
ours beside splashsurf's mesh through the same camera (csrc/mesh.c).
"""
import hashlib
import json
import time

import numpy as np
import pysplashsurf
from scipy.spatial import cKDTree

from . import common as C
from . import splashsurf_frames
from .common import markdown_table, write_csv
from surfpart import droplets, paths, sph_scale
from surfpart.sequence import sequence_scene, write_atom_frames
from surfpart.image import write_png
from surfpart.io import read_points
from surfpart.mesh import Mesh
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart_study.compare import side_by_side
from surfpart_study.mesh_measures import area_within, mesh_area, outer_triangles, point_mesh_distances

CUBES = (0.5, 0.75)             # splashsurf cube sizes, in r
STEPS = (4, 6, 8, 12)           # steps per frame tried
DISTRIBUTION_STEPS = 2          # the residual sweep: the first two of its steps also run the repulsion passes
RESIDUAL_TARGET = 1e-3          # mean |F - T| / T
PLAYED_TARGET = 1.0             # a played frame <= 1 x splashsurf's ms at 0.5 r
TARGET_RATIO = 1.0 / 3.0        # the moonshot: <= 1/3 of it
FIRST_TARGET = 3.0              # a first frame <= 3 x splashsurf's frame at 0.5 r
TARGET_MEDIAN, TARGET_P95, TARGET_AREA = 0.5, 1.5, 0.95
QUICK = {"atoms.extent": [0.4, 0.3, 0.3], "atoms.center": [0.2, 0.15, 0.15],
         "effects.walls.box_max": [0.8, 0.6, 0.3], "scene.frames": 8}
CACHE_VERSION = 1               # bump when write_atom_frames changes what it writes


def dam_break_frames(quick=False, root=None):
    """The dam break's atom frames, cached under out/cache/dam_break-<key>/
    (never in the repository): the key hashes the scene, so a changed
    scene regenerates them. Returns (folder, scene)."""
    sc = load_scene(paths.SCENES / "dam_break.toml", QUICK if quick else None)
    # the key: what the atom frames depend on (not the surface's settings)
    d = sc.to_dict()
    desc = {"atoms": d["atoms"], "seed": d["seed"], "frames": d["frames"],
            "atom_steps_per_frame": d["atom_steps_per_frame"],
            "effects": {k: v for k, v in d["effects"].items() if k in ("sph", "gravity", "walls", "bullet")}}
    desc["version"] = CACHE_VERSION
    key = hashlib.sha256(json.dumps(desc, sort_keys=True, default=str).encode()).hexdigest()[:12]
    folder = (root or paths.ROOT / "out" / "cache") / f"dam_break-{key}"
    manifest = folder / "manifest.json"
    if not (manifest.is_file() and json.loads(manifest.read_text()).get("frames") == sc.frames):
        t = time.perf_counter()
        write_atom_frames(sc, folder, ".vtk", progress=False)
        manifest.write_text(json.dumps({"frames": sc.frames, "scene": desc,
                                        "seconds": time.perf_counter() - t}, default=str, indent=1))
    return folder, sc


def splashsurf_mesh(x, r, cube):
    """(seconds, vertices, triangles) of pysplashsurf's reconstruction; its
    smoothing length and cube size are multiples of r (pysplashsurf 0.14.1's
    reconstruct_surface, whatever its docstring says: given in metres they
    make a kernel r times too small)."""
    x = np.ascontiguousarray(x, np.float32)
    t = time.perf_counter()
    rec = pysplashsurf.reconstruct_surface(x, particle_radius=r, rest_density=1000.0,
                                           smoothing_length=sph_scale.SPLASHSURF_SMOOTHING, cube_size=cube,
                                           iso_surface_threshold=sph_scale.SPLASHSURF_ISO, multi_threading=True)
    dt = time.perf_counter() - t
    m = rec.mesh
    return dt, np.asarray(m.vertices), np.asarray(m.triangles, np.int64)


def lone_atoms(x, r, T, alpha=0.0):
    """Atoms whose own F (Eq 43 at the atom, c = 1 / W(0, h), h = 4 r) is
    below T: no surface of ours around them, where splashsurf draws a
    droplet (its colour field peaks at 1 > 0.6 on a lone particle). With
    the droplet rule's alpha (N-DROPLET) F counts its copies: the atoms
    the rule leaves without a surface."""
    h = sph_scale.SURFACE_RADIUS * r
    k = droplets.multiplicity(x, h, alpha)
    F = droplets.own_field(np.repeat(np.asarray(x, np.float64), k, axis=0), h)
    first = np.concatenate([[0], np.cumsum(k)[:-1]])       # each atom's first copy
    return int((F[first] < T).sum())


def _scene(folder, r, steps, frames, count, camera=None):
    """The sequence scene of the frames in `folder`; steps None: its own
    steps per frame and distributing steps (sequence.sequence_scene's)."""
    ov = {"scene.frames": frames, "scene.quality_every": 0}
    if steps is not None:          # the residual sweep: the first DISTRIBUTION_STEPS also spread
        ov["scene.steps_per_frame"] = steps
        ov["scene.distribution_steps_per_frame"] = DISTRIBUTION_STEPS
    if count is not None:          # else the count rule's (N-COUNT-AREA)
        ov["surface.particle_count"] = count
    for k in ("eye", "target", "auto_frame", "width", "height"):
        if camera is not None:
            ov[f"camera.{k}"] = camera[k]
    return sequence_scene(folder, r, overrides=ov)


def _play(ctx, sc, frames, on_frame=None):
    """Plays `frames` frames; returns the per-frame rows and the pipeline's settle record."""
    rows = []
    t0 = time.perf_counter()
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        for f in range(frames):
            _, rec = pipe.frame(render=False)
            if f == 0:     # from the scene to the end of frame 0: sizes, hash, seeds, settle, frame 0
                first = (time.perf_counter() - t0) * 1e3
            m = pipe.quality(("residual",))["residual"]     # a readback, after the frame's clock
            row = {"frame": f, "ours_ms": rec["ms"]["frame_total"], "residual": m["mean"],
                   "residual_median": m["median"], "residual_p95": m["p95"],
                   "within_1e-3": m["within_1e-3"], "lost_fraction": m["lost"],
                   "hash_ms": rec["ms"]["hash_build_and_upload"], "constraint_ms": rec["ms"]["constraint"],
                   "repulsion_ms": rec["ms"]["repulsion_search"] + rec["ms"]["repulsion_integrate"]}
            if on_frame is not None:
                on_frame(pipe, f, row)
            rows.append(row)
        return rows, {"settle_ms": first, "settle_steps": sc.settle_steps, "count": pipe.surface.count,
                      "profile": pipe.summary()["first_frame"]}


def run(out, backend=None, quick=False, repeats=None, frames=None, r=0.025):
    out = C.out_dir(out)
    folder, dam = dam_break_frames(quick)
    r = dam.atoms["particle_radius"]
    n_frames = dam.frames
    count = None                  # the count rule's (N-COUNT-AREA)
    sweep_frames = n_frames if quick else 20
    agree_every = 2 if quick else 5
    shown = sorted({0, n_frames // 4, n_frames // 2, n_frames - 1})
    T = sph_scale.slab_threshold()
    with C.open_context(backend) as ctx:
        # -- steps per frame: the fewest that hold the residual
        sweep = []
        for s in STEPS:
            rows, _ = _play(ctx, _scene(folder, r, s, sweep_frames, count), sweep_frames)
            worst = max(x["residual"] for x in rows[1:]) if len(rows) > 1 else rows[0]["residual"]
            sweep.append({"steps": s, "worst_mean_residual": worst,
                          "worst_median_residual": max(x["residual_median"] for x in rows[1:] or rows),
                          "ours_ms": float(np.median([x["ours_ms"] for x in rows[1:] or rows]))})
            print(f"steps {s}: worst frame mean residual {worst:.2e}", flush=True)
            if worst < RESIDUAL_TARGET:
                break
        held_at = sweep[-1]["steps"] if sweep[-1]["worst_mean_residual"] < RESIDUAL_TARGET else None
        # the timed run plays the sequence scene's own steps per frame, as `surfpart run` would:
        # the sweep above is what more steps buy in residual, and at what time
        sc = _scene(folder, r, None, n_frames, count, None if quick else dam.camera)
        steps = sc.steps_per_frame

        # -- the run: ours and splashsurf interleaved frame by frame
        images = {}

        def on_frame(pipe, f, row):
            x = read_points(pipe.scene.atoms["paths"][f])["positions"]
            for cube in CUBES:
                dt, v, t = splashsurf_mesh(x, r, cube)
                row[f"splashsurf_{cube}_ms"] = dt * 1e3
                row[f"splashsurf_{cube}_triangles"] = len(t)
                if cube == CUBES[0]:
                    mesh = (v, t)
            row["atoms"] = len(x)
            alpha = pipe.scene.surface["droplet_weight"]
            row["droplet_copies"] = int(droplets.multiplicity(x, sph_scale.SURFACE_RADIUS * r, alpha).sum() - len(x))
            row["lone_atoms"] = lone_atoms(x.astype(np.float64), r, T, alpha)
            if f % agree_every == 0 or f in shown:
                st = pipe.surface.read(("position",))
                p = st["position"][st["status"] != 1]
                d = point_mesh_distances(p, *mesh) / r
                row["dist_median_r"] = float(np.median(d))
                row["dist_p95_r"] = float(np.percentile(d, 95))
                row["area_within_r"] = area_within(*mesh, p, r)
                row["mesh_area_m2"] = mesh_area(*mesh)
                # without the closed surfaces of voids inside the fluid (no view shows them)
                outer = outer_triangles(*mesh)
                row["void_fraction"] = 1.0 - mesh_area(mesh[0], mesh[1][outer]) / row["mesh_area_m2"]
                row["area_within_r_outer"] = area_within(mesh[0], mesh[1][outer], p, r)
            if f in shown:
                cam = pipe.camera()
                c = pipe.scene.camera
                with Mesh(ctx, *mesh) as mm:
                    images[f] = (pipe.render(), mm.render(cam, c["width"], c["height"]))

        rows, first = _play(ctx, sc, n_frames, on_frame)
        # the SPH files of --frames, side by side in the same process
        file_rows = splashsurf_frames.frame_rows(ctx, frames, r, splashsurf_mesh, CUBES) if frames else []
        header = C.header(ctx, "Surface particles against splashsurf on the same frames",
                          f"dam break (scenes/dam_break.toml{' at the --quick size' if quick else ''}): "
                          f"{dam.atoms['count']} atoms of r = {r} m, {n_frames} frames; {first['count']} particles "
                          f"(sequence.sequence_scene: constraint + repulsion, h = 4 r, T = {T:.4f}); "
                          f"pysplashsurf {getattr(pysplashsurf, '__version__', '0.14.1')} multithreaded")
    for f, (ours, theirs) in images.items():
        write_png(out / f"frame_{f:04d}.png", side_by_side(ours, theirs))
    write_csv(out / "frames.csv", rows)
    write_csv(out / "steps.csv", sweep)
    _report(out, header, rows, sweep, steps, held_at, first, r, shown, file_rows, sc.distribution_steps_per_frame)
    if file_rows:
        (out / "files.json").write_text(json.dumps(file_rows, indent=1, default=str))
    return 0


def _med(rows, k):
    v = [x[k] for x in rows if k in x and x[k] == x[k]]
    return float(np.median(v)) if v else float("nan")


def _report(out, header, rows, sweep, steps, held_at, first, r, shown, file_rows=(), distributing=None):
    later = rows[1:] or rows
    ours = _med(later, "ours_ms")
    ss = {c: _med(later, f"splashsurf_{c}_ms") for c in CUBES}
    ratio = ours / ss[CUBES[0]]
    agree = [x for x in rows if "dist_median_r" in x]
    dmed, dp95 = _med(agree, "dist_median_r"), _med(agree, "dist_p95_r")
    area = _med(agree, "area_within_r")
    area_outer = _med(agree, "area_within_r_outer")
    voids = max(agree, key=lambda x: x["void_fraction"])
    worst_area = min(agree, key=lambda x: x["area_within_r"])
    worst_res = max(later, key=lambda x: x["residual"])
    lone = max(rows, key=lambda x: x["lone_atoms"])

    def met(ok):
        return "met" if ok else "missed"

    L = header + [
        "## Targets", "",
        f"- Time: surface particles {ours:.0f} ms per frame (median over frames 1-{len(rows) - 1}; {steps} steps a "
        f"frame, {distributing} of them spreading, the sequence scene's own), splashsurf "
        f"{ss[0.5]:.0f} ms at cube 0.5 r and {ss[0.75]:.0f} ms at 0.75 r: ours is {ratio:.2f} x splashsurf's "
        f"0.5 r time; the target (<= {PLAYED_TARGET:g} x) is **{met(ratio <= PLAYED_TARGET)}**, the moonshot "
        f"(<= {TARGET_RATIO:.2f} x) **{met(ratio <= TARGET_RATIO)}**"
        + ("" if ratio <= TARGET_RATIO else f" by a factor {ratio / TARGET_RATIO:.1f}") + ".",
        f"- Residual: {steps} steps per frame; the sweep's fewest steps that hold the mean |F - T| / T below "
        f"{RESIDUAL_TARGET:g} over its frames: "
        + (f"{held_at}" if held_at is not None else f"none of {', '.join(str(x['steps']) for x in sweep)}")
        + f"; over the whole run its worst frame is {worst_res['residual']:.2e} (frame {worst_res['frame']}), "
        f"{sum(x['residual'] >= RESIDUAL_TARGET for x in later)} of {len(later)} frames at or above it; the median "
        f"particle's residual is {_med(later, 'residual_median'):.1e} and {100 * _med(later, 'within_1e-3'):.0f} % "
        f"of the particles are within 1e-3 T in the median frame (the mean is carried by a few particles far "
        f"off). The cheapest setting of the sweep, {sweep[0]['steps']} steps, takes {sweep[0]['ours_ms']:.0f} ms a "
        f"frame over the sweep's frames ({sweep[0]['ours_ms'] / ss[0.5]:.1f} x splashsurf's 0.5 r time of this "
        f"run) at a worst mean residual of {sweep[0]['worst_mean_residual']:.1e}.",
        f"- Agreement (median over the {len(agree)} measured frames): median distance of a particle to "
        f"splashsurf's 0.5 r mesh {dmed:.3f} r (target <= {TARGET_MEDIAN} r: **{met(dmed <= TARGET_MEDIAN)}**), "
        f"95th percentile {dp95:.3f} r (<= {TARGET_P95} r: **{met(dp95 <= TARGET_P95)}**), mesh area with a "
        f"particle within r {100 * area:.1f} % (>= {100 * TARGET_AREA:.0f} %: **{met(area >= TARGET_AREA)}**). "
        f"Without the closed surfaces of voids inside the fluid (splashsurf's mesh components inside another: "
        f"up to {100 * voids['void_fraction']:.1f} % of its area, frame {voids['frame']}), the outer surface's "
        f"area within r is {100 * area_outer:.1f} % ({met(area_outer >= TARGET_AREA)} against the same bound).",
        "", "## Where splashsurf wins", "",
        f"- Per frame, on this machine: splashsurf at 0.5 r takes {ss[0.5]:.0f} ms, "
        + (f"{ratio:.1f} x less than our {ours:.0f} ms" if ratio > 1 else
           f"more than our {ours:.0f} ms ({1 / ratio:.2f} x ours)")
        + f"; at 0.75 r {ss[0.75]:.0f} ms. Our frame is spent in the hash build and upload "
        f"({_med(later, 'hash_ms'):.0f} ms: the atoms move every frame), the constraint steps "
        f"({_med(later, 'constraint_ms'):.0f} ms) and the repulsion ({_med(later, 'repulsion_ms'):.0f} ms) "
        f"on a software rasteriser; splashsurf runs native code on the same two cores.",
        f"- A first frame from scratch: ours sizes, hashes, seeds on the surface and settles "
        f"({first['settle_steps']} steps), then runs frame 0: {first['settle_ms']:.0f} ms, "
        f"{first['settle_ms'] / ss[0.5]:.1f} x splashsurf's frame (target <= {FIRST_TARGET:g} x: "
        f"**{met(first['settle_ms'] / ss[0.5] <= FIRST_TARGET)}**); splashsurf needs nothing from the previous "
        f"frame. Profile (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in first["profile"].items()
                                           if isinstance(v, float)) + ".",
        f"- Splashes and thin sheets: T = {sph_scale.slab_threshold():.3f} is above a lone atom's peak F of 1, "
        f"so the droplet rule (N-DROPLET) counts a sparse atom round(alpha / F) times in F (up to "
        f"{max(x['droplet_copies'] for x in rows)} copies in a frame); atoms still without a surface of ours, "
        f"where splashsurf draws one: up to "
        f"{lone['lone_atoms']} of {lone['atoms']} atoms in frame {lone['frame']}. The least covered measured "
        f"frame is {worst_area['frame']}: {100 * (1 - worst_area['area_within_r']):.1f} % of splashsurf's mesh "
        f"has no particle within r.",
        "", "## Steps per frame (the sweep over the first frames)", "", markdown_table(sweep), "",
        *(["## SPH files (--frames), beside splashsurf", "",
           "First frame: from the scene to the end of frame 0; played frame: the file played as a sequence of "
           "copies (hash rebuilt and uploaded each frame); splashsurf's 0.5 r reconstruction is the ratio's "
           "denominator; agreement after frame 0 (surfpart_study.bench.splashsurf_frames).", ""]
          + splashsurf_frames.report_lines(file_rows, CUBES, (FIRST_TARGET, PLAYED_TARGET, TARGET_MEDIAN, TARGET_P95,
                                                              TARGET_AREA)) + [""] if file_rows else []),
        "## Per frame", "",
        markdown_table(rows, ["frame", "atoms", "droplet_copies", "lone_atoms", "ours_ms", "splashsurf_0.5_ms",
                              "splashsurf_0.75_ms",
                              "residual", "residual_median", "residual_p95", "dist_median_r", "dist_p95_r",
                              "area_within_r", "void_fraction", "area_within_r_outer"]), "",
        f"Images: frame_{shown[0]:04d}.png ... (ours left, splashsurf's 0.5 r mesh right, one camera).", ""]
    (out / "report.md").write_text("\n".join(L))
