"""Timing rules shared by every benchmark (issue 7):

- On llvmpipe (and any software renderer) GL timer queries do not cover the
  deferred rasterisation and report near-zero times: a stage is timed with
  glFinish before and after it and a monotonic clock (time.perf_counter).
- On a hardware GPU GL_TIME_ELAPSED queries would be the right clock; this
  module reports which method made each number, and uses glFinish +
  perf_counter everywhere for now (it is correct on both, only less precise
  on hardware).
- Several repetitions after a warm-up; median and spread (IQR) are reported.
  Configurations are compared side by side in one run, as ratios.
"""
import statistics
import time
from dataclasses import dataclass, field


@dataclass
class Timing:
    label: str
    samples_ms: list = field(default_factory=list)
    method: str = "glFinish + perf_counter"

    @property
    def median(self):
        return statistics.median(self.samples_ms)

    @property
    def q1(self):
        return _quantile(self.samples_ms, 0.25)

    @property
    def q3(self):
        return _quantile(self.samples_ms, 0.75)

    @property
    def fps(self):
        return 1e3 / self.median if self.median > 0 else float("inf")

    def row(self):
        return {"label": self.label, "median_ms": round(self.median, 4), "q1_ms": round(self.q1, 4),
                "q3_ms": round(self.q3, 4), "fps": round(self.fps, 2), "n": len(self.samples_ms),
                "method": self.method}


def _quantile(xs, q):
    s = sorted(xs)
    if not s:
        return float("nan")
    k = (len(s) - 1) * q
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def time_gpu(ctx, fn, label, repeats=7, warmup=2):
    """Median wall time of fn() fenced by glFinish on both sides."""
    for _ in range(warmup):
        fn()
    ctx.finish()
    t = Timing(label)
    for _ in range(repeats):
        ctx.finish()
        t0 = time.perf_counter()
        fn()
        ctx.finish()
        t.samples_ms.append((time.perf_counter() - t0) * 1e3)
    return t


def time_cpu(fn, label, repeats=7, warmup=1):
    for _ in range(warmup):
        fn()
    t = Timing(label, method="perf_counter (CPU)")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.samples_ms.append((time.perf_counter() - t0) * 1e3)
    return t


def renderer_line(ctx):
    i = ctx.info()
    return f"{i['gl_renderer']} ({i['backend']}, {i['gl_version']})"


def write_csv(path, rows):
    import csv
    rows = list(rows)
    if not rows:
        path.write_text("")
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def markdown_table(rows, keys=None):
    rows = list(rows)
    if not rows:
        return "(no rows)\n"
    keys = keys or list(dict.fromkeys(k for r in rows for k in r))
    out = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    for r in rows:
        out.append("| " + " | ".join(_fmt(r.get(k, "")) for k in keys) + " |")
    return "\n".join(out) + "\n"


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def load_average():
    """The (1, 5, 15 min) load average, rounded, or None where the OS has none."""
    import os
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return None


def machine_line():
    import os
    import platform
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
