"""The frame-rate half of 3.7.2 (Tables 1-4, Figures 23-25) compared by
shape: `compare(measured)` takes surfpart_study.bench.table_frames.measure's
result and returns, per table, each row's fps normalised to its table's
best row (ours and the thesis' alike), the Spearman rank correlation of our
fps order with the thesis', the ratios the text of 3.7.2 states, and the
per-stage times (CPU: hash build + upload; GPU: constraint pass, render)
that show where llvmpipe's balance differs from the thesis' GeForce 6800GT
beside a Pentium 4. `plot(out, cmp)` re-draws Figures 23-25 normalised.
Absolute frame rates are never compared: the machines differ.
"""
import math

import numpy as np
from scipy.stats import spearmanr

from .. import plots

TABLES = ("table1", "table2", "table3", "table4")
VARIANTS = ("corrected", "thesis")
SAME_HASH_SIZES = (4049, 32003)        # "All hash sizes above a bucket number of 2029": 4049 .. 32003


def _norm(vals):
    ok = [v for v in vals if v is not None]
    best = max(ok) if ok else None
    return [None if v is None or not best else v / best for v in vals]


def _rho(a, b):
    pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
    if len(pairs) < 3:
        return None
    r = spearmanr([p[0] for p in pairs], [p[1] for p in pairs]).statistic
    return None if r is None or math.isnan(r) else float(r)


def _by_table(rows):
    out = {t: [] for t in TABLES}
    for r in rows:
        out[r["table"]].append(r)
    return out


def _row(rr, **kw):
    return next(r for r in rr if all(r[k] == v for k, v in kw.items()))


def _ratio(a, b):
    return None if a is None or b in (None, 0) else a / b


