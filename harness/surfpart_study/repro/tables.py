"""Tables 1-4 of the thesis (3.7.2) beside ours: `repro_tables(out_dir, seed)`.

For every row of the thesis' Tables 1-4 (data/thesis/, surfpart_study.thesis) the hash is built
with that row's configuration (method, hash size, cell size; radius 3.0;
the 100 atoms of surfpart.atoms.default_rest_atoms(seed)) and the structural
columns (added elements, unique grid cells, nonempty buckets, collision
percentage, the two averages) are written beside the thesis' values with
the difference in percent. The fps columns are filled from
surfpart_study.bench.table_frames.measure (the measure `bench tables`
takes) when its result is passed as `fps` (the command line does), and
compared by shape (surfpart_study.repro.tables_fps); without it they carry
the thesis' value beside an empty "ours" and everything written is
deterministic for a seed (no timings).

Every difference above FLAG_PCT in unique grid cells or collision
percentage gets an explanation line in report.md. The thesis' test program "moves
them around in space" (3.7.1) and its Table 1 counts vary between rows of one
configuration, so one relaxed blob of ours is compared with the spread over
SPREAD_SEEDS relaxed blobs, each also in SPREAD_POSES random rigid poses
(`spread_blobs`), and with Eq 53 on a ball of the thesis' cell count
(`ball_collision_pct`). The mass readings of 3.7.1's "4.8" (DEVIATIONS
N-ATOMS-1) are compared in a table.
"""
import functools
import math
from pathlib import Path

import numpy as np

from surfpart import atoms as atoms_mod
from surfpart.spatial_hash import SpatialHash

from .. import measures, thesis
from ..tabular import write_csv
from . import collisions, tables_fps

RADIUS = 3.0
THESIS_MEAN_DISTANCE = thesis.fact("atom_mean_distance")   # 3.7.1
FLAG_PCT = 10.0              # differences above this get an explanation line
FPS_NOTE = "not measured: pass fps=table_frames.measure()"
SPREAD_SEEDS = 10            # relaxed blobs (seeds seed .. seed + 9) for the spread
SPREAD_POSES = 3             # random rigid poses of each, besides the relaxed one
SPREAD_SHIFT = 6.0           # pose translations uniform in [0, 6)^3: every sub-cell phase
BALL_TRIALS = 16             # sub-cell centres of the ball model
FORMER_MASS = 8.3            # the nearest-neighbour reading of 4.8 (the former default)
MASSES = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 4.0, FORMER_MASS)
NEAR_UNIFORM = 0.25          # "close to a uniform random hash": within 25 % of its value

# What each compared column tests, shown in every table: the atom
# mass (1.75, DEVIATIONS N-ATOMS-1) is chosen so that the blob covers the
# thesis' unique grid cells, so those columns, and the added elements and
# their culling (set by the same blob), agree by calibration; the nonempty
# buckets and the collision percentage test Eq 53 independently; the
# averages are ratios of the columns before them.
ROLES = {"added_reduction_pct": "calibrated (blob)", "added_elements": "calibrated (blob)",
         "unique_grid_cells": "calibrated (atom mass)", "nonempty_buckets": "tests Eq 53",
         "collision_pct": "tests Eq 53", "avg_elts_nonempty_grid": "ratio of calibrated",
         "avg_elts_nonempty_hash": "ratio (uses Eq 53's buckets)"}

# our metric name -> the column of the thesis CSVs (None: not in that table)
METRICS = [
    ("added_elements", "added_elements"),
    ("unique_grid_cells", "unique_grid_cells"),
    ("nonempty_buckets", "nonempty_buckets"),
    ("collision_pct", "collision_pct"),
    ("avg_elts_nonempty_grid", "avg_elts_nonempty_grid_cells"),
    ("avg_elts_nonempty_hash", "avg_elts_nonempty_hash_cells"),
]


def _diff_pct(ours, thesis):
    if thesis is None or ours is None:
        return None
    if thesis == 0:
        return 0.0 if ours == 0 else None  # undefined: reported in points
    return 100.0 * (ours - thesis) / thesis


def _fmt(v, nd=2):
    if v is None:
        return ""
    if isinstance(v, (int, np.integer)) or (isinstance(v, float) and v.is_integer() and abs(v) > 20):
        return str(int(v))
    return f"{v:.{nd}f}"


def expected_collision_pct(unique, hash_size):
    """Collision percentage if `unique` cells fell into `hash_size` buckets
    uniformly at random: 100 (1 - E[nonempty] / unique)."""
    if unique <= 0:
        return 0.0
    nonempty = hash_size * (1.0 - (1.0 - 1.0 / hash_size) ** unique)
    return 100.0 * (1.0 - nonempty / unique)


