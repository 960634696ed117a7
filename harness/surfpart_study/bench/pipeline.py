"""`bench pipeline`: milliseconds per pass of the full pipeline (Figure 16:
constraint, passes 1+2 of the image-space search, Eq 47 integration,
dispersion, render) at 16384 and 65536 particles, with the thesis' fixed
sizes (h' = 0.7) at position images of 256 and 512 pixels and with the
auto sizes (surfpart.sizing), and the level-of-detail scenes
of Figures 33-35, with what the passes buy after a fixed number of steps:
the recall of the image-space search against the brute-force pairs within
h', and the evenness (cv) of the particle density sigma (Eq 45).

Target: the full pipeline at 65536 particles at >= 24 fps (twice the
thesis' 12 fps at the highest level of detail, Figure 33).
"""
import numpy as np

from surfpart_study import reference as ref
from surfpart_study.measures import density_cv
from . import common as C
from . import compute
from .common import markdown_table
from surfpart.neighbours import project_pixels
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart import paths

TARGET_FPS = 24.0
RECALL_TARGET, RECALL_COST = 0.95, 1.5   # recall >= 0.95 at <= 1.5 x today's search
THESIS_FPS = 12.0       # Figure 33: 65536 particles, repulsion on
# vertex_order: the option's re-sorts (0 in seeded order), counted in the frame they run in
STAGES = ("constraint", "repulsion_search", "repulsion_integrate", "dispersion", "render",
          "hash_build_and_upload", "atoms_cpu", "vertex_order", "frame_total")


def default_scene(**overrides):
    return load_scene(paths.SCENES / "default.toml", overrides)


