"""The compute options beside the faithful point passes (GL 4.3, outside
the Shader Model 3.0 profile; DEVIATIONS N-COMPUTE-PASS1, N-COMPUTE-RENDER),
measured side by side for `bench pipeline` and `bench constraint`:

- pass 1 of 3.6.4 by points (positions.*) and by compute (pass1.comp),
  with the compute pass split into its depth, index and resolve dispatches;
- the full pipeline (Figure 16) on the faithful path (scatter, points,
  sprites), the gather variant, and the gather variant with the compute pass
  1 and the compute render, frames interleaved; each path's ratio to the
  floor of its own point passes (llvmpipe's per-point set-up, measured here
  by pass 1 of the points path: one 1-pixel point per particle);
- the render by sprites and by compute, and the Table-1 set-up (constraint +
  render) with each;
- the vertex order of the point passes: the same particles drawn in seeded
  (random) order, in Morton order of their positions, and in Morton order
  shuffled in batches of 128 (after Schuetz, Kerbl and Wimmer 2021): a
  prototype on one state, re-sorted once on the CPU.

No function here imports bench.pipeline or bench.constraint (they call in);
what they measure that this module needs comes in as arguments.
"""
import dataclasses

import numpy as np

from surfpart import vertex_order
from surfpart.image import to_uint8
from surfpart.neighbours import Neighbours
from surfpart.pipeline import Pipeline
from skimage.metrics import structural_similarity
from . import common as C
from .common import markdown_table, time_interleaved, write_csv

# the render's tolerance (tests/study/test_compute.py): pixels off by more than 8/255
OFF = 8
RENDER_TARGET = 1.0 / 3.0     # the compute render at most 1/3 of the sprite render's time
PIPELINE_TARGET_FPS = 24.0
TABLE1_TARGET_FPS = 46.38     # Table 3's best, the Table-1 set-up

def counts_for(quick):
    """The particle counts of the side-by-side rows."""
    return (4096,) if quick else (16384, 65536, 262144)


# (label, overrides): the paths of the pipeline side by side
PATHS = (
    ("faithful (scatter, points, sprites)", {"effects.repulsion.search": "scatter"}),
    ("gather (points, sprites)", {"effects.repulsion.search": "gather"}),
    ("gather + compute pass 1 (sprites)", {"effects.repulsion.search": "gather",
                                            "effects.repulsion.pass1": "compute"}),
    ("gather + compute pass 1 + compute render", {"effects.repulsion.search": "gather",
                                                  "effects.repulsion.pass1": "compute",
                                                  "camera.rasteriser": "compute"}),
    ("gather + compute pass 1 + compute render, Morton order", {"effects.repulsion.search": "gather",
                                                                "effects.repulsion.pass1": "compute",
                                                                "camera.rasteriser": "compute",
                                                                "surface.vertex_order": "morton"}),
    ("scatter + compute pass 1 + compute render", {"effects.repulsion.search": "scatter",
                                                   "effects.repulsion.pass1": "compute",
                                                   "camera.rasteriser": "compute"}),
)


def point_passes(ov):
    """The point draws of one frame: pass 1 (points), pass 2 (scatter
    sprites), the render (sprites)."""
    return ((ov.get("effects.repulsion.pass1", "points") == "points") +
            (ov.get("effects.repulsion.search", "scatter") == "scatter") +
            (ov.get("camera.rasteriser", "sprites") == "sprites"))


def image_agreement(a, b):
    """(fraction of pixels off by more than OFF/255 in a channel, SSIM of
    the RGB) of two float RGBA images in [0, 1]."""
    a8, b8 = (np.round(np.clip(x, 0, 1) * 255).astype(np.int16) for x in (a, b))
    off = float((np.abs(a8 - b8).max(axis=-1) > OFF).mean())
    ssim = structural_similarity(a8[..., :3].astype(np.float64), b8[..., :3].astype(np.float64),
                                 channel_axis=-1, data_range=255)
    return off, float(ssim)


# ---------------------------------------------------------------- pass 1 alone

