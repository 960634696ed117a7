"""The rows of the reproduction scorecard (surfpart_study.repro.scorecard
has the row shape and the rules): the columns of Tables 1-4, their fps
columns by shape (Figures 23-25), the claims of 3.7.1-3.7.2 as ratios, the
collision percentages Eq 53 cannot reproduce, and the figures' rows."""
import re

import numpy as np

from surfpart.atoms import default_rest_atoms

from . import tables_fps
from .tables import _fmt, _role
from .scorecard import (SAME_RATIO, VERDICTS, Row, _f, claims, quoted_row, verdict_optimum,
                        verdict_ratio, verdict_shape, verdict_values)

TABLE_NAMES = {"table1": "Table 1", "table2": "Table 2", "table3": "Table 3", "table4": "Table 4"}
FIGURE_OF = {"table1": "Figure 23", "table2": "Figure 24", "table3": "Figure 25"}
# our column -> (the thesis' row label as printed, a percentage?)
COLUMNS = {"added_reduction_pct": ("Added elements reduction", True),
           "added_elements": ("# of Added Elements", False),
           "unique_grid_cells": ("# of Unique Grid Cells", False),
           "nonempty_buckets": ("# of Nonempty Buckets", False),
           "collision_pct": ("Collision %", True),
           "avg_elts_nonempty_grid": ("Avg # of Elts over Nonempty Grid Cells", False),
           "avg_elts_nonempty_hash": ("Avg # of Elts over Nonempty Hash Cells", False)}
SECTION_TABLES = "3.7.2 Tables 1-4: the hash's columns"
SECTION_FPS = "3.7.2 Tables 1-4: frame rates by shape (Figures 23-25)"
SECTION_CLAIMS = "3.7.1-3.7.2: the text's claims"
SECTION_COLL = "3.7.2: collision percentages Eq 53 does not reproduce"
FIGURES = ("22", "26", "27", "28", "29", "30", "31", "32", "33", "34", "35", "36", "37", "38", "39", "44", "45")


def _key(name, r):
    return f"hash {r['hash_size']}" if name == "table1" else f"cell {r['cell_size']:g}"


def table_rows(tres):
    """One row per printed structural column of Tables 1-4."""
    out = []
    for name, rows in tres["tables"].items():
        for col, (label, pct) in COLUMNS.items():
            th = [r.get(f"{col}_thesis") for r in rows]
            if name == "table1" and col == "added_elements":
                continue   # not a printed column of Table 1 (the text's 12500: a claim row)
            if all(v is None for v in th):
                continue
            ours = [r[f"{col}_ours"] for r in rows]
            v = verdict_values(ours, th, percent=pct)
            diffs = [(r, r[f"{col}_diff_pct"]) for r in rows]
            off = [f"{_key(name, r)} ({'thesis 0' if d is None else f'{d:+.1f} %'})" for r, d in diffs
                   if r[f"{col}_thesis"] is not None and (d is None or abs(d) > 10.0) and
                   not (pct and abs(r[f"{col}_ours"] - r[f"{col}_thesis"]) <= 1.0)]
            cause = ""
            if v != "reproduced":
                cause = f"rows beyond the tolerance: {', '.join(off)}"
                if col in ("collision_pct", "nonempty_buckets"):
                    cause += ("; Eq 53 is linear and its collisions follow the blob's size, shape and pose "
                              "(see the rows of the collision section)")
                elif col in ("unique_grid_cells", "added_elements", "added_reduction_pct"):
                    cause += ("; our one relaxed blob (mass 1.75, DEVIATIONS N-ATOMS-1) against the thesis' "
                              "moving one (tables/report.md: the spread over 40 blobs)")
                else:
                    cause += "; a ratio of the columns above"
            out.append(Row(
                result=f"{TABLE_NAMES[name]}: {label}", section=SECTION_TABLES,
                claim=f"{TABLE_NAMES[name]} prints " + ", ".join(_fmt(t) for t in th),
                quoted=False,
                measure=f"ours ({_role(name, col)}): " + ", ".join(_fmt(o) for o in ours),
                ours={"both variants": "the hash is the same in both"}, verdict=v, cause=cause))
    return out