def blob_geometry(x):
    """Extent, radius of gyration and the radius of the ball of equal
    second moment (sqrt(5/3) R_g) of the atoms."""
    x = np.asarray(x, dtype=np.float64)
    c = x.mean(0)
    rg = float(np.sqrt(((x - c) ** 2).sum(1).mean()))
    d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    iu = np.triu_indices(len(x), 1)
    return {
        "extent": (x.max(0) - x.min(0)).tolist(),
        "radius_of_gyration": rg,
        "ball_radius": math.sqrt(5.0 / 3.0) * rg,
        "max_from_centre": float(np.sqrt(((x - c) ** 2).sum(1)).max()),
        "mean_all_pairs": float(d[iu].mean()),
    }


def shortest_collision_offset(hash_size, span=16):
    """Eq 53 is linear: cells d apart share a bucket iff d . (p1, p2, p3) = 0
    mod h. The shortest such nonzero offset in the Euclidean norm within
    `span` cells per axis: (length, offset), or None if there is none."""
    r = np.arange(-span, span + 1)
    dx, dy, dz = np.meshgrid(r, r, r, indexing="ij")
    key = (dx * 11113 + dy * 12979 + dz * 13513) % int(hash_size)
    n2 = dx * dx + dy * dy + dz * dz
    hit = (key == 0) & (n2 > 0)
    if not hit.any():
        return None
    i = np.argmin(np.where(hit, n2, 10 ** 9))
    return (math.sqrt(n2.flat[i]), (int(dx.flat[i]), int(dy.flat[i]), int(dz.flat[i])))


def ball_cells(n, centre):
    """The n integer cells whose centres lie nearest `centre` (a discrete
    ball of n cells)."""
    R = (3.0 * n / (4.0 * math.pi)) ** (1.0 / 3.0)
    r = np.arange(-int(R) - 2, int(R) + 3)
    g = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    d2 = ((g + 0.5 - np.asarray(centre)) ** 2).sum(1)
    return g[np.argsort(d2, kind="stable")[:int(n)]]


def ball_collision_pct(n, hash_size, trials=BALL_TRIALS):
    """Collision percentage of Eq 53 (exact integers) on a ball of n cells,
    (mean, min, max) over `trials` seeded sub-cell centres."""
    if n <= 0:
        return (0.0, 0.0, 0.0)
    rng = np.random.default_rng(12345)
    p = np.array([11113, 12979, 13513], dtype=np.int64)
    out = []
    for _ in range(trials):
        k = (ball_cells(n, rng.random(3)).astype(np.int64) @ p) % int(hash_size)
        out.append(100.0 * (1.0 - len(np.unique(k)) / n))
    return (float(np.mean(out)), float(min(out)), float(max(out)))


def random_rotation(rng):
    """A uniformly random proper rotation matrix (QR of a Gaussian matrix)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def spread_blobs(seed=0):
    """The blobs the report's spread is taken over: for each of SPREAD_SEEDS
    seeds the relaxed default_rest_atoms(s) and SPREAD_POSES random rigid
    poses of it (rotation about its centroid, translation in [0, 6)^3), as
    the thesis' moving blob would present itself. Deterministic."""
    rng = np.random.default_rng(20060000 + int(seed))
    out = []
    for s in range(int(seed), int(seed) + SPREAD_SEEDS):
        x = atoms_mod.default_rest_atoms(s).astype(np.float64)
        c = x.mean(0)
        out.append(x.astype(np.float32))
        for _ in range(SPREAD_POSES):
            R = random_rotation(rng)
            out.append(((x - c) @ R.T + c + rng.random(3) * SPREAD_SHIFT).astype(np.float32))
    return out


def union_ball_radius(unique, cell):
    """Radius of the ball whose volume equals `unique` cells of `cell`^3."""
    return (3.0 * unique * cell ** 3 / (4.0 * math.pi)) ** (1.0 / 3.0)


def _build(x, method, hash_size, cell):
    with SpatialHash(method=method, hash_size=int(hash_size), cell_size=float(cell),
                     radius=RADIUS) as sh:
        st = sh.build(x)
    st.pop("build_ms", None)
    return st


def _spread(blobs, method, hash_size, cell, unculled=False):
    """(min, max) of unique cells, collision percentage and (culled only)
    the added-element reduction over the spread blobs."""
    u, col, red = [], [], []
    for b in blobs:
        st = _build(b, method, hash_size, cell)
        u.append(st["unique_grid_cells"])
        col.append(st["collision_pct"])
        if unculled:
            a = _build(b, "A", hash_size, cell)["added_elements"]
            red.append(100.0 * (1.0 - st["added_elements"] / a))
    out = {"unique": (min(u), max(u)), "collision": (min(col), max(col))}
    if unculled:
        out["reduction"] = (min(red), max(red))
    return out


