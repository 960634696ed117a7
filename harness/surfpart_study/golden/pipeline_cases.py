"""Pipeline goldens: what the simulation steps produce, checked in state
space, not in pixels (golden/NAME.json + golden/NAME.npz).

A pipeline golden runs a shipped scene at the golden size (cases.small_overrides,
1/32 of its particles) for a fixed number of steps, reads the particles
back and checks

* against the float64 reference (surfpart_study.reference, independent of
  the library): the residual |F - T| / T of Eq 27 (field of Eq 43, brute
  force over the atoms) of the particles that are not lost, its mean and
  99th percentile under stated absolute bounds;
* against the stored state, in units of the spacing d the sizes follow
  (Pipeline.spacing()): the displacement of each particle from its stored
  position, its 99th percentile and, where the steps are a contraction onto
  F = T (constraint only), its median;
* distribution statistics against the stored values within stated bounds:
  the density cv (Eq 45, float64 pair sum, measures.density_cv), the
  coverage of the surface (measures.coverage, radius 0.75 d) and the lost
  fraction.

Bounds are absolute for the reference measures and "stored value +- margin"
for the others; docs/GOLDENS.md gives the spread measured across renderers
that set them. The stored state is only a regression guard; the residual
bound is the correctness check.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

import numpy as np

from surfpart.paths import SCENES
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart_study import measures
from surfpart_study.reference import SurfaceParams

from .cases import small_overrides
from .store import (GoldenChange, GoldenError, GoldenMissing, _dump_meta, _read_meta, _root, _today,
                    register, register_kind, renderer_label)

COVERAGE_RADIUS_D = 0.75     # coverage radius in units of d
CV_SAMPLE = 1024


@dataclass
class PipelineState:
    position: np.ndarray       # (N, 3) float32
    status: np.ndarray         # (N,) int
    spacing: float             # d
    atoms: np.ndarray          # (M, 3)
    params: SurfaceParams
    repulsion_radius: float | None
    steps: int


@dataclass
class PipelineResult:
    name: str
    passed: bool
    metrics: dict
    checks: list = field(default_factory=list)   # (what, value, bound text, ok)
    message: str = ""
    files: dict = field(default_factory=dict)

    def __bool__(self):
        return self.passed


def run_scene(ctx, scene_file, steps, frames=0, final=0):
    """Scene at the golden size: `steps` settle steps, then `frames` frames,
    then `final` constraint steps without repulsion (Eq 36 with P_env only:
    the particles the distribution moved return to F = T, so the residual
    can be held to the reference while the distribution stays)."""
    full = load_scene(SCENES / scene_file)
    ov = {**small_overrides(full), "scene.settle_steps": steps, "scene.frames": max(frames, 1)}
    scene = load_scene(SCENES / scene_file, overrides=ov)
    with Pipeline(ctx, scene, timing=False) as pipe:
        pipe.settle()
        for _ in range(frames):
            pipe.frame(render=False)
        if final:
            pipe.surface.clear_repulsion()
            pipe.surface.step(final)
        st = pipe.surface.read(("position",))
        p = pipe.surface.params()
        params = SurfaceParams(h=float(p["radius"]), c=float(p["scale"]), T=float(p["threshold"]),
                               kernel=full.surface["kernel"])
        rr = pipe.neighbours.desc["radius"] if pipe.neighbours is not None else None
        return PipelineState(st["position"], st["status"], pipe.spacing(),
                             np.asarray(pipe.atom_positions, np.float64), params, rr,
                             pipe.step_count + final)


def measure(state: PipelineState, stored: dict | None) -> dict:
    """The metrics of a state; the displacement ones need the stored state."""
    ok = state.status != 1
    res = measures.surface_residual(state.position[ok], state.atoms, state.params)
    d = state.spacing
    m = {"n": int(len(state.position)), "lost_frac": float(np.mean(~ok)),
         "residual_mean": res["mean"], "residual_p99": res["p99"], "spacing_d": d}
    h_p = state.repulsion_radius or 2.0 * d
    m["cv"], _ = measures.density_cv(state.position, h_p, sample=CV_SAMPLE, status=state.status)
    cov = measures.coverage(state.position[ok], state.atoms, state.params,
                            radius=COVERAGE_RADIUS_D * d, n_samples=4000)
    m["coverage"] = cov["fraction"]
    if stored is not None:
        ref = stored["position"]
        if ref.shape == state.position.shape:
            disp = np.linalg.norm(state.position.astype(np.float64) - ref, axis=1) / d
            m["disp_median_d"] = float(np.median(disp))
            m["disp_p99_d"] = float(np.percentile(disp, 99))
            m["disp_max_d"] = float(disp.max())
        else:
            m["disp_median_d"] = m["disp_p99_d"] = m["disp_max_d"] = math.inf
    return m


def evaluate(metrics: dict, stored_metrics: dict, bounds: dict) -> list:
    """[(what, value, bound text, ok)] for the bounds of a golden:
    "<metric>_max": absolute upper bound; "<metric>_margin": |value - stored| <= margin."""
    out = []
    for key, b in sorted(bounds.items()):
        if key.endswith("_max"):
            k = key[:-4]
            v = metrics.get(k, math.nan)
            out.append((k, v, f"<= {b:g}", bool(v <= b)))
        elif key.endswith("_margin"):
            k = key[:-7]
            v, s = metrics.get(k, math.nan), stored_metrics.get(k, math.nan)
            out.append((k, v, f"{s:.4g} +- {b:g}", bool(abs(v - s) <= b)))
    return out


# ----------------------------------------------------------------- store

def _paths(name, root=None):
    r = _root(root)
    return r / f"{name}.json", r / f"{name}.npz"


def load(name, root=None):
    js, npz = _paths(name, root)
    if not js.is_file() or not npz.is_file():
        raise GoldenMissing(f"pipeline golden {name!r} is missing ({js} / {npz}); create it with "
                            f".venv/bin/surfpart golden update {name}")
    meta = _read_meta(js)
    with np.load(npz) as z:
        stored = {k: z[k] for k in z.files}
    return stored, meta


def check(name, state: PipelineState, renderer_info, root=None) -> PipelineResult:
    stored, meta = load(name, root)
    m = measure(state, stored)
    checks = evaluate(m, meta.get("metrics", {}), meta["tolerance"]["bounds"])
    passed = all(c[3] for c in checks)
    lines = [f"pipeline golden {name!r}: {'passed' if passed else 'FAILED'}"]
    for what, v, b, ok in checks:
        lines.append(f"  {'ok ' if ok else 'BAD'} {what} = {v:.4g} ({b})")
    return PipelineResult(name, passed, m, checks, "\n".join(lines))


def update(name, state: PipelineState, renderer_info, command, note="", root=None):
    """Store the state and its metrics (explicit: `surfpart golden update NAME`)."""
    js, npz = _paths(name, root)
    old = None
    if js.is_file() and npz.is_file():
        old = measure(state, load(name, root)[0])
    m = measure(state, {"position": state.position.astype(np.float64)})
    buf = io.BytesIO()
    np.savez_compressed(buf, position=state.position.astype(np.float32),
                        status=state.status.astype(np.int8))
    npz.parent.mkdir(parents=True, exist_ok=True)
    npz.write_bytes(buf.getvalue())
    meta = {"name": name, "kind": "pipeline", "renderer": renderer_info["renderer"],
            "backend": renderer_info["backend"], "gl_version": renderer_info["gl_version"],
            "known_renderers": [renderer_label(renderer_info)],
            "tolerance": tolerance_of(name), "metrics": {k: round(v, 6) for k, v in m.items()},
            "steps": state.steps, "created": _today(), "command": command, "note": note}
    js.write_text(_dump_meta(meta), encoding="utf-8")
    if old is None:
        return GoldenChange(name, "new", renderer=renderer_info["renderer"], json=js,
                            text=f"{len(state.position)} particles, metrics {_short(m)}")
    return GoldenChange(name, "changed", renderer=renderer_info["renderer"], json=js,
                        text=(f"displacement from the old state median {old['disp_median_d']:.3g} d, "
                              f"p99 {old['disp_p99_d']:.3g} d, max {old['disp_max_d']:.3g} d; "
                              f"metrics {_short(m)}"))


def _short(m):
    return ", ".join(f"{k} {v:.4g}" for k, v in m.items() if not k.startswith("disp"))


# ------------------------------------------------------------ producers

# (scene, settle steps, frames, bounds). Bounds: the residual is against
# the float64 reference (absolute); disp_* in units of d against the stored
# state; cv, coverage, lost_frac against the stored values.
PIPELINE_CASES = {
    # constraint only (Eq 36): a contraction onto F = T, so rounding does not
    # grow: measured across llvmpipe EGL/OSMesa and softpipe, residual mean
    # 7.3e-4 .. 1.2e-3 (a few outliers), p99 6.3e-6; displacement median
    # 7.6e-8 d, p99 2.3e-6 d; cv spread 7e-4; coverage and lost 0.
    "pipeline_default": ("default.toml", 60, 0, 0, {
        "residual_mean_max": 3e-3, "residual_p99_max": 1e-4, "lost_frac_margin": 0.005,
        "disp_median_d_max": 1e-4, "disp_p99_d_max": 1e-3, "cv_margin": 0.005,
        "coverage_margin": 0.005}),
    # repulsion + dispersion: the rounding differences grow (softpipe moves
    # the median particle 0.83 d from llvmpipe's, p99 28 d: reseeded ones),
    # so only the median displacement is bounded (2 d: another scene's or a
    # clumped state is many d away);
    # measured residual mean 0.0090 .. 0.0094, p99 0.072 .. 0.39, cv 0.353 ..
    # 0.428, coverage 0.973 .. 0.985.
    "pipeline_two_blobs_dispersion": ("two_blobs_dispersion.toml", 20, 2, 30, {
        "residual_mean_max": 0.02, "residual_p99_max": 0.8, "lost_frac_margin": 0.005,
        "disp_median_d_max": 2.0, "cv_margin": 0.15, "coverage_margin": 0.03}),
}


def _register(name, scene_file, steps, frames, final, bounds):
    @register(name, tolerance=None, kind="pipeline",
              description=f"scenes/{scene_file} at 1/32 of its particles, {steps} settle steps"
                          f" + {frames} frames + {final} constraint steps, checked in state space")
    def producer(ctx):
        return run_scene(ctx, scene_file, steps, frames, final)
    return producer


PIPELINE_PRODUCERS = {n: _register(n, *c) for n, c in PIPELINE_CASES.items()}


def tolerance_of(name):
    return {"bounds": dict(PIPELINE_CASES[name][4])}


register_kind("pipeline", check, update)


__all__ = ["PipelineState", "PipelineResult", "run_scene", "measure", "evaluate", "check", "update",
           "load", "PIPELINE_CASES", "PIPELINE_PRODUCERS", "GoldenError"]