def _stage_cause(cmp, name):
    st = cmp["stages"][name]
    share = [s["render_ms"] / s["parts_ms"] for s in st]
    cpu = [s["cpu_ms"] for s in st]
    con = [s["constraint_ms"] for s in st]
    return (f"the render takes {min(share) * 100:.0f}-{max(share) * 100:.0f} % of every frame (of its parts) "
            f"({min(s['render_ms'] for s in st):.1f}-{max(s['render_ms'] for s in st):.1f} ms), the "
            f"constraint pass {min(con):.1f}-{max(con):.1f} ms and the CPU's hash build + upload "
            f"{min(cpu):.2f}-{max(cpu):.2f} ms: on llvmpipe the rows differ less than on the thesis' "
            "GPU-bound machine")


def fps_rows(tres, fps):
    """The fps columns of Tables 1-3 (Figures 23-25) by shape."""
    cmp = tres["fps"]
    out = []
    for name in ("table1", "table2", "table3"):
        t = cmp["tables"][name]
        v = verdict_shape(t["rho"]["corrected"], t["max_dev_corrected"])
        ours = {"corrected": f"rho {_f(t['rho']['corrected'])}, normalised " +
                ", ".join(_f(x) for x in t["ours_norm"]["corrected"])}
        if t["ours_norm"]["thesis"]:
            ours["thesis"] = (f"rho {_f(t['rho']['thesis'])}, normalised " +
                              ", ".join(_f(x) for x in t["ours_norm"]["thesis"]))
        what = {"table1": "against the hash size, beside the collision percentage",
                "table2": "against the cell size, beside the added elements and elements per cell",
                "table3": "against the cell size with culling, beside the unculled fps"}[name]
        out.append(Row(
            result=f"{TABLE_NAMES[name]}: Avg. FPS ({FIGURE_OF[name]})", section=SECTION_FPS,
            claim=(f"{TABLE_NAMES[name]}'s frame rates, normalised to its best row: " +
                   ", ".join(_f(x) for x in t["thesis_norm"]) + f"; {FIGURE_OF[name]} draws them {what}"),
            quoted=False,
            measure=(f"Spearman rank correlation with the thesis' order, max |normalised difference| "
                     f"{_f(t['max_dev_corrected'])} (tables/{FIGURE_OF[name].lower().replace(' ', '')}"
                     "_normalised.png)"),
            ours=ours, verdict=v, cause="" if v == "reproduced" else _stage_cause(cmp, name)))
    return out


def _ours_ratio(d, nd=2):
    out = {"corrected": _f(d.get("corrected"), nd)}
    if d.get("thesis") is not None and abs(d["thesis"] - d["corrected"]) > 1e-9:
        out["thesis"] = _f(d["thesis"], nd)
    return out


