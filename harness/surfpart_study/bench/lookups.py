"""Texture-lookup microbenchmarks: `surfpart bench lookups`.

What one texture lookup costs on this renderer, and what that says about
the constraint pass of the thesis (3.6.3 counts a "hash cell lookup" and
"atom attribute lookups", two textures each, per surface particle).

Microbenchmark (glsl/bench_lookup.frag): a fullscreen pass over a 256 x 256
target (65536 fragments, the thesis' particle count) whose fragments make N
lookups (N a compile-time define, so the loop is fixed) into one pool
texture and sum the results into the output. Variants:
  dependent    pointer chase: each address decoded from the previous fetch
               (table -> pool carried on) | independent: from the fragment
               index and the loop counter only
  addressing   texture() at sp_texel_uv's normalised texel centre, nearest
               filtering (SM 3.0) | texelFetch at ivec2 (shift and mask)
  format       RGBA32F | RGBA16F pool
  footprint    4 KiB ... 64 MiB (256 MiB for RGBA32F in the full run), and
  order        hash order (neighbouring fragments read neighbouring
               texels) | shuffled (a seeded pseudo-random permutation).
Both orders and both dependencies visit the same texels in the same order
(see the shader's header); a pass's base offset rotates between
repetitions so the whole pool streams through the caches.

ns per lookup = slope over N of the pass time, / fragments, with N = 0 (the
same pass without lookups) as the baseline; the per-N values
(t(N) - t(0)) / (N F) are in the CSV too. Timing: glFinish + perf_counter
(timing.py: GL timer queries miss llvmpipe's deferred rasterisation), the N
values of one configuration interleaved round by round after a warm-up;
median over rounds, IQR of the per-round slopes.

Thesis relation: the real constraint step at 65536 particles, hash method A,
cell 1.5, hash size 6067 on default_rest_atoms, against the same step with
an empty hash (zero atoms: every bucket empty, F = 0 everywhere, the pools
never read) - the no-lookup floor - and against floor + the lookups the
particles actually make (counted on the CPU from their positions and the
hash) times the measured ns per lookup.
"""
import math
import os
import statistics
from pathlib import Path

import numpy as np

from .common import Timing, load_average, markdown_table, machine_line, renderer_line, time_gpu, write_csv
from surfpart.gl import Context
from surfpart_study import plots
from surfpart.surface import Surface
from surfpart.spatial_hash import SpatialHash
from surfpart.atoms import default_rest_atoms
from .scaling import CpuClock
from surfpart.spatial_hash import METHODS
from surfpart_study.reference.hash import hash_cells_float32
plt = plots.plt

KiB = 1024
MiB = 1024 * KiB
TEXEL_BYTES = {"rgba32f": 16, "rgba16f": 8}
FORMATS = ("rgba32f", "rgba16f")
ORDERS = ("hash", "shuffled")
ADDRESSING = ("texture", "texelFetch")
TARGET = (256, 256)
SEED = 20060601
POOL_WIDTH_MAX = 4096
FLOAT_EXACT = 1 << 24    # sp_texel_uv is exact for indices below 2^24

FOOTPRINTS = tuple(4 * KiB * 4 ** i for i in range(8))            # 4 KiB .. 64 MiB
FOOTPRINTS_EXTRA = {"rgba32f": (256 * MiB,)}                      # 2^24 texels: the float-exact limit
FOOTPRINTS_QUICK = (16 * KiB, 1 * MiB, 16 * MiB)
LOOKUPS = (0, 1, 2, 4, 8, 16, 32, 64)
LOOKUPS_QUICK = (0, 4, 16)

# the thesis' best configuration (3.7.2, Table 2 / brief): method A, cell 1.5, hash 6067
THESIS_CFG = {"method": "A", "cell_size": 1.5, "hash_size": 6067, "particles": 65536}
LANES = 8   # llvmpipe "256 bits": 8 float lanes; a fragment loop runs max(count) over them


# ------------------------------------------------------------------ machine facts

def cache_sizes():
    """[(level, type, bytes, shared_cpu_list)] of cpu0 from sysfs."""
    out = []
    base = Path("/sys/devices/system/cpu/cpu0/cache")
    for d in sorted(base.glob("index*")):
        try:
            lvl = int((d / "level").read_text())
            typ = (d / "type").read_text().strip()
            size = (d / "size").read_text().strip()
            shared = (d / "shared_cpu_list").read_text().strip() if (d / "shared_cpu_list").exists() else ""
        except OSError:
            continue
        mult = {"K": KiB, "M": MiB, "G": 1024 * MiB}.get(size[-1:].upper(), 1)
        num = size[:-1] if size[-1:].isalpha() else size
        try:
            out.append((lvl, typ, int(float(num) * mult), shared))
        except ValueError:
            continue
    return out


def data_caches():
    """{level: bytes} for data / unified caches."""
    return {lvl: b for lvl, typ, b, _ in cache_sizes() if typ in ("Data", "Unified")}


def _fmt_bytes(b):
    for unit, s in (("GiB", 1024 * MiB), ("MiB", MiB), ("KiB", KiB)):
        if b >= s:
            v = b / s
            return f"{v:.0f} {unit}" if v == int(v) else f"{v:.3g} {unit}"
    return f"{b} B"


# ------------------------------------------------------------------ pool textures

