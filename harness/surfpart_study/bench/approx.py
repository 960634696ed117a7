"""`bench approx`: the approximations of thesis 3.8 measured beside
the exact method in one run.

Methods (hash method B, cell 6 = 2 x radius 3, 2029 buckets unless named):
  exact            every atom of the 8 corner cells, poly6 (the default path)
  ama              Adaptive Monopole Approximation (3.8.4): own cell exact, each
                   neighbour cell one atom at the lens centroid, mass Eq 55,
                   grid cell sphere R = s / 2 (Eq 54's r), gradient of the
                   approximated F (N-AMA-2)
  ama_fixed        the same with a fixed atom's gradient
  ama_lens         the same mass spread over the lens (N-AMA-3)
  inverse_exact    Eq 59's kernel 1/|x - a| over every atom of the 8 cells
  mp0, mp1, mp2    multipole moments of Eq 74 to order 0, 1, 2 for neighbour
                   cells, own cell exact, atoms where Figure 40's condition
                   |x - o| > rho fails
  mp2_nofallback   order 2 used also where the condition fails
  *_h13            13 buckets: hash collisions (3.8.3); records per grid cell
                   (Figure 42's leaves) or, "merged", per bucket
float64-only rows (surfpart_study.reference.approx on the CPU, no shader): the AMA with the
equal-volume grid cell sphere R = s (3 / 4 pi)^(1/3) (N-AMA-1's alternative).

Data sets: the thesis' 100 rest atoms; "dense": each of them split into 8
atoms (mass and c / 8, 8x the atoms per cell: ~47, the 10-100 of 3.8.2);
"splash": the rest atoms plus 50 isolated spray atoms 10-18 units out.

Errors (float64 on readbacks): at points on the exact surface F = T
(measures.surface_samples: where the particles live) and at points in the
atoms' spheres (where they are seeded: inside and around the fluid), the
constraint pass' F (velocity.w) and F^x (normal x |F^x|) against the exact
function with the same kernel (poly6 for the AMA rows, c sum 1/|x - a| over
the same 8 cells for the multipole rows): |dF| / max(F, T) and
|dF^x| / |F^x|, mean and p99, by local atom density (atoms within 2h,
tertiles of each data set and point set: sparse, medium, dense).
Beside them the float64 evaluation of the same approximation against the
exact function (the method's error: truncation for the multipole) and the
shader against that float64 evaluation (the implementation's error).

Lookups per particle: counted by the shader itself (SP_COUNT_LOOKUPS) at the
settled particles: table texels, atom pool texels, cell record texels, and
multipole cells read atom by atom; checked against surfpart_study.reference.approx's count.

Time: the constraint pass alone per method, from the same settled positions
(written before each timed step), methods interleaved round by round; frame =
constraint + a 512x512 render (the same for every method). The machine is
shared: the same exact step has measured 25 ms and 80 ms in runs minutes
apart, so read the ratios within one run (speedup_vs_exact), not the
absolute numbers across runs.

On the surface over time: particles settled by the exact method, then N
steps driven by each method, atoms at rest or turning about the vertical
axis at 0.5 rad/s (hash and records rebuilt and uploaded every step), the
residual |F_exact - T| / T of the exact poly6 F, the fraction further off
than 0.5 T, lost, and the particles' speed. The multipole rows are left out
here: c sum 1/|x - a| over a particle's 8 corner cells jumps where the set of
cells changes and has no level set comparable with Eq 43 (3.8.3).
"""
import math
import time

import numpy as np

from surfpart_study import plots
from surfpart import approx as approx_gpu
from surfpart_study.reference import approx as A
from surfpart_study import measures
from surfpart_study import reference as ref
from . import common as C
from .common import Timing, markdown_table, write_csv
from surfpart.surface import Surface
from surfpart.spatial_hash import SpatialHash

