"""Time per frame against particle and atom counts:
`surfpart bench scaling`.

Two sweeps, every stage timed separately:
  particles  2^10 .. 2^20 (quick: .. 2^16) surface particles on the thesis'
             default fluid (default_rest_atoms: 100 atoms at rest), hash
             method A, cell 1.5, hash size 6067;
  atoms      10^2 .. 10^5 (quick: .. 10^4) atoms on a cubic lattice at the
             rest spacing (m / rho0)^(1/3), the n lattice points nearest the
             centre (a ball: density constant, volume proportional to n),
             hash size 6067 n / 100 (constant load), 65536 particles seeded
             on it.
Stages: SPH atom step (CPU, surfpart.atoms.Atoms, effects {"sph"}), hash
build (CPU, SpatialHash.build), hash upload (Surface.set_hash with
timing=True: stats upload_ms), constraint pass (GPU), render (GPU, 512 x
512 sprites) and the image-space repulsion search (GPU, passes 1-2 of
3.6.4; only up to SEARCH_MAX_PARTICLES, where its sprites stay cheap on a
software rasteriser).

Clocks (timing.py): CPU stages perf_counter; GPU stages glFinish +
perf_counter (GL timer queries miss llvmpipe's deferred rasterisation);
median and IQR of the repetitions after a warm-up. The growth exponent of
each stage is the least-squares slope of log(time) over log(count) on the
upper part of each sweep (UPPER_FRACTION of the points, at least 3), where
fixed per-call overheads no longer dominate.
"""
import math
import time
from pathlib import Path

import numpy as np

from .common import Timing, load_average, markdown_table, machine_line, renderer_line, time_cpu, time_gpu, write_csv
from surfpart_study import plots
from surfpart.gl import Context
from surfpart.atoms import default_rest_atoms
from surfpart.surface import Surface
from surfpart.spatial_hash import SpatialHash
from surfpart.neighbours import Neighbours
from surfpart.atoms import Atoms
from surfpart.surface import Camera
from surfpart.atoms import resolved_desc
plt = plots.plt

PARTICLES = tuple(2 ** k for k in range(10, 21))
PARTICLES_QUICK = tuple(2 ** k for k in range(10, 17, 2))
ATOMS = (100, 316, 1000, 3162, 10000, 31623, 100000)
ATOMS_QUICK = (100, 1000, 10000)
ATOM_SWEEP_PARTICLES = 65536
SEARCH_MAX_PARTICLES = 65536
SEARCH_MAX_PARTICLES_QUICK = 16384
RENDER_SIZE = (512, 512)
CELL, HASH_SIZE, METHOD = 1.5, 6067, "A"
UPPER_FRACTION = 0.5
STAGES = ("sph_step", "hash_build", "hash_upload", "constraint", "render", "repulsion_search")
STAGE_LABEL = {"sph_step": "SPH atom step (CPU)", "hash_build": "hash build (CPU)",
               "hash_upload": "hash upload (set_hash)", "constraint": "constraint pass (GPU)",
               "render": "render 512x512 (GPU)", "repulsion_search": "repulsion search (GPU)"}
# what each stage should grow with: 1 for the swept quantity it works on, 0 otherwise
EXPECTED = {"particles": {"sph_step": 0, "hash_build": 0, "hash_upload": 0, "constraint": 1, "render": 1,
                          "repulsion_search": 1},
            "atoms": {"sph_step": 1, "hash_build": 1, "hash_upload": 1, "constraint": 0, "render": 0,
                      "repulsion_search": 0}}


def lattice_blob(n, spacing):
    """The n points of a cubic lattice (spacing) nearest the origin: a ball
    of n atoms at constant density. float32 (n, 3), deterministic."""
    r = (3.0 * n / (4.0 * math.pi)) ** (1.0 / 3.0) + 2.0
    k = int(math.ceil(r))
    g = np.arange(-k, k + 1, dtype=np.float64)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + 0.5
    d = (pts ** 2).sum(1)
    order = np.lexsort((pts[:, 2], pts[:, 1], pts[:, 0], d))
    return (pts[order[:n]] * spacing).astype(np.float32)


