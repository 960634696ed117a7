"""`bench tables`: the frame rates of every row of the thesis' Tables 1-4
(3.7.2) beside the thesis' own (the measure: surfpart_study.bench.table_frames,
which `repro tables` shares), with the structural columns and the
normalised comparison of surfpart_study.repro.tables.repro_tables, Figures
23-25 drawn again from our data in absolute numbers, and the two control
measurements of 3.7.2 (atom lookups removed, cell 6 and 0.75: thesis 93.55
and 11.13 fps).
"""
from pathlib import Path

import numpy as np

from surfpart_study import plots
from surfpart_study.repro import tables as repro
from . import common as C
from . import table_frames
from .common import markdown_table, write_csv
from .table_frames import FAR_ATOM, PARTS


def run(out, backend=None, quick=False, repeats=None):
    out = C.out_dir(out)
    m = table_frames.measure(backend=backend, quick=quick, repeats=repeats)
    rows, controls, n = m["rows"], m["controls"], m["particles"]
    for r in rows:   # the thesis-literal lookup's columns under their former names
        r["fps_nofilter"], r["constraint_ms_nofilter"] = r["fps_thesis_variant"], r["constraint_ms_thesis_variant"]
    L = list(m["header"])
    res = repro.repro_tables(out, fps=m)   # table1..4.csv + report.md, fps columns filled, normalised
    by_table = {}
    for r in rows:
        by_table.setdefault(r["table"], []).append(r)
    write_csv(out / "frames.csv", rows)
    write_csv(out / "controls.csv", controls)
    _plots(out, by_table)
    L += _shape(by_table, controls, n)
    structural = Path(res["report"]).read_text()
    structural = structural.replace("# Thesis Tables 1-4", "# Structural columns: thesis Tables 1-4")
    structural = "\n".join("#" + s if s.startswith("#") else s for s in structural.splitlines())
    (out / "report.md").write_text("\n".join(L) + "\n\n" + structural + "\n")
    return 0


