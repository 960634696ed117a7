"""`surfpart bench vertex_order`: the point passes with the particles stored
in seeded order, in Morton order and in Morton order with batches of 128
shuffled (the option `[surface] vertex_order`, csrc/vertex_order.c;
docs/COMPUTE.md "Vertex order"), side by side.

At each particle count, one settled surface per order (the same seed: the
same particles), re-sorted once by the option itself (sp_surface_reorder),
then, round-robin: one neighbour step with the faithful scatter pass 2
(pass 1 by points, pass 2 by blended sprites, Eq 47), the sprite render
into RGBA8 512x512, and the re-sort itself (readback of the four state
textures, the sort, the upload). Pass 1 and pass 2 alone come from the
neighbour search's fenced per-pass timers over the same steps. The
particles do not move between the samples, so each order is measured as
stored.

Then the whole pipeline (the default scene at the auto sizes, the faithful
scatter pass 2, dispersion on), one Pipeline per order, frames interleaved:
the particles move, so each re-sort (every reorder_every steps) restores an
order that the motion wears down, and its cost lands in the frame.
"""
import numpy as np

from surfpart import vertex_order as vo
from surfpart.neighbours import Neighbours
from surfpart.params import param
from surfpart.pipeline import Pipeline
from . import common as C
from .compute_pass2 import size_sets
from .pipeline import AUTO_SIZES, default_scene, search_quality
from .common import markdown_table, time_interleaved

ORDERS = ("seeded", "morton", "morton_shuffled")


def counts_for(quick):
    return (4096, 16384) if quick else (16384, 65536, 262144)


def measure_count(ctx, atoms, n, reps, settle, sizes="default", log=print):
    """The rows of one particle count: one per order. sizes: "default"
    (the library's h' on a 512 image, the sprite radius 0.35) or "auto"
    (the pipeline's sizes for n particles, N-SIZE-2: h', image, sprite)."""
    kw, bounds, sprite = size_sets(atoms, n)[sizes]
    cam = C.camera_for(atoms, sprite_radius=sprite)
    # the same view from the other side: whether the order's depth along the view matters
    back = C.camera_for(atoms, sprite_radius=sprite, view=(0.0, 0.0, -1.0))
    lo, hi = atoms.min(axis=0) - C.RADIUS, atoms.max(axis=0) + C.RADIUS
    objs, nbs, fns = [], {}, {}
    try:
        for order in ORDERS:
            s, h = C.settled(ctx, atoms, count=n, steps=settle, timing=True)
            objs += [s, h]
            if order != "seeded":
                vo.set_vertex_order(s, order, bounds=(lo, hi))
                vo.reorder(s)
            nb = Neighbours(s, search="scatter", **kw)
            nb.set_bounds(*bounds)
            t8 = ctx.texture(512, 512, "rgba8")
            objs += [nb, t8]
            nbs[order] = nb
            fns[f"{order}|step"] = nb.step
            fns[f"{order}|render"] = (lambda s=s, t=t8: s.render_into(cam, t))
            fns[f"{order}|render_back"] = (lambda s=s, t=t8: s.render_into(back, t))
            if order != "seeded":
                fns[f"{order}|resort"] = (lambda s=s: vo.reorder(s))
        before = {k: nb.stats() for k, nb in nbs.items()}
        timed = time_interleaved(ctx, fns, reps)
        rows = []
        every = param("sp_vertex_order_desc", "reorder_every").default
        for order, nb in nbs.items():
            s1, s0 = nb.stats(), before[order]
            m = max(s1["steps"] - s0["steps"], 1)
            st, rd, bk = timed[f"{order}|step"], timed[f"{order}|render"], timed[f"{order}|render_back"]
            rs = timed.get(f"{order}|resort")
            rows.append({"particles": n, "sizes": sizes, "order": order, "render_back_ms": bk.median,
                         "pass1_ms": (s1["pass1_ms"] - s0["pass1_ms"]) / m,
                         "pass2_ms": (s1["pass2_ms"] - s0["pass2_ms"]) / m,
                         "step_ms": st.median, "render_ms": rd.median, "render_q1": rd.q1, "render_q3": rd.q3,
                         "resort_ms": rs.median if rs else 0.0,
                         "resort_per_step_ms": (rs.median / every) if rs else 0.0, "reorder_every": every})
        base = rows[0]
        for r in rows:
            for k in ("pass1_ms", "pass2_ms", "render_ms", "render_back_ms"):
                r[f"{k[:-3]}_x_seeded"] = r[k] / base[k] if base[k] > 0 else ""
            log(f"{n} particles, {r['order']}: pass 1 {r['pass1_ms']:.1f} ms (x{r['pass1_x_seeded']:.2f}), "
                f"pass 2 {r['pass2_ms']:.1f} (x{r['pass2_x_seeded']:.2f}), render {r['render_ms']:.1f} "
                f"(x{r['render_x_seeded']:.2f}; from -z x{r['render_back_x_seeded']:.2f}), re-sort {r['resort_ms']:.1f} ms", flush=True)
        return rows
    finally:
        for o in reversed(objs):
            o.release()


