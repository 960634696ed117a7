"""`bench accuracy`: what accuracy costs in time. Error against
milliseconds per frame over the knobs of the method:

  particle count        4096 .. 262144 (sprite radius scaled so that
                        count x radius^2 stays, the LOD rule of Figures 33-35)
  position image        128 .. 1024 pixels for the repulsion search (3.6.4)
  hash                  method A at cells 0.75 .. 6 (Table 2's hash sizes),
                        A with culling, B
  state textures        RGBA32F vs RGBA16F
  collision filter      on vs off (off: the thesis' lookup, colliding atoms
                        counted), at hash 689 and 6067
  hash function         Eq 53 in float (the thesis') vs the uint32 option
                        (DEVIATIONS N-HASH-UINT), methods A and B; plus the
                        constraint pass and the hash build timed round-robin
  approximation         the exact method B against the AMA and its lens
                        kernel (3.8, bench approx's points)
  accumulation          pass 2's blend target RGBA16F (the Shader Model 3.0
                        setting) vs RGBA32F; plus the plane against the
                        float64 brute force and the search timed round-robin
                        (bench/variants.py)
  variant               the thesis as printed vs the corrected default,
                        repulsion and dispersion on; the full run adds each
                        correction reverted alone (bench/variants.py)
  steps per frame       1, 2, 4 } atoms translating at SPEED units/s, each
  time step             0.025, 0.05, 0.1 } frame covering steps x dt seconds:
                        the atoms move and the hash is sent once per frame
                        (as Pipeline.frame does), then the steps; the
                        particles are compared with the atoms at the time
                        their steps integrated to (t + steps x dt)

A frame is the thesis' frame (hash build + upload, the steps, a 512x512
render); the errors are float64 measures on readbacks (surfpart_study.measures):
surface residual |F - T| / T (mean, p99), coverage of the surface F = T by
discs of the sprite radius, density evenness (cv of sigma, Eq 45) and, with
repulsion, the recall of the image-space search.

The peer at equal accuracy: marching cubes (scikit-image) on a grid where F
(Eq 43, float64) is evaluated with NumPy, at the grid spacing whose mesh
vertices reach the particles' mean residual; its time (grid + marching
cubes, CPU) against one constraint step of 65536 particles.

The summary figure (accuracy_summary.png, bench/pareto.py) puts every row's
errors against its frame time with the Pareto front marked and labelled.
"""
import math
import re
import time

import numpy as np
from scipy.spatial import cKDTree

from surfpart_study import plots
from surfpart_study.reference import hash as hr
from surfpart_study import measures
from surfpart_study import reference as ref
from . import common as C
from .pipeline import search_quality
from .common import markdown_table, write_csv
from . import approx as AP
from . import pareto
from . import variants as V
from surfpart import spatial_hash as hg
from skimage.measure import marching_cubes
from surfpart.neighbours import Neighbours

BASE = dict(count=65536, method="A", hash_size=6067, cell=1.5, fmt="rgba32f", filter=True,
            dt=0.05, k=1, res=None, sprite=C.SPRITE, reseed=False, hash_function="float", shift=0.0,
            acc="fp16")
SETTLE_TIME = 7.5            # seconds of settling (150 steps at dt 0.05, the default scene)
SPEED = 4.0                  # units per second, the moving-atom knobs
MOVE_TIME = 2.0              # seconds of motion before the errors are read
TABLE2 = {0.75: 39019, 1.0: 16061, 1.5: 6067, 2.0: 4049, 3.0: 1523, 6.0: 631}
MC_TARGET_RATIO = 10.0
# method, cell, hash size, distance of the atoms from the origin (added to each coordinate):
# far from the origin the float Eq 53 leaves its exact range (csrc/hash.c's contract)
HASH_FUNCTION_CASES = (("A", 1.5, 6067, 0.0), ("B", 6.0, 2029, 0.0), ("A", 1.5, 6067, 2000.0),
                       ("A", 1.5, 6067, 20000.0), ("A", 1.5, 6067, 1e6))


def hash_function_cases(quick):
    return [c for c in HASH_FUNCTION_CASES if not (quick and c[3] in (2000.0, 20000.0))]


def _label(c):
    return c["label"]