def rest_spacing():
    d = resolved_desc(100, {"sph"})
    return (d["mass"] / d["rest_density"]) ** (1.0 / 3.0)


def _camera(atoms, radius):
    a = np.asarray(atoms, np.float64)
    lo, hi = a.min(0), a.max(0)
    c = (lo + hi) / 2
    rad = np.linalg.norm(hi - lo) / 2 + radius
    fov = 40.0
    dist = rad / math.tan(math.radians(fov) / 2) * 1.05
    return Camera(eye=tuple(c + np.array([0.0, 0.0, 1.0]) * dist), target=tuple(c), fov_y_degrees=fov,
                  far_plane=float(dist + 4 * rad + 10))


class CpuClock:
    """Process CPU time (time.process_time: every thread of this process,
    llvmpipe's rasteriser threads included) of each call of a wrapped fn,
    glFinish inside. A second clock beside the wall-clock rule of timing.py:
    other processes on a shared machine stretch wall time, not this."""

    def __init__(self, ctx=None):
        self.ctx = ctx
        self.samples_ms = []

    def wrap(self, fn):
        def wrapped():
            c0 = time.process_time()
            fn()
            if self.ctx is not None:
                self.ctx.finish()
            self.samples_ms.append((time.process_time() - c0) * 1e3)
        return wrapped

    def timing(self, label, warmup):
        t = Timing(label, method="process CPU time, all threads")
        t.samples_ms = self.samples_ms[warmup:]
        return t


def _timed_gpu(ctx, fn, label, repeats, warmup=2):
    clk = CpuClock(ctx)
    wall = time_gpu(ctx, clk.wrap(fn), label, repeats=repeats, warmup=warmup)
    return wall, clk.timing(label, warmup)


def _timed_cpu(fn, label, repeats, warmup=1):
    clk = CpuClock()
    wall = time_cpu(clk.wrap(fn), label, repeats=repeats, warmup=warmup)
    return wall, clk.timing(label, warmup)


def _stat_samples(get, fn, repeats, warmup=1):
    """Samples of a stats counter's increase across fn() (ms), and the
    process CPU time of the same calls."""
    for _ in range(warmup):
        fn()
    t = Timing("", method="glFinish + perf_counter (library stats)")
    c = Timing("", method="process CPU time, all threads")
    for _ in range(repeats):
        before = get()
        c0 = time.process_time()
        fn()
        c.samples_ms.append((time.process_time() - c0) * 1e3)
        t.samples_ms.append(get() - before)
    return t, c