def pass1_rows(ctx, make_surface, atoms, counts, reps, resolution=512, log=print):
    """Pass 1 by points and by compute on the same settled state, steps
    interleaved: ms per step from the neighbour search's fenced timers, the
    compute pass split into its three dispatches. make_surface(count) ->
    (surface with timing on, hash)."""
    rows = []
    for n in counts:
        surf, h = make_surface(n)
        nbs = {}
        try:
            for p1 in ("points", "compute"):
                nb = Neighbours(surf, resolution=resolution, search="gather", pass1=p1)
                nb.set_bounds_from_atoms(atoms, margin=4.0)
                nbs[p1] = nb
            for nb in nbs.values():
                nb.step()
            before = {k: nb.stats() for k, nb in nbs.items()}
            for _ in range(reps):
                for nb in nbs.values():
                    nb.step()
            for k, nb in nbs.items():
                s1, s0 = nb.stats(), before[k]
                m = max(s1["steps"] - s0["steps"], 1)
                row = {"particles": n, "pass1": k, "resolution": resolution,
                       "pass1_ms": (s1["pass1_ms"] - s0["pass1_ms"]) / m}
                row["ns_per_particle"] = 1e6 * row["pass1_ms"] / n
                if k == "compute":
                    for i, name in enumerate(("depth", "index", "ties")):
                        row[f"{name}_ms"] = (s1["pass1_stage_ms"][i] - s0["pass1_stage_ms"][i]) / m
                rows.append(row)
            pts, cs = rows[-2], rows[-1]
            log(f"{n} particles: pass 1 points {pts['pass1_ms']:.2f} ms, compute {cs['pass1_ms']:.2f} ms "
                f"(x{cs['pass1_ms'] / pts['pass1_ms']:.2f}; depth {cs['depth_ms']:.2f}, index "
                f"{cs['index_ms']:.2f}, ties {cs['ties_ms']:.2f})", flush=True)
        finally:
            for nb in nbs.values():
                nb.release()
            surf.release()
            h.release()
    return rows


# ---------------------------------------------------------------- the pipeline

def pipeline_rows(ctx, base_scene, counts, reps, steps, sizes, quality, summarise, log=print, paths=PATHS):
    """The paths of PATHS side by side at each count, frames interleaved
    (one of each in turn). base_scene(count, steps) -> Scene; sizes: the
    overrides every path gets (auto sizes, dispersion on); quality(pipe) ->
    dict (recall, density_cv, ...); summarise(pipe, records) -> dict (fps,
    per-stage ms) - bench.pipeline's own."""
    rows = []
    for n in counts:
        pipes = {}
        try:
            base = base_scene(n, steps)
            for label, ov in paths:
                pipes[label] = Pipeline(ctx, base.with_overrides({**sizes, **ov}))
                pipes[label].settle()
            q = {k: quality(p) for k, p in pipes.items()}
            before, recs = C.pipeline_frames_interleaved(pipes, reps)
            floor1 = None
            for label, ov in paths:
                pipe = pipes[label]
                s1, s0 = pipe.neighbours.stats(), before[label]
                m = max(s1["steps"] - s0["steps"], 1)
                prof = {f"{x}_ms": (s1[f"{x}_ms"] - s0[f"{x}_ms"]) / m for x in ("pass1", "pass2", "integrate")}
                row = {"particles": n, "path": label, **summarise(pipe, recs[label]), **q[label], **prof,
                       "point_passes": point_passes(ov)}
                if ov.get("effects.repulsion.pass1", "points") == "points" and floor1 is None:
                    floor1 = prof["pass1_ms"]     # one 1-pixel point per particle: the per-point floor
                rows.append(row)
            for r in rows[-len(paths):]:
                r["point_floor_ms"] = r["point_passes"] * (floor1 or 0.0)
                r["ceiling_fps"] = 1e3 / r["point_floor_ms"] if r["point_floor_ms"] > 0 else ""   # no point pass
                r["ratio_to_floor"] = r["passes_ms"] / r["point_floor_ms"] if r["point_floor_ms"] > 0 else ""
                log(f"{n} particles, {r['path']}: {r['fps']:.2f} fps ({r['passes_ms']:.1f} ms; pass 1 "
                    f"{r['pass1_ms']:.1f}, pass 2 {r['pass2_ms']:.1f}, render {r['render_ms']:.1f}), recall "
                    f"{r['recall']:.3f}, density cv {r['density_cv']:.3f}; {r['point_passes']} point pass(es), "
                    f"floor {r['point_floor_ms']:.1f} ms", flush=True)
        finally:
            for p in pipes.values():
                p.release()
    return rows