class Runner:
    def __init__(self, ctx, x, quick, reps):
        self.ctx, self.x, self.quick, self.reps = ctx, x, quick, reps
        self.samples = measures.surface_samples(x.astype(np.float64), n=4000 if quick else 20000,
                                                seed=0)
        self.cache = {}

    # ---------------------------------------------------------- timing
    def _time(self, parts, budget_ms=6000.0, weights=None):
        """Fenced parts; as many repeats as fit the budget (3 .. reps).
        weights: {part: share of a frame} for parts that run less often than
        once a frame (dispersion)."""
        weights = weights or {}
        for f in parts.values():
            f()
        self.ctx.finish()
        t0 = time.perf_counter()
        for f in parts.values():
            f()
        self.ctx.finish()
        first = (time.perf_counter() - t0) * 1e3
        reps = int(np.clip(budget_ms / max(first, 1e-3), 3, self.reps))
        t = C.time_frame(self.ctx, parts, reps, warmup=0, whole=False)
        row = {f"{k}_ms": v.median * weights.get(k, 1.0) for k, v in t.items() if k != "sum"}
        # the sum of the parts' medians: steadier than the median of the sums on a shared machine
        frame = sum(row.values())
        row.update(frame_ms=frame, frame_q1_ms=t["sum"].q1, frame_q3_ms=t["sum"].q3,
                   fps=1e3 / frame, repeats=reps)
        return row

    def _errors(self, surf, atoms, sprite, shift=None):
        st = surf.read(("position",))
        p = st["position"].astype(np.float64)
        ok = st["status"] != 1
        r = measures.surface_residual(p, atoms)
        s = self.samples if shift is None else self.samples + shift
        d, _ = cKDTree(p[ok]).query(s, k=1)
        return {"residual_mean": r["mean"], "residual_p99": r["p99"], "lost_frac": r["lost_frac"],
                "frac_below_1e-3": r["frac_below"], "coverage": float(np.mean(d <= sprite)),
                "density_cv": measures.density_cv(p[ok], 2 * sprite)[0]}

    def _surface(self, c, atoms, steps):
        return C.settled(self.ctx, atoms, c["count"], c["method"], c["hash_size"], c["cell"],
                         steps=steps, fmt=c["fmt"], collision_filter=c["filter"], dt=c["dt"],
                         reseed_lost=c["reseed"], hash_function=c["hash_function"])

    # ---------------------------------------------------------- static atoms
    def static(self, knob, label, **cfg):
        c = {**BASE, **cfg}
        key = ("static",) + tuple(sorted((k, v) for k, v in c.items()))
        if key not in self.cache:
            self.cache[key] = self._static(c)
        return {"knob": knob, "label": label, **self.cache[key]}

    def _static(self, c):
        x, ctx = self.x, self.ctx
        if c["shift"]:
            x = (x.astype(np.float64) + c["shift"]).astype(np.float32)
        settle = round((1.0 if self.quick else SETTLE_TIME) / c["dt"])
        surf, h = self._surface(c, x, 0 if c["res"] else settle)
        nb, extra = None, {}
        if c["res"]:
            # constraint-only settling, then repulsion steps at this image size
            settle_steps, steps = V.distribution_steps(self.quick)
            surf.step(settle_steps)
            nb = Neighbours(surf, resolution=c["res"], radius=2 * c["sprite"], accumulate=c["acc"])
            nb.set_bounds_from_atoms(x, margin=C.RADIUS + 1.0)
            for _ in range(steps):
                nb.step()
                surf.step(1)
            recall, _, _, stored = search_quality(nb, surf)
            extra = {"recall": recall, "stored_fraction": stored,
                     "splat_point_size_px": nb.stats()["point_size"]}
        err = self._errors(surf, x, c["sprite"], shift=c["shift"] or None)
        err.update({k: h.stats[k] for k in ("nonempty_buckets", "avg_elts_nonempty_hash")})
        cam = C.camera_for(x, sprite_radius=c["sprite"])
        parts = {"build": lambda: h.build(x), "upload": lambda: surf.set_hash(h)}
        if nb is not None:
            parts["search"] = nb.step
        parts["constraint"] = lambda: surf.step(c["k"])
        parts["render"] = lambda: surf.render_texture(cam, 512, 512)
        row = {**{k: v for k, v in c.items()}, **err, **extra, **self._time(parts)}
        for o in (nb, surf, h):
            if o is not None:
                o.release()
        return row

    # ---------------------------------------------------------- moving atoms
    def moving(self, knob, label, **cfg):
        c = {**BASE, **cfg}
        key = ("moving",) + tuple(sorted((k, v) for k, v in c.items()))
        if key not in self.cache:
            self.cache[key] = self._moving(c)
        return {"knob": knob, "label": label, **self.cache[key]}

    def _moving(self, c):
        x0, ctx = self.x, self.ctx
        k, dt = c["k"], c["dt"]
        v = np.array([SPEED, 0.0, 0.0], np.float32)
        vel = np.broadcast_to(v, x0.shape).copy()
        cam = C.camera_for(x0, sprite_radius=c["sprite"])
        # convergence from a fresh seed: 20 frames with the atoms at rest
        surf, h = self._surface(c, x0, 20 * k)
        conv = measures.surface_residual(surf.positions(), x0)["mean"]
        surf.release()
        h.release()
        surf, h = self._surface(c, x0, round((1.0 if self.quick else SETTLE_TIME) / dt))
        state = {"t": 0.0, "x": x0}

        def frame(advance=True):
            if advance:
                state["t"] += k * dt
                state["x"] = (x0 + v * np.float32(state["t"])).astype(np.float32)
            h.build(state["x"], vel)
            surf.set_hash(h)
            surf.step(k)
        frames = max(int(round((0.5 if self.quick else MOVE_TIME) / (k * dt))), 3)
        errs, lag = [], []
        for i in range(frames):
            frame()
            if i >= frames - 3:
                lag.append(measures.surface_residual(surf.positions(), state["x"])["mean"])
                # the steps integrate from t to t + k dt with the atoms' velocities (P_env,
                # Eq 37): the particles stand for the atoms at t + k dt
                te = np.float32(state["t"] + k * dt)
                errs.append(self._errors(surf, (x0 + v * te).astype(np.float32), c["sprite"],
                                         shift=v * te))
        err = {key: float(np.mean([e[key] for e in errs])) for key in errs[0]}
        xa = state["x"]
        parts = {"build": lambda: h.build(xa, vel), "upload": lambda: surf.set_hash(h),
                 "constraint": lambda: surf.step(k),
                 "render": lambda: surf.render_texture(cam, 512, 512)}
        row = {**c, **err, "residual_mean_vs_frame_atoms": float(np.mean(lag)),
               "residual_mean_after_20_frames_at_rest": conv,
               "speed": SPEED, "seconds_per_frame": k * dt, **self._time(parts)}
        row["ms_per_simulated_second"] = row["frame_ms"] / (k * dt)
        surf.release()
        h.release()
        return row