def _measure_point(ctx, atoms, particles, hash_size, repeats, search, settle, sph=True):
    """Every stage at one (atoms, particles) point: {stage: Timing}."""
    res, info = {}, {}
    cpu_reps = max(3, repeats // 2) if len(atoms) >= 30000 else repeats
    if sph:
        with Atoms(atoms, effects={"sph"}) as a:
            res["sph_step"] = _timed_cpu(lambda: a.step(1), "sph_step", repeats=cpu_reps)
    with SpatialHash(method=METHOD, hash_size=hash_size, cell_size=CELL) as hs:
        res["hash_build"] = _timed_cpu(lambda: hs.build(atoms), "hash_build", repeats=cpu_reps)
        st = hs.stats
        info.update(added_elements=st["added_elements"], unique_grid_cells=st["unique_grid_cells"],
                    avg_elts_nonempty_hash=round(st["avg_elts_nonempty_hash"], 3),
                    collision_pct=round(st["collision_pct"], 3), pool_texels=st["pool_width"] * st["pool_height"])
        info["unique_keys"] = unique_cells_and_keys(atoms, CELL, hs.desc["radius"])[1]
        info["avg_elts_nonempty_grid"] = round(st["avg_elts_nonempty_grid"], 3)
        surf = Surface(ctx, particle_count=particles, hash_method=METHOD, timing=True, seed=1)
        try:
            res["hash_upload"] = _stat_samples(lambda: surf.stats()["upload_ms"], lambda: surf.set_hash(hs),
                                               cpu_reps)
            surf.seed(atoms, seed=1)
            surf.step(settle)
            ctx.finish()
            res["constraint"] = _timed_gpu(ctx, lambda: surf.step(1), "constraint", repeats=repeats)
            cam = _camera(atoms, surf.params()["radius"])
            res["render"] = _timed_gpu(ctx, lambda: surf.render_texture(cam, *RENDER_SIZE), "render",
                                       repeats=repeats)
            if search:
                nb = Neighbours(surf, resolution=512, radius=0.7, seed=1)
                try:
                    nb.set_bounds_from_atoms(atoms, margin=surf.params()["radius"] + 1.0)
                    res["repulsion_search"] = _stat_samples(lambda: nb.stats()["search_ms"], nb.step, repeats)
                    info["search_point_size"] = nb.stats().get("point_size")
                finally:
                    nb.release()
            s = surf.read(("position",))
            info["lost_fraction"] = round(float(np.mean(s["status"] == 1)), 4)
        finally:
            surf.release()
    for k, (t, c) in res.items():
        t.label = c.label = k
    return res, info


def unique_cells_and_keys(atoms, cell=CELL, radius=3.0):
    """(unique grid cells, unique Eq 53 keys Bx p1 + By p2 + Bz p3) of the
    cells method A fills: the cells of each atom's box [a - r, a + r]. Two
    distinct cells with one key share a bucket whatever the hash size, and
    the collision filter (which compares keys) cannot tell them apart."""
    x = np.asarray(atoms, np.float64)
    lo = np.floor((x - radius) / cell).astype(np.int64)
    hi = np.floor((x + radius) / cell).astype(np.int64)
    span = int((hi - lo).max()) + 1
    d = np.stack(np.meshgrid(*[np.arange(span)] * 3, indexing="ij"), -1).reshape(-1, 3)
    codes = []
    for off in d:
        c = lo + off
        ok = np.all(c <= hi, axis=1)
        c = c[ok] + (1 << 20)
        codes.append((c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2])
    u = np.unique(np.concatenate(codes))
    m = (1 << 21) - 1
    cells = np.stack([(u >> 42) & m, (u >> 21) & m, u & m], -1) - (1 << 20)
    keys = cells @ np.array([11113, 12979, 13513], np.int64)
    return len(u), len(np.unique(keys))


def growth_exponent(xs, ys, fraction=UPPER_FRACTION):
    """(slope, points used, first x used) of log y over log x on the upper
    part of the range."""
    pts = [(x, y) for x, y in zip(xs, ys) if y and y > 0 and np.isfinite(y)]
    if len(pts) < 2:
        return float("nan"), len(pts), None
    m = max(min(3, len(pts)), int(math.ceil(fraction * len(pts))))
    use = pts[-m:]
    lx = np.log([p[0] for p in use])
    ly = np.log([p[1] for p in use])
    return float(np.polyfit(lx, ly, 1)[0]), len(use), use[0][0]


def run(out, backend=None, quick=False, repeats=None):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    repeats = int(repeats or (3 if quick else 5))
    parts = PARTICLES_QUICK if quick else PARTICLES
    atom_counts = ATOMS_QUICK if quick else ATOMS
    search_max = SEARCH_MAX_PARTICLES_QUICK if quick else SEARCH_MAX_PARTICLES
    rows = []
    spacing = rest_spacing()
    load0 = load_average()
    with Context(backend=backend) as ctx:
        renderer = renderer_line(ctx)
        base_atoms = default_rest_atoms(seed=0, count=100)
        for n in parts:
            res, info = _measure_point(ctx, base_atoms, n, HASH_SIZE, repeats, search=n <= search_max,
                                       settle=5 if quick else 10)
            for stage, t in res.items():
                rows.append(dict(sweep="particles", particles=n, atoms=len(base_atoms), hash_size=HASH_SIZE,
                                 stage=stage, **_trow(*t), **info))
        for na in atom_counts:
            atoms = lattice_blob(na, spacing)
            hsz = max(HASH_SIZE, int(round(HASH_SIZE * na / 100)))
            res, info = _measure_point(ctx, atoms, ATOM_SWEEP_PARTICLES, hsz, repeats, search=False,
                                       settle=5 if quick else 10)
            for stage, t in res.items():
                rows.append(dict(sweep="atoms", particles=ATOM_SWEEP_PARTICLES, atoms=na, hash_size=hsz,
                                 stage=stage, **_trow(*t), **info))
    fits = _fits(rows)
    write_csv(out / "scaling.csv", rows)
    write_csv(out / "exponents.csv", fits)
    _plots(out, rows, fits)
    _report(out, rows, fits, renderer, repeats, quick, spacing, search_max, (load0, load_average()))
    return 0




def _trow(t, c):
    return {"median_ms": round(t.median, 4), "q1_ms": round(t.q1, 4), "q3_ms": round(t.q3, 4),
            "n": len(t.samples_ms), "method": t.method, "cpu_median_ms": round(c.median, 4),
            "cpu_q1_ms": round(c.q1, 4), "cpu_q3_ms": round(c.q3, 4)}


def _fits(rows):
    out = []
    for sweep, xkey in (("particles", "particles"), ("atoms", "atoms")):
        for stage in STAGES:
            sel = sorted((r for r in rows if r["sweep"] == sweep and r["stage"] == stage), key=lambda r: r[xkey])
            pts = [(r[xkey], r["median_ms"]) for r in sel]
            if len(pts) < 2:
                continue
            k, used, x0 = growth_exponent([p[0] for p in pts], [p[1] for p in pts])
            kc, _, _ = growth_exponent([r[xkey] for r in sel], [r["cpu_median_ms"] for r in sel])
            out.append({"sweep": sweep, "stage": stage, "exponent": round(k, 3), "exponent_cpu": round(kc, 3),
                        "expected": EXPECTED[sweep][stage],
                        "points_used": used, "from": x0, "to": pts[-1][0],
                        "ms_at_max": round(pts[-1][1], 3)})
    return out


def _plots(out, rows, fits):
    _plot(out / "scaling.png", rows, fits, "median_ms", "q1_ms", "q3_ms", "exponent", "ms per frame (stage, wall)")
    _plot(out / "scaling_cpu.png", rows, fits, "cpu_median_ms", "cpu_q1_ms", "cpu_q3_ms", "exponent_cpu",
          "process CPU ms per frame (stage, all threads)")


def _plot(path, rows, fits, med, q1, q3, expkey, ylabel):
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    for ax, sweep in zip(axes, ("particles", "atoms")):
        for stage in STAGES:
            pts = sorted((r[sweep], r[med], r[q1], r[q3]) for r in rows
                         if r["sweep"] == sweep and r["stage"] == stage)
            if not pts:
                continue
            x = np.array([p[0] for p in pts], float)
            y = np.array([p[1] for p in pts], float)
            fit = next((f for f in fits if f["sweep"] == sweep and f["stage"] == stage), None)
            lab = STAGE_LABEL[stage] + (f"  (k = {fit[expkey]:.2f})" if fit else "")
            line, = ax.plot(x, np.maximum(y, 1e-4), "o-", ms=4, label=lab)
            ax.fill_between(x, np.maximum([p[2] for p in pts], 1e-4), np.maximum([p[3] for p in pts], 1e-4),
                            color=line.get_color(), alpha=0.15)
            if fit and fit["from"] is not None and np.isfinite(fit[expkey]):
                sel = x >= fit["from"]
                x0, y0 = x[sel][0], y[sel][0]
                xx = x[sel]
                ax.plot(xx, y0 * (xx / x0) ** fit[expkey], ":", color=line.get_color(), lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("surface particles" if sweep == "particles" else "fluid atoms")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{sweep} sweep" + (" (100 atoms, hash 6067)" if sweep == "particles"
                                          else f" ({ATOM_SWEEP_PARTICLES} particles, hash 6067 n/100)"))
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    plots.save(fig, path, dpi=110)