def compare(measured):
    """The comparison (see the module text), all numbers, no verdicts."""
    T = _by_table(measured["rows"])
    tables = {}
    for name, rr in T.items():
        ft = [r["fps_thesis"] for r in rr]
        ours = {"corrected": [r["fps"] for r in rr], "thesis": [r.get("fps_thesis_variant") for r in rr]}
        tables[name] = {
            "thesis_norm": _norm(ft),
            "ours_norm": {v: _norm(ours[v]) if all(x is not None for x in ours[v]) else None
                          for v in VARIANTS},
            "rho": {v: _rho(ours[v], ft) for v in VARIANTS},
            "keys": [r["hash_size"] if name == "table1" else r["cell_size"] for r in rr],
        }
        for k, v in tables[name]["ours_norm"].items():
            tables[name][f"max_dev_{k}"] = (None if v is None else
                                            max(abs(a - b) for a, b in zip(v, tables[name]["thesis_norm"])))
    t1, t2, t3, t4 = (T[k] for k in TABLES)
    c = {}

    def both(fn):
        """fn(fps key) for our two variants and the thesis' printed column."""
        out = {"thesis_printed": fn("fps_thesis"), "corrected": fn("fps")}
        try:
            out["thesis"] = fn("fps_thesis_variant")
        except TypeError:
            out["thesis"] = None
        return out

    same = [r for r in t1 if SAME_HASH_SIZES[0] <= r["hash_size"] <= SAME_HASH_SIZES[1]]
    c["hash_above_2029"] = both(lambda k: min(r[k] for r in same) / max(r[k] for r in same))
    c["hash_below_2029"] = both(lambda k: _row(t1, hash_size=689)[k] / max(r[k] for r in t1))
    c["hash_32003"] = both(lambda k: _row(t1, hash_size=99817)[k] / _row(t1, hash_size=32003)[k])
    c["hash_cpu_ms"] = {"99817": _row(t1, hash_size=99817)["cpu_ms"],
                        "32003": _row(t1, hash_size=32003)["cpu_ms"],
                        "6067": _row(t1, hash_size=6067)["cpu_ms"]}
    c["shift_1_5"] = both(lambda k: max(t2, key=lambda r: r[k])["cell_size"])
    c["shift_1"] = both(lambda k: max(t3, key=lambda r: r[k])["cell_size"])
    c["culling_gain"] = both(lambda k: min(a[k] / b[k] for a, b in zip(t3, t2)))
    c["culling_gain_rows"] = {k: [a[k] / b[k] if a.get(k) and b.get(k) else None for a, b in zip(t3, t2)]
                              for k in ("fps_thesis", "fps", "fps_thesis_variant")}
    a6 = _row(t2, cell_size=6.0)
    c["method_b_sixth"] = both(lambda k: t4[0][k] / a6[k])
    c["method_b_vs_table1_best"] = both(lambda k: t4[0][k] / max(r[k] for r in t1))
    best1 = max(t1, key=lambda r: r["fps"])
    best1_t = max(r["fps_thesis"] for r in t1)
    ctrl = {}
    for cc in measured["controls"]:
        if cc["control"] != "atom lookups removed":
            continue
        normal = _row(t2, cell_size=cc["cell_size"])
        ctrl[cc["cell_size"]] = {
            "fps_thesis": cc["fps_thesis"], "fps": cc["fps"], "fps_normal": normal["fps"],
            "fps_normal_thesis": normal["fps_thesis"],
            "vs_normal": {"thesis_printed": cc["fps_thesis"] / normal["fps_thesis"],
                          "corrected": cc["fps"] / normal["fps"]},
            "vs_table1_best": {"thesis_printed": cc["fps_thesis"] / best1_t,
                               "corrected": cc["fps"] / best1["fps"]},
            "no_render_vs_normal": cc["fps_no_render"] / normal["fps_no_render"],
            "constraint_ms": cc["constraint_ms"], "normal_constraint_ms": normal["constraint_ms"],
            "render_ms": cc["render_ms"], "cpu_ms": cc["cpu_ms"], "lost_after_step": cc["lost_after_step"]}
    c["controls"] = ctrl
    stages = {name: [{"key": tables[name]["keys"][i], "cpu_ms": r["cpu_ms"], "build_ms": r["build_ms"],
                      "upload_ms": r["upload_ms"], "constraint_ms": r["constraint_ms"],
                      "render_ms": r["render_ms"], "frame_ms": r["frame_ms"],
                      "parts_ms": r["cpu_ms"] + r["constraint_ms"] + r["render_ms"]}
                     for i, r in enumerate(rr)] for name, rr in T.items()}
    # the balance: the share of the frame each stage takes, at the two ends of Table 2
    bal = {}
    for cell in (6.0, 0.75):
        r = _row(t2, cell_size=cell)
        tot = sum(r[f"{k}_ms"] for k in ("build", "upload", "constraint", "render"))
        bal[cell] = {k: r[f"{k}_ms"] / tot for k in ("build", "upload", "constraint", "render")}
    # the thesis' frame at cell 0.75 is CPU-bound: 1000/11.13 ms with no lookups at all;
    # its frame at cell 6 without lookups, 1000/93.55 ms, bounds its render + CPU there
    thesis_bal = {"cpu_and_render_ms_cell_6": 1e3 / ctrl[6.0]["fps_thesis"] if 6.0 in ctrl else None,
                  "frame_ms_cell_6": 1e3 / a6["fps_thesis"],
                  "cpu_and_render_ms_cell_0_75": 1e3 / ctrl[0.75]["fps_thesis"] if 0.75 in ctrl else None,
                  "frame_ms_cell_0_75": 1e3 / _row(t2, cell_size=0.75)["fps_thesis"]}
    return {"tables": tables, "claims": c, "stages": stages, "balance": bal, "thesis_balance": thesis_bal,
            "particles": measured["particles"], "repeats": measured["repeats"],
            "quick": measured.get("quick", False)}


def _f(v, nd=2):
    return "-" if v is None else f"{v:.{nd}f}"