def lod_scene(name, quick, steps):
    """A level-of-detail scene, one surface step per frame (the thesis'
    frame rates are per rendered frame); quick: a sixteenth of the count."""
    sc = load_scene(paths.SCENES / name, {"scene.settle_steps": steps, "scene.steps_per_frame": 1,
                                          "scene.quality_every": 0})
    if quick:
        sc = sc.with_overrides({"surface.particle_count": max(1024, sc.surface["particle_count"] // 16)})
    return sc


def search_quality(nb, surf):
    """(recall, density cv, lost fraction, stored fraction) of the current
    state: pass 1 runs on the current positions; a directed pair (j
    receives from i) of the brute-force pairs within h' is found when j is
    stored in the position image (pass 2 splats every particle, a receiver
    must be front-most in its pixel; with K depth-peeled layers, stored in
    any of them)."""
    nb.step()
    st = surf.read(("position",))
    p, ok = st["position"].astype(np.float64), st["status"] != 1
    idx = nb.read_layers()[..., 3].ravel()
    stored = np.zeros(len(p), bool)
    stored[idx[idx >= 0].astype(np.int64)] = True
    h_p = nb.desc["radius"]
    keep = np.nonzero(ok)[0]
    pairs = keep[ref.true_pairs(p[keep], h_p)]
    recall = (stored[pairs[:, 0]].sum() + stored[pairs[:, 1]].sum()) / max(2 * len(pairs), 1)
    return float(recall), density_cv(p[keep], h_p, nb.desc["strength"])[0], float(1 - ok.mean()), \
        float(stored[keep].mean())


def _frames(pipe, reps, warmup=2):
    for _ in range(warmup):
        pipe.frame()
    return summarise(pipe, [pipe.frame()[1] for _ in range(reps)])


def summarise(pipe, recs):
    """Medians per stage over Pipeline run-report records."""
    ms = {k: np.array([r["ms"][k] for r in recs]) for k in STAGES}
    row = {f"{k}_ms": float(np.median(v)) for k, v in ms.items()}
    # dispersion runs every `interval`: its mean per frame, not the median (0)
    row["dispersion_ms"] = float(ms["dispersion"].mean())
    passes = sum(ms[k] for k in STAGES[:-1])
    row["passes_ms"] = float(np.median(passes))
    row["passes_q1_ms"], row["passes_q3_ms"] = np.percentile(passes, [25, 75]).tolist()
    row["readback_ms"] = float(np.median(ms["frame_total"] - passes))
    row["fps"] = 1e3 / row["passes_ms"]
    row["fps_with_readback"] = 1e3 / row["frame_total_ms"]
    if pipe.neighbours is not None:
        s = pipe.neighbours.stats()
        row["dispersion_ms_per_event"] = s["dispersion_ms"] / max(s["dispersion_events"], 1)
        row["splat_point_size_px"] = s["point_size"]
    row["draw_calls_per_frame"] = float(np.mean([r["draw_calls"] for r in recs]))
    row["bytes_uploaded_per_frame"] = float(np.mean([r["bytes_uploaded"] for r in recs]))
    row["passes_per_frame"] = " ".join(f"{k}x{v}" for k, v in recs[-1]["pass_counts"].items())
    return row


def window_reads(positions, matrix, resolution, h_p, status=None):
    """The texel reads of the gather pass per particle, as
    glsl/repulsion_gather.frag counts them (in float64): the pixels of the
    pass-1 image meeting the disc of radius h' pixels_per_unit + 1/256
    around the particle's window position; lost particles read none."""
    px, clip = project_pixels(positions, matrix, resolution)
    w = (clip[:, :2] * 0.5 + 0.5) * resolution
    ppu = 0.5 * resolution * np.linalg.norm(np.asarray(matrix, np.float64).reshape(4, 4).T[0, :3])
    R = h_p * ppu + 1.0 / 256.0
    y0 = np.maximum(np.floor(w[:, 1] - R), 0)
    y1 = np.minimum(np.floor(w[:, 1] + R), resolution - 1)
    reads = np.zeros(len(w))
    for k in range(int(np.floor(2 * R)) + 2):
        y = y0 + k
        row = y <= y1
        dy = np.maximum(0, np.maximum(y - w[:, 1], w[:, 1] - (y + 1)))
        half = np.sqrt(np.maximum(R * R - dy * dy, 0))
        x0 = np.maximum(np.floor(w[:, 0] - half), 0)
        x1 = np.minimum(np.floor(w[:, 0] + half), resolution - 1)
        reads += np.where(row, np.maximum(x1 - x0 + 1, 0), 0)
    if status is not None:
        reads[np.asarray(status) == 1] = 0
    return reads


def receiving_fraction(nb, surf):
    """The fraction of particles (not lost) that received a force in the
    last step: the scatter pass reaches only those front-most in their
    pixel (the rest read sigma = -1), the gather pass every particle with a
    front-most neighbour within h'. From sigma > c W(0, h') (a term added)."""
    st = surf.read(("position", "repulsion"))
    ok = st["status"] != 1
    self_term = nb.desc["strength"] * 15.0 / (np.pi * nb.desc["radius"] ** 6) * nb.desc["radius"] ** 3
    return float((st["sigma"][ok] > self_term * (1 + 1e-5)).mean())


# (label, search, layers, image scale): the faithful scatter pass of 3.6.4
# (K = 1) beside the gather variant, depth-peeled images (K layers) and a
# single image of twice the pixels (x sqrt 2 a side) for the same recall budget
SEARCH_CONFIGS = (("scatter K1", "scatter", 1, 1.0), ("gather K1", "gather", 1, 1.0),
                  ("scatter K2", "scatter", 2, 1.0), ("gather K2", "gather", 2, 1.0),
                  ("gather K4", "gather", 4, 1.0), ("scatter K1 x1.41", "scatter", 1, 2 ** 0.5))
FAITHFUL = "scatter K1"


def search_rows(ctx, counts, reps, steps, log=print, configs=SEARCH_CONFIGS):
    """The faithful scatter pass and its variants side by side at the auto
    sizes (dispersion on), frames interleaved (one of each in turn) so that
    the machine's load falls on all alike; per-pass profile from the
    neighbour search's own fenced timers."""
    rows = []
    for n in counts:
        base = default_scene(**{"surface.particle_count": n, "scene.settle_steps": steps})
        pipes, res = {}, None
        try:
            for label, search, layers, scale in configs:
                ov = {**AUTO_SIZES, "effects.repulsion.enabled": True, "effects.dispersion": True,
                      "effects.repulsion.search": search, "effects.repulsion.layers": layers}
                if scale != 1.0:
                    ov["effects.repulsion.resolution"] = int(round(scale * res))
                pipes[label] = Pipeline(ctx, base.with_overrides(ov))
                if res is None:
                    res = pipes[label].neighbours.resolution     # the rule's, for the scaled image
                pipes[label].settle()
            quality, recs, before = {}, {k: [] for k in pipes}, {}
            for k, pipe in pipes.items():
                q = _quality_row(pipe, pipe.scene)
                q["receiving_fraction"] = receiving_fraction(pipe.neighbours, pipe.surface)
                st = pipe.surface.read(("position",))
                img = pipe.neighbours.read()
                reads = window_reads(st["position"], img["matrix"], pipe.neighbours.resolution,
                                     pipe.neighbours.desc["radius"], st["status"])
                q["gather_reads_per_particle"] = float(reads[st["status"] != 1].mean())
                q["nn_cv"] = pipe.quality(("evenness",))["evenness"]["cv"]
                quality[k] = q
            for _ in range(2):
                for pipe in pipes.values():
                    pipe.frame()
            for k, pipe in pipes.items():
                before[k] = pipe.neighbours.stats()
            for _ in range(reps):
                for k, pipe in pipes.items():
                    recs[k].append(pipe.frame()[1])
            for (label, search, layers, scale), pipe in zip(configs, pipes.values()):
                s1, s0 = pipe.neighbours.stats(), before[label]
                m = max(s1["steps"] - s0["steps"], 1)
                prof = {f"{p}_ms": (s1[f"{p}_ms"] - s0[f"{p}_ms"]) / m
                        for p in ("pass1", "pass2", "integrate")}
                q = quality[label]
                # fragments: pass 1 one per point and layer; pass 2 the rasterised sprites
                # (scatter) or the texel reads (gather: each pixel of the disc in every layer)
                frag1 = n * layers
                frag2 = n * s1["point_size"] ** 2 if search == "scatter" else n * q["gather_reads_per_particle"] * layers
                prof.update(pass1_fragments=frag1, pass2_fragments=frag2,
                            pass1_ns_per_fragment=1e6 * prof["pass1_ms"] / frag1,
                            pass2_ns_per_fragment=1e6 * prof["pass2_ms"] / max(frag2, 1),
                            integrate_ns_per_particle=1e6 * prof["integrate_ms"] / n,
                            search_step_ms=prof["pass1_ms"] + prof["pass2_ms"] + prof["integrate_ms"])
                row = {"particles": n, "config": label, "search": search, "layers": layers, "image_scale": scale,
                       "sizes": "auto", **summarise(pipe, recs[label]), **q, **prof}
                rows.append(row)
                log(f"{n} particles, {label} (image {q['resolution']}): {row['fps']:.2f} fps, search step "
                    f"{row['search_step_ms']:.1f} ms (pass 1 {prof['pass1_ms']:.1f}, pass 2 {prof['pass2_ms']:.1f}, "
                    f"Eq 47 {prof['integrate_ms']:.1f}), recall {q['recall']:.3f}, receiving "
                    f"{q['receiving_fraction']:.3f}, density cv {q['density_cv']:.3f}, nn cv {q['nn_cv']:.3f}",
                    flush=True)
        finally:
            for pipe in pipes.values():
                pipe.release()
    return rows


THESIS_SIZES = {"effects.repulsion.radius": 0.0, "effects.repulsion.strength": 1.0}   # h' = 2 x 0.35
AUTO_SIZES = {"camera.sprite_radius": "auto", "effects.repulsion.radius": "auto",
              "effects.repulsion.resolution": "auto", "effects.repulsion.strength": "auto"}
LOD = (("lod_1.toml", 12.0), ("lod_2.toml", 22.0), ("lod_3.toml", 30.0))   # Figures 33-35


def _quality_row(pipe, sc):
    recall, cv, lost, stored = search_quality(pipe.neighbours, pipe.surface)
    return {"recall": recall, "stored_fraction": stored, "density_cv": cv, "lost_fraction": lost,
            "h_p": pipe.neighbours.desc["radius"], "sprite_radius": pipe.sprite_radius,
            "resolution": pipe.neighbours.resolution}


def run(out, backend=None, quick=False, repeats=None):
    out = C.out_dir(out)
    # 10 frames of 1 step: one dispersion event (every 10 steps) falls inside
    reps = C.repeats_for(quick, repeats, full=10, fast=10)
    counts = (4096, 16384) if quick else (16384, 65536)
    resolutions = (256, 512)
    steps = 20 if quick else 100      # 100 x 0.05 s = 5 s (the thesis: about 10 s to even out, 3.7.4)
    rows = []

    def measure(ctx):
        for n in counts:
            base = default_scene(**{"surface.particle_count": n, "scene.settle_steps": steps})
            with Pipeline(ctx, base) as pipe:        # distribution off: the reference evenness
                pipe.settle()
                st = pipe.surface.read(("position",))
                cv_off, _ = density_cv(st["position"], 2 * base.camera["sprite_radius"], status=st["status"])
                r0 = _frames(pipe, reps)
            rows.append({"particles": n, "sizes": "", "resolution": "", "effects": "constraint", **r0,
                         "density_cv": cv_off, "steps": steps})
            configs = [("thesis", {**THESIS_SIZES, "effects.repulsion.resolution": res}) for res in resolutions]
            configs.append(("auto", AUTO_SIZES))
            for label, sizes in configs:
                sc = base.with_overrides({**sizes, "effects.repulsion.enabled": True,
                                          "effects.dispersion": True})
                with Pipeline(ctx, sc) as pipe:
                    pipe.settle()
                    q = _quality_row(pipe, sc)
                    r = _frames(pipe, reps)
                rows.append({"particles": n, "sizes": label, "effects": "constraint+repulsion+dispersion", **r,
                             **q, "steps": steps})
                print(f"{n} particles, {label} sizes, image {q['resolution']}: {r['fps']:.2f} fps, recall "
                      f"{q['recall']:.3f}, cv {q['density_cv']:.3f}", flush=True)
        # Figures 33-35: the level-of-detail scenes (auto sizes), one step per frame
        for name, thesis_fps in LOD:
            sc = lod_scene(name, quick, steps)
            with Pipeline(ctx, sc) as pipe:
                pipe.settle()
                q = _quality_row(pipe, sc)
                r = _frames(pipe, reps)
            rows.append({"particles": sc.surface["particle_count"], "sizes": name.removesuffix(".toml"),
                         "effects": "constraint+repulsion", **r, **q, "steps": steps, "thesis_fps": thesis_fps})
            print(f"{name}: {r['fps']:.2f} fps (thesis {thesis_fps:g})", flush=True)
        search_counts = counts[:1] if quick else counts
        searched = search_rows(ctx, search_counts, reps, steps)
        # the compute options side by side (bench/compute.py; N-COMPUTE-*): GL 4.3 contexts only
        compute_lines = compute.pipeline_section(
            ctx, out, lambda n, s: default_scene(**{"surface.particle_count": n, "scene.settle_steps": s}),
            compute.counts_for(quick), reps, steps,
            {**AUTO_SIZES, "effects.repulsion.enabled": True, "effects.dispersion": True},
            lambda pipe: _quality_row(pipe, pipe.scene), summarise) if ctx.info()["compute"] else []
        return searched, search_counts, compute_lines

    return C.report(out, backend, "The full pipeline per pass (Figure 16)",
                    f"scenes/default.toml (100 rest atoms, method A, cell 1.5, hash 6067) with "
                    f"[effects.repulsion] (damping 1) and [effects.dispersion] (every 0.5 s, factor 0.5) "
                    f"added: sizes 'thesis' (sprite radius 0.35, h' = 0.7, strength 1, the position "
                    f"image as in the row) or 'auto' (surfpart.sizing: multiples of the "
                    f"particles' even spacing d); the level-of-detail scenes lod_1..3 (Figures 33-35, "
                    f"auto sizes, one step per frame); {steps} steps before the quality readings; "
                    f"{reps} frames timed after 2 warm-up frames (Pipeline run report, passes fenced "
                    f"by glFinish in C); render 512x512",
                    measure, lambda res: _write(rows, *res, counts), lambda res: _plot(rows))


def _write(rows, searched, search_counts, compute_lines, counts):
    keys = ["particles", "sizes", "resolution", "effects", "sprite_radius", "h_p", "constraint_ms",
            "repulsion_search_ms", "repulsion_integrate_ms", "dispersion_ms", "render_ms",
            "hash_build_and_upload_ms", "passes_ms", "fps", "readback_ms", "fps_with_readback", "recall",
            "stored_fraction", "density_cv"]
    L = ["## Milliseconds per pass (median over frames; dispersion: mean per frame)", "",
          markdown_table(rows, keys), "",
          "fps = 1000 / passes_ms, the sum of the passes (and the hash upload, none: static atoms) "
          "as a display would run them; readback_ms is the rest of the Pipeline frame (reading "
          "the 512x512 image back to 8-bit RGB for a PNG), fps_with_readback includes it.", "",
          "recall: directed pairs (j receives from i) of the brute-force pairs within h' whose "
          "receiver j is stored in the position image (pass 1), over all pairs; stored_fraction: "
          "particles front-most in their pixel; density_cv: std / mean of sigma (Eq 45, "
          "surfpart_study.reference.repulsion_density, spiky, all pairs within h') on the positions.", ""]
    lod = [r for r in rows if r["sizes"].startswith("lod_")]
    L += ["## Levels of detail (Figures 33-35)", ""]
    for r in lod:
        L.append(f"- {r['sizes']}: {r['particles']} particles, sprite radius {r['sprite_radius']:.4g}, "
                 f"h' {r['h_p']:.4g}, image {r['resolution']}: {r['fps']:.2f} fps (thesis "
                 f"{r['thesis_fps']:g} fps on a GeForce 6800GT); recall {r['recall']:.3f}")
    L.append("")
    big = [r for r in rows if r["particles"] == max(counts) and r["sizes"] in ("thesis", "auto")]
    L += [f"## Target: full pipeline at {max(counts)} particles >= 24 fps", ""]
    for r in big:
        ok = r["fps"] >= TARGET_FPS
        gpu = {k: r[f"{k}_ms"] for k in ("constraint", "repulsion_search", "repulsion_integrate",
                                         "dispersion", "render")}
        worst = max(gpu, key=gpu.get)
        L.append(f"- {r['particles']} particles, {r['sizes']} sizes, image {r['resolution']}: {r['fps']:.2f} fps "
                 f"({r['passes_ms']:.1f} ms; {r['fps_with_readback']:.2f} fps with the image "
                 f"readback): {'met' if ok else 'missed'} (target "
                 f"{TARGET_FPS:g} fps = {1e3 / TARGET_FPS:.1f} ms; thesis {THESIS_FPS:g} fps). "
                 f"Largest pass: {worst} {gpu[worst]:.1f} ms; " +
                 ", ".join(f"{k} {v:.1f}" for k, v in gpu.items()) + " ms.")
    for r in big:
        if r["fps"] >= TARGET_FPS:
            continue
        parts = sorted(((k, r[f"{k}_ms"]) for k in ("repulsion_search", "render", "constraint",
                                                     "repulsion_integrate", "dispersion")),
                       key=lambda kv: -kv[1])
        px = r.get("splat_point_size_px", 0)
        L.append(f"- Why ({r['particles']}, {r['sizes']} sizes, image {r['resolution']}): " +
                 ", ".join(f"{k} {100 * v / r['passes_ms']:.0f} %" for k, v in parts) +
                 f". Pass 2 draws every particle as a {px}x{px}-pixel point (the disc of h' = "
                 f"{r.get('h_p', 0.7):.3g} at this image resolution) with additive RGBA16F blending (the faithful target, N-SM3-BLEND): "
                 f"{r['particles'] * px * px / 1e6:.1f} M fragments per step "
                 f"({1e6 * r['repulsion_search_ms'] / (r['particles'] * px * px):.1f} ns each, "
                 "passes 1 and 2 together), shaded by llvmpipe on "
                 "the same two CPU cores that run everything else; the render of the sprites adds a "
                 "per-point vertex cost and the fill (bench constraint). Without the render: "
                 f"{1e3 / (r['passes_ms'] - r['render_ms']):.1f} fps.")
    L.append("")
    L += search_report(searched, max(search_counts))
    L += compute_lines
    return {"pipeline.csv": rows, "search.csv": searched}, L


def _plot(rows):
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    lab = [f"{r['particles']}\n{r['sizes'] or 'off'}\n{r['resolution']}" for r in rows]
    bottom = np.zeros(len(rows))
    for k in ("constraint", "repulsion_search", "repulsion_integrate", "dispersion", "render",
              "hash_build_and_upload"):
        v = np.array([r[f"{k}_ms"] for r in rows])
        ax.bar(lab, v, bottom=bottom, label=k)
        bottom += v
    ax.axhline(1e3 / TARGET_FPS, color="k", ls="--", label=f"target {TARGET_FPS:g} fps")
    ax.set_ylabel("ms per frame")
    ax.set_xlabel("particles / position image (off: distribution off)")
    ax.legend(fontsize=7)
    return [(fig, "pipeline.png", 100)]


def search_report(rows, big):
    """The report's section on the faithful scatter pass and its variants
    side by side, with the per-pass profile and the targets in words."""
    keys = ["particles", "config", "resolution", "h_p", "pass1_ms", "pass2_ms", "integrate_ms", "search_step_ms",
            "pass2_fragments", "pass2_ns_per_fragment", "constraint_ms", "render_ms", "passes_ms", "fps",
            "recall", "stored_fraction", "receiving_fraction", "density_cv", "nn_cv"]
    L = ["## The faithful scatter pass and its variants side by side (auto sizes, dispersion on)", "",
         markdown_table(rows, keys), "",
         "config: pass 2 `scatter` (3.6.4's blended sprites, the faithful path) or `gather` (each particle "
         "sums its neighbours in the pass-1 image itself, Eq 47 in the same pass: DEVIATIONS "
         "N-NEIGH-GATHER); K: depth-peeled pass-1 layers (N-NEIGH-PEEL); x1.41: one image of twice the "
         "pixels. Frames of all configurations interleaved (one of each in turn). pass1/pass2/integrate_ms: "
         "the neighbour search's own timers (glFinish-fenced) per step; pass 1 runs once per layer; pass 2 "
         "is the blended sprites (scatter) or the gather pass with Eq 47 in it (gather: integrate_ms 0); "
         "pass2_fragments: rasterised sprite fragments (count x sprite side^2, before the disc's discard) or "
         "the gather pass's texel reads (the pixels meeting each disc in every layer, "
         "surfpart_study.bench.pipeline.window_reads); recall: directed pairs within h' with the receiver "
         "stored in a layer (the gather pass: the contributor; the same fraction); stored_fraction: "
         "particles stored in a layer; receiving_fraction: particles that received a force in the step; "
         "density_cv (Eq 45, float64) and nn_cv (nearest-neighbour distances) after the settle steps.", ""]
    for n in sorted({r["particles"] for r in rows}):
        by = {r["config"]: r for r in rows if r["particles"] == n}
        if FAITHFUL not in by:
            continue
        f = by[FAITHFUL]
        L.append(f"- {n} particles, against the faithful {FAITHFUL} ({f['search_step_ms']:.1f} ms per search "
                 f"step, {f['fps']:.2f} fps, recall {f['recall']:.3f}, density cv {f['density_cv']:.3f}, nn cv "
                 f"{f['nn_cv']:.3f}): " + "; ".join(
                     f"{k} x{r['search_step_ms'] / f['search_step_ms']:.2f} time, {r['fps']:.2f} fps, recall "
                     f"{r['recall']:.3f}, receiving {r['receiving_fraction']:.3f}, density cv {r['density_cv']:.3f}, "
                     f"nn cv {r['nn_cv']:.3f}" for k, r in by.items() if k != FAITHFUL) + ".")
        if n != big:
            continue
        best = max(by.values(), key=lambda r: r["fps"])
        L.append(f"- Target at {n}: full pipeline >= {TARGET_FPS:g} fps on the best path: {best['config']} "
                 f"{best['fps']:.2f} fps, {'met' if best['fps'] >= TARGET_FPS else 'missed'}; the faithful path "
                 f"{f['fps']:.2f} fps (thesis {THESIS_FPS:g} fps, Figure 33).")
        ok = [r for r in by.values() if r["recall"] >= RECALL_TARGET and
              r["search_step_ms"] <= RECALL_COST * f["search_step_ms"]]
        top = max(by.values(), key=lambda r: r["recall"])
        L.append(f"- Target at {n}: recall >= {RECALL_TARGET:g} at <= {RECALL_COST:g} x the faithful search "
                 f"step: {'met by ' + ', '.join(r['config'] for r in ok) if ok else 'missed'} (highest recall "
                 f"{top['recall']:.3f}, {top['config']}, x{top['search_step_ms'] / f['search_step_ms']:.2f} time).")
        for r in by.values():
            parts = {"constraint": r["constraint_ms"], "pass 1": r["pass1_ms"], "pass 2": r["pass2_ms"],
                     "Eq 47": r["integrate_ms"], "dispersion": r["dispersion_ms"], "render": r["render_ms"]}
            tot = max(r["passes_ms"], 1e-9)
            L.append(f"  - where the time goes ({r['config']}): " +
                     ", ".join(f"{k} {v:.1f} ms ({100 * v / tot:.0f} %)" for k, v in parts.items()) +
                     f"; pass 1 {r['pass1_ns_per_fragment']:.0f} ns per point, pass 2 "
                     f"{r['pass2_ns_per_fragment']:.2f} ns per "
                     f"{'fragment' if r['search'] == 'scatter' else 'texel read'}.")
    L.append("")
    return L