RADIUS = 3.0
CELL = 6.0
HASH = 2029
HASH_COLLIDE = 13
CLASSES = ("sparse", "medium", "dense")
W_TURN = 0.5                  # rad/s, the moving-atom test

# label, family, mode, GPU kwargs, hash size, merged records
METHODS = [
    ("exact", "poly6", "exact", {}, HASH, False),
    ("ama", "poly6", "ama", {}, HASH, False),
    ("ama_fixed", "poly6", "ama", {"fixed_atom": True}, HASH, False),
    ("ama_lens", "poly6", "ama", {"ama_kernel": "lens"}, HASH, False),
    ("inverse_exact", "inverse", "inverse_exact", {}, HASH, False),
    ("mp0", "inverse", "multipole", {"order": 0}, HASH, False),
    ("mp1", "inverse", "multipole", {"order": 1}, HASH, False),
    ("mp2", "inverse", "multipole", {"order": 2}, HASH, False),
    ("mp2_nofallback", "inverse", "multipole", {"order": 2, "fallback": False}, HASH, False),
    ("inverse_exact_h13", "inverse", "inverse_exact", {}, HASH_COLLIDE, False),
    ("mp2_h13", "inverse", "multipole", {"order": 2}, HASH_COLLIDE, False),
    ("mp2_h13_merged", "inverse", "multipole", {"order": 2}, HASH_COLLIDE, True),
    ("mp2_h13_merged_nofallback", "inverse", "multipole", {"order": 2, "fallback": False}, HASH_COLLIDE, True),
]
FLOAT64_ONLY = [("ama_Req", {"ama_kernel": "centre"}), ("ama_lens_Req", {"ama_kernel": "lens"})]
STAY_METHODS = ("exact", "ama", "ama_lens")


# ---------------------------------------------------------------- data