def _role(name, column):
    """What a column of table `name` tests (ROLES; method B's added elements
    are one per atom by construction, Table 1's from the text's formula)."""
    if column == "added_elements" and name == "table4":
        return "fixed (one entry per atom)"
    if column == "added_elements" and name == "table1":
        return "the text's count (3.7.2)"
    return ROLES[column]


def _table2_added(cell):
    """Table 2's (method A, no culling) added elements at `cell`, or None."""
    return next((u["added_elements"] for u in thesis.table("table2")[1] if u["cell_size"] == cell), None)


def _table_rows(name, ref_rows, method, x, seed, blobs):
    out = []
    for r in ref_rows:
        cell = r.get("cell_size", 1.5)
        hsize = r["hash_size"]
        st = _build(x, method, hsize, cell)
        row = {"table": name, "method": method, "hash_size": int(hsize), "cell_size": cell,
               "radius": RADIUS, "atoms": len(x), "seed": seed}
        for ours_key, ref_key in METRICS:
            thesis = r.get(ref_key)
            if name == "table1" and ours_key == "added_elements":
                thesis = 100 * (2 * RADIUS / cell + 1) ** 3  # 12500, 3.7.2 text
            ours = st[ours_key]
            row[f"{ours_key}_thesis"] = thesis
            row[f"{ours_key}_ours"] = ours
            row[f"{ours_key}_diff_pct"] = _diff_pct(ours, thesis)
        if name == "table3":
            unculled = _build(x, "A", hsize, cell)["added_elements"]
            ours = 100.0 * (1.0 - st["added_elements"] / unculled)
            thesis = r["added_elements_reduction_pct"]
            row["added_reduction_pct_thesis"] = thesis
            row["added_reduction_pct_ours"] = ours
            row["added_reduction_pct_diff_pct"] = _diff_pct(ours, thesis)
            # the thesis' own columns: 1 - Table 3's added elements / Table 2's at this cell
            t2 = _table2_added(cell)
            row["added_reduction_pct_thesis_recomputed"] = (
                100.0 * (1.0 - r["added_elements"] / t2) if t2 else None)
        row["avg_fps_thesis"] = r.get("avg_fps")
        row["avg_fps_ours"] = None
        row["expected_collision_pct_uniform_ours"] = expected_collision_pct(
            st["unique_grid_cells"], hsize)
        row["expected_collision_pct_uniform_thesis"] = expected_collision_pct(
            r.get("unique_grid_cells", 0), hsize)
        sp = _spread(blobs, method, hsize, cell, unculled=(name == "table3"))
        row["unique_grid_cells_spread_min"], row["unique_grid_cells_spread_max"] = sp["unique"]
        row["collision_pct_spread_min"], row["collision_pct_spread_max"] = sp["collision"]
        if name == "table3":
            row["added_reduction_pct_spread_min"], row["added_reduction_pct_spread_max"] = \
                sp["reduction"]
        bm, blo, bhi = ball_collision_pct(int(r.get("unique_grid_cells", 0)), hsize)
        row["collision_pct_ball_thesis_size"] = bm
        row["collision_pct_ball_thesis_size_min"] = blo
        row["collision_pct_ball_thesis_size_max"] = bhi
        out.append(row)
    return out


@functools.lru_cache(maxsize=len(MASSES) + 4)
def _relaxed(seed, mass):
    """default_rest_atoms(seed) relaxed with `mass` (the default mass: the
    cached default blob itself)."""
    if mass == atoms_mod.resolved_desc(100)["mass"]:
        return atoms_mod.default_rest_atoms(seed), atoms_mod.rest_steps(seed)
    x, steps = atoms_mod._relax(seed, 100, mass=mass)
    x.setflags(write=False)
    return x, steps


def mass_readings(seed=0, masses=MASSES):
    """How the two distance readings, the cell counts and the elements per
    grid cell move with the atom mass (same relaxation, same seed)."""
    out = []
    for mass in masses:
        x, steps = _relaxed(int(seed), float(mass))
        nn, within = measures.neighbour_distances(x)
        g = blob_geometry(x)
        a = _build(x, "A", 6067, 1.5)
        c = _build(x, "A_culled", 6067, 1.5)
        b = _build(x, "B", 2029, 6.0)
        out.append({"mass": float(mass), "steps": steps, "nn": nn, "within_h": within,
                    "all_pairs": g["mean_all_pairs"], "unique_a15": a["unique_grid_cells"],
                    "unique_culled15": c["unique_grid_cells"],
                    "elts_grid_a15": a["avg_elts_nonempty_grid"],
                    "unique_b6": b["unique_grid_cells"]})
    return out


def _in(v, lo, hi, slack=1e-9):
    return lo - slack <= v <= hi + slack


def _range(lo, hi, nd=2):
    return f"{_fmt(lo, nd)}-{_fmt(hi, nd)}" if lo != hi else _fmt(lo, nd)