def pipeline_report(rows, big=65536):
    keys = ["particles", "path", "pass1_ms", "pass2_ms", "integrate_ms", "constraint_ms", "render_ms",
            "passes_ms", "fps", "point_passes", "point_floor_ms", "ceiling_fps", "ratio_to_floor", "recall",
            "density_cv"]
    L = ["## The compute options side by side (GL 4.3, outside the Shader Model 3.0 profile)", "",
         markdown_table(rows, keys), "",
         "path: pass 2 (scatter: 3.6.4's blended sprites; gather: N-NEIGH-GATHER), pass 1 (points: "
         "positions.*; compute: pass1.comp, N-COMPUTE-PASS1) and the render (sprites; compute: raster_tiled.comp, "
         "N-COMPUTE-RENDER). Frames of all paths interleaved. point_passes: the passes that draw GL_POINTS "
         "(pass 1 by points, pass 2 scatter, the sprite render); point_floor_ms: that many times pass 1 by "
         "points in the same run (one 1-pixel point per particle: llvmpipe's per-point set-up and binning); "
         "ceiling_fps = 1000 / point_floor_ms; ratio_to_floor = passes_ms / point_floor_ms.", ""]
    by = {r["path"]: r for r in rows if r["particles"] == big}
    if by:
        g = by.get("gather (points, sprites)")
        best = max(by.values(), key=lambda r: r["fps"])
        L.append(f"- Target at {big}: full pipeline with compute pass 1 and render >= {PIPELINE_TARGET_FPS:g} fps: "
                 + "; ".join(f"{k} {r['fps']:.2f} fps ({'met' if r['fps'] >= PIPELINE_TARGET_FPS else 'missed'})"
                             for k, r in by.items() if "compute render" in k)
                 + f". Fastest path: {best['path']} {best['fps']:.2f} fps.")
        if g:
            for k, r in by.items():
                if "compute" not in k:
                    continue
                L.append(f"- {k} against the gather variant: x{r['passes_ms'] / g['passes_ms']:.2f} time, "
                         f"recall {r['recall']:.3f} (gather {g['recall']:.3f}), density cv {r['density_cv']:.3f} "
                         f"(gather {g['density_cv']:.3f}): "
                         f"{'no worse' if r['recall'] >= g['recall'] - 1e-3 and r['density_cv'] <= g['density_cv'] * 1.02 else 'worse'}.")
    L.append("")
    return L


def pipeline_section(ctx, out, base_scene, counts, reps, steps, sizes, quality, summarise):
    """bench pipeline's hook: the rows above into compute_pipeline.csv and
    the report's lines."""
    rows = pipeline_rows(ctx, base_scene, counts, reps, steps, sizes, quality, summarise)
    write_csv(out / "compute_pipeline.csv", rows)
    return pipeline_report(rows, 65536 if 65536 in counts else max(counts))   # the target's count


# ---------------------------------------------------------------- bench constraint

def constraint_fns(surf, cam, target8, morton=None):
    """The compute render's entries for bench constraint's round-robin
    (into the RGBA8 display target, as render_rgba8 and both_rgba8); with
    `morton` (the same settled state stored in Morton order, the vertex
    order option) the constraint pass and both renders on it too."""
    camc = dataclasses.replace(cam, rasteriser="compute")
    fns = {"render_compute_rgba8": lambda: surf.render_into(camc, target8),
           "both_compute_rgba8": lambda: (surf.step(1), surf.render_into(camc, target8))}
    labels = {"render_compute_rgba8": "render into RGBA8 by compute (N-COMPUTE-RENDER)",
              "both_compute_rgba8": "constraint + render into RGBA8 by compute"}
    if morton is not None:
        fns.update({"constraint_morton": lambda: morton.step(1),
                    "render_rgba8_morton": lambda: morton.render_into(cam, target8),
                    "render_compute_rgba8_morton": lambda: morton.render_into(camc, target8),
                    "both_compute_rgba8_morton": lambda: (morton.step(1), morton.render_into(camc, target8))})
        labels.update({"constraint_morton": "constraint pass, Morton order",
                       "render_rgba8_morton": "render into RGBA8 by sprites, Morton order",
                       "render_compute_rgba8_morton": "render into RGBA8 by compute, Morton order",
                       "both_compute_rgba8_morton": "constraint + render into RGBA8 by compute, Morton order"})
    return fns, labels


def morton_copy(surface):
    """Stores a settled surface in Morton order of its positions, once (the
    vertex order option, re-sorted now and not again while it is timed)."""
    vertex_order.set_vertex_order(surface, "morton", reorder_every=10 ** 6)
    vertex_order.reorder(surface)
    return surface