# ---------------------------------------------------------------- marching cubes

def field_grid(atoms, lo, spacing, shape, h=C.RADIUS):
    """F of Eq 43 (poly6, c = 1 / W(0, h), float64) on the grid lo + spacing
    * index, summed atom by atom over the grid points within h of it."""
    K = ref.get_kernel("poly6")
    c = ref.default_c(h, "poly6")
    F = np.zeros(shape)
    ax = [lo[i] + spacing * np.arange(shape[i]) for i in range(3)]
    for a in np.asarray(atoms, np.float64):
        sl = []
        for i in range(3):
            i0 = max(int(math.floor((a[i] - h - lo[i]) / spacing)), 0)
            i1 = min(int(math.ceil((a[i] + h - lo[i]) / spacing)) + 1, shape[i])
            sl.append(slice(i0, i1))
        dx, dy, dz = (ax[i][sl[i]] - a[i] for i in range(3))
        r = np.sqrt(dx[:, None, None] ** 2 + dy[None, :, None] ** 2 + dz[None, None, :] ** 2)
        F[tuple(sl)] += c * np.where(r < h, K.W(np.minimum(r, h), h), 0.0)
    return F


def marching_cubes_run(atoms, spacing, T=0.05, h=C.RADIUS):
    """(seconds for grid + marching cubes, vertices) at one spacing."""
    a = np.asarray(atoms, np.float64)
    t0 = time.perf_counter()
    lo = a.min(0) - h - spacing
    shape = tuple(int(v) for v in np.ceil((a.max(0) + h + spacing - lo) / spacing) + 1)
    F = field_grid(a, lo, spacing, shape, h)
    verts, faces, _, _ = marching_cubes(F, T, spacing=(spacing,) * 3)
    sec = time.perf_counter() - t0
    return sec, verts + lo, faces, int(np.prod(shape))


def mc_sweep(atoms, spacings, target, repeats):
    rows = []
    for s in spacings:
        times, verts = [], None
        for _ in range(repeats):
            sec, verts, faces, npts = marching_cubes_run(atoms, s)
            times.append(sec * 1e3)
        err = ref.residual(verts, atoms)
        rows.append({"spacing": s, "grid_points": npts, "vertices": len(verts),
                     "triangles": len(faces), "mc_ms": float(np.median(times)),
                     "vertex_residual_mean": float(err.mean()),
                     "vertex_residual_p99": float(np.percentile(err, 99))})
        print(f"marching cubes spacing {s}: {rows[-1]['mc_ms']:.0f} ms, residual "
              f"{rows[-1]['vertex_residual_mean']:.4f}", flush=True)
        if rows[-1]["vertex_residual_mean"] <= target:
            break
    return rows


def _interp_equal(rows, target):
    """Spacing and ms where the vertex residual equals target: log-log
    interpolation between the two spacings that bracket it, or, when none
    reached it, extrapolation of log-log fits over the finest three."""
    for a, b in zip(rows, rows[1:]):
        if b["vertex_residual_mean"] <= target < a["vertex_residual_mean"]:
            la, lb = math.log(a["vertex_residual_mean"]), math.log(b["vertex_residual_mean"])
            f = (math.log(target) - la) / (lb - la)
            lerp = lambda u, v: math.exp(math.log(u) + f * (math.log(v) - math.log(u)))
            return {"spacing": lerp(a["spacing"], b["spacing"]), "mc_ms": lerp(a["mc_ms"], b["mc_ms"]),
                    "grid_points": lerp(a["grid_points"], b["grid_points"]), "extrapolated": False}
    if rows and rows[0]["vertex_residual_mean"] <= target:
        return {**{k: rows[0][k] for k in ("spacing", "mc_ms", "grid_points")}, "extrapolated": False}
    if len(rows) < 2:
        return None
    tail = rows[-3:]
    ls = np.log([r["spacing"] for r in tail])
    e_fit = np.polyfit(ls, np.log([r["vertex_residual_mean"] for r in tail]), 1)
    t_fit = np.polyfit(ls, np.log([r["mc_ms"] for r in tail]), 1)
    g_fit = np.polyfit(ls, np.log([r["grid_points"] for r in tail]), 1)
    sp = (math.log(target) - e_fit[1]) / e_fit[0]
    return {"spacing": math.exp(sp), "mc_ms": math.exp(np.polyval(t_fit, sp)),
            "grid_points": math.exp(np.polyval(g_fit, sp)), "extrapolated": True,
            "error_order": float(e_fit[0]), "time_order": float(t_fit[0])}