def _explain_unique(name, r, tables, n_blobs, desc, seed):
    t, o = r["unique_grid_cells_thesis"], r["unique_grid_cells_ours"]
    lo, hi = r["unique_grid_cells_spread_min"], r["unique_grid_cells_spread_max"]
    cell = r["cell_size"]
    why = (f"our atoms are one relaxed blob (seed {seed}, mass {desc['mass']:g}) where the thesis' "
           f"moved around during its runs (3.7.1); {int(o)} cells of {cell:g}^3 fill a ball of "
           f"radius {union_ball_radius(o, cell):.1f}, the thesis' {int(t)} one of "
           f"{union_ball_radius(t, cell):.1f}. Over our {n_blobs} blobs ({SPREAD_SEEDS} seeds x "
           f"{SPREAD_POSES + 1} poses) the count is {int(lo)}-{int(hi)}.")
    if _in(t, lo, hi):
        return why + (" The thesis' value lies within our spread: the difference is which blob "
                      "and pose was measured, not a systematic one.")
    why += (" The thesis' value lies " + ("below" if t < lo else "above") + " our whole spread.")
    un = next((u for u in tables["table2"] if u["cell_size"] == cell), None)
    if name == "table3" and un is not None:
        uo, ut = un["unique_grid_cells_ours"], un["unique_grid_cells_thesis"]
        dev = max(abs(q["added_reduction_pct_ours"] - q["added_reduction_pct_thesis"])
                  for q in tables["table3"] if 0.75 <= q["cell_size"] <= 3.0)
        why += (f" Part of it is size: unculled (Table 2, cell {cell:g}) ours {int(uo)} against "
                f"{int(ut)} ({_diff_pct(uo, ut):+.1f} %). The rest is shape: culling keeps "
                f"{100 * o / uo:.1f} % of our cells against {100 * t / ut:.1f} % of the thesis'. "
                "The cells it drops are box corners on the blob's outer shell, so the thesis' "
                "blob had more shell per cell than our relaxed, round ones (a moving or less "
                "compact blob). The culling itself agrees with the thesis': the added-element "
                f"reduction, which does not depend on the blob's shape, matches within "
                f"{dev:.1f} points at cells 0.75-3.")
    elif t < lo:
        why += f" Our blobs at mass {desc['mass']:g} are larger than the thesis' at this cell size."
    else:
        why += f" Our blobs at mass {desc['mass']:g} are smaller than the thesis' at this cell size."
    return why


def _explain_collision(r, n_blobs):
    t, o = r["collision_pct_thesis"], r["collision_pct_ours"]
    ut, uo, h = r["unique_grid_cells_thesis"], r["unique_grid_cells_ours"], r["hash_size"]
    lo, hi = r["collision_pct_spread_min"], r["collision_pct_spread_max"]
    bm = r["collision_pct_ball_thesis_size"]
    blo, bhi = r["collision_pct_ball_thesis_size_min"], r["collision_pct_ball_thesis_size_max"]
    et = r["expected_collision_pct_uniform_thesis"]
    eo = r["expected_collision_pct_uniform_ours"]
    sc = shortest_collision_offset(h)
    diam = 2.0 * union_ball_radius(ut, 1.0)  # in cells
    why = (f"our atoms cover {int(uo)} unique cells against the thesis' {int(ut)} "
           f"({_diff_pct(uo, ut):+.1f} %). Eq 53 is linear, so cells d apart share a bucket "
           "only if d . (p1, p2, p3) = 0 mod h: ")
    if sc is None:
        why += f"for h = {h} no such d lies within 16 cells per axis"
    else:
        why += (f"for h = {h} the shortest such d is {sc[1]}, {sc[0]:.1f} cells long, against "
                f"{diam:.1f} cells across a ball of the thesis' {int(ut)} cells")
    why += (". The collision percentage is then set by how many such offsets fit inside the "
            "blob (its size, shape and pose), not by the load unique / h alone (a uniformly "
            f"random hash would give {eo:.1f} % for ours, {et:.1f} % for the thesis' count). "
            f"Over our {n_blobs} blobs ({SPREAD_SEEDS} seeds x {SPREAD_POSES + 1} poses) Eq 53 "
            f"gives {_range(lo, hi)} %; on a ball of the thesis' {int(ut)} cells "
            f"{bm:.2f} % ({_range(blo, bhi)} over {BALL_TRIALS} sub-cell centres).")
    if _in(t, lo, hi):
        why += (" The thesis' value lies within our spread: the difference is which blob and "
                "pose was measured (the thesis' atoms moved, 3.7.1; ours are one relaxed blob "
                "at one pose), not a systematic difference of our atom configuration.")
    elif _in(t, blo, bhi):
        why += (" The thesis' value lies within what a ball of its size gives but outside our "
                "spread: our relaxed blobs are less round than a ball (or larger), and that "
                "shape is the difference.")
    else:
        why += " The thesis' value lies outside both"
        if hi == 0.0 and bhi == 0.0 and t > 0:
            why += (": Eq 53 as printed gives no collision at all for any of our blobs or a "
                    "ball of the thesis' size")
        why += (", so no difference in our atom configuration accounts for it (neither the "
                f"size nor the shape or pose of our {n_blobs} relaxed 100-atom blobs); we "
                "cannot reproduce it from Eq 53 as printed")
        if et > 0 and abs(t - et) <= NEAR_UNIFORM * et and abs(bm - et) > 2 * NEAR_UNIFORM * et:
            why += (f". It is close to what a uniformly random hash predicts ({et:.1f} %), as "
                    "if the thesis' hash did not behave like the linear Eq 53 on its blob")
        why += "."
    return why