def constraint_report(surf, cam, target8, t, morton=None):
    """The lines of bench constraint's report on the compute render: its time
    against the sprites', the targets, and the image against the sprites'
    (and the same in Morton order, where `morton` is the copy timed)."""
    sprites = surf.render_into(cam, target8).read()
    compute = surf.render_into(dataclasses.replace(cam, rasteriser="compute"), target8).read()
    off, ssim = image_agreement(sprites, compute)
    r = t["render_compute_rgba8"] / t["render_rgba8"]
    fps = 1e3 / t["both_compute_rgba8"]
    L = ["## The render by compute (GL 4.3, outside the Shader Model 3.0 profile)", "",
         f"- render into RGBA8: sprites {t['render_rgba8']:.2f} ms, compute {t['render_compute_rgba8']:.2f} ms "
         f"(x{r:.2f}; target <= x{RENDER_TARGET:.2f}: {'met' if r <= RENDER_TARGET else 'missed'})",
         f"- constraint + render into RGBA8 by compute: {t['both_compute_rgba8']:.2f} ms = {fps:.2f} fps "
         f"(target {TABLE1_TARGET_FPS} fps: {'met' if fps >= TABLE1_TARGET_FPS else 'missed'}); by sprites "
         f"{1e3 / t['both_rgba8']:.2f} fps",
         f"- the image against the sprites': {100 * off:.3f} % of the pixels off by more than {OFF}/255 in a "
         f"channel, SSIM {ssim:.4f} (the test's tolerance: <= 0.2 %, >= 0.99)"]
    if morton is not None and "both_compute_rgba8_morton" in t:
        fm = 1e3 / t["both_compute_rgba8_morton"]
        om, sm = image_agreement(sprites, morton.render_into(dataclasses.replace(cam, rasteriser="compute"),
                                                             target8).read())
        L += [f"- the same particles stored in Morton order (the vertex order option, re-sorted once): "
              f"constraint pass {t['constraint_morton']:.2f} ms (seeded order {t['constraint']:.2f}), render by "
              f"sprites {t['render_rgba8_morton']:.2f} ms, by compute {t['render_compute_rgba8_morton']:.2f} ms "
              f"(x{t['render_compute_rgba8_morton'] / t['render_rgba8']:.2f} the seeded sprites); constraint + "
              f"compute render {t['both_compute_rgba8_morton']:.2f} ms = {fm:.2f} fps (target "
              f"{TABLE1_TARGET_FPS} fps: {'met' if fm >= TABLE1_TARGET_FPS else 'missed'}); its image against "
              f"the seeded sprites': {100 * om:.3f} % off, SSIM {sm:.4f}"]
    return L + [""]


def run(out, backend=None, quick=False, repeats=None, counts=None, steps=None, log=print):
    """Pass 1 alone and the constraint-side render rows,
    standalone (bench pipeline and bench constraint call the parts)."""
    out = C.out_dir(out)
    reps = C.repeats_for(quick, repeats, full=7, fast=3)
    counts = counts or ((4096, 16384) if quick else (16384, 65536, 262144))
    x = C.rest_atoms()
    with C.open_context(backend) as ctx:
        if not ctx.info()["compute"]:
            raise SystemExit(f"bench compute: the context has no GL 4.3 compute ({ctx.info()['gl_version']})")
        mk = (lambda n, steps=steps or (40 if quick else 100): C.settled(ctx, x, count=n, steps=steps, timing=True))
        cam = C.camera_for(x)
        L = C.header(ctx, "The compute options (pass 1, render)",
                     f"default rest atoms, method A, cell 1.5, hash 6067; {reps} repeats, interleaved")
        rows = pass1_rows(ctx, mk, x, counts, reps, log=log)
        write_csv(out / "compute_pass1.csv", rows)
        L += ["## Pass 1 alone: points against compute", "",
              markdown_table(rows, ["particles", "pass1", "resolution", "pass1_ms", "ns_per_particle", "depth_ms",
                                    "index_ms", "ties_ms"]), ""]
        L += ["The vertex order of the point passes is `surfpart bench vertex_order`'s.", ""]
        render = []
        for n in counts:
            surf, h = mk(n)
            t8 = ctx.texture(512, 512, "rgba8")
            fns, _ = constraint_fns(surf, cam, t8)
            fns["render_rgba8"] = lambda s=surf, t=t8: s.render_into(cam, t)
            fns["both_rgba8"] = lambda s=surf, t=t8: (s.step(1), s.render_into(cam, t))
            surf.reset_stats()
            timed = time_interleaved(ctx, fns, reps)
            t = {k: v.median for k, v in timed.items()}
            # the compute render's two dispatches (fenced: timing on), mean over its renders
            calls = 2 * (reps + 2)
            stages = [v / calls for v in surf.stats()["render_stage_ms"]]
            L += [f"### {n} particles", ""] + constraint_report(surf, cam, t8, t)
            L += [f"- the compute render's dispatches (glFinish between them): set-up and binning "
                  f"{stages[0]:.2f} ms, tile resolve {stages[1]:.2f} ms", ""]
            render.append({"particles": n, **{f"{k}_ms": v for k, v in t.items()},
                           "setup_bin_ms": stages[0], "resolve_ms": stages[1]})
            log(f"{n} particles, render: " + ", ".join(f"{k} {v:.1f} ms" for k, v in t.items()), flush=True)
            t8.release()
            surf.release()
            h.release()
        write_csv(out / "compute_render.csv", render)
        L.append(C.load_line())
    (out / "report.md").write_text("\n".join(L))
    return 0