def permutation_params(n_bits, order, seed=SEED):
    """(m1, m2, shift) of the shader's bijection A on n_bits-bit indices."""
    if order == "hash":
        return 1, 1, 31
    rng = np.random.default_rng([seed, n_bits])
    m1 = int(rng.integers(1, 1 << 23)) | 1
    m2 = int(rng.integers(1, 1 << 23)) | 1
    return m1, m2, max(1, n_bits // 2)


def perm(k, n_bits, params):
    """The shader's bench_perm in uint arithmetic (same low bits)."""
    m1, m2, s = params
    mask = np.uint64((1 << n_bits) - 1)
    x = (np.asarray(k, np.uint64) * np.uint64(m1)) & mask
    x ^= x >> np.uint64(s)
    return (x * np.uint64(m2)) & mask


def pool_shape(count):
    w = min(count, POOL_WIDTH_MAX)
    return w, count // w


def chain_texels(count, frags, order, seed=SEED):
    """Texel A(k) holds the encoded A(k + F): (lo, mid, hi, payload), float32
    (count, 4), index = lo + 2048 mid + 2048^2 hi (exact in half floats)."""
    n = count.bit_length() - 1
    params = permutation_params(n, order, seed)
    k = np.arange(count, dtype=np.uint64)
    a = perm(k, n, params)
    nxt = perm((k + np.uint64(frags)) & np.uint64(count - 1), n, params)
    tex = np.empty((count, 4), np.float32)
    tex[a, 0] = (nxt & np.uint64(2047)).astype(np.float32)
    tex[a, 1] = ((nxt >> np.uint64(11)) & np.uint64(2047)).astype(np.float32)
    tex[a, 2] = (nxt >> np.uint64(22)).astype(np.float32)
    tex[a, 3] = ((a & np.uint64(7)).astype(np.float32) * np.float32(0.125))
    return tex, params


def expected_sums(tex, count, frags, n_lookups, params, base=0):
    """What the shader writes (x component) for every fragment: float64."""
    n = count.bit_length() - 1
    i = np.arange(frags, dtype=np.uint64)
    s = i.astype(np.float64) * 1e-7
    k = (np.uint64(base) + i)
    for _ in range(n_lookups):
        a = perm(k & np.uint64(count - 1), n, params)
        s = s + tex[a.astype(np.int64), 0]
        k = k + np.uint64(frags)
    return s


# ------------------------------------------------------------------ the pass

class LookupBench:
    def __init__(self, ctx, target=TARGET):
        self.ctx = ctx
        self.w, self.h = target
        self.frags = self.w * self.h
        self.target = ctx.texture(self.w, self.h)
        self._progs = {}

    def program(self, n, dependent, addressing):
        key = (n, dependent, addressing)
        if key not in self._progs:
            self._progs[key] = self.ctx.program("fullscreen.vert", "bench_lookup.frag", defines={
                "SP_LOOKUPS": int(n), "SP_DEPENDENT": int(bool(dependent)),
                "SP_FETCH": int(addressing == "texelFetch")})
        return self._progs[key]

    def bind(self, prog, pool, count, params):
        w, h = pool.width, pool.height
        prog["u_pool"] = pool
        prog["u_pool_size"] = (float(w), float(h))
        prog["u_log2w"] = int(w.bit_length() - 1)
        prog["u_mask"] = int(count - 1)
        prog["u_m1"] = int(params[0])
        prog["u_m2"] = int(params[1])
        prog["u_shift"] = int(params[2])
        prog["u_frags"] = int(self.frags)
        prog["u_target_w"] = int(self.w)
        prog["u_base"] = 0

    def pass_fn(self, prog, n, count):
        state = {"base": 0}
        stride = n * self.frags
        ctx, target = self.ctx, self.target

        def fn():
            prog["u_base"] = int(state["base"])
            state["base"] = (state["base"] + stride) & (count - 1)
            ctx.draw(prog, target)
        return fn

    def measure(self, pool, count, params, dependent, addressing, lookups, repeats, warmup=1):
        """Interleaved rounds over the N values; returns {N: Timing} and the
        per-round slopes (ms per lookup per fragment-pass)."""
        fns, clocks = {}, {}
        for n in lookups:
            prog = self.program(n, dependent, addressing)
            self.bind(prog, pool, count, params)
            clocks[n] = CpuClock(self.ctx)
            fns[n] = clocks[n].wrap(self.pass_fn(prog, n, count))
        timings = {n: Timing(f"N={n}") for n in lookups}
        for n in lookups:
            for _ in range(warmup):
                fns[n]()
        self.ctx.finish()
        for _ in range(repeats):
            for n in lookups:
                t = time_gpu(self.ctx, fns[n], f"N={n}", repeats=1, warmup=0)
                timings[n].samples_ms.extend(t.samples_ms)
        ns = np.array(lookups, float)
        slopes = []
        for r in range(repeats):
            y = np.array([timings[n].samples_ms[r] for n in lookups])
            slopes.append(np.polyfit(ns, y, 1)[0])
        self.last_cpu = {n: clocks[n].timing(f"N={n}", warmup) for n in lookups}
        return timings, slopes

    def check(self, pool_tex, count, params, tex, dependent, addressing, n=4):
        """Reads one pass back and compares it with NumPy (the pass really
        does the lookups it claims)."""
        prog = self.program(n, dependent, addressing)
        self.bind(prog, pool_tex, count, params)
        self.ctx.draw(prog, self.target)
        got = self.target.read()[..., 0].reshape(-1).astype(np.float64)
        want = expected_sums(tex, count, self.frags, n, params)
        return float(np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))))

    def release(self):
        for p in self._progs.values():
            p.release()
        self._progs.clear()
        self.target.release()


def _fit_row(variant, footprint, count, timings, slopes, frags, lookups):
    meds = np.array([timings[n].median for n in lookups])
    ns = np.array(lookups, float)
    slope, intercept = np.polyfit(ns, meds, 1)
    sl = sorted(slopes)
    q1 = np.quantile(sl, 0.25) if sl else float("nan")
    q3 = np.quantile(sl, 0.75) if sl else float("nan")
    scale = 1e6 / frags   # ms per (lookup x pass) -> ns per lookup
    return dict(variant, footprint_bytes=int(footprint), footprint=_fmt_bytes(footprint), texels=int(count),
                ns_per_lookup=round(float(slope * scale), 4), ns_q1=round(float(q1 * scale), 4),
                ns_q3=round(float(q3 * scale), 4), baseline_ms=round(float(timings[0].median), 4)
                if 0 in timings else float("nan"), intercept_ms=round(float(intercept), 4),
                max_n=int(max(lookups)))


# ------------------------------------------------------------------ thesis relation