def claim_rows(tres, fps):
    cmp = tres["fps"]
    c = cmp["claims"]
    T = tres["tables"]
    out = []
    d = tres["distances"]
    v = verdict_ratio(d["within_h"], d["thesis"], pivot=None)
    out.append(quoted_row("mean_distance", "4.8 units", measure=(
        f"mean over atom pairs closer than h = 7 at rest (the reading adopted, N-ATOMS-1); the mean "
        f"nearest-neighbour distance is {d['nearest_neighbour']:.2f}"),
        ours={"both variants": f"{d['within_h']:.2f} units"}, verdict=v,
        cause="" if v == "reproduced" else f"{d['within_h']:.2f} against 4.8"))
    r15 = next(r for r in T["table2"] if r["cell_size"] == 1.5)
    u = r15["unique_grid_cells_ours"]
    v = verdict_ratio(u, 1800, pivot=None)
    out.append(quoted_row("unique_cells_1800", "around 1800 grid cells", measure=(
        "unique grid cells at cell 1.5, method A (calibrated: the atom mass is chosen to meet Tables 1-4)"),
        ours={"both variants": f"{u}"}, verdict=v, cause="" if v == "reproduced" else f"{u} against 1800"))
    a = next(r for r in T["table1"] if r["hash_size"] == 6067)["added_elements_ours"]
    v = verdict_ratio(a, 12500, pivot=None)
    out.append(quoted_row("added_12500", "12500 added elements", measure="elements inserted, method A, cell 1.5",
                          ours={"both variants": f"{a}"}, verdict=v))

    def ratio_row(key, result, d, measure, pivot=1.0, cause=""):
        v = verdict_ratio(d["corrected"], d["thesis_printed"], pivot=pivot)
        out.append(quoted_row(key, result, measure=f"{measure}; the thesis' numbers give "
                              f"{_f(d['thesis_printed'])}", ours=_ours_ratio(d), verdict=v,
                              cause="" if v == "reproduced" else cause))

    h = c["hash_above_2029"]
    same = h["corrected"] >= SAME_RATIO
    vv = "reproduced" if same else ("reproduced in direction only"
                                    if h["corrected"] > c["hash_below_2029"]["corrected"] else "not reproduced")
    out.append(quoted_row("hash_above_2029", "hash sizes above 2029 perform the same", measure=(
        f"slowest / fastest fps over hash sizes 4049-32003 (rule: >= {SAME_RATIO}); the thesis' numbers give "
        f"{_f(h['thesis_printed'])}"), ours=_ours_ratio(h), verdict=vv,
        cause="" if same else _stage_cause(cmp, "table1")))
    t1 = fps["rows"][:10]
    r689 = t1[0]
    ratio_row("hash_below_2029", "small hash sizes are slower", c["hash_below_2029"],
              f"fps at hash 689 / Table 1's best (collisions at 689: ours {r689['collision_pct']:.1f} %, "
              f"constraint {r689['constraint_ms']:.1f} ms)", cause=_stage_cause(cmp, "table1"))
    cm = c["hash_cpu_ms"]
    ratio_row("hash_32003", "the hash build limits beyond 32003", c["hash_32003"],
              f"fps at hash 99817 / fps at 32003 (CPU build + upload ours {cm['99817']:.2f} ms at 99817, "
              f"{cm['32003']:.2f} at 32003, {cm['6067']:.2f} at 6067)",
              cause=(f"our CPU builds and sends 99817 buckets in {cm['99817']:.2f} ms, "
                     f"{cm['99817'] - cm['32003']:+.2f} ms against 32003, small beside our frame"))
    for key, cell, res in (("control_93_55", 6.0, "93.55 fps without atom lookups (cell 6)"),
                           ("control_11_13", 0.75, "11.13 fps without atom lookups (cell 0.75)")):
        k = c["controls"][cell]
        d = dict(k["vs_normal"])
        ratio_row(key, res, d, (f"fps without the atom lookups / the normal frame at cell {cell:g} "
                                f"(ours {k['fps']:.2f} / {k['fps_normal']:.2f} fps; against Table 1's best: "
                                f"ours {k['vs_table1_best']['corrected']:.2f}, thesis "
                                f"{k['vs_table1_best']['thesis_printed']:.2f}; without the render "
                                f"{k['no_render_vs_normal']:.2f})"),
                  cause=(f"the lookups are {k['normal_constraint_ms'] - k['constraint_ms']:.1f} ms of our "
                         f"frame while the render is {k['render_ms']:.1f} ms and the CPU side "
                         f"{k['cpu_ms']:.2f} ms"))
    cells = [r["cell_size"] for r in T["table2"]]
    t2 = [r for r in fps["rows"] if r["table"] == "table2"]
    t3 = [r for r in fps["rows"] if r["table"] == "table3"]
    for key, rr, stated, res in (("shift_1_5", t2, 1.5, "Table 2's optimum around cell 1.5"),):
        best = max(rr, key=lambda r: r["fps"])
        v = verdict_optimum(best["cell_size"], stated, cells, rr[-1]["fps"], best["fps"])
        bt = c[key].get("thesis")
        out.append(quoted_row(key, res, measure=(
            f"cell size of the fastest row (the thesis' own fastest: {c[key]['thesis_printed']:g})"),
            ours={"corrected": f"cell {best['cell_size']:g}", **({"thesis": f"cell {bt:g}"} if bt else {})},
            verdict=v, cause="" if v == "reproduced" else _stage_cause(cmp, "table2")))
    s1 = c["shift_1"]
    b2, b3 = c["shift_1_5"]["corrected"], s1["corrected"]
    v = ("reproduced" if b3 < b2 else "reproduced in direction only" if b3 == b2 else "not reproduced")
    out.append(quoted_row("shift_1", "culling moves the optimum to smaller cells", measure=(
        f"cell of the fastest row with culling (Table 3) against without (Table 2): ours {b3:g} against {b2:g}; "
        f"the thesis' numbers {s1['thesis_printed']:g} against {c['shift_1_5']['thesis_printed']:g}"),
        ours={"corrected": f"cell {b3:g} (Table 2: {b2:g})"}, verdict=v,
        cause="" if v == "reproduced" else _stage_cause(cmp, "table3")))
    g = c["culling_gain"]
    rows_g = c["culling_gain_rows"]["fps"]
    v = ("reproduced" if g["corrected"] > 1.0 else
         "reproduced in direction only" if float(np.median(rows_g)) > 1.0 else "not reproduced")
    out.append(quoted_row("culling_gain", "culling is faster at every cell size", measure=(
        "fps with culling / without, per cell size (Table 3 / Table 2): " +
        ", ".join(f"{cc:g}: {x:.2f}" for cc, x in zip(cells, rows_g)) +
        f"; the thesis' smallest {g['thesis_printed']:.2f}"), ours=_ours_ratio(g), verdict=v,
        cause="" if v == "reproduced" else _stage_cause(cmp, "table3")))
    red = [r["added_reduction_pct_ours"] for r in T["table3"]]
    red_t = [r["added_reduction_pct_thesis"] for r in T["table3"]]
    m, mt = float(np.mean(red)), float(np.mean(red_t))
    v = verdict_ratio(m, 30.0, pivot=None)
    out.append(quoted_row("culling_30pct", "around 30 % fewer elements with culling", measure=(
        f"added-element reduction of culling, mean over the six cell sizes (the printed column's mean {mt:.1f} %)"),
        ours={"both variants": f"{m:.1f} %"}, verdict=v, cause="" if v == "reproduced" else f"{m:.1f} % against 30 %"))
    e = T["table4"][0]["avg_elts_nonempty_hash_ours"]
    v = verdict_ratio(e, 6.0, pivot=None)
    out.append(quoted_row("method_b_6", "method B: around 6 atoms per corner query", measure=(
        "Table 4's elements per nonempty hash cell"), ours={"both variants": f"{e:.2f}"}, verdict=v,
        cause="" if v == "reproduced" else (f"{e:.2f} against 6: our atoms fill "
                                            f"{T['table4'][0]['unique_grid_cells_ours']} cells of 6 "
                                            f"(the thesis' 18)")))
    b = c["method_b_sixth"]
    ratio_row("method_b_sixth", "6.22 fps, a sixth of method A (Table 4)", b, (
        f"fps of method B (Table 4) / method A at the same cell 6 (Table 2); against Table 1's best: ours "
        f"{c['method_b_vs_table1_best']['corrected']:.2f}, the thesis' 6.22 / 40.65 = "
        f"{c['method_b_vs_table1_best']['thesis_printed']:.2f}"), cause=_stage_cause(cmp, "table4"))
    mr = tables_fps.median_atoms_read(fps["positions_a"], default_rest_atoms(0))
    for val, stated, what in ((("read_corrected", "read_thesis"), 12, "elements accessed"),
                              (("influencing", None), 5, "atoms influencing")):
        oc = mr[val[0]]
        v = verdict_ratio(oc, stated, pivot=None)
        ours = {"corrected": f"{oc:g}"}
        if val[1] and mr[val[1]] != oc:
            ours["thesis"] = f"{mr[val[1]]:g}"
        out.append(quoted_row("median_12_5", f"median {stated} {what} per particle (cell 1.5)", measure=(
            f"median over {mr['particles']} settled particles, method A, cell 1.5, hash 6067 (float64 NumPy: "
            "corrected: the entries of the particle's own cell; thesis: its whole bucket, colliding cells "
            "too; influencing: atoms closer than r = 3)"), ours=ours, verdict=v,
            cause="" if v == "reproduced" else f"{oc:g} against {stated}"))
    return out


