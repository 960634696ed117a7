"""`bench accuracy`'s summary: every configuration's error against its frame
time, the Pareto front marked and labelled, one panel per error measure
(mean and p99 residual, density evenness, uncovered surface), so "what does
accuracy cost in time" has one picture as its answer."""
import numpy as np

from surfpart_study import plots

from . import common as C

# (row key, axis title): lower is better for each
MEASURES = [("residual_mean", "mean |F - T| / T"), ("residual_p99", "p99 |F - T| / T"),
            ("density_cv", "density cv (evenness)"), ("uncovered", "1 - coverage")]


def pareto_front(points):
    """Indices of the non-dominated (time, error) points, both to be
    minimised, in increasing time: no other point is at least as fast and at
    least as accurate and better in one. Ties (equal points) are kept once."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    front, best = [], np.inf
    for i in order:
        if pts[i, 1] < best:
            front.append(int(i))
            best = pts[i, 1]
    return front


def front_table(rows):
    """[{measure, knob, label, frame_ms, error}] of each measure's front."""
    out = []
    for key, name in MEASURES:
        rr = [r for r in rows if np.isfinite(r.get(key, np.nan))]
        for i in pareto_front([(r["frame_ms"], r[key]) for r in rr]):
            out.append({"measure": key, "knob": rr[i]["knob"], "label": rr[i]["label"],
                        "frame_ms": rr[i]["frame_ms"], "error": rr[i][key]})
    return out


def summary_plot(path, rows):
    """One figure: a panel per measure, every row a point coloured by its
    knob, the Pareto front as a step line with its points labelled."""
    plt = C.plt()
    knobs = list(dict.fromkeys(r["knob"] for r in rows))
    cmap = plt.get_cmap("tab20")
    colour = {k: cmap(i % 20) for i, k in enumerate(knobs)}
    fig, axs = plt.subplots(2, 2, figsize=(13, 10))
    for ax, (key, name) in zip(axs.ravel(), MEASURES):
        rr = [r for r in rows if np.isfinite(r.get(key, np.nan))]
        for k in knobs:
            pts = [(r["frame_ms"], r[key]) for r in rr if r["knob"] == k]
            if pts:
                ax.scatter(*zip(*pts), s=18, color=colour[k], label=k,
                           marker="D" if k == "variant" else "o")
        front = pareto_front([(r["frame_ms"], r[key]) for r in rr])
        fx = [rr[i]["frame_ms"] for i in front]
        fy = [rr[i][key] for i in front]
        ax.step(fx, fy, where="post", color="k", lw=1.2, label="Pareto front")
        ax.scatter(fx, fy, s=60, facecolors="none", edgecolors="k")
        for j, i in enumerate(front):
            ax.annotate(f"{rr[i]['knob']}: {rr[i]['label']}", (fx[j], fy[j]), fontsize=7,
                        xytext=(4, 4 + 8 * (j % 3)), textcoords="offset points")
        ys = [r[key] for r in rr]
        if ys and min(ys) > 0 and max(ys) > 20 * min(ys):
            ax.set_yscale("log")
        ax.set_xscale("log")
        ax.set_xlabel("ms per frame (log)")
        ax.set_title(name, fontsize=10)
    axs[0, 0].legend(fontsize=7, loc="best", ncol=2)
    fig.suptitle("bench accuracy: error against frame time, every configuration and both variants; "
                 "black: the Pareto front (nothing faster is as accurate)", fontsize=10)
    plots.save(fig, path, dpi=100)
