"""Tables 1-4 of the thesis (3.7.2) beside ours: `repro_tables(out_dir, seed)`.

For every row of ../shared/reference/thesis-table*.csv the hash is built
with that row's configuration (method, hash size, cell size; radius 3.0;
the 100 atoms of harness.atoms.default_rest_atoms(seed)) and the structural
columns (added elements, unique grid cells, nonempty buckets, collision
percentage, the two averages) are written beside the thesis' values with
the difference in percent. Frame rates are not measured here: the fps
columns carry the thesis' value and an empty "ours" ("filled by bench
tables"). Everything written is deterministic for a seed (no timings).
"""
import csv
import math
import os
from pathlib import Path

import numpy as np

from . import atoms as atoms_mod
from .hash_grid import SpatialHash

RADIUS = 3.0
THESIS_MEAN_DISTANCE = 4.8   # 3.7.1
FLAG_PCT = 10.0              # differences above this get an explanation line
FPS_NOTE = "filled by bench tables"

TABLES = {
    "table1": ("thesis-table1-hash-size.csv", "A"),
    "table2": ("thesis-table2-cell-size.csv", "A"),
    "table3": ("thesis-table3-cell-size-culled.csv", "A_culled"),
    "table4": ("thesis-table4-method-b.csv", "B"),
}

# our metric name -> the column of the thesis CSVs (None: not in that table)
METRICS = [
    ("added_elements", "added_elements"),
    ("unique_grid_cells", "unique_grid_cells"),
    ("nonempty_buckets", "nonempty_buckets"),
    ("collision_pct", "collision_pct"),
    ("avg_elts_nonempty_grid", "avg_elts_nonempty_grid_cells"),
    ("avg_elts_nonempty_hash", "avg_elts_nonempty_hash_cells"),
]


def repo_root():
    return Path(__file__).resolve().parent.parent


def shared_dir(root=None):
    """The shared folder: $SURFPART_SHARED, else ../shared beside the repo
    (the layout of /work and of CI), else shared/ inside the repo."""
    env = os.environ.get("SURFPART_SHARED")
    if env:
        return Path(env)
    root = Path(root) if root is not None else repo_root()
    for cand in (root.parent / "shared", root / "shared"):
        if (cand / "reference").is_dir():
            return cand
    return root.parent / "shared"


def reference_dir(root=None):
    d = shared_dir(root) / "reference"
    if not d.is_dir():
        raise FileNotFoundError(
            f"thesis reference tables not found at {d}: set SURFPART_SHARED to the shared folder")
    return d


def read_reference(path):
    """(comment lines, rows as dicts of floats) of one thesis CSV."""
    comments, lines = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            lines.append(line)
    rows = []
    for r in csv.DictReader(lines):
        rows.append({k: float(v) for k, v in r.items()})
    return comments, rows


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


def min_collision_offset(hash_size, span=12):
    """Eq 53 is linear: cells d apart share a bucket iff d . (p1, p2, p3) = 0
    mod h. The smallest such offset in the max norm (None if none within
    `span` cells), with the offset."""
    best = None
    r = np.arange(-span, span + 1)
    dx, dy, dz = np.meshgrid(r, r, r, indexing="ij")
    key = (dx * 11113 + dy * 12979 + dz * 13513) % int(hash_size)
    norm = np.maximum(np.maximum(abs(dx), abs(dy)), abs(dz))
    hit = (key == 0) & (norm > 0)
    if hit.any():
        i = np.argmin(np.where(hit, norm, 10 ** 9))
        best = (int(norm.flat[i]), (int(dx.flat[i]), int(dy.flat[i]), int(dz.flat[i])))
    return best


def union_ball_radius(unique, cell):
    """Radius of the ball whose volume equals `unique` cells of `cell`^3."""
    return (3.0 * unique * cell ** 3 / (4.0 * math.pi)) ** (1.0 / 3.0)


def _build(x, method, hash_size, cell):
    with SpatialHash(method=method, hash_size=int(hash_size), cell_size=float(cell),
                     radius=RADIUS) as sh:
        st = sh.build(x)
    st.pop("build_ms", None)
    return st


def _table_rows(name, ref_rows, method, x, seed):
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
        row["avg_fps_thesis"] = r.get("avg_fps")
        row["avg_fps_ours"] = None
        row["expected_collision_pct_uniform_ours"] = expected_collision_pct(
            st["unique_grid_cells"], hsize)
        row["expected_collision_pct_uniform_thesis"] = expected_collision_pct(
            r.get("unique_grid_cells", 0), hsize)
        out.append(row)
    return out


def _write_csv(path, rows):
    cols = list(rows[0].keys())
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([_fmt(r[c], 4) if isinstance(r[c], float) else
                        ("" if r[c] is None else r[c]) for c in cols])


