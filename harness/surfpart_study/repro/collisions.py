"""The collision percentages of Tables 1-4 (3.7.2) that Eq 53 cannot
reproduce: the rows whose printed value lies outside both our spread (Eq 53
exact, 40 relaxed blobs in random poses) and the ball model (Eq 53 on a ball
of the thesis' cell count), as repro.tables computes them. For each such row
`causes` tests, with numbers, the candidate causes:

- arithmetic: the printed percentage recomputed from the printed unique-cell
  and nonempty-bucket columns, 100 (1 - nonempty / unique);
- a uniformly random hash: the expected nonempty buckets of the printed
  cells in the printed buckets, its standard deviation and the z-score of
  the printed count (the thesis' hash behaving like a random one, not like
  the linear Eq 53);
- float rounding of Eq 53: our float hash (csrc/hash.c, DEVIATIONS N-HASH-1)
  with the seed-0 blob moved OFFSETS units from the origin along the
  diagonal, where the sum of Eq 53 leaves the exact range 2^24 and rounds;
- geometry: the shortest offset d with d . (p1, p2, p3) = 0 mod h (the only
  way two cells of the linear Eq 53 share a bucket) against the diameter of
  a ball of the printed cell count.
The rows: those repro.tables flags (more than 10 % from ours). A cause fits by the rule in `_fits`; a row none fits is not reproducible.
"""
import math

import numpy as np

from surfpart.spatial_hash import SpatialHash

RADIUS = 3.0
OFFSETS = (0.0, 250.0, 500.0, 750.0, 1000.0, 1250.0, 1500.0, 2000.0, 3000.0, 4000.0)
REL_FIT = 0.15          # a model fits a printed percentage within 15 % of it ...
ABS_FIT = 0.5           # ... or within half a point
Z_FIT = 3.0             # a random hash fits a printed count within 3 standard deviations
PRIMES = (11113, 12979, 13513)


def _in(v, lo, hi, slack=1e-9):
    return lo - slack <= v <= hi + slack


def _fits(model, printed):
    return abs(model - printed) <= max(REL_FIT * abs(printed), ABS_FIT)


def uniform_nonempty(unique, hash_size):
    """Mean and standard deviation of the nonempty buckets when `unique`
    cells fall into `hash_size` buckets independently and uniformly (the
    occupancy distribution)."""
    n, h = int(unique), float(hash_size)
    a, b = (1 - 1 / h) ** n, (1 - 2 / h) ** n
    mean = h * (1 - a)
    var = h * (h - 1) * b + h * a - h * h * a * a
    return mean, math.sqrt(max(var, 0.0))


def shortest_offset(hash_size, span=16):
    r = np.arange(-span, span + 1)
    dx, dy, dz = np.meshgrid(r, r, r, indexing="ij")
    key = (dx * PRIMES[0] + dy * PRIMES[1] + dz * PRIMES[2]) % int(hash_size)
    n2 = dx * dx + dy * dy + dz * dz
    hit = (key == 0) & (n2 > 0)
    return float(math.sqrt(n2[hit].min())) if hit.any() else None


def _float_offsets(x, method, hash_size, cell):
    out = []
    for off in OFFSETS:
        with SpatialHash(method=method, hash_size=int(hash_size), cell_size=float(cell), radius=RADIUS) as sh:
            st = sh.build((np.asarray(x, np.float64) + off).astype(np.float32))
        out.append((off, float(st["collision_pct"])))
    return out


def unexplained_rows(tables, flag_pct=10.0):
    """(table, row) of every row whose printed collision percentage differs
    from ours by more than flag_pct percent and which Eq 53 cannot reproduce
    (outside our spread and the ball model)."""
    out = []
    for name, rows in tables.items():
        for r in rows:
            t, d = r["collision_pct_thesis"], r["collision_pct_diff_pct"]
            if t is None or (d is not None and abs(d) <= flag_pct):
                continue
            if _in(t, r["collision_pct_spread_min"], r["collision_pct_spread_max"]):
                continue
            if _in(t, r["collision_pct_ball_thesis_size_min"], r["collision_pct_ball_thesis_size_max"]):
                continue
            out.append((name, r))
    return out