def collision_rows(tres):
    out = []
    for c in tres["collision_causes"]:
        cause = "; ".join(c["fits"]) if c["fits"] else ("none of the tested causes gives it (the measure "
                                                         "column): not reproducible")
        out.append(Row(
            result=f"{TABLE_NAMES[c['table']]} collision %, hash {c['hash_size']}, cell {c['cell_size']:g}",
            section=SECTION_COLL, claim=f"{TABLE_NAMES[c['table']]} prints {c['printed']:.2f} % collisions",
            quoted=False, measure=c["evidence"],
            ours={"both variants": f"{c['ours']:.2f} % (Eq 53 exact on our blob)"},
            verdict="not reproduced", cause=cause))
    return out


def _caption_key(num):
    """The claims.csv key of Figure num's caption (the first of a multi-part one)."""
    cl = claims()
    for k in (f"fig{num}", f"fig{num}_a"):
        if k in cl:
            return k
    return None


def _clean(r):
    """A figure row from repro figures, checked: the keys of Row, a known verdict."""
    d = {k: r.get(k) for k in ("result", "section", "claim", "quoted", "measure", "ours", "verdict", "cause")}
    d["ours"] = dict(d["ours"] or {})
    d["quoted"] = bool(d["quoted"])
    d["cause"] = d["cause"] or ""
    if d["quoted"] and d["claim"] not in {c["text"] for c in claims().values()}:
        # only the thesis' words carried in data/thesis/claims.csv go in quotation marks
        d["quoted"] = False
    if d["verdict"] not in VERDICTS:
        d["cause"] = f"the figure's verdict {d['verdict']!r} is not one of the scorecard's; " + d["cause"]
        d["verdict"] = "not measured"
    return d