def _shape(T, controls, n):
    keys = ["hash_size", "cell_size", "fps_thesis", "fps", "fps_from_min", "fps_no_render", "build_ms", "upload_ms",
            "constraint_ms", "render_ms", "frame_ms", "added_elements", "avg_elts_nonempty_hash"]
    L = ["## Frames per second, ours beside the thesis'", "",
         "fps = 1000 / median frame ms (build + upload + 1 constraint step + render 512x512, back "
         "to back); the parts are timed separately (each fenced); `fps_no_render` leaves the "
         "render out (build + upload + constraint); `fps_from_min` = 1000 / the fastest frame, "
         "less sensitive to other processes on the shared machine than the median.", ""]
    for name in ("table1", "table2", "table3", "table4"):
        k = keys + (["collision_pct", "fps_nofilter", "constraint_ms_nofilter"] if name == "table1" else [])
        L += [f"### {name} (method {T[name][0]['method']})", "", markdown_table(T[name], k), ""]
    L += ["### Controls of 3.7.2 (Table 2, method A)", "",
          "Atom lookups removed: the CPU builds the real hash and sends it every frame as in "
          "the normal frame, and the frame renders the settled particles as in the normal "
          "frame; the constraint pass runs on a second surface holding the same particles "
          "whose table has the same hash size and cell size but comes from one atom far away "
          f"at {FAR_ATOM} (all buckets empty but the few of that atom, whose entries the cell "
          "key rejects): every particle reads its table entry, no atom is read and every "
          "particle ends lost (`lost_after_step`). The Python API cannot upload a "
          "zero-count table for a real hash into the same surface (sp_surface_set_hash uploads "
          "what the hash holds), so this two-surface frame is the closest honest variant. "
          "Surface simulation off: no constraint pass at all.", "",
          markdown_table(controls, ["control", "cell_size", "hash_size", "fps_thesis", "fps",
                                    "fps_normal_thesis", "fps_normal_ours", "fps_no_render",
                                    "fps_normal_no_render", "build_ms",
                                    "upload_ms", "constraint_ms", "render_ms", "lost_after_step"]), ""]

    # -- the shape, computed
    t1, t2, t3, t4 = (T[k] for k in ("table1", "table2", "table3", "table4"))
    best = lambda rr, key: max(rr, key=lambda r: r[key] or 0)
    L += ["## The shape", ""]
    b1 = best(t1, "fps")
    L.append(f"- Table 1 (hash size at cell 1.5): our best {b1['fps']:.2f} fps at hash "
             f"{b1['hash_size']} (thesis best {best(t1, 'fps_thesis')['fps_thesis']} at "
             f"{best(t1, 'fps_thesis')['hash_size']}); smallest hash 689: {t1[0]['fps']:.2f} fps, "
             f"constraint {t1[0]['constraint_ms']:.2f} ms at {t1[0]['collision_pct']:.1f} % "
             f"collisions vs {b1['constraint_ms']:.2f} ms; largest 99817: build + upload "
             f"{t1[-1]['cpu_ms']:.2f} ms vs {t1[5]['cpu_ms']:.2f} ms at 6067.")
    if t1[0].get("fps_nofilter") is not None:
        L.append(f"  Without the collision filter (the thesis' lookup, colliding atoms read "
                 f"too) the constraint at hash 689 costs {t1[0]['constraint_ms_nofilter']:.2f} ms "
                 f"({t1[0]['fps_nofilter']:.2f} fps), at 16061 "
                 f"{t1[7]['constraint_ms_nofilter']:.2f} ms: the filter skips the position "
                 "lookup and the kernel of a colliding atom but still reads its key.")
    for name, rr, tname in (("Table 2", t2, "unculled"), ("Table 3", t3, "culled")):
        b, bt = best(rr, "fps"), best(rr, "fps_thesis")
        bn = best(rr, "fps_no_render")
        shift = next((r for r in rr if r["cpu_ms"] > r["constraint_ms"]), None)
        L.append(f"- {name} ({tname}): optimum cell size ours {b['cell_size']:g} "
                 f"({b['fps']:.2f} fps; without the render {bn['cell_size']:g}, "
                 f"{bn['fps_no_render']:.1f} fps), thesis {bt['cell_size']:g} ({bt['fps_thesis']} fps). "
                 "CPU build + upload ms / GPU constraint ms per cell size: " +
                 ", ".join(f"{r['cell_size']:g}: {r['cpu_ms']:.2f} / {r['constraint_ms']:.2f}" for r in rr) +
                 ". " + (f"The CPU side overtakes the constraint at cell {shift['cell_size']:g}."
                         if shift else "The CPU side never overtakes the constraint pass."))
    ratios = [(a["cell_size"], a["fps"] / b["fps"], b["constraint_ms"] / a["constraint_ms"],
               b["build_ms"] / max(a["build_ms"], 1e-9)) for a, b in zip(t3, t2)]
    L.append("- Culling (Table 3 / Table 2), per cell size: fps ratio, constraint speed-up, build "
             "time ratio (culled / unculled): " +
             ", ".join(f"{c:g}: {f:.2f}x, {g:.2f}x, {bb:.2f}" for c, f, g, bb in ratios) +
             " (thesis fps ratio: " +
             ", ".join(f"{a['cell_size']:g}: {a['fps_thesis'] / b['fps_thesis']:.2f}x" for a, b in zip(t3, t2)) + ").")
    a6 = next(r for r in t2 if r["cell_size"] == 6.0)
    L.append(f"- Method B (Table 4, cell 6, 8 corner queries): {t4[0]['fps']:.2f} fps, constraint "
             f"{t4[0]['constraint_ms']:.2f} ms; method A at cell 6 (Table 2): {a6['fps']:.2f} fps, "
             f"constraint {a6['constraint_ms']:.2f} ms: B is {a6['fps'] / t4[0]['fps']:.2f}x slower per frame, "
             f"{t4[0]['constraint_ms'] / a6['constraint_ms']:.2f}x per constraint pass (thesis "
             f"{a6['fps_thesis'] / t4[0]['fps_thesis']:.2f}x per frame).")
    c6 = [c for c in controls if c["control"] == "atom lookups removed"]
    line = "- Atom lookups removed: " + "; ".join(
        f"cell {c['cell_size']:g}: {c['fps']:.2f} fps (normal {c['fps_normal_ours']:.2f}; without "
        f"the render {c['fps_no_render']:.1f} vs {c['fps_normal_no_render']:.1f}; thesis "
        f"{c['fps_thesis']} vs {c['fps_normal_thesis']})" for c in c6) + "."
    gain = [c["fps_no_render"] / c["fps_normal_no_render"] for c in c6]
    if len(gain) == 2 and gain[0] > gain[1]:
        line += (f" As in the thesis, removing the lookups helps more at cell 6 ({gain[0]:.2f}x "
                 f"without the render: the GPU side is the bottleneck there) than at cell 0.75 "
                 f"({gain[1]:.2f}x: the CPU side weighs more).")
    L.append(line)
    render = float(np.median([r["render_ms"] for r in t2]))
    share = float(np.median([r["render_ms"] / r["frame_ms"] for r in t2]))
    per_read = ", ".join(f"{r['cell_size']:g}: {1e6 * r['constraint_ms'] / (n * r['avg_elts_nonempty_hash']):.1f}"
                         for r in t2)
    L += ["", "## Why ours differ from the thesis", "",
          f"- The render is a large part of every frame here: {render:.1f} ms for {n} sprites at "
          f"512x512 on llvmpipe (median {100 * share:.0f} % of a Table 2 frame; bench constraint "
          "splits it into a per-point vertex cost and the fill). It is the same in every row, so "
          "our frame rates vary less than the thesis'; `fps_no_render` (build + upload + "
          "constraint) shows the shape of the hash work alone.",
          "- Our 'GPU' is the same two CPU cores (llvmpipe) that build the hash: the CPU and "
          "GPU parts add up and cannot overlap, where the thesis' GeForce 6800GT ran beside its "
          "Pentium 4.",
          "- The hash build in C on a current CPU is fast against the thesis' (cell 0.75, "
          f"{t2[-1]['added_elements']} insertions: {t2[-1]['build_ms']:.2f} ms here), so the "
          "CPU-bound end of Table 2 (thesis 10-12 fps at cell 0.75) is not reproduced: the CPU "
          "side grows, but stays small against the render.",
          "- Estimated constraint cost per atom entry a particle reads (constraint ms / "
          "(particles x average entries per nonempty bucket), ns) per cell size, Table 2: "
          f"{per_read}. Big cells make every particle read many atoms, which llvmpipe pays in "
          "CPU time per texel fetch.",
          "- The collision filter (DEVIATIONS N-HASH-FILTER) is on by default; Table 1's "
          "`fps_nofilter` is the thesis-literal lookup.",
          "- Our atoms' cell counts (structural columns below) differ from the thesis' where the "
          "repro report says so; the timings follow our counts.", ""]
    return L