def _report(out, rows, fits, renderer, repeats, quick, spacing, search_max, loads=(None, None)):
    L = ["# Scaling: time per frame against particle and atom counts\n"]
    L.append(f"- Renderer: {renderer}")
    L.append(f"- Machine: {machine_line()}; load average (1, 5, 15 min) at start {loads[0]}, at end {loads[1]} "
             "(the machine is shared: other processes on its 2 cores add noise)")
    L.append("- Timing: CPU stages perf_counter; GPU stages glFinish + perf_counter (GL timer queries miss "
             "llvmpipe's deferred rasterisation); hash upload and repulsion search from the library's stats "
             "(upload_ms, search_ms: glFinish-fenced with timing on); median (IQR) over "
             f"{repeats} repetitions after a warm-up (fewer for the CPU stages at >= 30000 atoms). "
             "Beside it, in the same repetitions, the process CPU time (time.process_time: all threads, "
             "llvmpipe's rasteriser threads included, glFinish inside): on this shared machine other processes "
             "stretch the wall clock by whatever share of the 2 cores they take at that moment, and a sweep "
             "runs over minutes, so wall-clock exponents inherit the load's drift; CPU time does not (it counts "
             "both cores' work, so it is up to 2 x the wall time of a well-parallelised GPU stage).")
    L.append("- " + ("QUICK run (smoke sizes): indicative only." if quick else "Full run."))
    L.append(f"- Particle sweep: {sorted({r['particles'] for r in rows if r['sweep'] == 'particles'})} particles, "
             "default_rest_atoms(seed 0, 100 atoms), method A, cell 1.5, hash 6067; repulsion search only "
             f"up to {search_max} particles (resolution 512, h' 0.7: its pass 2 draws one sprite per particle, "
             "and a software rasteriser pays each sprite's pixels).")
    L.append(f"- Atom sweep: {sorted({r['atoms'] for r in rows if r['sweep'] == 'atoms'})} atoms on a cubic lattice "
             f"at the rest spacing (m / rho0)^(1/3) = {spacing:.3f}, the atoms nearest the centre (a ball, "
             f"constant density), hash size 6067 n / 100, {ATOM_SWEEP_PARTICLES} particles seeded on it.")
    L.append(f"- Growth exponent: least-squares slope of log t over log n over the upper "
             f"{int(100 * UPPER_FRACTION)} % of each sweep's points (at least 3); `exponent` from the wall "
             "clock, `exponent_cpu` from the process CPU time. Plots: scaling.png (wall), scaling_cpu.png (CPU).\n")
    L.append("## Growth exponents\n")
    L.append(markdown_table(fits))
    L.append("expected: 1 for a stage linear in the swept count, 0 for one that does not depend on it.\n")
    notes = []
    for f in fits:
        if f["expected"] == 1 and np.isfinite(f["exponent"]) and abs(f["exponent"] - 1) > 0.25:
            notes.append(f"- {f['sweep']} / {f['stage']}: k = {f['exponent']:.2f} (wall), "
                         f"{f['exponent_cpu']:.2f} (CPU time), away from 1.")
    if notes:
        L.append("Stages away from linear:\n")
        L += notes
        L.append("")
    for sweep, key in (("particles", "particles"), ("atoms", "atoms")):
        L.append(f"## {sweep} sweep (median ms per stage)\n")
        xs = sorted({r[key] for r in rows if r["sweep"] == sweep})
        tab = []
        for x in xs:
            rr = [r for r in rows if r["sweep"] == sweep and r[key] == x]
            row = {key: x}
            for stage in STAGES:
                m = next((r for r in rr if r["stage"] == stage), None)
                row[stage] = m["median_ms"] if m else ""
            info = rr[0] if rr else {}
            row["elements"] = info.get("added_elements", "")
            if sweep == "atoms":
                row["unique cells"] = info.get("unique_grid_cells", "")
                row["unique keys"] = info.get("unique_keys", "")
                row["collision %"] = info.get("collision_pct", "")
                row["elts/grid cell"] = info.get("avg_elts_nonempty_grid", "")
            row["elts/hash cell"] = info.get("avg_elts_nonempty_hash", "")
            row["lost"] = info.get("lost_fraction", "")
            tab.append(row)
        L.append(markdown_table(tab))
    L += _notes(rows, fits)
    (out / "report.md").write_text("\n".join(L) + "\n")