def pipeline_rows(ctx, n, reps, settle, reorder_every=None, log=print):
    """The pipeline in each order, frames interleaved: per frame (medians)
    pass 1, pass 2, the render, the re-sorts and all passes; the density cv
    and recall of the search at the end (the orders' trajectories part at
    the first re-sort: one run each)."""
    base = default_scene(**{"surface.particle_count": n, "scene.settle_steps": settle})
    pipes = {}
    try:
        for order in ORDERS:
            pipes[order] = Pipeline(ctx, base.with_overrides({**AUTO_SIZES, "effects.repulsion.enabled": True,
                                                              "effects.repulsion.search": "scatter",
                                                              "effects.dispersion": True,
                                                              "surface.vertex_order": order,
                                                              **({"surface.reorder_every": reorder_every}
                                                                 if reorder_every else {})}))
            pipes[order].settle()
        before, recs = C.pipeline_frames_interleaved(pipes, reps)
        rows = []
        for order, p in pipes.items():
            s1, s0 = p.neighbours.stats(), before[order]
            m = max(s1["steps"] - s0["steps"], 1)
            ms = lambda key: float(np.median([r["ms"][key] for r in recs[order]]))
            total = float(np.median([sum(v for k, v in r["ms"].items() if k not in ("frame_total", "atoms_cpu",
                                                                                    "hash_build_and_upload",
                                                                                    "sizes"))
                                     for r in recs[order]]))
            recall, cv, _, _ = search_quality(p.neighbours, p.surface)
            vst = vo.get_vertex_order(p.surface)[1]
            rows.append({"particles": n, "order": order, "pass1_ms": (s1["pass1_ms"] - s0["pass1_ms"]) / m,
                         "pass2_ms": (s1["pass2_ms"] - s0["pass2_ms"]) / m, "render_ms": ms("render"),
                         "constraint_ms": ms("constraint"),
                         "vertex_order_ms": float(np.mean([r["ms"]["vertex_order"] for r in recs[order]])),
                         "passes_ms": total, "reorders": vst["reorders"],
                         "resort_each_ms": vst["reorder_ms"] / vst["reorders"] if vst["reorders"] else 0.0,
                         "steps_per_frame": p.scene.steps_per_frame, "recall": recall, "density_cv": cv})
        for r in rows:
            r["passes_x_seeded"] = r["passes_ms"] / rows[0]["passes_ms"]
            log(f"{n} particles, pipeline, {r['order']}: passes {r['passes_ms']:.1f} ms (x{r['passes_x_seeded']:.2f}; "
                f"pass 1 {r['pass1_ms']:.1f}, pass 2 {r['pass2_ms']:.1f}, render {r['render_ms']:.1f}, re-sorts "
                f"{r['vertex_order_ms']:.1f}), recall {r['recall']:.3f}, density cv {r['density_cv']:.3f}", flush=True)
        return rows
    finally:
        for p in pipes.values():
            p.release()


def report_lines(rows):
    keys = ["particles", "sizes", "order", "pass1_ms", "pass1_x_seeded", "pass2_ms", "pass2_x_seeded", "render_ms",
            "render_x_seeded", "render_back_ms", "render_back_x_seeded", "step_ms", "resort_ms", "resort_per_step_ms"]
    L = ["## Vertex order of the point passes (the option, re-sorted by sp_surface_reorder)", "",
         markdown_table(rows, keys), "",
         "pass1_ms, pass2_ms: the neighbour search's fenced per-pass timers (pass 1 by points; the faithful "
         "scatter pass 2: blended sprites); step_ms the whole neighbour step (passes 1-2, Eq 47); render_ms "
         "the sprite render into RGBA8 512x512 (render_back_ms: the same view from -z); *_x_seeded the ratio to the seeded order in the same run; "
         "resort_ms one re-sort (readback of four RGBA32F state textures, 30-bit Morton codes, stable radix "
         "sort, permutation, upload), resort_per_step_ms that over the default reorder_every. All samples "
         "round-robin (one of each per round).", ""]
    return L


def pipeline_lines(rows):
    keys = ["particles", "order", "passes_ms", "passes_x_seeded", "pass1_ms", "pass2_ms", "render_ms",
            "constraint_ms", "vertex_order_ms", "reorders", "resort_each_ms", "steps_per_frame", "recall",
            "density_cv"]
    return ["## The pipeline in each order (default scene, auto sizes, scatter pass 2, dispersion)", "",
            markdown_table(rows, keys), "",
            "Frames interleaved, one Pipeline per order (a re-sort every reorder_every steps, the default; "
            "--quick: 4). "
            "passes_ms: the median frame's GPU stages (constraint, search, Eq 47, dispersion, the re-sorts, the "
            "render); vertex_order_ms the re-sorts' mean per frame; reorders the re-sorts since the start, "
            "resort_each_ms their mean (settle included). "
            "recall and density_cv of the search at the end (one run each: the trajectories part at the "
            "first re-sort).", ""]


def run(out, backend=None, quick=False, repeats=None, log=print):
    out = C.out_dir(out)
    reps = C.repeats_for(quick, repeats, full=7, fast=3)
    settle = 40 if quick else 100
    x = C.rest_atoms()
    rows, pipe_rows = [], []
    with C.open_context(backend) as ctx:
        for n in counts_for(quick):
            for sizes in ("auto", "default"):
                rows += measure_count(ctx, x, n, reps, settle, sizes, log=log)
        for n in counts_for(quick):
            # quick: a re-sort every 4 steps, so the few steps see some
            pipe_rows += pipeline_rows(ctx, n, reps, 10 if quick else 60, 4 if quick else None, log=log)
        L = C.header(ctx, "Vertex order of the point passes",
                     f"default rest atoms, method A, cell 1.5, hash 6067, {settle} settle steps; "
                     f"{reps} repeats, round-robin")
    C.write_csv(out / "vertex_order.csv", rows)
    C.write_csv(out / "vertex_order_pipeline.csv", pipe_rows)
    L += report_lines(rows) + pipeline_lines(pipe_rows) + [C.load_line(), ""]
    (out / "report.md").write_text("\n".join(L))
    log(f"wrote {out}/report.md")
    return 0