# ---------------------------------------------------------------- the report

def _knobs(R, quick):
    rows = []
    counts = (4096, 16384) if quick else (4096, 16384, 65536, 262144)
    base_n = 4096 if quick else 65536
    for n in counts:
        rows.append(R.static("particle count", f"{n}", count=n,
                             sprite=round(C.SPRITE * math.sqrt(65536 / n), 4)))
    small = {"count": base_n, "sprite": round(C.SPRITE * math.sqrt(65536 / base_n), 4)}
    # a quarter of the particles at the default sprite (h' = 0.7, as bench pipeline's 16384
    # rows): pass 2 costs particles x point size^2, which 65536 at 1024 pixels cannot afford
    for res in ((128, 256) if quick else (128, 256, 512, 1024)):
        rows.append(R.static("position image", f"{res}", res=res, count=base_n // 4,
                             sprite=C.SPRITE))
    # pass 2's blend target, the faithful RGBA16F against RGBA32F
    for acc in V.ACCUMULATE:
        rows.append(R.static("accumulation", acc, res=512, count=base_n // 4, sprite=C.SPRITE, acc=acc))
    hashes = [("A", 1.5), ("A", 3.0)] if quick else [("A", c) for c in sorted(TABLE2)]
    for m, cell in hashes:
        rows.append(R.static("hash", f"A {cell:g}/{TABLE2[cell]}", method=m, cell=cell,
                             hash_size=TABLE2[cell], **small))
    rows.append(R.static("hash", "A_culled 1.5/6067", method="A_culled", **small))
    rows.append(R.static("hash", "B 6/2029", method="B", cell=6.0, hash_size=2029, **small))
    for rs in (False, True):
        rows.append(R.static("re-seeding", "on" if rs else "off", reseed=rs, **small))
    for fmt in ("rgba32f", "rgba16f"):
        rows.append(R.static("state format", fmt, fmt=fmt, **small))
    for hs in ((689,) if quick else (689, 6067)):
        for f in (True, False):
            rows.append(R.static("collision filter", f"{'on' if f else 'off'} {hs}", filter=f,
                                 hash_size=hs, **small))
    for m, cell, hs, shift in hash_function_cases(quick):
        for fn in ("float", "uint32"):
            rows.append(R.static("hash function", f"{fn} {m}" + (f" +{shift:g}" if shift else ""),
                                 method=m, cell=cell, hash_size=hs, hash_function=fn, shift=shift,
                                 **small))
    for k in ((1, 2) if quick else (1, 2, 4)):
        rows.append(R.moving("steps per frame", f"{k}", k=k, **small))
    for dt in ((0.05, 0.1) if quick else (0.025, 0.05, 0.1)):
        rows.append(R.moving("time step", f"{dt:g}", dt=dt, **small))
    return rows


def hash_function_timing(ctx, x, count, reps, quick):
    """Float against uint32 Eq 53, side by side: the constraint pass (several
    steps per sample) and the CPU hash build, each configuration timed
    round-robin (C.time_interleaved) so that the ratios hold on a loaded
    machine. The settled states differ only in the order the atoms are
    summed in, so the passes do the same work but for the hash arithmetic."""
    steps = 2 if quick else 5
    objs, fns, stats = [], {}, {}
    fn_names = ("float", "uint32")
    for case in hash_function_cases(quick):
        m, cell, hs, shift = case
        xs = (x.astype(np.float64) + shift).astype(np.float32)
        for fn in fn_names:
            s, h = C.settled(ctx, xs, count, m, hs, cell, steps=10 if quick else 40, hash_function=fn)
            objs += [s, h]
            stats[(case, fn)] = h.stats
            fns[(case, fn, "constraint")] = lambda s=s: s.step(steps)
            fns[(case, fn, "build")] = lambda h=h, xs=xs: h.build(xs)
    t = C.time_interleaved(ctx, fns, reps, warmup=1)
    rows = []
    for case in hash_function_cases(quick):
        m, cell, hs, shift = case
        xs = (x.astype(np.float64) + shift).astype(np.float32)
        lo = hr.cells_exact(xs - np.float32(C.RADIUS), cell, 0.0)
        hi = hr.cells_exact(xs + np.float32(C.RADIUS), cell, 0.0)
        margin = max(hr.exact_range_margin(lo, hs).max(), hr.exact_range_margin(hi, hs).max())
        r = {"method": m, "cell": cell, "hash_size": hs, "shift": shift, "count": count,
             "float_contract": "inside" if margin <= hg.FLOAT_EXACT_INT else "beyond",
             "steps_per_sample": steps, "repeats": reps}
        for fn in fn_names:
            c, b = t[(case, fn, "constraint")], t[(case, fn, "build")]
            r.update({f"{fn}_step_ms": c.median / steps, f"{fn}_step_q1_ms": c.q1 / steps,
                      f"{fn}_step_q3_ms": c.q3 / steps, f"{fn}_build_ms": b.median,
                      f"{fn}_nonempty_buckets": stats[(case, fn)]["nonempty_buckets"],
                      f"{fn}_elts_per_bucket": stats[(case, fn)]["avg_elts_nonempty_hash"]})
        r["step_ratio_uint32_over_float"] = r["uint32_step_ms"] / r["float_step_ms"]
        r["build_ratio_uint32_over_float"] = r["uint32_build_ms"] / r["float_build_ms"]
        rows.append(r)
    for o in objs:
        o.release()
    return rows


ERRORS = [("residual_mean", "mean |F-T|/T", True), ("residual_p99", "p99 |F-T|/T", True),
          ("uncovered", "1 - coverage", True), ("density_cv", "density cv", False)]


def plot_name(knob):
    """The file-name part of a knob's plot: "approximation (3.8)" ->
    "approximation_3_8"."""
    return re.sub(r"[^\w-]+", "_", knob).strip("_")


def _plots(out, rows):
    plt = C.plt()
    for knob in dict.fromkeys(r["knob"] for r in rows):
        rr = [r for r in rows if r["knob"] == knob]
        errs = ERRORS + ([("miss", "1 - recall", True)] if "recall" in rr[0] else [])
        fig, axs = plt.subplots(1, len(errs), figsize=(3.3 * len(errs), 3.2))
        for ax, (key, name, log) in zip(axs, errs):
            xs = [r["frame_ms"] for r in rr]
            ys = [r[key] for r in rr]
            ax.plot(xs, ys, "o")
            for j, (xv, yv, r) in enumerate(zip(xs, ys, rr)):
                ax.annotate(r["label"], (xv, yv), fontsize=7, xytext=(3, 3 + 7 * (j % 2)),
                            textcoords="offset points")
            if log and all(y > 0 for y in ys) and max(ys) > 10 * min(ys):
                ax.set_yscale("log")
            ax.set_xlabel("ms per frame")
            ax.set_title(name, fontsize=9)
        fig.suptitle(f"{knob}: error against time", fontsize=10)
        plots.save(fig, out / f"accuracy_{plot_name(knob)}.png", dpi=100)


def run(out, backend=None, quick=False, repeats=None):
    out = C.out_dir(out)
    reps = C.repeats_for(quick, repeats, full=9, fast=3)
    x = C.rest_atoms()
    with C.open_context(backend) as ctx:
        R = Runner(ctx, x, quick, reps)
        rows = _knobs(R, quick)
        base_n = 4096 if quick else 65536
        sprite = round(C.SPRITE * math.sqrt(65536 / base_n), 4)
        # approximations (bench approx's accuracy points) on the same measures
        rows += AP.accuracy_points(ctx, quick, reps, count=base_n, errors=R._errors, sprite=sprite)
        hf = hash_function_timing(ctx, x, base_n, reps, quick)
        # the thesis-literal mode beside the corrected one, and the fp16 plane
        rows += V.variant_rows(R, quick, base_n // 4)
        acc_plane = V.accumulation_plane(ctx)
        acc_time = V.accumulation_timing(ctx, base_n // 4, reps)
        L = C.header(ctx, "Accuracy against time",
                     f"100 rest atoms (seed 0); base: {'4096' if quick else '65536'} particles, "
                     "method A, cell 1.5, hash 6067, RGBA32F, collision filter on, dt 0.05, 1 step "
                     f"per frame, distribution off, sprite radius {C.SPRITE} at 65536 "
                     "(count x radius^2 kept); each row changes one knob; frame = hash build + "
                     "upload + steps + render 512x512, parts fenced, frame_ms = sum of the parts' medians "
                     f"over 3-{reps} repeats (as many as fit 6 s)")
    for r in rows:
        r["uncovered"] = 1.0 - r["coverage"]
        if "recall" in r:
            r["miss"] = 1.0 - r["recall"]
    base = next(r for r in rows if r["knob"] == "state format" and r["label"] == "rgba32f")

    # -- marching cubes at the particles' error (default particles, and with re-seeding)
    reseeded = next(r for r in rows if r["knob"] == "re-seeding" and r["label"] == "on")
    spacings = (1.0, 0.5) if quick else (1.0, 0.7, 0.5, 0.35, 0.3, 0.25, 0.2, 0.15, 0.125, 0.1)
    mc = mc_sweep(x, spacings, min(base["residual_mean"], reseeded["residual_mean"]),
                  1 if quick else 3)
    write_csv(out / "accuracy.csv", rows)
    write_csv(out / "marching_cubes.csv", mc)
    write_csv(out / "hash_function.csv", hf)
    write_csv(out / "accumulation_plane.csv", acc_plane)
    write_csv(out / "accumulation_timing.csv", [acc_time])
    front = pareto.front_table(rows)
    write_csv(out / "pareto_front.csv", front)

    keys = ["label", "frame_ms", "build_ms", "upload_ms", "constraint_ms", "render_ms",
            "residual_mean", "residual_p99", "frac_below_1e-3", "lost_frac", "coverage",
            "density_cv"]
    L += ["## Error against time, one knob at a time", "",
          "Errors (float64, on readbacks after the settling): residual |F - T| / T over the "
          "particles not lost (measures.surface_residual: mean, p99, fraction below 1e-3); "
          "coverage: fraction of 20000 surface samples (measures.surface_samples, computed once) "
          "within the sprite radius of a particle, as measures.coverage computes it; density_cv: "
          "std / mean of sigma (Eq 45, h' = 2 x sprite radius, all pairs); recall: see bench "
          "pipeline. Position-image rows: a quarter of the base particles at sprite radius "
          f"{C.SPRITE} (h' = {2 * C.SPRITE:g}), {20 if quick else 60} constraint steps, then "
          f"{10 if quick else 100} steps of repulsion (passes 1-2, Eq 47) and constraint, no "
          "dispersion.", ""]
    for knob in dict.fromkeys(r["knob"] for r in rows):
        rr = [r for r in rows if r["knob"] == knob]
        k = list(keys)
        if knob in ("position image", "accumulation"):
            k[1:1] = ["count", "search_ms"]
            k += ["recall", "stored_fraction", "splat_point_size_px"]
        if knob == "variant":
            k[1:1] = ["count", "search_ms", "dispersion_ms"]
            k += ["recall", "overrides"]
        if knob == "hash function":
            k += ["nonempty_buckets", "avg_elts_nonempty_hash"]
        if knob in ("steps per frame", "time step"):
            k += ["ms_per_simulated_second", "residual_mean_vs_frame_atoms",
                  "residual_mean_after_20_frames_at_rest"]
        L += [f"### {knob}", "", markdown_table(rr, k), ""]
        if knob in ("steps per frame", "time step"):
            L += [f"Atoms translating at {SPEED:g} units/s (after {SETTLE_TIME:g} s of settling at "
                  f"rest, {MOVE_TIME:g} s of motion): per frame the atoms move by steps x dt x "
                  "speed and the hash is rebuilt and sent (Pipeline.frame's order), then the "
                  "steps run on that hash; the errors (mean over the last 3 frames) compare the "
                  "particles with the atoms at the time the steps integrated to (t + steps x dt: "
                  "Euler with P_env = the atoms' velocity carries them there); "
                  "residual_mean_vs_frame_atoms compares them with the atoms the frame's hash "
                  "holds (time t, what the frame shows the fluid at). With more than one step "
                  "per hash the later steps read stale atoms: P_env carries the particles ahead "
                  "while the feedback pulls them back to the old surface. "
                  "ms_per_simulated_second = frame_ms / (steps x dt); "
                  "residual_mean_after_20_frames_at_rest: from a fresh seed, static atoms.", ""]
        if knob == "hash function":
            L += _hash_function_text(rr, hf)
        if knob == "accumulation":
            L += _accumulation_text(acc_plane, acc_time)
        if knob == "variant":
            L += _variant_text(rr)
        if knob == "approximation (3.8)":
            L += ["Method B at cell 6, hash 2029 (3.8 needs each atom in one cell): the exact "
                  "walk against the Adaptive Monopole Approximation (3.8.4) with the thesis' "
                  "kernel and with the lens kernel, each settled from the seeds by itself "
                  "(surfpart_study.bench.approx.accuracy_points); the frame builds the cell records "
                  "too. `bench approx` has the per-density errors and lookup counts.", ""]
        L += _finding(knob, rr)

    L += ["## Marching cubes at the particles' surface error", "",
          "Marching cubes (skimage.measure.marching_cubes) on F (Eq 43) evaluated with NumPy in "
          "float64 on a grid over the atoms' box grown by h (atom by atom over the grid points "
          "within h; equal to surfpart_study.reference.field to 1e-12, tested); error = mean |F - T| / T "
          "at the mesh vertices, evaluated exactly (surfpart_study.reference.residual); time = grid "
          "evaluation + marching cubes (time.perf_counter, CPU, one thread, median of the "
          "repeats). The particle side: one constraint step (the base rows' constraint_ms, "
          "fenced), since the particles keep the surface from frame to frame (temporal "
          "coherence, thesis 1.3) and one step per frame holds it.", "",
          markdown_table(mc), ""]
    for name, prow in (("default particles (re-seeding off, as scenes/default.toml)", base),
                       ("particles with re-seeding of lost and trapped particles", reseeded)):
        target, step_ms = prow["residual_mean"], prow["constraint_ms"]
        eq = _interp_equal(mc, target)
        L += [f"### {name}", "",
              f"{prow['count']} particles: mean residual {target:.4g} after settling (p99 "
              f"{prow['residual_p99']:.3g}; {100 * (1 - prow['frac_below_1e-3']):.1f} % of the "
              "particles above 1e-3" + (": trapped in pockets where F stays above T, far from "
                                         "F = T; the mean is theirs" if not prow["reseed"] else "")
              + f"); one constraint step {step_ms:.2f} ms.", ""]
        if eq is None:
            L += ["No marching-cubes estimate (too few spacings).", ""]
            continue
        ratio = eq["mc_ms"] / step_ms
        if eq["extrapolated"]:
            how = (f"extrapolated from the finest three spacings (error ~ spacing^"
                   f"{eq['error_order']:.2f}, time ~ spacing^{eq['time_order']:.2f}): a grid of "
                   f"{eq['grid_points']:.3g} points, beyond this machine's memory"
                   if eq["grid_points"] > 2e9 else
                   f"extrapolated from the finest three spacings (error ~ spacing^"
                   f"{eq['error_order']:.2f}, time ~ spacing^{eq['time_order']:.2f})")
        else:
            how = "interpolated (log-log) between the two spacings that bracket it"
        L += [f"Equal surface error at spacing {eq['spacing']:.3g}: {eq['mc_ms']:.4g} ms per "
              f"surface ({how}). Marching cubes / particle step = {ratio:.3g}x; against the "
              f"particles' whole frame ({prow['frame_ms']:.1f} ms: hash build, upload, step, "
              f"512x512 render; the mesh is not even rendered) {eq['mc_ms'] / prow['frame_ms']:.3g}x.",
              "",
              f"Target (particles >= {MC_TARGET_RATIO:g}x faster at equal surface error, "
              f"{prow['count']} particles): {'met' if ratio >= MC_TARGET_RATIO else 'missed'} "
              f"({ratio:.3g}x).", ""]
    if base["count"] != 65536:
        L.append("(--quick: fewer particles; the target is stated for 65536.)\n")
    L += ["## Summary: error against time, every configuration and both variants", "",
          "Every row of the tables above (each knob, both variants) as a point of frame time "
          "against each error measure; the black step line is the Pareto front: no configuration "
          "is both faster and more accurate than a point on it. Rows differ in what a frame holds "
          "(the distribution rows run a quarter of the particles with repulsion; see each table), "
          "so the picture answers which settings are worth their time, not one scene's budget.", "",
          "![summary](accuracy_summary.png)", "",
          "The fronts (pareto_front.csv):", "",
          markdown_table(front, ["measure", "knob", "label", "frame_ms", "error"]), ""]
    (out / "report.md").write_text("\n".join(L))
    _plots(out, rows)
    pareto.summary_plot(out / "accuracy_summary.png", rows)
    return 0


def _accumulation_text(plane, timing):
    by = {r["accumulate"]: r for r in plane}
    f16, f32 = by["fp16"], by["fp32"]
    return ["Pass 2 sums the contributions of Eq 45-46 by additive blending (3.6.4). The GeForce 6 "
            "of the thesis blended FP16 targets only, so RGBA16F is the faithful setting (the "
            "default); RGBA32F is the option outside the Shader Model 3.0 profile "
            "(docs/SM3_PROFILE.md). The rows above: the default blob, a quarter of the particles, "
            "h' = 0.7, 512-pixel position image, as the position-image rows. On the plane of "
            "tests/study/test_distribution.py (576 particles facing the projection, none sharing a "
            "pixel, so the search finds every pair), against the float64 brute force "
            "(ref.repulsion_density); within_derived_bound: the fraction of particles inside "
            "ref.accumulation_bound (2 k 2^-11 sum |term| for fp16, 2^-24 for fp32) plus 1e-4:", "",
            markdown_table(plane), "",
            f"fp16 costs {f16['sigma_rel_err_max'] / max(f32['sigma_rel_err_max'], 1e-300):.3g}x "
            f"fp32's largest density error ({f16['sigma_rel_err_max']:.3g} against "
            f"{f32['sigma_rel_err_max']:.3g} relative) and stays within the derived bound for "
            f"{100 * f16['within_derived_bound']:.1f} % of the particles.", "",
            "The search (passes 1, 2 and Eq 47) with each target, timed round-robin on one settled "
            "surface:", "", markdown_table([timing]), "",
            f"fp32 / fp16 search time: {timing['ratio_fp32_over_fp16']:.3f} (llvmpipe blends both in "
            "software; on the hardware of the thesis fp32 blending did not exist).", ""]


def _variant_text(rr):
    by = {r["label"]: r for r in rr}
    t, c = by["thesis"], by["corrected"]
    L = ["`scene.variant = \"thesis\"` against the corrected default (surfpart.scene.VARIANTS; "
         "docs/DEVIATIONS.md lists each setting): the default scene with repulsion and dispersion "
         "on at a quarter of the particles, settled by the constraint alone, then the distribution "
         "steps with dispersion every 0.5 s, measured half an interval after a dispersion event; "
         "the variants' frames timed round-robin (dispersion_ms: its share of a frame). The thesis variant reads colliding cells' atoms "
         "(N-HASH-FILTER), leaves the correction unbounded (N-REF-4), integrates the raw force "
         "undamped and unclamped (N-REF-5, N-REF-6, N-NEIGH-3) through one fixed projection "
         "(N-NEIGH-2) with the front particle's sums (N-NEIGH-1), and disperses onto the tangent "
         "plane (N-DISP-1); both keep E-1 and E-2 (the printed forms cannot run).", "",
         f"Thesis against corrected: mean residual {t['residual_mean']:.3g} against "
         f"{c['residual_mean']:.3g}, p99 {t['residual_p99']:.3g} against {c['residual_p99']:.3g}, "
         f"lost {t['lost_frac']:.3g} against {c['lost_frac']:.3g}, density cv "
         f"{t['density_cv']:.3g} against {c['density_cv']:.3g}, coverage {t['coverage']:.3f} "
         f"against {c['coverage']:.3f}; frame {t['frame_ms']:.1f} against {c['frame_ms']:.1f} ms "
         f"(thesis / corrected {t['frame_ms'] / c['frame_ms']:.3f})."]
    others = [r for r in rr if r["label"] not in ("thesis", "corrected")]
    if others:
        L += ["", "Each correction reverted alone (the corrected method with that one thesis "
                  "setting): what the correction buys is the row's difference from `corrected`:", ""]
        for r in others:
            L.append(f"- {r['label']}: residual {r['residual_mean']:.3g} (p99 {r['residual_p99']:.3g}), "
                     f"lost {r['lost_frac']:.3g}, cv {r['density_cv']:.3g}, coverage "
                     f"{r['coverage']:.3f}, frame {r['frame_ms']:.1f} ms")
    return L + [""]


def _hash_function_text(rr, hf):
    L = ["The thesis' Eq 53 in float arithmetic (the Shader Model 3.0 way; exact inside the "
         "contract of csrc/hash.c, |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24) against the uint32 "
         "option (DEVIATIONS N-HASH-UINT: (Bx p1 + By p2 + Bz p3) mod 2^32 mod h in GLSL 3.30 uint "
         "arithmetic, exact for every cell). They are different hash functions: the same cells land "
         "in other buckets. Within a cell the atoms keep their order and the collision filter "
         "(N-HASH-FILTER) keeps only the queried cell's atoms. As long as the float keys of "
         "nearby cells stay apart, both hashes therefore read the same atoms in the same order, "
         "and the surface and every error measure are the same. The rows `+D` move the "
         "atoms D units from the origin on each axis. Beyond the contract the float sum rounds, "
         "so nearby cells fall into fewer buckets (nonempty_buckets). Each query then walks longer "
         "buckets and skips more foreign atoms. The cost of the float hash therefore grows with "
         "the distance from the origin, while the uint32 hash's cost stays flat. Farther out "
         "(+1e6) the rounding also gives several cells of one atom's box the same bucket and the "
         "same key, and the float hash counts that atom once per cell (F too large: "
         "tests/hard_cases/test_hash_edges.py). There the float32 spacing of the positions "
         "(0.06 units) limits both hashes.", "",
         _pair_accuracy(rr), "",
         "Side by side, round-robin (constraint pass per step, hash build on the CPU):", "",
         markdown_table(hf, ["method", "shift", "float_contract", "count", "float_step_ms",
                             "uint32_step_ms", "step_ratio_uint32_over_float", "float_step_q1_ms",
                             "float_step_q3_ms", "uint32_step_q1_ms", "uint32_step_q3_ms",
                             "float_nonempty_buckets", "uint32_nonempty_buckets",
                             "float_elts_per_bucket", "uint32_elts_per_bucket", "float_build_ms",
                             "uint32_build_ms", "build_ratio_uint32_over_float", "repeats"]), ""]
    for r in hf:
        L.append(f"Method {r['method']}, atoms +{r['shift']:g} ({r['float_contract']} the float "
                 f"contract): the uint32 step takes {r['step_ratio_uint32_over_float']:.3f}x the "
                 f"float one ({r['uint32_step_ms']:.3f} against {r['float_step_ms']:.3f} ms; buckets "
                 f"in use {r['uint32_nonempty_buckets']} against {r['float_nonempty_buckets']}); "
                 f"the build {r['build_ratio_uint32_over_float']:.3f}x.")
    return L + [""]


def _pair_accuracy(rr):
    """Whether each float row and its uint32 twin reached the same errors."""
    by = {r["label"]: r for r in rr}
    same, diff = [], []
    for lab, r in by.items():
        if not lab.startswith("float"):
            continue
        u = by.get("uint32" + lab[len("float"):])
        if u is None:
            continue
        d = max(abs(r[k] - u[k]) for k in ("residual_mean", "residual_p99", "coverage", "density_cv"))
        (same if d == 0 else diff).append((lab[len("float "):], d))
    s = f"Measured: {len(same)} of {len(same) + len(diff)} float / uint32 pairs reach identical errors"
    if diff:
        s += "; they differ in " + ", ".join(f"{lab} (largest difference {d:.3g})" for lab, d in diff)
    return s + "."


def _finding(knob, rr):
    if len(rr) < 2:
        return []
    lo, hi = min(rr, key=lambda r: r["frame_ms"]), max(rr, key=lambda r: r["frame_ms"])
    best = min(rr, key=lambda r: r["residual_mean"])
    s = (f"Cheapest {lo['label']} ({lo['frame_ms']:.1f} ms, residual {lo['residual_mean']:.3g}, "
         f"coverage {lo['coverage']:.3f}, cv {lo['density_cv']:.3f}); dearest {hi['label']} "
         f"({hi['frame_ms']:.1f} ms, residual {hi['residual_mean']:.3g}, coverage "
         f"{hi['coverage']:.3f}, cv {hi['density_cv']:.3f}); lowest mean residual: "
         f"{best['label']} ({best['residual_mean']:.3g}).")
    if "recall" in rr[0]:
        s += " Recall: " + ", ".join(f"{r['label']}: {r['recall']:.3f}" for r in rr) + "."
    return [s, ""]