def datasets(quick):
    """name -> (atoms float32 (m, 3), SurfaceParams, description)."""
    x = C.rest_atoms()
    out = {"rest": (x, ref.SurfaceParams(), "the thesis' 100 rest atoms (3.7.1)")}
    rng = np.random.default_rng(8)
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], np.float64)
    kids = (x[:, None, :] + 0.6 * corners[None] + rng.normal(0, 0.1, (len(x), 8, 3))).reshape(-1, 3)
    out["dense"] = (kids.astype(np.float32), ref.SurfaceParams(c=ref.default_c(RADIUS) / 8),
                    "each rest atom split into 8 (offsets +-0.6, jitter 0.1), c / 8")
    if not quick:
        d = rng.normal(size=(50, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        spray = x.mean(0) + d * rng.uniform(10, 18, (50, 1))
        out["splash"] = (np.vstack([x, spray]).astype(np.float32), ref.SurfaceParams(),
                         "the rest atoms and 50 spray atoms 10-18 units from their centre")
    return out


def make_hash(atoms, hash_size=HASH, merge=False, velocities=None, cells=True):
    h = SpatialHash(method="B", hash_size=hash_size, cell_size=CELL, radius=RADIUS)
    if cells:
        approx_gpu.enable_cells(h, merge=merge)
    h.build(atoms, velocities)
    return h


def make_surface(ctx, n, params, method, count_lookups=False):
    label, fam, mode, kw, hs, merged = method
    s = Surface(ctx, particle_count=n, hash_method="B", scale=params.c)
    if mode != "exact" or count_lookups:
        approx_gpu.set_approx(s, mode, count_lookups=count_lookups, **kw)
    return s


def settled_surface(ctx, n, params, h, atoms, seed, quick):
    """Exact-lookup particles seeded on `atoms` and settled on F = T: the
    positions every approximation is evaluated at."""
    s = make_surface(ctx, n, params, METHODS[0])
    s.set_hash(h)
    s.seed(atoms, seed=seed)
    s.step(40 if quick else 150)
    return s


def _ap(method):
    label, fam, mode, kw, hs, merged = method
    return A.ApproxParams(mode=mode, order=kw.get("order", 2), fallback=kw.get("fallback", True),
                          fixed_atom=kw.get("fixed_atom", False), ama_kernel=kw.get("ama_kernel", "centre"))


# ---------------------------------------------------------------- errors

def _err_rows(name, where, label, fam, lab, F, G, Fm, Gm, Fe, Ge, extra, T):
    rows = []
    eF, eG = A.rel_errors(F, G, Fe, Ge, F_floor=T)
    mF, mG = A.rel_errors(Fm, Gm, Fe, Ge, F_floor=T) if Fm is not None else (None, None)
    # implementation: shader against the float64 evaluation of the same approximation,
    # relative to the exact function's magnitude (at least T)
    with np.errstate(divide="ignore", invalid="ignore"):
        iF = np.abs(F - Fm) / np.maximum(np.abs(Fe), T) if Fm is not None else None
        iG = (np.linalg.norm(G - Gm, axis=1) / np.linalg.norm(Ge, axis=1)) if Fm is not None else None
    for cls in ("all",) + CLASSES:
        m = np.ones(len(F), bool) if cls == "all" else lab == cls
        row = {"dataset": name, "points": where, "method": label, "kernel": fam, "density": cls,
               "n": int(m.sum())}
        for key, arr in (("F", eF), ("grad", eG)):
            s = A.summarise(arr[m])
            row[f"{key}_err_mean"], row[f"{key}_err_p99"] = s["mean"], s["p99"]
        if mF is not None:
            for key, arr in (("F", mF), ("grad", mG)):
                s = A.summarise(arr[m])
                row[f"float64_{key}_err_mean"], row[f"float64_{key}_err_p99"] = s["mean"], s["p99"]
            row["impl_F_max"] = float(np.nanmax(iF[m])) if m.any() else float("nan")
            g = iG[m][np.isfinite(iG[m])]
            row["impl_grad_p99"] = float(np.quantile(g, 0.99)) if g.size else float("nan")
        row.update({k: float(np.mean(v[m])) if m.any() else float("nan") for k, v in extra.items()})
        rows.append(row)
    return rows


def volume_samples(x, n, h, seed):
    """n points uniform in the balls of radius h around uniformly chosen atoms (where
    the particles are seeded, N-SURF-SEED): inside the fluid and around it."""
    rng = np.random.default_rng(seed)
    j = rng.integers(0, len(x), n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return x[j].astype(np.float64) + d * (h * rng.random(n) ** (1 / 3))[:, None]


def errors_table(ctx, sets, quick, log):
    """Rows of the error table, and the density edges of each data set and point set."""
    n = 400 if quick else 2000
    rows, edges = [], {}
    for name, (x, prm, _) in sets.items():
        for where in ("surface", "volume"):
            if where == "surface":
                p = measures.surface_samples(x.astype(np.float64), prm, n=n, seed=11)
            else:
                p = volume_samples(x, n, RADIUS, 12)
            cnt = A.local_density(p, x, 2 * RADIUS)
            q1, q2 = np.quantile(cnt, [1 / 3, 2 / 3])
            edges[(name, where)] = (float(q1), float(q2))
            lab = np.where(cnt <= q1, "sparse", np.where(cnt <= q2, "medium", "dense"))
            rows += _errors_at(ctx, name, where, x, prm, p, lab, log)
    return rows, edges


def _errors_at(ctx, name, where, x, prm, p, lab, log):
    """The error rows of one data set and point set (see the module's docstring)."""
    rows = []
    exact_p6 = ref.field(p, x.astype(np.float64), prm.h, prm.c, prm.kernel)
    cells_py = {}
    for m in METHODS:
        label, fam, mode, kw, hs, merged = m
        key = (hs, merged)
        if key not in cells_py:
            cells_py[key] = A.build_cells(x, None, CELL, 0.0, hs, RADIUS, merge=merged)
        cells = cells_py[key]
        if fam == "poly6":
            Fe, Ge = exact_p6
        else:
            Fe, Ge, _ = A.exact_inverse(p, cells, prm)
        with make_hash(x, hs, merged) as h:
            s = make_surface(ctx, len(p), prm, m)
            s.set_hash(h)
            F, G, _ = approx_gpu.evaluate_gpu(s, p)
            s.release()
        fm = A.approx_field(p, cells, prm, _ap(m))
        extra = {"fallback_cells": fm["fallback"]}
        rows += _err_rows(name, where, label, fam, lab, F, G, fm["F"], fm["Fx"], Fe, Ge, extra, prm.T)
        log(f"errors {name} {where} {label}: F {rows[-4]['F_err_mean']:.3g} / p99 {rows[-4]['F_err_p99']:.3g}")
    cells = A.build_cells(x, None, CELL, 0.0, HASH, RADIUS, sphere_radius=A.equal_volume_radius(CELL))
    for label, kw in FLOAT64_ONLY:
        fm = A.approx_field(p, cells, prm, A.ApproxParams(mode="ama", **kw))
        rows += _err_rows(name, where, label, "poly6", lab, fm["F"], fm["Fx"], None, None, *exact_p6,
                          {"fallback_cells": fm["fallback"]}, prm.T)
    return rows


# ---------------------------------------------------------------- lookups and time

def timing_table(ctx, sets, quick, reps, log):
    n = 16384 if quick else 65536
    rows = []
    for name, (x, prm, _) in sets.items():
        with make_hash(x) as h0:
            base = settled_surface(ctx, n, prm, h0, x, 1, quick)
            P = base.positions()
            cam = C.camera_for(x)
            render = lambda: base.render_texture(cam, 512, 512)
            zero = np.zeros_like(P)
            hashes, surfs = {}, {}
            for m in METHODS:
                label, fam, mode, kw, hs, merged = m
                if (hs, merged) not in hashes:
                    hashes[(hs, merged)] = make_hash(x, hs, merged)
                h = hashes[(hs, merged)]
                s = make_surface(ctx, n, prm, m)
                s.set_hash(h)
                surfs[label] = s
                # lookups counted by the shader at the settled particles
                sc = make_surface(ctx, n, prm, m, count_lookups=True)
                sc.set_hash(h)
                _, _, st = approx_gpu.evaluate_gpu(sc, P)
                sc.release()
                L = st["lookups"]
                cells = A.build_cells(x, None, CELL, 0.0, hs, RADIUS, merge=merged)
                sub = np.arange(0, n, max(1, n // (64 if quick else 256)))
                t = A.approx_terms(P[sub], cells, prm, _ap(m))
                agree = bool(np.array_equal(L[sub], np.stack([t["table"], t["atom_texels"], t["record_texels"],
                                                               t["fallback"]], 1)))
                cst = approx_gpu.cell_stats(h)
                rows.append({"dataset": name, "method": label, "kernel": fam, "hash_size": hs,
                             "merged_records": merged, "particles": n,
                             "table_texels": float(L[:, 0].mean()), "atom_texels": float(L[:, 1].mean()),
                             "record_texels": float(L[:, 2].mean()),
                             "texels_total": float(L[:, :3].sum(1).mean()),
                             "fallback_cells": float(L[:, 3].mean()), "count_matches_cpu": agree,
                             "records": cst["records"], "colliding_buckets": cst["colliding_buckets"],
                             "records_build_ms": cst["build_ms"], "records_bytes": cst["bytes"]})

            def one(s):
                def f():
                    s.step(1)
                return f
            # interleaved rounds; the positions are written (untimed) before each step
            samples = {k: [] for k in list(surfs) + ["render"]}
            for r in range(reps + 1):
                for k, s in list(surfs.items()) + [("render", None)]:
                    if s is not None:
                        s.write(P, zero)
                    ctx.finish()
                    t0 = time.perf_counter()
                    if s is None:
                        render()
                    else:
                        s.step(1)
                    ctx.finish()
                    if r > 0:                      # round 0 is the warm-up
                        samples[k].append((time.perf_counter() - t0) * 1e3)
            rmed = float(np.median(samples["render"]))
            for row in rows:
                if row["dataset"] != name:
                    continue
                t = Timing(row["method"], samples[row["method"]])
                row.update(constraint_ms=t.median, constraint_q1_ms=t.q1, constraint_q3_ms=t.q3,
                           render_ms=rmed, frame_ms=t.median + rmed, repeats=reps)
            for s in surfs.values():
                s.release()
            for h in hashes.values():
                h.release()
            base.release()
        ref_ms = {r["method"]: r["constraint_ms"] for r in rows if r["dataset"] == name}
        for row in rows:
            if row["dataset"] == name:
                peer = "exact" if row["kernel"] == "poly6" else (
                    "inverse_exact_h13" if row["hash_size"] == HASH_COLLIDE else "inverse_exact")
                row["speedup_vs_exact"] = ref_ms[peer] / row["constraint_ms"]
        log(f"timing {name}: " + ", ".join(f"{k} {v:.1f}" for k, v in ref_ms.items()))
    return rows


# ---------------------------------------------------------------- staying on the surface

def _turn(x0, c, t):
    a = W_TURN * t
    ca, sa = math.cos(a), math.sin(a)
    y = x0.astype(np.float64) - c
    x = np.stack([ca * y[:, 0] + sa * y[:, 2], y[:, 1], -sa * y[:, 0] + ca * y[:, 2]], 1)
    v = W_TURN * np.stack([x[:, 2], np.zeros(len(x)), -x[:, 0]], 1)   # w x r, w = (0, W, 0)
    return (x + c).astype(np.float32), v.astype(np.float32)


def stay_table(ctx, sets, quick, log):
    n = 4096 if quick else 16384
    steps = 40 if quick else 200
    marks = sorted({0, 10, steps // 4, steps // 2, steps})
    rows = []
    for name, (x0, prm, _) in sets.items():
        c = x0.astype(np.float64).mean(0)
        with make_hash(x0) as h:
            base = settled_surface(ctx, n, prm, h, x0, 3, quick)
            P0 = base.positions()
            base.release()
        for motion in ("static", "turning"):
            for label in STAY_METHODS:
                m = next(mm for mm in METHODS if mm[0] == label)
                s = make_surface(ctx, n, prm, m)
                h = make_hash(x0)
                s.set_hash(h)
                s.write(P0, np.zeros_like(P0))
                dt = s.params()["dt"]
                for k in range(steps + 1):
                    t = k * dt
                    x = x0 if motion == "static" else _turn(x0, c, t)[0]
                    if k in marks:
                        st = s.read(("position", "velocity"))
                        r = measures.surface_residual(st["position"], x.astype(np.float64), prm)
                        F, _ = ref.field(st["position"], x.astype(np.float64), prm.h, prm.c)
                        res = np.abs(F - prm.T) / prm.T
                        sp = np.linalg.norm(st["velocity"], axis=1)
                        rows.append({"dataset": name, "motion": motion, "method": label, "step": k,
                                     "time_s": t, "residual_mean": r["mean"], "residual_p50": float(np.median(res)),
                                     "residual_p99": r["p99"], "off_frac": float(np.mean(res > 0.5)),
                                     "lost_frac": r["lost_frac"], "speed_mean": float(sp.mean()),
                                     "speed_p99": float(np.quantile(sp, 0.99))})
                    if k == steps:
                        break
                    if motion == "turning":
                        xa, va = _turn(x0, c, t)
                        h.build(xa, va)
                        s.set_hash(h)
                    s.step(1)
                last = rows[-1]
                log(f"stay {name} {motion} {label}: residual mean {last['residual_mean']:.3g}, "
                    f"off {last['off_frac']:.3f}")
                s.release()
                h.release()
    return rows


def accuracy_points(ctx, quick, reps, count=None, errors=None, sprite=None):
    """The accuracy-against-time report's points (bench accuracy's columns): the
    default rest atoms, settled by each method of the poly6 family, and its frame
    (hash + records build, upload, one step, 512x512 render), parts fenced.
    bench accuracy passes its particle count, sprite radius and its error
    measures (`errors(surface, atoms, sprite)`: coverage and density evenness
    besides the residual) so that these points sit on its plots."""
    x = C.rest_atoms()
    prm = ref.SurfaceParams()
    n = count or (16384 if quick else 65536)
    cam = C.camera_for(x) if sprite is None else C.camera_for(x, sprite_radius=sprite)
    out, objs, parts = [], [], {}
    for label in STAY_METHODS:
        m = next(mm for mm in METHODS if mm[0] == label)
        h = make_hash(x, cells=m[2] != "exact")    # the exact frame builds no records
        s = make_surface(ctx, n, prm, m)
        s.set_hash(h)
        s.seed(x, seed=1)
        s.step(40 if quick else 150)
        r = measures.surface_residual(s.positions(), x.astype(np.float64), prm)
        objs += [s, h]
        for part, f in (("build", lambda h=h: h.build(x)), ("upload", lambda h=h, s=s: s.set_hash(h)),
                        ("constraint", lambda s=s: s.step(1)),
                        ("render", lambda s=s: s.render_texture(cam, 512, 512))):
            parts[(label, part)] = f
        row = {"knob": "approximation (3.8)", "label": label, "method": "B", "hash_size": HASH,
               "cell": CELL, "count": n, "residual_mean": r["mean"], "residual_p99": r["p99"],
               "lost_frac": r["lost_frac"], "frac_below_1e-3": r["frac_below"]}
        if errors is not None:
            row.update(errors(s, x, sprite))
        out.append(row)
    t = C.time_interleaved(ctx, parts, reps, warmup=1)     # methods and parts round-robin
    for row in out:
        ms = {part: t[(row["label"], part)].median for part in ("build", "upload", "constraint", "render")}
        row.update({f"{k}_ms": v for k, v in ms.items()}, frame_ms=sum(ms.values()))
    for o in objs:
        o.release()
    return out


# ---------------------------------------------------------------- truncation

def truncation_table():
    """Eq 63's convergence: the float64 truncated expansion of one cell's atoms
    against the direct sum, by order, as the point recedes (|v| = rho / |x - o|)."""
    rng = np.random.default_rng(5)
    a = rng.uniform(-1.0, 1.0, (12, 3))
    o, rho = A.expansion_centre(a)
    o = o.astype(np.float64)
    rows = []
    for v in (0.9, 0.7, 0.5, 0.3, 0.1):
        d = rng.normal(size=(400, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        xs = o + d * rho / v
        ex, _ = A.inverse_sum(xs, a)
        row = {"v": v}
        for order in range(3):
            f, _ = A.expansion(xs, o, A.moments(a, o), order)
            e = np.abs(f - ex) / ex
            row[f"order{order}_err_max"] = float(e.max())
        rows.append(row)
    return rows


# ---------------------------------------------------------------- the report

def _plots(out, err, tim, stay, tr, pyplot):
    # accuracy against time
    fig, ax = pyplot.subplots(figsize=(7, 4.5))
    e_all = {(r["dataset"], r["method"]): r for r in err if r["density"] == "all" and r["points"] == "surface"}
    for fam, mk in (("poly6", "o"), ("inverse", "s")):
        for r in tim:
            if r["kernel"] != fam:
                continue
            e = e_all.get((r["dataset"], r["method"]))
            if e is None or not np.isfinite(e["F_err_mean"]):
                continue
            yv = max(e["F_err_mean"], 1e-8)
            ax.scatter(r["frame_ms"], yv, marker=mk, c={"rest": "C0", "dense": "C1", "splash": "C2"}[r["dataset"]])
            ax.annotate(r["method"], (r["frame_ms"], yv), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_xlabel("ms per frame (constraint + 512x512 render)")
    ax.set_ylabel("mean |dF| / F at surface points")
    ax.set_yscale("log")
    ax.set_title("approximations of 3.8: error against time (o poly6, s 1/r; colour: data set)")
    plots.save(fig, out / "approx_error_vs_time.png", dpi=120)
    # by density class
    fig, axes = pyplot.subplots(2, 2, figsize=(11, 8))
    meths = [m[0] for m in METHODS if m[0] not in ("exact", "inverse_exact", "inverse_exact_h13")] + \
        [m[0] for m in FLOAT64_ONLY]
    for row_ax, where in zip(axes, ("surface", "volume")):
        for ax, key in zip(row_ax, ("F_err_mean", "grad_err_mean")):
            for j, cls in enumerate(CLASSES):
                ys = []
                for mth in meths:
                    rr = [r[key] for r in err if r["method"] == mth and r["density"] == cls
                          and r["dataset"] == "rest" and r["points"] == where]
                    ys.append(rr[0] if rr else np.nan)
                ax.bar(np.arange(len(meths)) + 0.27 * (j - 1), np.maximum(ys, 1e-9), width=0.27, label=cls)
            ax.set_xticks(np.arange(len(meths)))
            ax.set_xticklabels(meths, rotation=70, fontsize=7)
            ax.set_yscale("log")
            ax.set_title(f"rest atoms, {where} points: {key}", fontsize=9)
            ax.legend(fontsize=7)
    plots.save(fig, out / "approx_density.png", dpi=120)
    # staying on the surface
    fig, axes = pyplot.subplots(1, 2, figsize=(11, 4))
    for ax, motion in zip(axes, ("static", "turning")):
        for r_name in dict.fromkeys(r["dataset"] for r in stay):
            for j, mth in enumerate(STAY_METHODS):
                rr = [r for r in stay if r["dataset"] == r_name and r["motion"] == motion and r["method"] == mth]
                ax.plot([r["step"] for r in rr], [max(r["residual_mean"], 1e-6) for r in rr],
                        ["-", "--", ":"][j], label=f"{r_name} {mth}")
        ax.set_yscale("log")
        ax.set_xlabel("steps after settling (exact)")
        ax.set_ylabel("mean |F_exact - T| / T")
        ax.set_title(f"atoms {motion}")
        ax.legend(fontsize=6)
    plots.save(fig, out / "approx_surface.png", dpi=120)
    # truncation
    fig, ax = pyplot.subplots(figsize=(5, 4))
    for order in range(3):
        ax.plot([r["v"] for r in tr], [r[f"order{order}_err_max"] for r in tr], "o-", label=f"order {order}")
    ax.set_xlabel("|v| = rho / |x - o|")
    ax.set_ylabel("max relative truncation error")
    ax.set_yscale("log")
    ax.legend()
    plots.save(fig, out / "approx_truncation.png", dpi=120)


def run(out, backend=None, quick=False, repeats=None):
    out = C.out_dir(out)
    reps = C.repeats_for(quick, repeats, full=9, fast=3)
    t0 = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    sets = datasets(quick)
    with C.open_context(backend) as ctx:
        err, edges = errors_table(ctx, sets, quick, log)
        tim = timing_table(ctx, sets, quick, reps, log)
        stay = stay_table(ctx, {k: v for k, v in sets.items() if k in (("rest",) if quick else sets)}, quick, log)
        points = accuracy_points(ctx, quick, reps)
        tr = truncation_table()
        head = C.header(ctx, "Approximations of 3.8: AMA and multipole moments",
                        f"{'quick' if quick else 'full'} run, {reps} timed repeats per method")
    write_csv(out / "approx_errors.csv", err)
    write_csv(out / "approx_lookups_time.csv", tim)
    write_csv(out / "approx_surface.csv", stay)
    write_csv(out / "approx_truncation.csv", tr)
    write_csv(out / "accuracy_points.csv", points)
    _plots(out, err, tim, stay, tr, C.plt())
    lines = head + [__doc__.split("\n\n", 1)[1], ""]
    lines += ["## Data sets", ""]
    for k, (x, prm, desc) in sets.items():
        lines.append(f"- **{k}**: {len(x)} atoms, c = {prm.c:.4g}; {desc}")
    lines += ["", f"Density classes: the atoms within 2h = {2 * RADIUS:g} of a point, split at the tertiles "
                  "of each data set and point set (sparse <= q1 < medium <= q2 < dense): "
              + "; ".join(f"{k[0]} {k[1]} {v[0]:g} / {v[1]:g}" for k, v in edges.items()) + ".", ""]
    lines += ["## Error by density", "",
              "At points on the exact surface F = T (`surface`, where the particles live) and at points "
              "inside the atoms' spheres (`volume`, where they are seeded). "
              "Relative to the exact function with the same kernel: |dF| / max(F, T) (below the threshold "
              "in units of T: outside the fluid F -> 0), |dF^x| / |F^x| (points where |F^x| is below "
              "1e-3 of its median left out). `float64_*`: the approximation "
              "evaluated in float64 (the method's own error; for the multipole the truncation); "
              "`impl_*`: shader minus float64 evaluation over the exact magnitude.", ""]
    keys = ["dataset", "points", "method", "density", "n", "F_err_mean", "F_err_p99", "grad_err_mean", "grad_err_p99",
            "float64_F_err_mean", "float64_F_err_p99", "impl_F_max", "impl_grad_p99", "fallback_cells"]
    lines.append(markdown_table(err, keys))
    lines += ["## Lookups per particle and time", "",
              "Texels the constraint shader reads per particle at the settled particles (counted by the "
              "shader; `count_matches_cpu`: equal to surfpart_study.reference.approx's count on a subset). Constraint pass "
              "alone; frame = constraint + render. speedup: the exact method with the same kernel over this one.",
              ""]
    keys = ["dataset", "method", "hash_size", "table_texels", "atom_texels", "record_texels", "texels_total",
            "fallback_cells", "count_matches_cpu", "constraint_ms", "constraint_q1_ms", "constraint_q3_ms",
            "frame_ms", "speedup_vs_exact", "records", "colliding_buckets", "records_build_ms"]
    lines.append(markdown_table(tim, keys))
    lines += ["## On the surface over time", "",
              "Settled by the exact method, then driven by each method. residual: |F_exact - T| / T "
              "(exact poly6 F, atoms at the particles' time); off: residual > 0.5.", ""]
    lines.append(markdown_table(stay, ["dataset", "motion", "method", "step", "time_s", "residual_mean",
                                       "residual_p50", "residual_p99", "off_frac", "lost_frac", "speed_mean",
                                       "speed_p99"]))
    lines += ["## Eq 63's convergence", "",
              "One cell of 12 atoms, the float64 truncated expansion against the direct sum of 1/|x - a| "
              "at 400 points with |x - o| = rho / |v|.", "", markdown_table(tr)]
    lines += ["## Points for the accuracy-against-time report", "",
              "accuracy_points.csv has bench accuracy's columns (knob, label, frame_ms, residual_mean, "
              "residual_p99, lost_frac): settled by each method from the seeds.", "",
              markdown_table(points, ["label", "frame_ms", "build_ms", "upload_ms", "constraint_ms",
                                      "render_ms", "residual_mean", "residual_p99", "lost_frac"])]
    lines += ["![error against time](approx_error_vs_time.png)", "", "![by density](approx_density.png)", "",
              "![on the surface](approx_surface.png)", "", "![truncation](approx_truncation.png)", ""]
    (out / "report.md").write_text("\n".join(lines))
    log(f"wrote {out}/report.md")
    return 0