def report_lines(cmp, rows_by_table):
    """The report section: per table, the normalised fps side by side and
    the rank correlation; per-stage times; the balance."""
    L = ["## Frame rates by shape (fps / the table's best row)", "",
         f"Ours: {cmp['particles']} particles, {cmp['repeats']} rounds, llvmpipe; thesis: GeForce 6800GT "
         "+ Pentium 4 (3.7.2). Each row is divided by its table's best row (ours by ours, the thesis' by "
         "the thesis'), so only the shape is compared. Spearman's rank correlation (scipy.stats.spearmanr) "
         "of our fps with the thesis' over a table's rows: 1 = the same order. Variants: corrected "
         "(collision filter on, the default), thesis (colliding cells' atoms read, as printed; '-' where "
         "not measured).", ""]
    for name in TABLES:
        t = cmp["tables"][name]
        rr = rows_by_table[name]
        key = "hash" if name == "table1" else "cell"
        L.append(f"### {name}: Spearman rho corrected {_f(t['rho']['corrected'])}, thesis variant "
                 f"{_f(t['rho']['thesis'])}")
        L.append("")
        L.append(f"| {key} | fps thesis | norm thesis | fps ours | norm ours | fps ours (thesis variant) | "
                 "norm ours (thesis variant) | build ms | upload ms | constraint ms | render ms |")
        L.append("|" + " --- |" * 11)
        for i, r in enumerate(rr):
            nt = t["ours_norm"]["thesis"]
            L.append(f"| {t['keys'][i]:g} | {r['fps_thesis']:.2f} | {t['thesis_norm'][i]:.2f} | {r['fps']:.2f} | "
                     f"{t['ours_norm']['corrected'][i]:.2f} | {_f(r.get('fps_thesis_variant'))} | "
                     f"{_f(nt[i] if nt else None)} | {r['build_ms']:.2f} | {r['upload_ms']:.2f} | "
                     f"{r['constraint_ms']:.2f} | {r['render_ms']:.2f} |")
        L.append("")
    L += balance_lines(cmp)
    return L


def balance_lines(cmp):
    """Per-stage shares of our frame at the ends of Table 2 beside what the
    thesis' own numbers say about its machine."""
    b, tb = cmp["balance"], cmp["thesis_balance"]
    L = ["### Where llvmpipe's balance differs", "",
          "Share of our frame per stage (of the sum of the four parts, each timed fenced) at the two ends of Table 2 (cell 6: the thesis' GPU-bound end; "
          "cell 0.75: its CPU-bound end): " +
          "; ".join(f"cell {cell:g}: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in s.items())
                    for cell, s in b.items()) + ".", "",
          f"The thesis' own numbers: at cell 6 a frame takes {_f(tb['frame_ms_cell_6'], 1)} ms and "
          f"{_f(tb['cpu_and_render_ms_cell_6'], 1)} ms without the atom lookups, so the lookups are "
          f"{_f(100 * (1 - tb['cpu_and_render_ms_cell_6'] / tb['frame_ms_cell_6']), 0)} % of its frame; "
          f"at cell 0.75 {_f(tb['frame_ms_cell_0_75'], 1)} ms and {_f(tb['cpu_and_render_ms_cell_0_75'], 1)} "
          f"ms without them ({_f(100 * (1 - tb['cpu_and_render_ms_cell_0_75'] / tb['frame_ms_cell_0_75']), 0)} %): "
          "the CPU's hash build dominates. On llvmpipe the 'GPU' is the same CPU cores, the render of "
          "every sprite is paid in CPU time in every row, and the hash build in C on a current CPU is "
          "small beside it, so our frame rates vary less across a table and the CPU-bound end is weaker.",
          ""]
    return L