def _particle_lookups(positions, hs, cell, hash_size, state_width):
    """Lookups the constraint shader makes for each particle (method A):
    1 table (hash cell lookup) + count velocity-pool reads + the position
    reads of the entries whose key matches (collision filter). Also the
    8-lane lock-step counts (the loop runs max(count) over a 4x2 block)."""
    tx = hs.textures()
    table = tx["table"].reshape(-1, 4)
    keys = tx["velocity_pool"].reshape(-1, 4)[:, 3]
    p = np.asarray(positions, np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        cells = np.floor((p + np.float32(0.0)) / np.float32(cell))
    buckets = hash_cells_float32(cells, hash_size).astype(np.int64)
    f = np.float32
    key = (cells[:, 0] * f(11113) + cells[:, 1] * f(12979)) + cells[:, 2] * f(13513)
    off = table[buckets, 0].astype(np.int64)
    cnt = table[buckets, 1].astype(np.int64)
    tot = int(cnt.sum())
    owner = np.repeat(np.arange(len(p)), cnt)
    starts = np.repeat(off - np.concatenate(([0], np.cumsum(cnt)[:-1])), cnt)
    idx = np.arange(tot) + starts
    match = np.bincount(owner, weights=(keys[idx] == key[owner]).astype(np.float64),
                        minlength=len(p)).astype(np.int64) if tot else np.zeros(len(p), np.int64)
    # lock-step: llvmpipe shades 4x4 stamps as 2 vectors of 4x2 pixels (8 lanes)
    n = len(p)
    W = state_width
    H = -(-n // W)
    pad = W * (-(-H // 2) * 2)
    c2 = np.zeros(pad, np.int64)
    c2[:n] = cnt
    Hp = pad // W

    def lock(a):
        g = a.reshape(Hp // 2, 2, W // 4, 4).max(axis=(1, 3))
        return int(g.sum() * LANES)
    return {"table": n, "vel": tot, "pos": int(match.sum()),
            "per_particle_mean": float((1 + cnt + match).mean()),
            "per_particle_median": float(np.median(1 + cnt + match)),
            "atom_elements_median": float(np.median(cnt)), "matched_median": float(np.median(match)),
            "vel_lockstep": lock(c2),
            # llvmpipe turns the key test into a mask: the position fetch runs
            # for all 8 lanes on every iteration of the loop
            "pos_lockstep": lock(c2)}


class _LookupsOnly:
    """bench_atom_lookups.frag over the settled particles with the real hash
    and with the empty one: the constraint pass' lookups without its
    arithmetic. fns["real"], fns["empty"] draw one pass each."""

    def __init__(self, ctx, positions, sw, sh, hs, h0, method):
        self.ctx = ctx
        n = len(positions)
        st = np.zeros((sw * sh, 4), np.float32)
        st[:n, :3] = positions
        self._made = []
        self.pos_tex = self._tex(sw, sh, st.reshape(sh, sw, 4))
        self.target = self._tex(sw, sh, None)
        self.prog = ctx.program("fullscreen.vert", "bench_atom_lookups.frag",
                                defines={"SP_HASH_METHOD": METHODS[method.lower()], "SP_COLLISION_FILTER": 1})
        self.n, self.sw, self.sh = n, sw, sh
        self.binds = {}
        for name, h in (("real", hs), ("empty", h0)):
            tx = h.textures()
            d = h.desc
            self.binds[name] = dict(
                table=self._tex(tx["table"].shape[1], tx["table"].shape[0], tx["table"]),
                pp=self._tex(tx["position_pool"].shape[1], tx["position_pool"].shape[0], tx["position_pool"]),
                vp=self._tex(tx["velocity_pool"].shape[1], tx["velocity_pool"].shape[0], tx["velocity_pool"]),
                cell=d["cell_size"], offset=d["offset"], hash_size=d["hash_size"], radius=d["radius"])
        self.fns = {k: self._fn(k) for k in self.binds}

    def _tex(self, w, h, data):
        t = self.ctx.texture(w, h, data=data)
        self._made.append(t)
        return t

    def _bind(self, b):
        prog = self.prog
        prog["u_state_size"] = (float(self.sw), float(self.sh))
        prog["u_count"] = float(self.n)
        prog["u_position"] = self.pos_tex
        prog["u_table"] = b["table"]
        prog["u_atom_pos"] = b["pp"]
        prog["u_atom_vel"] = b["vp"]
        prog["u_table_size"] = (float(b["table"].width), float(b["table"].height))
        prog["u_pool_size"] = (float(b["pp"].width), float(b["pp"].height))
        prog["u_cell"] = float(b["cell"])
        prog["u_offset"] = float(b["offset"])
        prog["u_hash_size"] = float(b["hash_size"])
        prog["u_query_radius"] = float(b["radius"])

    def _fn(self, name):
        def fn():
            self._bind(self.binds[name])
            self.ctx.draw(self.prog, self.target)
        return fn

    def matched(self):
        """Position-pool reads the real pass made (the sum of its w)."""
        self.fns["real"]()
        return int(round(float(self.target.read()[..., 3].astype(np.float64).sum())))

    def release(self):
        self.prog.release()
        for t in self._made:
            t.release()
        self._made.clear()


def _paired(ctx, fns, rounds, warmup=2):
    """Interleaved timing: every round times each fn once (glFinish-fenced),
    so that load from other processes hits all of them alike. Returns
    {name: Timing}."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    ctx.finish()
    ts = {k: Timing(k) for k in fns}
    clocks = {k: CpuClock(ctx) for k in fns}
    wrapped = {k: clocks[k].wrap(fn) for k, fn in fns.items()}
    for _ in range(rounds):
        for k, fn in wrapped.items():
            ts[k].samples_ms += time_gpu(ctx, fn, k, repeats=1, warmup=0).samples_ms
    for k in fns:
        ts[k].cpu = clocks[k].timing(k, 0)
    return ts


def _ratio_stats(num, den):
    r = sorted(a / b for a, b in zip(num.samples_ms, den.samples_ms) if b > 0)
    return {"median": statistics.median(r), "q1": float(np.quantile(r, 0.25)), "q3": float(np.quantile(r, 0.75))}


def _interp_ns(rows, variant, footprint):
    """ns per lookup of `variant` at `footprint` (log-linear between the
    measured footprints)."""
    pts = sorted((r["footprint_bytes"], r["ns_per_lookup"]) for r in rows
                 if all(r[k] == v for k, v in variant.items()))
    if not pts:
        return float("nan")
    xs = np.log2([p[0] for p in pts])
    ys = [p[1] for p in pts]
    return float(np.interp(math.log2(max(footprint, 1)), xs, ys))


def constraint_relation(ctx, rows, rounds=21, settle=40, method="A"):
    """Real constraint step vs the no-lookup floor vs the prediction."""
    cfg = THESIS_CFG
    atoms = default_rest_atoms(seed=0, count=100)
    out = {"method": method, "cell_size": cfg["cell_size"], "hash_size": cfg["hash_size"],
           "particles": cfg["particles"]}
    with SpatialHash(method=method, hash_size=cfg["hash_size"], cell_size=cfg["cell_size"]) as hs, \
            SpatialHash(method=method, hash_size=cfg["hash_size"], cell_size=cfg["cell_size"]) as h0:
        st = hs.build(atoms)
        floor_atoms = "zero atoms"
        try:
            st0 = h0.build(np.zeros((0, 3), np.float32))
        except Exception:   # the API refuses zero atoms: one atom far from every particle
            st0 = h0.build(np.array([[300.0, 300.0, 300.0]], np.float32))
            floor_atoms = "one atom at (300, 300, 300)"
        real = Surface(ctx, particle_count=cfg["particles"], hash_method=method, seed=1)
        flo = Surface(ctx, particle_count=cfg["particles"], hash_method=method, seed=1)
        try:
            real.set_hash(hs)
            real.seed(atoms, seed=1)
            real.step(settle)
            flo.set_hash(h0)
            flo.seed(atoms, seed=1)
            flo.step(2)
            ctx.finish()
            state = real.read(("position", "velocity"))
            fl_state = flo.read(("velocity",))
            ss = real.stats()
            sw, sh = ss["state_width"], ss["state_height"]
            look = _particle_lookups(state["position"], hs, cfg["cell_size"], cfg["hash_size"], sw)
            lo = _LookupsOnly(ctx, state["position"], sw, sh, hs, h0, method)
            try:
                ts = _paired(ctx, {"real": lambda: real.step(1), "floor": lambda: flo.step(1),
                                   "lookups_real": lo.fns["real"], "lookups_empty": lo.fns["empty"]},
                             rounds)
                matched = lo.matched()
            finally:
                lo.release()
            t_real, t_floor = ts["real"], ts["floor"]
            t_real.label, t_floor.label = "constraint, real hash", "constraint, empty hash (floor)"
            only = {"real": ts["lookups_real"].row(), "empty": ts["lookups_empty"].row(),
                    "atom_lookup_ms": ts["lookups_real"].median - ts["lookups_empty"].median,
                    "matched": matched}
            ratios = {"real_over_floor": _ratio_stats(t_real, t_floor)}
            ex = Timing("x")
            ex.samples_ms = [a - b for a, b in zip(ts["lookups_real"].samples_ms, ts["lookups_empty"].samples_ms)]
            ratios["lookups_only_over_floor"] = _ratio_stats(ex, t_floor)
            ratios["cpu_real_over_floor"] = _ratio_stats(t_real.cpu, t_floor.cpu)
            exc = Timing("x")
            exc.samples_ms = [a - b for a, b in zip(ts["lookups_real"].cpu.samples_ms,
                                                    ts["lookups_empty"].cpu.samples_ms)]
            ratios["cpu_lookups_only_over_floor"] = _ratio_stats(exc, t_floor.cpu)
            cpu_rows = {k: ts[k].cpu.row() for k in ts}
        finally:
            real.release()
            flo.release()
    pool_bytes = st["pool_width"] * st["pool_height"] * 16
    foot = 2 * pool_bytes + st["table_width"] * st["table_height"] * 16
    atom_lookups = look["vel"] + look["pos"]
    atom_lock = look["vel_lockstep"] + look["pos_lockstep"]
    preds = {}
    for order in ORDERS:
        v = {"format": "rgba32f", "order": order, "dependent": False, "addressing": "texture"}
        ns = _interp_ns(rows, v, foot)
        preds[order] = {"ns_per_lookup": ns,
                        "lookup_ms": atom_lookups * ns * 1e-6,
                        "lookup_ms_lockstep": atom_lock * ns * 1e-6}
    real_ms, floor_ms = t_real.median, t_floor.median
    out["lookups_only"] = only
    out["lookups_only_matched_ok"] = only["matched"] == look["pos"]
    out.update({
        "hash_stats": {k: st[k] for k in ("added_elements", "unique_grid_cells", "nonempty_buckets",
                                          "collision_pct", "avg_elts_nonempty_grid", "avg_elts_nonempty_hash")},
        "pool_bytes_each": pool_bytes, "lookup_footprint_bytes": foot, "floor_hash": floor_atoms,
        "floor_added_elements": st0["added_elements"],
        "real": t_real.row(), "floor": t_floor.row(),
        "floor_F_zero_fraction": float(np.mean(fl_state["F"] == 0.0)),
        "real_F_positive_fraction": float(np.mean(state["F"] > 0.0)),
        "lookups": look, "atom_lookups": atom_lookups, "atom_lookups_lockstep": atom_lock,
        "predictions": preds,
        "ratio_real_over_floor": real_ms / floor_ms,
        "lookup_excess_over_floor": (real_ms - floor_ms) / floor_ms,
        "measured_atom_share": (real_ms - floor_ms) / real_ms,
    })
    out["lookups_only_over_floor"] = only["atom_lookup_ms"] / floor_ms
    out["paired_ratios"] = ratios
    out["cpu"] = cpu_rows
    out["met"] = ratios["real_over_floor"]["median"] <= 2.0
    return out


# ------------------------------------------------------------------ plots

def _plots(out, rows, per_n, caches, lookups, footprints_by_fmt):
    styles = {(False, "hash"): ("tab:blue", "-"), (False, "shuffled"): ("tab:blue", "--"),
              (True, "hash"): ("tab:red", "-"), (True, "shuffled"): ("tab:red", "--")}
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True, sharey=True)
    for r_i, fmt in enumerate(FORMATS):
        for c_i, addr in enumerate(ADDRESSING):
            ax = axes[r_i][c_i]
            for (dep, order), (col, ls) in styles.items():
                pts = sorted((r["footprint_bytes"], r["ns_per_lookup"], r["ns_q1"], r["ns_q3"]) for r in rows
                             if r["format"] == fmt and r["addressing"] == addr and r["dependent"] == dep
                             and r["order"] == order)
                if not pts:
                    continue
                x = [p[0] for p in pts]
                ax.plot(x, [p[1] for p in pts], ls, color=col, marker="o", ms=3,
                        label=f"{'dependent' if dep else 'independent'}, {order}")
                ax.fill_between(x, [p[2] for p in pts], [p[3] for p in pts], color=col, alpha=0.12)
            for lvl, b in sorted(caches.items()):
                ax.axvline(b, color="grey", ls=":", lw=1)
                ax.text(b, 1.0, f" L{lvl} {_fmt_bytes(b)}", rotation=90, va="top", ha="left", fontsize=7,
                        color="grey", transform=ax.get_xaxis_transform())
            ax.set_xscale("log", base=2)
            ax.set_title(f"{fmt}, {addr}()", fontsize=10)
            ax.grid(alpha=0.3)
            if c_i == 0:
                ax.set_ylabel("ns per lookup (slope over N)")
            if r_i == 1:
                ax.set_xlabel("pool footprint (bytes)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Texture lookup cost against pool footprint (LLC marked)")
    plots.save(fig, out / "ns_per_lookup_vs_footprint.png", dpi=110)

    # time per fragment against lookups per fragment, smallest and largest footprint
    fps = sorted({r["footprint_bytes"] for r in per_n if r["format"] == "rgba32f"})
    pick = [fps[0], fps[-1]] if len(fps) > 1 else fps
    fig, axes = plt.subplots(1, len(pick), figsize=(6 * len(pick), 4.5), squeeze=False)
    for ax, fp in zip(axes[0], pick):
        for dep in (False, True):
            for order in ORDERS:
                for addr in ADDRESSING:
                    pts = sorted((r["lookups"], r["extra_ns_per_fragment"]) for r in per_n
                                 if r["format"] == "rgba32f" and r["footprint_bytes"] == fp
                                 and r["dependent"] == dep and r["order"] == order and r["addressing"] == addr)
                    if not pts:
                        continue
                    col, _ = styles[(dep, order)]
                    ls = "-" if addr == "texelFetch" else "--"
                    mk = "o" if order == "hash" else "s"
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, marker=mk, ms=3, color=col,
                            alpha=0.9 if order == "hash" else 0.6,
                            label=f"{'dep' if dep else 'indep'}, {order}, {addr}")
        ax.set_xlabel("lookups per fragment N")
        ax.set_ylabel("t(N) - t(0), ns per fragment")
        ax.set_title(f"rgba32f pool, footprint {_fmt_bytes(fp)}")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    plots.save(fig, out / "time_vs_lookups.png", dpi=110)


def _plot_constraint(out, rel):
    labels = ["floor\n(empty hash)", "real\n(measured)", "floor + lookups\n(measured alone)"]
    vals = [rel["floor"]["median_ms"], rel["real"]["median_ms"],
            rel["floor"]["median_ms"] + rel["lookups_only"]["atom_lookup_ms"]]
    for order in ORDERS:
        p = rel["predictions"][order]
        labels.append(f"floor + predicted\n({order}, per lane)")
        vals.append(rel["floor"]["median_ms"] + p["lookup_ms"])
        labels.append(f"floor + predicted\n({order}, 8-lane)")
        vals.append(rel["floor"]["median_ms"] + p["lookup_ms_lockstep"])
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.bar(range(len(vals)), vals, color=["grey", "tab:blue", "tab:green"] + ["tab:orange"] * (len(vals) - 3))
    ax.axhline(2 * rel["floor"]["median_ms"], color="red", ls="--", lw=1, label="2 x floor (target)")
    ax.set_xticks(range(len(vals)))
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_ylabel("constraint step, ms")
    ax.set_title(f"Constraint step at {rel['particles']} particles, method {rel['method']}, "
                 f"cell {rel['cell_size']}, hash {rel['hash_size']}")
    ax.legend(fontsize=8)
    plots.save(fig, out / "constraint_vs_floor.png", dpi=110)


# ------------------------------------------------------------------ the report

KNEE_FACTORS = (1.5, 4.0)


def _variant_key(r):
    return (r["format"], r["addressing"], r["dependent"], r["order"])


def _variant_name(k):
    return f"{k[0]}, {k[1]}, {'dependent' if k[2] in (True, 'True') else 'independent'}, {k[3]}"


def _sustained_knee(pts, plateau, factor):
    """The smallest footprint from which on every measured point exceeds
    factor x plateau (a single noisy point does not make a knee)."""
    knee = None
    for fp, v in reversed(pts):
        if v > factor * plateau:
            knee = fp
        else:
            break
    return knee


def _knees(rows, caches, col="ns_per_lookup"):
    """Per variant: the plateau (median of the three smallest footprints)
    and the footprints from which on the cost stays above 1.5 x and 4 x it."""
    out = []
    for key in sorted({_variant_key(r) for r in rows}, key=str):
        pts = sorted((r["footprint_bytes"], r[col]) for r in rows if _variant_key(r) == key)
        plateau = statistics.median([p[1] for p in pts[:3]])
        row = {"variant": _variant_name(key), "plateau_ns": round(plateau, 3),
               "largest_ns": round(pts[-1][1], 3), "largest_footprint": _fmt_bytes(pts[-1][0]),
               "growth": round(pts[-1][1] / plateau, 2) if plateau > 0 else float("nan")}
        for f in KNEE_FACTORS:
            k = _sustained_knee(pts, plateau, f)
            row[f"above_{f:g}x_from"] = _fmt_bytes(k) if k else "none"
            row[f"_k{f:g}"] = k
        out.append(row)
    return out


def _pivot(rows, col="ns_per_lookup"):
    fps = sorted({r["footprint_bytes"] for r in rows})
    out = []
    for key in sorted({_variant_key(r) for r in rows}, key=str):
        row = {"variant": _variant_name(key)}
        for fp in fps:
            v = [r[col] for r in rows if _variant_key(r) == key and r["footprint_bytes"] == fp]
            row[_fmt_bytes(fp)] = round(v[0], 2) if v else ""
        out.append(row)
    return out


def _knee_summary(kn, caches):
    """A data-driven sentence on where the knees are against the caches."""
    def typical(order, f):
        ks = [r[f"_k{f:g}"] for r in kn if r["variant"].endswith(order)]
        ks = [k for k in ks if k]
        return (int(statistics.median_low(ks)), len(ks), sum(1 for r in kn if r["variant"].endswith(order))) \
            if ks else (None, 0, sum(1 for r in kn if r["variant"].endswith(order)))
    lines = []
    for order in ORDERS:
        parts = []
        for f in KNEE_FACTORS:
            k, n, tot = typical(order, f)
            parts.append(f"above {f:g} x the plateau from {_fmt_bytes(k)} on (median over the {n} of {tot} "
                         "variants that get there)" if k else f"never above {f:g} x the plateau to the end")
        lines.append(f"{order.capitalize()} order: " + "; ".join(parts) + ".")
    l2, l3 = caches.get(2), caches.get(3)
    lines.append(
        f"Caches (sysfs): L2 {_fmt_bytes(l2) if l2 else '?'} per core, L3 {_fmt_bytes(l3) if l3 else '?'}. "
        "This is a KVM guest: the L3 figure is what the hypervisor reports (the host's, shared with other "
        "guests), not what this guest can keep resident, so the knee measured here is the effective last-level "
        "capacity; the largest float-exact pool (2^24 texels: 256 MiB in RGBA32F, sp_texel_uv's limit) stays "
        "below the reported L3.")
    return " ".join(lines) + "\n"


def run(out, backend=None, quick=False, repeats=None):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lookups = LOOKUPS_QUICK if quick else LOOKUPS
    repeats = int(repeats or (3 if quick else 7))
    caches = data_caches()
    load0 = load_average()
    rows, per_n, checks = [], [], []
    with Context(backend=backend) as ctx:
        renderer = renderer_line(ctx)
        bench = LookupBench(ctx)
        frags = bench.frags
        max_tex = ctx.max_texture_size
        for fmt in FORMATS:
            fps = list(FOOTPRINTS_QUICK if quick else FOOTPRINTS + FOOTPRINTS_EXTRA.get(fmt, ()))
            for fp in fps:
                count = fp // TEXEL_BYTES[fmt]
                w, h = pool_shape(count)
                if count > FLOAT_EXACT or h > max_tex:
                    continue
                for order in ORDERS:
                    tex, params = chain_texels(count, frags, order)
                    pool = ctx.texture(w, h, fmt=fmt, data=tex.reshape(h, w, 4))
                    try:
                        if fp == fps[0] or (quick and fp == fps[-1]):
                            for dep in (False, True):
                                for addr in ADDRESSING:
                                    err = bench.check(pool, count, params, tex, dep, addr)
                                    checks.append({"format": fmt, "footprint": _fmt_bytes(fp), "order": order,
                                                   "dependent": dep, "addressing": addr,
                                                   "max_rel_error": err, "ok": err < 1e-5})
                        for dep in (False, True):
                            for addr in ADDRESSING:
                                variant = {"format": fmt, "order": order, "dependent": dep, "addressing": addr}
                                timings, slopes = bench.measure(pool, count, params, dep, addr, lookups, repeats)
                                row = _fit_row(variant, fp, count, timings, slopes, frags, lookups)
                                cpu_meds = [bench.last_cpu[n].median for n in lookups]
                                row["ns_per_lookup_cpu"] = round(float(np.polyfit(
                                    np.array(lookups, float), cpu_meds, 1)[0] * 1e6 / frags), 4)
                                rows.append(row)
                                t0 = timings[0].median if 0 in timings else 0.0
                                for n in lookups:
                                    t = timings[n]
                                    per_n.append(dict(variant, footprint_bytes=fp, footprint=_fmt_bytes(fp),
                                                      lookups=n, median_ms=round(t.median, 4),
                                                      q1_ms=round(t.q1, 4), q3_ms=round(t.q3, 4),
                                                      samples=len(t.samples_ms),
                                                      extra_ns_per_fragment=round((t.median - t0) * 1e6 / frags, 3),
                                                      ns_per_lookup=round((t.median - t0) * 1e6 / (n * frags), 4)
                                                      if n else float("nan"),
                                                      method=t.method,
                                                      cpu_median_ms=round(bench.last_cpu[n].median, 4)))
                    finally:
                        pool.release()
                        del tex
        bench.release()
        rel = constraint_relation(ctx, rows, rounds=7 if quick else 31, settle=10 if quick else 40)
    write_csv(out / "lookups.csv", rows)
    write_csv(out / "lookups_per_n.csv", per_n)
    write_csv(out / "checks.csv", checks)
    rel_rows = [dict(rel["real"], what="real hash (method A, cell 1.5, hash 6067)"),
                dict(rel["floor"], what=f"floor: {rel['floor_hash']}, pools never read")]
    write_csv(out / "constraint.csv", rel_rows)
    import json
    (out / "constraint.json").write_text(json.dumps(rel, indent=1, default=str) + "\n")
    _plots(out, rows, per_n, caches, lookups, None)
    _plot_constraint(out, rel)
    _report(out, rows, rel, caches, renderer, lookups, repeats, quick, checks, frags, (load0, load_average()))
    return 0




def _report(out, rows, rel, caches, renderer, lookups, repeats, quick, checks, frags, loads=(None, None)):
    rel_rounds = rel["real"]["n"]
    L = []
    L.append("# Texture-lookup microbenchmarks\n")
    L.append(f"- Renderer: {renderer}")
    L.append(f"- Machine: {machine_line()}; caches (cpu0 sysfs): " + ", ".join(
        f"L{lvl} {typ} {_fmt_bytes(b)} (cpus {sh})" for lvl, typ, b, sh in cache_sizes()))
    L.append(f"- LP_NUM_THREADS: {os.environ.get('LP_NUM_THREADS', '(unset: one rasteriser thread per core)')}; "
             f"load average (1, 5, 15 min) at start {loads[0]}, at end {loads[1]} (the machine is shared: "
             "other processes on its 2 cores add noise)")
    L.append("- Timing: glFinish + perf_counter around each pass (GL timer queries miss llvmpipe's "
             f"deferred rasterisation); one warm-up pass per N, then {repeats} rounds, each round timing "
             f"every N once (interleaved); medians, IQR over the per-round slopes. The constraint comparison: "
             f"{rel_rounds} interleaved rounds of real step, floor step and the two lookups-only passes.")
    L.append(f"- Pass: fullscreen {TARGET[0]} x {TARGET[1]} = {frags} fragments, N in {list(lookups)} "
             "(a compile-time define); ns per lookup = least-squares slope of the pass time over N / fragments "
             "(the N = 0 pass is the same pass without lookups).")
    L.append("- " + ("QUICK run (smoke sizes): numbers are indicative only." if quick else "Full run."))
    ok = all(c["ok"] for c in checks)
    L.append(f"- Read-back check of the shader against NumPy: {'all ok' if ok else 'FAILED'} "
             f"({len(checks)} configurations, N = 4).\n")

    L.append("## ns per lookup (slope over N), variant x pool footprint\n")
    L.append(markdown_table(_pivot(rows)))
    L.append("Per-round spread (q1/q3 of the per-round slopes), the N = 0 baseline and the per-N values: "
             "lookups.csv and lookups_per_n.csv.\n")
    L.append("The same in process CPU time (time.process_time over the same passes: all threads of this "
             "process, llvmpipe's rasteriser threads included, glFinish inside; other processes on the shared "
             "machine stretch the wall clock, not this):\n")
    L.append(markdown_table(_pivot(rows, "ns_per_lookup_cpu")))
    cw = [r["ns_per_lookup_cpu"] / r["ns_per_lookup"] for r in rows if r["ns_per_lookup"] > 0]
    if cw:
        L.append(f"CPU / wall per lookup: median {statistics.median(cw):.2f} (2 would mean both cores busy "
                 "for the whole pass, 1 one core's worth of work or the other core taken by other processes).\n")
    L.append("## Plateau, growth and the cache knee\n")
    L.append("plateau = median of the three smallest footprints; 'above f x from' = the smallest footprint from "
             "which on every measured footprint costs more than f x the plateau.\n")
    kn = _knees(rows, caches)
    L.append("Wall clock:\n")
    L.append(markdown_table([{k: v for k, v in r.items() if not k.startswith("_")} for r in kn]))
    L.append(_knee_summary(kn, caches))
    knc = _knees(rows, caches, "ns_per_lookup_cpu")
    L.append("Process CPU time (less disturbed by the other processes on the machine):\n")
    L.append(markdown_table([{k: v for k, v in r.items() if not k.startswith("_")} for r in knc]))
    L.append(_knee_summary(knc, caches).split(" Caches (sysfs)")[0] + "\n")

    # side by side ratios at the largest and smallest common footprint
    L.append("## Side-by-side ratios\n")
    L.append(markdown_table(_ratios(rows)))

    L.append("## Relation to the thesis (3.6.3, 3.7.2)\n")
    r = rel
    hs = r["hash_stats"]
    lk = r["lookups"]
    L.append(f"Configuration: {r['particles']} particles, method {r['method']}, cell {r['cell_size']}, hash "
             f"{r['hash_size']}, default_rest_atoms(seed 0, 100 atoms); hash: {hs['added_elements']} elements, "
             f"{hs['unique_grid_cells']} unique cells, {hs['nonempty_buckets']} nonempty buckets, collisions "
             f"{hs['collision_pct']:.2f} %, avg elements per nonempty hash cell {hs['avg_elts_nonempty_hash']:.2f} "
             f"(thesis Table 2: 7.85). Pools {_fmt_bytes(r['pool_bytes_each'])} each; table + 2 pools "
             f"{_fmt_bytes(r['lookup_footprint_bytes'])}.\n")
    L.append(f"Lookups the particles make (counted on the CPU from their positions after settling): "
             f"{lk['table']} hash cell lookups, {lk['vel']} velocity-pool and {lk['pos']} position-pool atom "
             f"attribute lookups (collision filter: positions only for entries of the particle's own cell); "
             f"per particle mean {lk['per_particle_mean']:.2f}, median {lk['per_particle_median']:.0f} "
             f"(median bucket {lk['atom_elements_median']:.0f} elements; thesis: median 12 accessed). "
             f"On 8 lock-step lanes (the loop runs max(count) over a 4x2 block, both pools): "
             f"{r['atom_lookups_lockstep']} atom lookups.\n")
    rows_c = [dict(r["real"], what="real hash"), dict(r["floor"], what=f"floor ({r['floor_hash']})")]
    L.append(markdown_table(rows_c, ["what", "median_ms", "q1_ms", "q3_ms", "n", "method"]))
    L.append(f"Floor check: F = 0 at {100 * r['floor_F_zero_fraction']:.1f} % of the floor's particles "
             f"(F > 0 at {100 * r['real_F_positive_fraction']:.1f} % with the real hash).\n")
    pr = []
    for order, p in r["predictions"].items():
        src = f"independent, texture(), rgba32f, {order}, at {_fmt_bytes(r['lookup_footprint_bytes'])}"
        pr.append({"ns/lookup from": src,
                   "ns_per_lookup": round(p["ns_per_lookup"], 3),
                   "predicted lookup ms (per lane)": round(p["lookup_ms"], 3),
                   "predicted lookup ms (8-lane)": round(p["lookup_ms_lockstep"], 3),
                   "predicted step ms (per lane)": round(r["floor"]["median_ms"] + p["lookup_ms"], 3),
                   "predicted step ms (8-lane)": round(r["floor"]["median_ms"] + p["lookup_ms_lockstep"], 3)})
    L.append(markdown_table(pr))
    lo = r["lookups_only"]
    L.append(f"Lookups alone (glsl/bench_atom_lookups.frag: the same particles, the same atom_lookup.glsl walk "
             f"and collision filter, the visit only sums what it read): {lo['real']['median_ms']:.2f} ms with the "
             f"real hash, {lo['empty']['median_ms']:.2f} ms with the empty one, so the atom attribute lookups cost "
             f"{lo['atom_lookup_ms']:.2f} ms = {1e6 * lo['atom_lookup_ms'] / max(1, r['atom_lookups']):.2f} ns per "
             f"lane lookup, {1e6 * lo['atom_lookup_ms'] / max(1, r['atom_lookups_lockstep']):.2f} ns per 8-lane "
             f"lock-step lookup (position reads the pass counted: {lo['matched']}, CPU count {lk['pos']}: "
             f"{'equal' if r['lookups_only_matched_ok'] else 'DIFFERENT'}).\n")
    meas = r["real"]["median_ms"] - r["floor"]["median_ms"]
    L.append(f"Measured atom-lookup share of the constraint step: (real - floor) / real = "
             f"{100 * r['measured_atom_share']:.1f} % ({meas:.2f} ms of {r['real']['median_ms']:.2f} ms). "
             "The difference also holds the per-atom arithmetic of Eq 36-38 (sp_visit_atom), the loop and "
             "the key test, which the floor skips with the pools; the prediction counts lookups only, so "
             "measured - predicted is roughly that arithmetic and divergence.\n")
    L.append(f"Decomposition of the real step: floor {r['floor']['median_ms']:.2f} ms + atom attribute lookups "
             f"{lo['atom_lookup_ms']:.2f} ms (measured alone) + the rest {meas - lo['atom_lookup_ms']:.2f} ms "
             f"(per-atom kernel arithmetic, Eq 36-38, loop and divergence): lookups are "
             f"{100 * lo['atom_lookup_ms'] / r['real']['median_ms']:.0f} % of the step.\n")
    L.append("### Target: atom-lookup cost within a factor 2 of the no-lookup floor\n")
    pr_ = r["paired_ratios"]
    a_, b_ = pr_["real_over_floor"], pr_["lookups_only_over_floor"]
    L.append(f"real / floor = {a_['median']:.2f} (median of the per-round ratios, IQR {a_['q1']:.2f}-{a_['q3']:.2f}; "
             f"ratio of the medians {r['ratio_real_over_floor']:.2f}; lookup excess (real - floor) / floor = "
             f"{r['lookup_excess_over_floor']:.2f}): **{'met' if r['met'] else 'not met'}** "
             "(read as real step <= 2 x floor step, same run, same context, rounds interleaved). Read instead "
             f"as the atom attribute lookups alone (measured with bench_atom_lookups.frag) against the floor: "
             f"{b_['median']:.2f} x the floor (IQR {b_['q1']:.2f}-{b_['q3']:.2f}; "
             f"{'within' if b_['median'] <= 2 else 'beyond'} a factor 2).\n")
    c_, d_ = pr_["cpu_real_over_floor"], pr_["cpu_lookups_only_over_floor"]
    L.append(f"In process CPU time (same rounds): real / floor = {c_['median']:.2f} (IQR {c_['q1']:.2f}-"
             f"{c_['q3']:.2f}), lookups alone / floor = {d_['median']:.2f} (IQR {d_['q1']:.2f}-{d_['q3']:.2f}); "
             f"medians real {r['cpu']['real']['median_ms']:.2f} ms, floor {r['cpu']['floor']['median_ms']:.2f} ms, "
             f"lookups-only passes {r['cpu']['lookups_real']['median_ms']:.2f} / "
             f"{r['cpu']['lookups_empty']['median_ms']:.2f} ms.\n")
    L.append(_why(r))
    (out / "report.md").write_text("\n".join(L) + "\n")


def _why(r):
    lk = r["lookups"]
    s = [f"Why: the floor's fragment makes 1 hash cell lookup and 2 state reads and writes 3 targets, "
         f"then leaves by the F = 0 branch; the real one adds {lk['per_particle_mean'] - 1:.1f} atom attribute "
         "lookups per particle on average plus the kernel arithmetic of each atom within reach, and on "
         "llvmpipe the bucket loop of a 4x2 block of fragments runs as long as its longest bucket. ",
         "Each lookup is a gather on the CPU (no texture cache beyond the CPU's, latency hidden only by its "
         "out-of-order window, not by other warps), and "
         + _footprint_note(r["lookup_footprint_bytes"])]
    s.append(" For scale: the thesis gives a no-lookup number only at cell size 6 (3.7.2, Table 2: "
             "eliminating the atom position lookups took the whole frame from 35.09 fps to 93.55 fps on its "
             "GeForce 6800 GT, a factor 2.67), so by the same reading its hardware missed a factor 2 there too.")
    return "".join(s) + "\n"


def _footprint_note(foot):
    l2 = data_caches().get(2)
    if l2 and foot <= l2:
        return (f"the {_fmt_bytes(foot)} of table and pools fit in L2 ({_fmt_bytes(l2)}), so the cost is the "
                "gather and its address arithmetic, not memory.")
    return f"the {_fmt_bytes(foot)} of table and pools exceed L2, so part of the cost is memory."


def _ratios(rows):
    """Side by side: dependent / independent, texture / texelFetch, 16f / 32f,
    shuffled / hash, at each footprint, averaged over the other factors."""
    out = []
    fps = sorted({r["footprint_bytes"] for r in rows})
    idx = {(r["format"], r["addressing"], r["dependent"], r["order"], r["footprint_bytes"]): r["ns_per_lookup"]
           for r in rows}
    pairs = [("dependent / independent", 2, True, False), ("texture / texelFetch", 1, "texture", "texelFetch"),
             ("rgba16f / rgba32f", 0, "rgba16f", "rgba32f"), ("shuffled / hash", 3, "shuffled", "hash")]
    for fp in fps:
        row = {"footprint": _fmt_bytes(fp)}
        for name, pos, a, b in pairs:
            rs = []
            for k, v in idx.items():
                if k[4] != fp or k[pos] != a:
                    continue
                kb = list(k)
                kb[pos] = b
                vb = idx.get(tuple(kb))
                if vb and vb > 0 and v > 0:
                    rs.append(v / vb)
            row[name] = round(float(np.exp(np.mean(np.log(rs)))), 3) if rs else ""
        out.append(row)
    return out