def _plots(out, T):
    plt = C.plt()
    t1 = T["table1"]
    fig, ax = plt.subplots(figsize=(7, 4))
    hs = [r["hash_size"] for r in t1]
    ax.plot(hs, [r["fps"] for r in t1], "b--o", label="fps ours")
    ax.plot(hs, [r["fps_thesis"] for r in t1], "b:", alpha=0.5, label="fps thesis")
    if t1[0].get("fps_nofilter") is not None:
        ax.plot(hs, [r["fps_nofilter"] for r in t1], "c--s", ms=3, label="fps ours, no collision filter")
    ax.plot(hs, [r["fps_no_render"] for r in t1], "g-.^", ms=3, label="fps ours without render")
    ax.set_xscale("log")
    ax.set_xlabel("hash size")
    ax.set_ylabel("frames per second")
    ax2 = ax.twinx()
    ax2.plot(hs, [r["collision_pct"] for r in t1], "r-", lw=1, label="collision % ours")
    ax2.set_ylabel("collision %")
    _legend(ax, ax2)
    ax.set_title("Figure 23 again: fps and collisions vs hash size (cell 1.5)")
    plots.save(fig, out / "figure23.png", dpi=100)

    for fig_no, name in ((24, "table2"), (25, "table3")):
        rr = T[name]
        cs = [r["cell_size"] for r in rr]
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(cs, [r["added_elements"] for r in rr], "r-", lw=1, label="added elements")
        ax.set_xlabel("cell size")
        ax.set_ylabel("added elements")
        ax2 = ax.twinx()
        ax2.plot(cs, [r["avg_elts_nonempty_hash"] for r in rr], "b-", lw=3, label="avg elements per nonempty hash cell")
        ax2.plot(cs, [r["fps"] for r in rr], "k--o", label="fps ours")
        ax2.plot(cs, [r["fps_no_render"] for r in rr], "g-.^", ms=3, label="fps ours without render")
        ax2.plot(cs, [r["fps_thesis"] for r in rr], "k:", alpha=0.5, label="fps thesis")
        if name == "table3":
            ax2.plot(cs, [r["fps"] for r in T["table2"]], "--", color="grey", label="fps ours unculled")
        ax2.set_ylabel("elements per cell, fps")
        _legend(ax, ax2)
        ax.set_title(f"Figure {fig_no} again: cell size{' with culling' if name == 'table3' else ''}")
        plots.save(fig, out / f"figure{fig_no}.png", dpi=100)

    # where the time goes per row
    fig, axs = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, name in zip(axs, ("table2", "table3")):
        rr = T[name]
        lab = [f"{r['cell_size']:g}" for r in rr]
        bottom = np.zeros(len(rr))
        for k in PARTS:
            v = np.array([r[f"{k}_ms"] for r in rr])
            ax.bar(lab, v, bottom=bottom, label=k)
            bottom += v
        ax.set_title(f"{name}: ms per part")
        ax.set_xlabel("cell size")
    axs[0].set_ylabel("ms per frame")
    axs[0].legend(fontsize=8)
    plots.save(fig, out / "parts.png", dpi=100)


def _legend(ax, ax2):
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="best")