def _explain_other(name, r, c):
    """One line for a >10 % difference in a column other than unique cells
    and collision percentage."""
    if c == "nonempty_buckets":
        return "nonempty = unique x (1 - collision / 100): follows from those two columns."
    if c in ("avg_elts_nonempty_grid", "avg_elts_nonempty_hash"):
        return ("added elements / unique cells (resp. nonempty buckets): follows from those "
                "columns.")
    if c in ("added_reduction_pct", "added_elements") and name == "table3":
        lo, hi = r["added_reduction_pct_spread_min"], r["added_reduction_pct_spread_max"]
        cell = r["cell_size"]
        t = r["added_reduction_pct_thesis"]
        rc = r.get("added_reduction_pct_thesis_recomputed")
        verdict = ("lies within that spread: the difference is where the measured blob sat "
                   "relative to the cell faces" if _in(t, lo, hi) else
                   "lies outside that spread: not explained by our atom configuration")
        return (f"culling drops the box cells whose closest point is farther than r from the "
                f"atom, which depends on where the atoms sit relative to the cell faces: over our "
                f"blobs the reduction is {_range(lo, hi)} % at cell {cell:g} (ours, seed "
                f"{r['seed']}: {r['added_reduction_pct_ours']:.2f} %; atoms spread uniformly: "
                f"{_uniform_reduction(cell):.1f} %). With cells of {cell:g} the blob spans only "
                f"a few cells per axis and its atoms, which pair up, sample few positions within "
                f"a cell, so the value varies from blob to blob. The thesis' {_fmt(t)} % {verdict}"
                + (f"; its own columns give {rc:.1f} % (Table 3's added elements against Table 2's), "
                   "the printed value contradicts them" if rc is not None and abs(rc - t) >= 1.0 else "")
                + ".")
    return "follows from the atom configuration (see the columns above)."


@functools.lru_cache(maxsize=8)
def _uniform_reduction(cell, n=4000):
    """Added-element reduction of culling for n atoms spread uniformly."""
    rng = np.random.default_rng(7)
    x = (rng.random((n, 3)) * 1000.0 - 500.0).astype(np.float32)
    a = _build(x, "A", 99817, cell)["added_elements"]
    b = _build(x, "A_culled", 99817, cell)["added_elements"]
    return 100.0 * (1.0 - b / a)


def _flagged(d, t):
    return t is not None and (d is None or abs(d) > FLAG_PCT)


FPS_COLUMNS = ("build_ms", "upload_ms", "cpu_ms", "constraint_ms", "render_ms", "frame_ms", "frame_q1_ms",
               "frame_q3_ms", "fps_no_render", "fps_from_min", "particles", "repeats")


def _fill_fps(tables, fps):
    """Puts the measured frame rates (both variants), each row's fps over
    its table's best row (ours and the thesis'), and the part timings into
    the table rows; returns tables_fps.compare's result."""
    cmp = tables_fps.compare(fps)
    by = {}
    for m in fps["rows"]:
        by.setdefault(m["table"], []).append(m)
    for name, rows in tables.items():
        t = cmp["tables"][name]
        for i, (r, m) in enumerate(zip(rows, by[name])):
            assert r["hash_size"] == m["hash_size"] and r["cell_size"] == m["cell_size"]
            r["avg_fps_ours"] = m["fps"]
            r["avg_fps_ours_thesis_variant"] = m.get("fps_thesis_variant")
            r["avg_fps_norm_thesis"] = t["thesis_norm"][i]
            r["avg_fps_norm_ours"] = t["ours_norm"]["corrected"][i]
            nt = t["ours_norm"]["thesis"]
            r["avg_fps_norm_ours_thesis_variant"] = nt[i] if nt else None
            for k in FPS_COLUMNS:
                r[k] = m.get(k)
    return cmp