def _notes(rows, fits):
    """Data-driven remarks on the exponents."""
    L = ["## Notes\n"]
    fit = {(f["sweep"], f["stage"]): f for f in fits}
    ar = sorted((r for r in rows if r["sweep"] == "atoms" and r["stage"] == "constraint"), key=lambda r: r["atoms"])
    if len(ar) >= 2:
        a0, a1 = ar[0], ar[-1]
        k = fit.get(("atoms", "constraint"), {}).get("exponent", float("nan"))
        kc = fit.get(("atoms", "constraint"), {}).get("exponent_cpu", float("nan"))
        L.append(
            f"- Constraint pass against atoms (k = {k:.2f} wall, {kc:.2f} CPU; expected 0 at "
            f"{ATOM_SWEEP_PARTICLES} particles): "
            f"elements per nonempty hash cell go from {a0['avg_elts_nonempty_hash']} ({a0['atoms']} atoms) to "
            f"{a1['avg_elts_nonempty_hash']} ({a1['atoms']} atoms), per grid cell from "
            f"{a0['avg_elts_nonempty_grid']} to {a1['avg_elts_nonempty_grid']} (the blob's surface-to-volume "
            f"ratio falls), and collisions reach {a1['collision_pct']} % although the hash size grows with the "
            f"atoms (6067 n / 100).")
        kc = [(r["atoms"], r["unique_grid_cells"] - r["unique_keys"], r["unique_grid_cells"]) for r in ar]
        big = [t for t in kc if t[1] > 0]
        if big:
            (n0, d0, u0), (n1, d1, u1) = big[0], big[-1]
            L.append(
                "  The collisions at large n are key collisions of Eq 53 itself: "
                + f"{n0} atoms: {u0} unique cells but {u0 - d0} distinct keys"
                + (f"; {n1} atoms: {u1} cells, {u1 - d1} keys" if len(big) > 1 else "")
                + ". The key Bx p1 + By p2 + Bz p3 (p = 11113, 12979, 13513, close together) cancels for "
                "small integer differences once the world spans about 100 cells per axis; cells with one key "
                "share a bucket at any hash size and pass the collision filter (it compares keys), so a "
                "particle reads and evaluates more atoms. The pools also outgrow L2 (bench lookups: lookups "
                "cost more beyond it).")
    hb = fit.get(("atoms", "hash_build"))
    if hb:
        extra = (" Above linear: the element arrays (16 bytes x 2 pools x 125 per atom, 400 MB at 10^5 atoms) "
                 "leave the caches, a likely cause." if min(hb["exponent"], hb["exponent_cpu"]) > 1.15 else "")
        L.append(f"- Hash build against atoms: k = {hb['exponent']:.2f} (CPU {hb['exponent_cpu']:.2f}). "
                 "Method A inserts 125 elements per atom "
                 "(cell 1.5, radius 3) and fills a table as large as the hash (Theorem 2: O(n_b + n_a))." + extra)
    sp = fit.get(("atoms", "sph_step"))
    if sp and min(sp["exponent"], sp["exponent_cpu"]) > 1.1:
        L.append(f"- SPH step against atoms: k = {sp['exponent']:.2f} (CPU {sp['exponent_cpu']:.2f}), "
                 "a little above linear; a likely cause is "
                 "the ball's surface-to-volume ratio: the share of atoms with a full neighbourhood (about 41 "
                 "within h = 7 at this spacing) grows with n.")
    rd = fit.get(("particles", "render"))
    if rd:
        L.append(f"- Render against particles: k = {rd['exponent']:.2f} (CPU {rd['exponent_cpu']:.2f}; "
                 "one sprite per particle into a fixed "
                 "512 x 512 image).")
    L.append("- SPH step, hash build and upload do not depend on the particle count, nor render on the atom "
             "count (the camera frames the blob, so the sprites shrink as it grows): exponents near 0.")
    L.append("- Timings come from a machine shared with other processes (load average in the header): medians "
             "damp that noise, exponents over 1-2 decades are robust to it, single points are not.\n")
    return L