def plot(out, cmp, rows_by_table):
    """Figures 23-25 again, ours against the thesis', both normalised to
    their table's best row: Figure 23 fps and collision % against the hash
    size (Table 1); Figures 24 and 25 fps, added elements and elements per
    nonempty hash cell against the cell size (Tables 2 and 3; 25 also the
    unculled fps as the grey reference line)."""
    plt = plots.plt
    files = []
    for fig_no, name, xlabel in ((23, "table1", "hash size"), (24, "table2", "cell size"),
                                 (25, "table3", "cell size")):
        t, rr = cmp["tables"][name], rows_by_table[name]
        x = t["keys"]
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(x, t["thesis_norm"], "k:", marker="o", alpha=0.6, label="fps thesis / best")
        ax.plot(x, t["ours_norm"]["corrected"], "b--", marker="s", label="fps ours / best (corrected)")
        if t["ours_norm"]["thesis"]:
            ax.plot(x, t["ours_norm"]["thesis"], "c-.", marker="^", ms=3, label="fps ours / best (thesis variant)")
        if name == "table3":
            ax.plot(x, cmp["tables"]["table2"]["ours_norm"]["corrected"], "--", color="grey",
                    label="fps ours unculled / its best")
            ax.plot(x, cmp["tables"]["table2"]["thesis_norm"], ":", color="grey", alpha=0.6,
                    label="fps thesis unculled / its best")
        ax.set_ylabel("fps / the table's best row")
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 1.1)
        ax2 = ax.twinx()
        if name == "table1":
            ax2.plot(x, [r["collision_pct"] for r in rr], "r-", lw=1, label="collision % ours")
            ax2.set_ylabel("collision %")
            ax.set_xscale("log")
        else:
            ax2.plot(x, _norm([r["added_elements"] for r in rr]), "r-", lw=1, label="added elements / max")
            ax2.plot(x, _norm([r["avg_elts_nonempty_hash"] for r in rr]), "b-", lw=3, alpha=0.4,
                     label="elements per nonempty hash cell / max")
            ax2.set_ylabel("added elements, elements per cell (/ max)")
            ax2.set_ylim(0, 1.1)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="lower center")
        rho = t["rho"]["corrected"]
        ax.set_title(f"Figure {fig_no} again, normalised ({name}; Spearman rho {_f(rho)})")
        fname = f"figure{fig_no}_normalised.png"
        plots.save(fig, out / fname, dpi=100)
        files.append(fname)
    return files


def median_atoms_read(positions, atoms, cell=1.5, radius=3.0, hash_size=6067):
    """3.7.2's "median number of elements accessed per surface particle"
    (method A, cell 1.5) and the median number of atoms within the radius,
    in float64 NumPy from the particles' positions: the atoms the particle's
    cell holds (corrected: that cell's own entries), the entries of its
    whole bucket (thesis: colliding cells read too, exact Eq 53), and the
    atoms actually influencing it (|p - a| < r)."""
    p = np.asarray(positions, np.float64)
    a = np.asarray(atoms, np.float64)
    lo = np.floor((a - radius) / cell).astype(np.int64)
    hi = np.floor((a + radius) / cell).astype(np.int64)
    cells = {}
    for j in range(len(a)):
        r = [np.arange(lo[j, k], hi[j, k] + 1) for k in range(3)]
        g = np.stack(np.meshgrid(*r, indexing="ij"), -1).reshape(-1, 3)
        for c in map(tuple, g):
            cells[c] = cells.get(c, 0) + 1
    primes = np.array([11113, 12979, 13513], np.int64)
    bucket_count = {}
    for c, k in cells.items():
        b = int(np.dot(c, primes) % hash_size)
        bucket_count[b] = bucket_count.get(b, 0) + k
    pc = np.floor(p / cell).astype(np.int64)
    own = np.array([cells.get(tuple(c), 0) for c in pc])
    bucket = np.array([bucket_count.get(int(np.dot(c, primes) % hash_size), 0) for c in pc])
    infl = np.concatenate([(((q[:, None, :] - a[None]) ** 2).sum(-1) < radius * radius).sum(1)
                           for q in np.array_split(p, max(1, len(p) // 4096))])
    return {"read_corrected": float(np.median(own)), "read_thesis": float(np.median(bucket)),
            "influencing": float(np.median(infl)), "particles": len(p)}