def repro_tables(out_dir, seed=0, fps=None):
    """Writes table1.csv .. table4.csv and report.md into out_dir; returns
    {"tables": {name: rows}, "distances": {...}, "report": path, ...}.
    fps: surfpart_study.bench.table_frames.measure's result (None: the fps
    columns stay empty and the output is deterministic)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x = atoms_mod.default_rest_atoms(seed)
    nn, within = measures.neighbour_distances(x)
    geom = blob_geometry(x)
    desc = atoms_mod.resolved_desc(len(x), {"sph"})
    blobs = spread_blobs(seed)
    seed_d = [measures.neighbour_distances(atoms_mod.default_rest_atoms(s))
              for s in range(seed, seed + SPREAD_SEEDS)]

    tables, files = {}, {}
    for name, (_, method) in thesis.TABLES.items():
        _, ref_rows = thesis.table(name)
        tables[name] = _table_rows(name, ref_rows, method, x, seed, blobs)
    cmp = _fill_fps(tables, fps) if fps is not None else None
    causes = collisions.causes(tables, blobs)
    for name, rows in tables.items():
        files[name] = out_dir / f"{name}.csv"
        write_csv(files[name], rows)
    readings = mass_readings(seed)
    by_mass = {s["mass"]: s for s in readings}
    t1 = [r["unique_grid_cells_thesis"] for r in tables["table1"]]
    t2_15 = next(r for r in tables["table2"] if r["cell_size"] == 1.5)

    # ---------------------------------------------------------------- report
    L = []
    L.append("# Thesis Tables 1-4 (3.7.2) beside ours")
    L.append("")
    L.append(f"Atoms: `default_rest_atoms(seed={seed})`, {len(x)} atoms relaxed to rest with SPH "
             f"(h = {desc['kernel_radius']:g}, rho0 = {desc['rest_density']:g}, "
             f"mass = {desc['mass']:g}, k = {desc['stiffness']:g}, mu = {desc['viscosity']:g}; "
             f"{atoms_mod.rest_steps(seed)} steps). Visualisation radius {RADIUS}. "
             "Frame-rate columns: thesis value beside an empty cell, "
             f"{FPS_NOTE}. The thesis gives no atom mass; ours is chosen so that the blob covers "
             "the unique grid cells of Tables 1-4 (DEVIATIONS N-ATOMS-1). So the unique-cell "
             "columns, and the added elements of the same blob, agree by calibration; only the "
             "nonempty buckets and the collision percentage test Eq 53 independently: each table's "
             "row *what it tests* says which.")
    L.append("")
    L.append("## Mean distance between atoms at rest (3.7.1)")
    L.append("")
    L.append(f"| reading | ours (seed {seed}) | seeds {seed}-{seed + SPREAD_SEEDS - 1} | thesis |")
    L.append("| --- | --- | --- | --- |")
    nns, wis = [d[0] for d in seed_d], [d[1] for d in seed_d]
    L.append(f"| mean nearest-neighbour distance | {nn:.3f} | {min(nns):.2f}-{max(nns):.2f} | "
             f"{THESIS_MEAN_DISTANCE} |")
    L.append(f"| mean over all pairs closer than h = 7 (the reading adopted) | {within:.3f} | "
             f"{min(wis):.2f}-{max(wis):.2f} | {THESIS_MEAN_DISTANCE} |")
    L.append(f"| mean over all pairs | {geom['mean_all_pairs']:.3f} | - | - |")
    L.append("")
    L.append(f"Our blob: extent {', '.join(f'{e:.1f}' for e in geom['extent'])}; radius of "
             f"gyration {geom['radius_of_gyration']:.2f} (ball of equal moment: radius "
             f"{geom['ball_radius']:.2f}); farthest atom {geom['max_from_centre']:.2f} from the "
             "centre.")
    L.append("")
    L.append("The thesis' \"average distance between two fluid atoms has been measured to be 4.8 "
             "units\" (3.7.1) has two readings, "
             "and the mass (which the thesis does not give) decides which one holds:")
    L.append("")
    L.append("| mass | reading of 4.8 | nearest neighbour | pairs < 7 | "
             "unique cells (A, cell 1.5, h 6067) | elements per nonempty grid cell (A, 1.5) |")
    L.append("| --- | --- | --- | --- | --- | --- |")
    m0 = desc["mass"]
    for m, label in ((FORMER_MASS, "nearest neighbour (former default)"),
                     (m0, "pairs < 7 (default)")):
        s_ = by_mass.get(float(m))
        if s_ is None:
            continue
        L.append(f"| {m:g} | {label} | {s_['nn']:.2f} | {s_['within_h']:.2f} | "
                 f"{s_['unique_a15']} | {s_['elts_grid_a15']:.2f} |")
    L.append(f"| thesis | - | 4.8 (either) | 4.8 (either) | {int(min(t1))}-{int(max(t1))} "
             f"(Table 1) | {t2_15['avg_elts_nonempty_grid_thesis']:.2f} (Table 2) |")
    L.append("")
    m83 = by_mass.get(FORMER_MASS)
    if m83 is not None:
        L.append(f"Mass {FORMER_MASS:g} meets 4.8 as the nearest-neighbour mean but covers "
                 f"{m83['unique_a15'] / max(t1):.1f}-{m83['unique_a15'] / min(t1):.1f} times "
                 f"the thesis' cells (Table 1) with {m83['elts_grid_a15']:.1f} elements per grid "
                 f"cell; mass {m0:g} "
                 "meets the tables, and 4.8 as the mean over pairs closer than the kernel radius, "
                 f"while its nearest neighbours sit about {nn:.1f} apart (the atoms pair up: the "
                 "tensile instability of the negative pressure p = k (rho - rho0) < 0 that holds "
                 "the blob together). The tables are the quantitative anchor, so the default is "
                 f"{m0:g}.")
        L.append("")
    wr = [s_["within_h"] for s_ in readings]
    mid = [s_["within_h"] for s_ in readings if 1.25 <= s_["mass"] <= 2.5]
    L.append("The ERRATA says the mean over pairs within the kernel radius is \"about 5.6 whatever "
             f"the mass\". Our relaxation contradicts it: {min(mid):.2f}-{max(mid):.2f} for masses "
             f"1.25-2.5 and {min(wr):.2f}-{max(wr):.2f} over masses "
             f"{min(MASSES):g}-{max(MASSES):g} (table below); it grows with the mass. For "
             "reference, a uniform gas (pair distances distributed as r^2 up to h) gives "
             "3 h / 4 = 5.25; pairing pulls our value below it.")
    L.append("")

    flagged, other = [], []
    for name, rows in tables.items():
        fname, method = thesis.TABLES[name]
        L.append(f"## {name} ({fname}, method {method})")
        L.append("")
        cols = [m for m, _ in METRICS]
        if name == "table3":
            cols = ["added_reduction_pct"] + cols
        head = "| hash | cell | " + " | ".join(f"{c} thesis / ours (diff %)" for c in cols) + \
            " | fps thesis / ours |"
        L.append(head)
        L.append("|" + " --- |" * (len(cols) + 3))
        L.append("| *what it tests* | | " + " | ".join(f"*{_role(name, c)}*" for c in cols) + " | *timing* |")
        for r in rows:
            cells = []
            for c in cols:
                t, o, d = r[f"{c}_thesis"], r[f"{c}_ours"], r[f"{c}_diff_pct"]
                cell_text = f"{_fmt(t)} / {_fmt(o)} ({_fmt(d, 1) if d is not None else 'n/a'})"
                rc = r.get(f"{c}_thesis_recomputed")
                if rc is not None and abs(rc - t) >= 1.0:
                    cell_text = (f"{_fmt(t)} [printed; its own columns give {rc:.1f}] / {_fmt(o)} "
                                 f"({_fmt(d, 1) if d is not None else 'n/a'})")
                cells.append(cell_text)
                if _flagged(d, t):
                    (flagged if c in ("unique_grid_cells", "collision_pct") else other).append(
                        (name, r, c))
            fo = (f"{r['avg_fps_ours']:.2f} (norm {r['avg_fps_norm_thesis']:.2f} / "
                  f"{r['avg_fps_norm_ours']:.2f})" if r["avg_fps_ours"] is not None else f"({FPS_NOTE})")
            L.append(f"| {r['hash_size']} | {r['cell_size']:g} | " + " | ".join(cells) +
                     f" | {_fmt(r['avg_fps_thesis'])} / {fo} |")
        L.append("")
        if name == "table3":
            bad = [r for r in rows if r.get("added_reduction_pct_thesis_recomputed") is not None
                   and abs(r["added_reduction_pct_thesis_recomputed"] - r["added_reduction_pct_thesis"]) >= 1.0]
            if bad:
                L.append("Table 3's printed row \"Added elements reduction\" contradicts its own columns: "
                         "1 - (Table 3's added elements) / (Table 2's at the same cell) gives " +
                         "; ".join(f"{r['added_reduction_pct_thesis_recomputed']:.1f} % at cell "
                                   f"{r['cell_size']:g} (printed {_fmt(r['added_reduction_pct_thesis'])} %)"
                                   for r in bad) +
                         ". Our diff column compares with the printed value; "
                         "table3.csv carries the recomputed one (added_reduction_pct_thesis_recomputed).")
                L.append("")

    n_blobs = len(blobs)
    L.append("## Differences above 10 percent in unique grid cells or collision percentage")
    L.append("")
    if not flagged:
        L.append("None.")
    for name, r, c in flagged:
        t, o = r[f"{c}_thesis"], r[f"{c}_ours"]
        d = r[f"{c}_diff_pct"]
        dd = f"{d:+.1f} %" if d is not None else f"{o - t:+.2f} points (thesis 0)"
        where = f"{name}, method {r['method']}, hash {r['hash_size']}, cell {r['cell_size']:g}"
        if c == "unique_grid_cells":
            why = _explain_unique(name, r, tables, n_blobs, desc, seed)
        else:
            why = _explain_collision(r, n_blobs)
        L.append(f"- {where}: {c} thesis {_fmt(t)}, ours {_fmt(o)} ({dd}): {why}")
    L.append("")
    L.append("## Other columns above 10 percent")
    L.append("")
    if not other:
        L.append("None.")
    for name, r, c in other:
        t, o, d = r[f"{c}_thesis"], r[f"{c}_ours"], r[f"{c}_diff_pct"]
        dd = f"{d:+.1f} %" if d is not None else "thesis 0"
        where = f"{name}, method {r['method']}, hash {r['hash_size']}, cell {r['cell_size']:g}"
        L.append(f"- {where}: {c} thesis {_fmt(t)}, ours {_fmt(o)} ({dd}): "
                 f"{_explain_other(name, r, c)}")
    L.append("")
    L.append("## What the thesis' counts say about its blob")
    L.append("")
    R_thesis = union_ball_radius(t2_15["unique_grid_cells_thesis"], 1.5)
    R_ours = union_ball_radius(t2_15["unique_grid_cells_ours"], 1.5)
    L.append(f"At cell 1.5 the thesis reports {int(t2_15['unique_grid_cells_thesis'])} unique "
             f"cells ({int(min(t1))}-{int(max(t1))} over the rows of Table 1, which share one "
             "configuration: the thesis' blob was not one fixed set of positions): the union of "
             f"the atoms' boxes is the volume of a ball of radius {R_thesis:.1f}, against "
             f"{R_ours:.1f} for ours. Table 4 (method B, cell 6) puts the thesis' 100 atoms in "
             f"{int(tables['table4'][0]['unique_grid_cells_thesis'])} cells of 6^3, ours in "
             f"{int(tables['table4'][0]['unique_grid_cells_ours'])}. With rest density 0.05 the "
             "spacing is set by the mass; the same relaxation (same seed) with other masses "
             "gives:")
    L.append("")
    L.append("| mass | relaxation steps | nearest neighbour | pairs < 7 | all pairs | "
             "unique cells (A, 1.5, 6067) | unique cells (A culled, 1.5, 6067) | "
             "unique cells (B, 6, 2029) |")
    L.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for s_ in readings:
        tag = " (default)" if s_["mass"] == float(m0) else ""
        L.append(f"| {s_['mass']:g}{tag} | {s_['steps']} | {s_['nn']:.2f} | {s_['within_h']:.2f} | "
                 f"{s_['all_pairs']:.2f} | {s_['unique_a15']} | {s_['unique_culled15']} | "
                 f"{s_['unique_b6']} |")
    t3_15 = next(r for r in tables["table3"] if r["cell_size"] == 1.5)
    L.append(f"| thesis | - | 4.8 (either) | 4.8 (either) | - | "
             f"{int(t2_15['unique_grid_cells_thesis'])} | "
             f"{int(t3_15['unique_grid_cells_thesis'])} | "
             f"{int(tables['table4'][0]['unique_grid_cells_thesis'])} |")
    L.append("")
    u0 = t2_15["unique_grid_cells_ours"]
    pos = ("within" if min(t1) <= u0 <= max(t1) else "above" if u0 > max(t1) else "below")
    L.append(f"Masses about 1.5-2 reproduce the thesis' cell counts in all three methods; {m0:g} "
             f"is the default (seed {seed} gives {int(u0)} cells at 1.5, {pos} the thesis' "
             f"Table 1 range {int(min(t1))}-{int(max(t1))}; over seeds {seed}-"
             f"{seed + SPREAD_SEEDS - 1} and poses our blobs give "
             f"{int(t2_15['unique_grid_cells_spread_min'])}-"
             f"{int(t2_15['unique_grid_cells_spread_max'])}).")
    L.append("")
    L += collisions.report_lines(causes)
    plots_written = []
    if cmp is not None:
        by = {name: [m for m in fps["rows"] if m["table"] == name] for name in tables}
        L += tables_fps.report_lines(cmp, by)
        plots_written = tables_fps.plot(out_dir, cmp, by)
        L += [f"![Figure {n[6:8]} normalised]({n})" for n in plots_written] + [""]
    report = out_dir / "report.md"
    report.write_text("\n".join(L))
    return {"tables": tables, "files": {k: str(v) for k, v in files.items()}, "fps": cmp,
            "collision_causes": causes, "plots": plots_written,
            "report": str(report), "distances": {"nearest_neighbour": nn, "within_h": within,
                                                 "thesis": THESIS_MEAN_DISTANCE},
            "geometry": geom, "mass_readings": readings}