def _sensitivity(seed):
    """Lighter atoms relax to a tighter, clumpier blob: how the cell counts
    and the two distance readings move with the mass (3.7.1 vs Tables 1-4)."""
    out = []
    for mass in (1.0, 1.5, 2.0, 4.0):
        x, _ = atoms_mod._relax(seed, 100, mass=mass)
        nn, within = atoms_mod.neighbour_distances(x)
        g = blob_geometry(x)
        a = _build(x, "A", 6067, 1.5)
        b = _build(x, "B", 2029, 6.0)
        out.append({"mass": mass, "nn": nn, "within_h": within, "all_pairs": g["mean_all_pairs"],
                    "unique_a15": a["unique_grid_cells"], "unique_b6": b["unique_grid_cells"]})
    return out


def repro_tables(out_dir, seed=0):
    """Writes table1.csv .. table4.csv and report.md into out_dir; returns
    {"tables": {name: rows}, "distances": {...}, "report": path, ...}."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ref = reference_dir()
    x = atoms_mod.default_rest_atoms(seed)
    nn, within = atoms_mod.neighbour_distances(x)
    geom = blob_geometry(x)
    desc = atoms_mod.resolved_desc(len(x), {"sph"})

    tables, files = {}, {}
    for name, (fname, method) in TABLES.items():
        _, ref_rows = read_reference(ref / fname)
        rows = _table_rows(name, ref_rows, method, x, seed)
        tables[name] = rows
        files[name] = out_dir / f"{name}.csv"
        _write_csv(files[name], rows)

    # ---------------------------------------------------------------- report
    L = []
    L.append("# Thesis Tables 1-4 (3.7.2) beside ours")
    L.append("")
    L.append(f"Atoms: `default_rest_atoms(seed={seed})`, {len(x)} atoms relaxed to rest with SPH "
             f"(h = {desc['kernel_radius']:g}, rho0 = {desc['rest_density']:g}, "
             f"mass = {desc['mass']:g}, k = {desc['stiffness']:g}, mu = {desc['viscosity']:g}; "
             f"{atoms_mod.rest_steps(seed)} steps). Visualisation radius {RADIUS}. "
             "Frame-rate columns: thesis value beside an empty cell, "
             f"{FPS_NOTE}.")
    L.append("")
    L.append("## Mean distance between atoms at rest (3.7.1)")
    L.append("")
    L.append("| reading | ours | thesis |")
    L.append("| --- | --- | --- |")
    L.append(f"| mean nearest-neighbour distance | {nn:.3f} | {THESIS_MEAN_DISTANCE} |")
    L.append(f"| mean over all pairs closer than h = 7 | {within:.3f} | {THESIS_MEAN_DISTANCE} |")
    L.append(f"| mean over all pairs | {geom['mean_all_pairs']:.3f} | - |")
    L.append("")
    L.append(f"Our blob: extent {', '.join(f'{e:.1f}' for e in geom['extent'])}; radius of "
             f"gyration {geom['radius_of_gyration']:.2f} (ball of equal moment: radius "
             f"{geom['ball_radius']:.2f}); farthest atom {geom['max_from_centre']:.2f} from the "
             "centre.")
    L.append("")

    flagged = []
    for name, rows in tables.items():
        fname, method = TABLES[name]
        L.append(f"## {name} ({fname}, method {method})")
        L.append("")
        cols = [m for m, _ in METRICS]
        if name == "table3":
            cols = ["added_reduction_pct"] + cols
        head = "| hash | cell | " + " | ".join(f"{c} thesis / ours (diff %)" for c in cols) + \
            " | fps thesis / ours |"
        L.append(head)
        L.append("|" + " --- |" * (len(cols) + 3))
        for r in rows:
            cells = []
            for c in cols:
                t, o, d = r[f"{c}_thesis"], r[f"{c}_ours"], r[f"{c}_diff_pct"]
                cells.append(f"{_fmt(t)} / {_fmt(o)} ({_fmt(d, 1) if d is not None else 'n/a'})")
            L.append(f"| {r['hash_size']} | {r['cell_size']:g} | " + " | ".join(cells) +
                     f" | {_fmt(r['avg_fps_thesis'])} / ({FPS_NOTE}) |")
            for c in ("unique_grid_cells", "collision_pct"):
                d = r[f"{c}_diff_pct"]
                t, o = r[f"{c}_thesis"], r[f"{c}_ours"]
                if t is None:
                    continue
                if d is None or abs(d) > FLAG_PCT:
                    flagged.append((name, r, c))
        L.append("")

    L.append("## Differences above 10 percent in unique grid cells or collision percentage")
    L.append("")
    if not flagged:
        L.append("None.")
    u15 = next(r for r in tables["table2"] if r["cell_size"] == 1.5)
    R_thesis = union_ball_radius(u15["unique_grid_cells_thesis"], 1.5)
    R_ours = union_ball_radius(u15["unique_grid_cells_ours"], 1.5)
    for name, r, c in flagged:
        t, o = r[f"{c}_thesis"], r[f"{c}_ours"]
        d = r[f"{c}_diff_pct"]
        dd = f"{d:+.1f} %" if d is not None else f"{o - t:+.2f} points (thesis 0)"
        where = f"{name}, method {r['method']}, hash {r['hash_size']}, cell {r['cell_size']:g}"
        if c == "unique_grid_cells":
            Rt = union_ball_radius(t, r["cell_size"])
            Ro = union_ball_radius(o, r["cell_size"])
            margin = r["cell_size"] / 2 + (0 if r["method"] == "B" else RADIUS)
            why = (f"the cells cover our blob, which is larger than theirs: {int(o)} cells of "
                   f"{r['cell_size']:g}^3 fill a ball of radius {Ro:.1f}, the thesis' {int(t)} "
                   f"one of {Rt:.1f}. Our atoms sit {nn:.2f} apart (nearest neighbour, tuned to "
                   f"the thesis' 4.8), so 100 of them span {geom['extent'][0]:.0f} units; the "
                   f"thesis' counts imply a blob of radius about {max(Rt - margin, 0):.1f}"
                   f" (ours {geom['ball_radius']:.1f}).")
        else:
            et = r["expected_collision_pct_uniform_thesis"]
            eo = r["expected_collision_pct_uniform_ours"]
            why = (f"collisions follow the load unique cells / hash size: ours "
                   f"{int(r['unique_grid_cells_ours'])} / {r['hash_size']} = "
                   f"{r['unique_grid_cells_ours'] / r['hash_size']:.2f} against the thesis' "
                   f"{int(r['unique_grid_cells_thesis'])} / {r['hash_size']} = "
                   f"{r['unique_grid_cells_thesis'] / r['hash_size']:.2f}; a uniform random "
                   f"hash predicts {eo:.1f} % for ours (measured {o:.2f}) and {et:.1f} % for "
                   f"theirs (printed {t:.2f}). ")
            mc = min_collision_offset(r["hash_size"])
            lin = ("Eq 53 is linear, so two cells share a bucket only if their offset d has "
                   "d . (p1, p2, p3) = 0 mod h: ")
            if mc is None:
                lin += f"for h = {r['hash_size']} no offset within 12 cells does."
            else:
                lin += (f"for h = {r['hash_size']} the nearest such offset is {mc[1]}, "
                        f"{mc[0]} cells apart.")
            if o < t and mc is not None:
                lin += (f" A blob of {int(r['unique_grid_cells_thesis'])} cells spans fewer than "
                        f"{mc[0]} cells, so Eq 53 as printed gives it no collision at all: we "
                        "cannot reproduce the thesis' value from Eq 53.")
            else:
                lin += (" More unique cells spread over a larger region (our larger blob) "
                        "reach more of the colliding offsets.")
            why += lin
        L.append(f"- {where}: {c} thesis {_fmt(t)}, ours {_fmt(o)} ({dd}): {why}")
    L.append("")
    L.append("## What the thesis' counts say about its blob")
    L.append("")
    L.append(f"At cell 1.5 the thesis reports {int(u15['unique_grid_cells_thesis'])} unique cells "
             f"(about 1700-1800 throughout Table 1): the union of the atoms' boxes is a volume "
             f"of a ball of radius {R_thesis:.1f}, against {R_ours:.1f} for ours. Table 4 (method "
             f"B, cell 6) puts the thesis' 100 atoms in {int(tables['table4'][0]['unique_grid_cells_thesis'])} "
             f"cells of 6^3, ours in {int(tables['table4'][0]['unique_grid_cells_ours'])}. "
             "With rest density 0.05 the spacing is set by the mass (the free parameter); "
             "the same relaxation with lighter atoms gives:")
    L.append("")
    L.append("| mass | nearest neighbour | all pairs < 7 | all pairs | unique cells (A, 1.5, 6067) | unique cells (B, 6, 2029) |")
    L.append("| --- | --- | --- | --- | --- | --- |")
    for s in _sensitivity(seed):
        L.append(f"| {s['mass']:g} | {s['nn']:.2f} | {s['within_h']:.2f} | {s['all_pairs']:.2f} | "
                 f"{s['unique_a15']} | {s['unique_b6']} |")
    L.append(f"| {desc['mass']:g} (default) | {nn:.2f} | {within:.2f} | {geom['mean_all_pairs']:.2f} | "
             f"{u15['unique_grid_cells_ours']} | {tables['table4'][0]['unique_grid_cells_ours']} |")
    L.append("")
    L.append("")
    L.append("Lighter atoms (mass about 1.5-2) reproduce the thesis' cell counts, and their mean "
             "distance over pairs closer than 7 is then near 4.8: 3.7.1's 4.8 may be that "
             "reading of a tighter blob. But such atoms clump (nearest neighbours about 1 unit "
             "apart: the tensile instability of the negative pressure p = k (rho - rho0) < 0 "
             "that holds the blob together), so the default follows the nearest-neighbour "
             "reading the ERRATA gives (DEVIATIONS N-ATOMS-1).")
    L.append("")
    report = out_dir / "report.md"
    report.write_text("\n".join(L))
    return {"tables": tables, "files": {k: str(v) for k, v in files.items()},
            "report": str(report), "distances": {"nearest_neighbour": nn, "within_h": within,
                                                 "thesis": THESIS_MEAN_DISTANCE},
            "geometry": geom}
