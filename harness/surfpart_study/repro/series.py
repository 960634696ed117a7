"""Time series of the motion measures behind the dynamic figures (3.7.3,
3.7.4): per sampled frame of a run,

  restless    the mean tangential speed of the particles over one frame
              (measures.tangential_speed, the atoms' mean motion removed)
  uncovered   1 - coverage: the share of the visible iso-surface's pixels
              that no disc covers (surfpart.quality, the GPU ray cast of
              F = T against the sprites' alpha) -- the thesis' "gaps"
  nn_cv       std / mean of the nearest-neighbour distances (evenness)
  density_cv  std / mean of sigma (Eq 45, float64, a seeded subsample)
  lost        the fraction of particles lost (status 1)
  blob_dz     the atoms' mean displacement along z since the start (the
              camera looks down -z: negative is away from the viewer)
  spread      the atoms' RMS distance from their centroid over its start

written to CSV and drawn with matplotlib (one line per run)."""
import csv

import numpy as np

from surfpart import quality
from surfpart_study import measures
from surfpart_study.plots import plt, save

COLUMNS = ("t", "restless", "uncovered", "nn_cv", "density_cv", "lost", "blob_dz", "spread")


class Recorder:
    """Samples one Pipeline. coverage_size: the ray cast's image side
    (the render's camera, a smaller image: the ray cast costs ~2 s at 512 on
    llvmpipe); density_sample: particles in the density cv's subsample."""

    def __init__(self, pipe, label, coverage_size=256, density_sample=1200):
        self.p, self.label = pipe, label
        self.size, self.sample = int(coverage_size), int(density_sample)
        self.rows = []
        a = pipe.atom_positions.astype(np.float64)
        self._c0 = a.mean(axis=0)
        self._s0 = float(np.sqrt(((a - self._c0) ** 2).sum(1).mean()))

    def _uncovered(self):
        p = self.p
        if p.raycaster is None:          # the Pipeline releases it with its surface
            p.raycaster = quality.Raycaster(p.surface)
        q = quality.measure(p.surface, p.raycaster, p.camera(), self.size, self.size, p.atom_positions,
                            ("coverage",))
        return 1.0 - q["coverage"]["coverage"]

    def advance(self, t, step, coverage=True, **extra):
        """Runs `step()` (one frame or one step of the run) between two
        readbacks and records the measures at the state after it, t its
        time; returns the row."""
        p = self.p
        st0 = p.surface.read(("position", "normal"))
        a0 = p.atom_positions.astype(np.float64).mean(axis=0)
        dt = step()
        st1 = p.surface.read(("position",))
        a = p.atom_positions.astype(np.float64)
        c = a.mean(axis=0)
        v = measures.tangential_speed(st0["position"], st1["position"], st0["normal"], dt,
                                      status=(st0["status"], st1["status"]), drift=c - a0)
        pos, status = st1["position"], st1["status"]
        h_p = p.neighbours.desc["radius"] if p.neighbours is not None else 2 * p.sprite_radius
        cv, _ = measures.density_cv(pos, h_p, sample=self.sample, status=status)
        row = {"t": float(t), "restless": v["mean"], "uncovered": self._uncovered() if coverage else float("nan"),
               "nn_cv": quality.nn_stats(pos, status)["cv"], "density_cv": cv,
               "lost": float(np.mean(status == 1)), "blob_dz": float(c[2] - self._c0[2]),
               "spread": float(np.sqrt(((a - c) ** 2).sum(1).mean()) / self._s0) if self._s0 > 0 else 1.0,
               **extra}
        self.rows.append(row)
        return row

    def at(self, t):
        """The row nearest to time t."""
        return min(self.rows, key=lambda r: abs(r["t"] - t))

    def mean(self, key, t0=-np.inf, t1=np.inf):
        v = [r[key] for r in self.rows if t0 - 1e-9 <= r["t"] <= t1 + 1e-9 and np.isfinite(r[key])]
        return float(np.mean(v)) if v else float("nan")


def frame_step(pipe):
    """A Recorder step: one frame of the pipeline, no render; returns its
    surface time."""
    def go():
        pipe.frame(render=False)
        return pipe.dt * pipe.scene.steps_per_frame
    return go


def write(out, name, recorders, keys=("restless", "uncovered", "nn_cv", "density_cv"), title="",
          marks=(), xlabel="time (s)"):
    """name.csv (one row per sample, a column `run` for the recorder's
    label) and name.png (one panel per key, one line per run); marks: the
    times to draw as vertical lines (the figures' moments). Returns the two
    file names."""
    cols = ["run"] + list(COLUMNS) + sorted({k for r in recorders for row in r.rows for k in row} - set(COLUMNS))
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in recorders:
            for row in r.rows:
                w.writerow({"run": r.label, **{k: (f"{v:.6g}" if isinstance(v, float) else v)
                                               for k, v in row.items()}})
    fig, axes = plt.subplots(1, len(keys), figsize=(4.0 * len(keys), 3.2))
    axes = np.atleast_1d(axes)
    for ax, k in zip(axes, keys):
        for r in recorders:
            pts = [(row["t"], row[k]) for row in r.rows if np.isfinite(row.get(k, np.nan))]
            if pts:
                ax.plot(*zip(*pts), marker=".", label=r.label)
        for m in marks:
            ax.axvline(m, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(xlabel)
        ax.set_title(k)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    save(fig, out / f"{name}.png")
    return f"{name}.csv", f"{name}.png"