def figure_rows(figs, ran=None):
    """Each figure's rows (Figure.rows, from repro figures); a figure
    without rows, or not run, gets one row 'not measured'. Also the stated
    numbers that only the figures measure ("about ten seconds", the 12 / 22
    / 30 fps of Figures 33-35) where no figure row covers them."""
    out, have = [], {}
    for f in figs:
        rows = getattr(f, "rows", None) or []
        have[str(f.number)] = [_clean(r) for r in rows]
    covered = set()                 # figures a row of a range ("Figures 33-35") speaks for
    for rows in have.values():
        for r in rows:
            m = re.fullmatch(r"Figures (\d+)-(\d+)", r["result"])
            if m:
                covered |= {str(k) for k in range(int(m.group(1)), int(m.group(2)) + 1)}
    for num in FIGURES:
        rows = have.get(num)
        if rows:
            out += rows
            continue
        if num in covered:
            continue
        key = _caption_key(num)
        why = ("repro figures was not run in this invocation" if ran == () else
               "repro figures made no image of it" if num not in have else
               "the figure has images but no measure yet")
        if key:
            r = quoted_row(key, f"Figure {num}", measure=why, verdict="not measured")
        else:
            r = Row(result=f"Figure {num}", section="3.7", claim=f"Figure {num}", quoted=False,
                    measure=why, verdict="not measured")
        out.append(r.as_dict())
    claimed = {r["claim"] for r in out}
    text = claims()["ten_seconds"]["text"]
    if text not in claimed and not any("ten seconds" in r["result"] for r in out):
        out.append(quoted_row("ten_seconds", "about ten seconds to distribute evenly",
                              measure="no figure row measures it", verdict="not measured").as_dict())
    return out

