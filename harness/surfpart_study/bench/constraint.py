"""`bench constraint`: the Table 1 set-up (3.7.2) - method A, cell 1.5,
hash 6067, 65536 particles, distribution off, the default rest atoms,
settled - timed as the constraint pass alone, rendering alone and the two
together at 512x512, beside the thesis' best frame rate (Table 3, 46.38
fps). The render is split into a fixed per-frame part (a one-particle
surface), the per-point part (65536 sprites of a tiny radius) and the
fill part (the default radius minus the tiny one). render
candidates beside it, timed in the same round-robin: the display target in
RGBA16F and RGBA8 instead of RGBA32F (the image compared in 8 bits).
"""
import dataclasses

import numpy as np

from surfpart.image import to_uint8
from surfpart_study import plots
from . import compute
from .common import (SETTLE, SPRITE, camera_for, header, markdown_table, open_context, out_dir, plt, renderer_line,
                     repeats_for, rest_atoms, settled, time_interleaved, write_csv)

THESIS_BEST_FPS = 46.38     # Table 3, cell 1.5, hash 6067, culling on
def run(out, backend=None, quick=False, repeats=None):
    out = out_dir(out)
    n = 16384 if quick else 65536
    reps = repeats_for(quick, repeats)
    x = rest_atoms()
    with open_context(backend) as ctx:
        surf, h = settled(ctx, x, count=n, steps=40 if quick else SETTLE)
        cam, tiny = camera_for(x), camera_for(x, sprite_radius=0.01)
        # the same eye looking the other way: every point is shaded, then clipped
        # (the vertex stage alone, no point set-up or fill)
        away = dataclasses.replace(cam, target=tuple(2 * np.asarray(cam.eye) - np.asarray(cam.target)))
        one, _ = settled(ctx, x, count=1, steps=1)
        render = lambda c, s=surf: s.render_texture(c, 512, 512)
        targets = {f: ctx.texture(512, 512, f) for f in ("rgba16f", "rgba8")}
        fns = {"constraint": lambda: surf.step(1),
               "render": lambda: render(cam),
               "both": lambda: (surf.step(1), render(cam)),
               "thesis_frame": lambda: (h.build(x), surf.set_hash(h), surf.step(1), render(cam)),
               "hash": lambda: (h.build(x), surf.set_hash(h)),
               "render_tiny": lambda: render(tiny),
               "render_away": lambda: render(away),
               "render_one": lambda: render(cam, one),
               "render_rgba16f": lambda: surf.render_into(cam, targets["rgba16f"]),
               "render_rgba8": lambda: surf.render_into(cam, targets["rgba8"]),
               "both_rgba8": lambda: (surf.step(1), surf.render_into(cam, targets["rgba8"]))}
        labels = {"constraint": "constraint pass", "render": "render 512x512",
                  "both": "constraint + render",
                  "thesis_frame": "hash build + upload + constraint + render",
                  "hash": "hash build + upload",
                  "render_tiny": "render, sprite radius 0.01",
                  "render_away": "render, camera turned away (all clipped)",
                  "render_one": "render, 1 particle",
                  "render_rgba16f": "render into RGBA16F",
                  "render_rgba8": "render into RGBA8",
                  "both_rgba8": "constraint + render into RGBA8"}
        morton = None
        if ctx.info()["compute"]:       # the render by compute (bench/compute.py; N-COMPUTE-RENDER)
            # the same settled state stored in Morton order (the vertex order option)
            morton, morton_hash = settled(ctx, x, count=n, steps=40 if quick else SETTLE)
            compute.morton_copy(morton)
            cfns, clabels = compute.constraint_fns(surf, cam, targets["rgba8"], morton)
            fns.update(cfns)
            labels.update(clabels)
        rows = time_interleaved(ctx, fns, reps)
        for k, v in rows.items():
            v.label = labels[k]
        renderer = renderer_line(ctx)
        L = header(ctx, "Constraint pass and rendering (Table 1 set-up)",
                   f"{n} particles, method A, cell 1.5, hash 6067, radius 3, distribution off, "
                   f"default rest atoms (seed 0), {SETTLE if not quick else 40} settle steps, "
                   f"512x512 render, sprite radius {SPRITE}; {reps} repeats")
        st = surf.read(("position",))["status"]
        # the candidates' images against the RGBA32F one, in the 8 bits a display shows
        ref8 = to_uint8(render(cam).read())
        image_diff = {f: int(np.abs(to_uint8(surf.render_into(cam, t).read()).astype(int) - ref8).max())
                      for f, t in targets.items()}
        compute_lines = compute.constraint_report(surf, cam, targets["rgba8"], {k: v.median for k, v in rows.items()},
                                                  morton) if "render_compute_rgba8" in rows else []

    t = {k: v.median for k, v in rows.items()}
    csv_rows = []
    for k, v in rows.items():
        r = v.row()
        r.update(key=k, min_ms=round(min(v.samples_ms), 4), particles=n if k != "render_one" else 1, hash_method="A", cell_size=1.5,
                 hash_size=6067, width=512, height=512,
                 thesis_target_fps=THESIS_BEST_FPS if k in ("both", "thesis_frame") else "")
        csv_rows.append(r)
    write_csv(out / "constraint.csv", csv_rows)

    fixed = t["render_one"]
    per_point = max(t["render_tiny"] - fixed, 0.0)
    vertex = max(t["render_away"] - fixed, 0.0)
    setup = max(t["render_tiny"] - t["render_away"], 0.0)
    fill = max(t["render"] - t["render_tiny"], 0.0)
    both = t["both"]
    L += ["## Milliseconds per frame", "",
          markdown_table([{"what": v.label, "median ms": v.median, "q1": v.q1, "q3": v.q3,
                           "min": min(v.samples_ms), "fps": v.fps} for v in rows.values()]), "",
          "(min: the fastest repeat, less sensitive to other processes on the shared machine.)", "",
          f"Thesis target (Table 3 best: cell 1.5, hash 6067, culled, GeForce 6800GT): "
          f"{THESIS_BEST_FPS} fps = {1e3 / THESIS_BEST_FPS:.2f} ms per frame. Ours, constraint + "
          f"render: {1e3 / both:.2f} fps ({'met' if 1e3 / both >= THESIS_BEST_FPS else 'missed'}); "
          f"the thesis' frame with the hash rebuilt and sent: {rows['thesis_frame'].fps:.2f} fps.", "",
          "## Where the time goes", "",
          f"- constraint pass: {t['constraint']:.2f} ms ({100 * t['constraint'] / both:.0f} % of "
          f"constraint + render)",
          f"- render: {t['render']:.2f} ms ({100 * t['render'] / both:.0f} %), of which",
          f"  - fixed per frame (clear, draw call, one particle): {fixed:.2f} ms",
          f"  - per point, independent of sprite size ({n} sprites of radius 0.01 minus the fixed "
          f"part): {per_point:.2f} ms = {1e6 * per_point / n:.0f} ns per point, of which",
          f"    - the vertex stage (three vertex texture fetches, the projection; camera turned "
          f"away so that every point is clipped, minus the fixed part): {vertex:.2f} ms = "
          f"{1e6 * vertex / n:.0f} ns per point",
          f"    - point set-up and binning (radius 0.01 minus camera turned away): {setup:.2f} ms = "
          f"{1e6 * setup / n:.0f} ns per point",
          f"  - fill (radius {SPRITE} minus radius 0.01): {fill:.2f} ms",
          f"- hash build + upload (the thesis' per-frame CPU work, 3.7.2): "
          f"{t['hash']:.2f} ms, timed on its own (the difference of the two frames above, "
          f"{t['thesis_frame'] - both:.2f} ms, mixes two medians' noise)", "",
          "## Render candidates", ""] + [
          f"- {rows[k].label}: {t[k]:.2f} ms against {t['render']:.2f} ms into RGBA32F "
          f"(x{t[k] / t['render']:.2f}); the 8-bit image differs by at most {image_diff[f]} level(s)"
          for k, f in (("render_rgba16f", "rgba16f"), ("render_rgba8", "rgba8"))] + [
          f"- constraint + render into RGBA8: {t['both_rgba8']:.2f} ms = {1e3 / t['both_rgba8']:.2f} fps "
          f"({'met' if 1e3 / t['both_rgba8'] >= THESIS_BEST_FPS else 'missed'}: the thesis' {THESIS_BEST_FPS} "
          f"fps); into RGBA32F {1e3 / both:.2f} fps. The per-point set-up above is what no target format "
          f"changes.", "",
          f"Particle status after settling: {np.bincount(st, minlength=4).tolist()} "
          "(ok, lost, degenerate, clipped).", "",
          "On llvmpipe the GPU is two CPU cores. The per-point cost is mostly the set-up of each "
          "point sprite, which llvmpipe does on the CPU, not the vertex shader (see DEVIATIONS "
          "N-RENDER-1 for quads instead of points). The constraint pass is a fragment shader "
          "over a 256x256 state texture.", ""]
    L += compute_lines
    (out / "report.md").write_text("\n".join(L))

    p = plt()
    fig, ax = p.subplots(figsize=(6, 3.5))
    parts = [("constraint", t["constraint"]), ("render fixed", fixed), ("render vertex stage", vertex),
             ("render point set-up", setup),
             ("render fill", fill), ("hash build+upload", t["hash"])]
    left = 0.0
    for name, v in parts:
        ax.barh([0], [v], left=left, label=f"{name} {v:.1f} ms")
        left += v
    ax.axvline(1e3 / THESIS_BEST_FPS, color="k", ls="--", label=f"thesis {THESIS_BEST_FPS} fps")
    ax.set_yticks([])
    ax.set_xlabel("ms per frame")
    ax.set_title(f"{n} particles, 512x512, {renderer.split(' (')[0]}")
    ax.legend(fontsize=7, loc="upper right")
    plots.save(fig, out / "constraint.png", dpi=100)
    return 0