def causes(tables, blobs):
    """One dict per unexplained row: the numbers of every candidate cause,
    which fit, and the cause text (see the module text)."""
    x0 = blobs[0]
    res = []
    for name, r in unexplained_rows(tables):
        t, u, h, cell = (r["collision_pct_thesis"], r["unique_grid_cells_thesis"], r["hash_size"],
                         r["cell_size"])
        ne = r["nonempty_buckets_thesis"]
        recomputed = 100.0 * (1.0 - ne / u)
        mean, sd = uniform_nonempty(u, h)
        z = (ne - mean) / sd if sd > 0 else float("inf")
        uni_pct = 100.0 * (1.0 - mean / u)
        fl = _float_offsets(x0, r["method"], h, cell)
        best_off, best = min(fl, key=lambda p: abs(p[1] - t))
        sc = shortest_offset(h)
        diam = 2.0 * (3.0 * u / (4.0 * math.pi)) ** (1.0 / 3.0)
        fit = []
        if abs(recomputed - t) > 0.01:
            fit.append(f"the printed column's arithmetic: its own columns give {recomputed:.2f} %")
        if abs(z) <= Z_FIT:
            fit.append(f"a uniformly random hash of the printed {int(u)} cells in {h} buckets: "
                       f"{mean:.1f} +- {sd:.1f} nonempty buckets ({uni_pct:.2f} %), the printed "
                       f"{int(ne)} is z = {z:+.1f}: the thesis' hash behaved as a random one, not as the "
                       "linear Eq 53 on a compact blob")
        if _fits(best, t) and best_off > 0:
            fit.append(f"float rounding of Eq 53: our blob {best_off:g} units from the origin gives "
                       f"{best:.2f} % (the sum leaves the exact range 2^24 and rounds)")
        ev = (f"printed {t:.2f} % = 100 (1 - {int(ne)} / {int(u)}) ({recomputed:.2f} %, the arithmetic holds); "
              f"Eq 53 exact on our 40 blobs {r['collision_pct_spread_min']:.2f}-{r['collision_pct_spread_max']:.2f} %, "
              f"on a ball of {int(u)} cells {r['collision_pct_ball_thesis_size_min']:.2f}-"
              f"{r['collision_pct_ball_thesis_size_max']:.2f} %; a random hash {uni_pct:.2f} % "
              f"(printed count z = {z:+.1f}); float Eq 53 at offsets {OFFSETS[0]:g}-{OFFSETS[-1]:g} units "
              f"{min(p[1] for p in fl):.2f}-{max(p[1] for p in fl):.2f} % (nearest {best:.2f} % at {best_off:g}); "
              + (f"the shortest colliding offset is {sc:.1f} cells against {diam:.1f} cells across a ball "
                 f"of {int(u)} cells" if sc is not None else
                 f"no colliding offset within 16 cells per axis (a ball of {int(u)} cells is {diam:.1f} across)"))
        if sc is not None and sc > diam and t > 0:
            ev += ": no compact set of that many cells can collide at all under the linear Eq 53"
        res.append({"table": name, "method": r["method"], "hash_size": h, "cell_size": cell,
                    "printed": t, "recomputed": recomputed, "ours": r["collision_pct_ours"],
                    "spread": (r["collision_pct_spread_min"], r["collision_pct_spread_max"]),
                    "uniform_pct": uni_pct, "z": z, "float_offsets": fl, "float_best": (best_off, best),
                    "shortest_offset": sc, "ball_diameter": diam, "fits": fit, "evidence": ev})
    # one blob had one position: does one offset fit every row at once?
    if res:
        per = [sum(_fits(c["float_offsets"][i][1], c["printed"]) for c in res) for i in range(len(OFFSETS))]
        k = int(np.argmax(per))
        for c in res:
            c["float_single_offset"] = (OFFSETS[k], per[k], len(res))
    return res


def report_lines(res):
    L = ["## Collision percentages Eq 53 does not reproduce: causes tested", "",
         f"Rows whose printed value lies outside our spread and the ball model. A model fits within "
         f"{100 * REL_FIT:.0f} % of the printed value or {ABS_FIT} point; a random hash within {Z_FIT:g} "
         "standard deviations of the printed nonempty count.", ""]
    if not res:
        return L + ["None.", ""]
    off, k, n = res[0]["float_single_offset"]
    for c in res:
        fits = "; ".join(c["fits"]) if c["fits"] else "none of the causes fits: not reproducible"
        L.append(f"- {c['table']}, method {c['method']}, hash {c['hash_size']}, cell {c['cell_size']:g}: "
                 f"{fits}. Evidence: {c['evidence']}.")
    L += ["", f"One blob position for all rows: the best single offset ({off:g} units) fits {k} of the {n} "
          "rows by float rounding.", ""]
    return L
