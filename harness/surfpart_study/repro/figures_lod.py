"""Figures 33-35 (thesis 3.7.3) for `repro figures`: the three levels of
detail (scenes/lod_1..3.toml, 4x fewer particles each level, twice the
size), their pictures and the frame rate of the steady frame, measured as
`bench pipeline` measures it: one surface step per frame, the passes
fenced by glFinish in C (the Pipeline run report, timing on) and summed
(bench.pipeline.summarise: fps = 1000 / the median of the passes' ms,
the image readback apart), the three levels' frames interleaved round by
round so that a drifting machine load falls on all of them alike."""
from surfpart.image import write_png

from surfpart_study.bench.pipeline import lod_scene, summarise

from . import verdicts
from .figure import Figure, pipe as _pipe

LEVELS = (("33", "lod_1.toml", 12.0), ("34", "lod_2.toml", 22.0), ("35", "lod_3.toml", 30.0))
CAPTION = ("One out of three images showing the fluid surface rendered at various levels of detail. {what} "
           "The framerate is {fps:g} fps{tail}.")
WHAT = {"33": "This first picture has the highest resolution, with low performance due to the high number of "
              "simulated particles.",
        "34": "This second picture has a resolution four times as low as the first, with an equivalent "
              "increase in particle size. This increases the performance of the visualisation compared to "
              "[Figure 33].",
        "35": "This third picture has a resolution four times as low as the second, with an equivalent "
              "increase in particle size. This increases the performance of the visualisation compared to "
              "[Figure 34]."}


def sizes(quick):
    """(settle steps before the timed frames, timed rounds, warm-up rounds)."""
    return (20, 3, 1) if quick else (60, 7, 2)


def fig33_35(ctx, out, q):
    settle, reps, warm = sizes(q)
    pipes, recs, figs = {}, {}, []
    try:
        for num, name, _ in LEVELS:
            sc = lod_scene(name, False, settle)
            if q:   # a sixteenth of each level's count (bench's quick floor of 1024 would merge levels 2 and 3)
                sc = sc.with_overrides({"surface.particle_count": sc.surface["particle_count"] // 16})
            p = _pipe(ctx, sc, timing=True)
            pipes[num] = p
            p.settle()
            recs[num] = []
        for _ in range(warm):
            for p in pipes.values():
                p.frame()
        last = {}
        for _ in range(reps):
            for num, p in pipes.items():
                img, rec = p.frame()
                recs[num].append(rec)
                last[num] = img
        rows = {num: summarise(pipes[num], recs[num]) for num in pipes}
        for num, name, thesis_fps in LEVELS:
            p, r = pipes[num], rows[num]
            fname = f"fig{num}.png"
            write_png(out / fname, last[num])
            f = Figure(num, CAPTION.format(what=WHAT[num], fps=thesis_fps, tail=" in this case" if num == "33" else ""),
                       [(fname, f"ours: {r['fps']:.1f} fps (passes {r['passes_ms']:.1f} ms)")])
            f.config = (f"scenes/{name}, {p.surface.count} particles, sprite radius {p.sprite_radius:.3g}, h' "
                        f"{p.neighbours.desc['radius']:.3g}, image {p.neighbours.resolution}; {settle} steps "
                        f"before, {reps} frames timed per level after {warm} warm-up, interleaved")
            f.measures.append(f"steady frame: {r['fps']:.2f} fps = 1000 / {r['passes_ms']:.2f} ms (median of "
                              f"the passes; with the image readback {r['fps_with_readback']:.2f} fps); the "
                              f"thesis: {thesis_fps:g} fps on a GeForce 6800GT")
            figs.append(f)
    finally:
        for p in pipes.values():
            p.release()
    fps = [rows[num]["fps"] for num, _, _ in LEVELS]
    ours = {"corrected": ", ".join(f"Figure {num} {v:.1f} fps" for (num, _, _), v in zip(LEVELS, fps))
            + " (llvmpipe; the thesis 12 / 22 / 30 on a GeForce 6800GT)"}
    row = verdicts.row("Figures 33-35", "3.7.3", "Each level of detail (a quarter of the particles, discs "
                       "twice as large) renders faster than the one before: 12, 22 and 30 fps", False, "fps of the steady frame per level (bench pipeline's measure: glFinish-fenced "
                       "passes, frames interleaved)", ours,
                       {"corrected": [("fps level 2 / level 1", fps[1], fps[0], 1.2),
                                      ("fps level 3 / level 2", fps[2], fps[1], 1.2)]})
    figs[-1].rows.append(row)
    return figs
