"""Long runs of the shipped scenes and the invariants every step must keep.

    inv = check_invariants(surface, atom_positions, atom_velocities, params)
    assert inv["ok"], inv["violations"]

    res = long_run("scenes/drop.toml", steps=10000, particle_count=4096,
                   every=100, out="out/longrun/drop")
    res["series"]["residual_p99"]          # one value per check

    .venv/bin/surfpart longrun --full --out out/longrun

The invariants (docs/HARD_CASES.md, "Invariants"):

1. Finite state. No NaN or Inf in any channel of any state texture:
   position + w, velocity + F, normal + |F^x|, P_repulsion + sigma (all 16
   channels, read with sp_surface_read). position.w is status + 4 * stuck
   (particle_state.glsl): a whole number >= 0 with stuck <= 4096 (or, for
   a dead texel of the adaptive count, status 1 with stuck 4097); the
   status (0-3) is w mod 4.

2. Speed bound. Eq 36 sets a particle's velocity to v = P - lam F^x with
   P = P_env + P_rep (Eq 41). P_env (Eq 37 with the weights of Eq 38,
   w_j = |F^{x-a_j}| >= 0) is a convex combination of the velocities of the
   atoms within h, so |P_env| <= max_j |v_j|. P_rep is clamped to the
   repulsion limit R (sp_neighbours_desc.max_speed, default h' / (4 dt),
   repulsion_integrate.frag). The correction is clipped to
   |lam F^x| dt <= max_step (status 3; DEVIATIONS N-REF-4). A lost particle
   has v = 0, a degenerate one v = P. Hence, for every particle,

       |v| <= max_j |v_atom_j| + R + max_step / dt        (SPEED_BOUND)

   checked with a relative tolerance SPEED_RTOL for float rounding. R is the
   `repulsion_limit` argument; without it, R is the largest |P_rep| stored
   (0 for a surface without repulsion). With it, every stored |P_rep| must
   also be <= R (1 + SPEED_RTOL).

3. Lost particles. The fraction with status 1 (no atom within h, F = 0) is
   reported; `lost_max` bounds it where the surface exists.

4. Residual. |F - T| / T (reference.residual, float64, exact neighbour
   sums) over the particles that are not lost: mean, p99 and max reported;
   `residual_p99_max` bounds the p99 once the particles have settled.

`long_run` drives surfpart.pipeline.Pipeline over a scene, checks the
invariants every `every` surface steps, and records the residual (mean,
p99; for moving atoms also against the atoms advanced by their velocity
over the frame's surface steps, "lead": the particles follow P_env ahead of
the discrete atom steps), the evenness of the particle density (cv of sigma of Eq 45 from
reference.repulsion_density_pairs on a subsample, exact pair search), the
lost fraction and the largest particle speed with its bound. With `out` it
writes series.csv, plot.png and report.md.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from surfpart_study import reference as ref
from surfpart._lib import call, fptr
from surfpart.cli import out_dir, positive_int
from surfpart.errors import UsageError
from surfpart.gl import Context
from surfpart_study import plots
from surfpart_study.tabular import write_csv
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart_study.measures import density_cv
plt = plots.plt

SPEED_RTOL = 1e-5          # float rounding of the GPU's |v| against the float64 bound
SPEED_ATOL = 1e-6          # units per second, for bounds of 0
STUCK_MAX = 4096           # cap of the stuck counter in position.w (constraint.frag)
DEAD_STUCK = 4097          # the stuck count of a dead texel of the adaptive count (constraint.frag SP_DEAD)
STATE_FIELDS = ("position", "velocity", "normal", "repulsion")
CHANNELS = {
    "position": ("x", "y", "z", "w"),
    "velocity": ("vx", "vy", "vz", "F"),
    "normal": ("nx", "ny", "nz", "grad_norm"),
    "repulsion": ("px", "py", "pz", "sigma"),
}

# The full-size configuration of `python -m surfpart_study.longrun --full`.
# bullet and drop at 4096 particles instead of the scenes' 65536: on
# llvmpipe with two cores a step with repulsion at 65536 particles takes
# about 0.2 s, 10^4 steps would be 35 minutes per scene (--scene-particles
# runs them at the scenes' own counts).
FULL = (
    {"scene": "scenes/bullet.toml", "steps": 10_000, "particle_count": 4096, "every": 100},
    {"scene": "scenes/drop.toml", "steps": 10_000, "particle_count": 4096, "every": 100},
    {"scene": "scenes/default.toml", "steps": 100_000, "particle_count": 1024, "every": 1000},
    # the probes and the adaptive count (N-PROBE-1, N-ADAPT-1) over a
    # cavity that opens and grows, then a droplet that leaves: 4096 alive at
    # the start of a budget of 8192
    {"scene": "scenes/hole.toml", "steps": 10_000, "particle_count": 8192, "every": 100,
     "overrides": {"effects.probes.enabled": True, "effects.probes.adapt": True,
                   "effects.probes.initial_count": 4096}},
)
# The reduced configuration of tests/study/test_longrun.py.
QUICK = (
    {"scene": "scenes/bullet.toml", "steps": 500, "particle_count": 1024, "every": 20},
    {"scene": "scenes/drop.toml", "steps": 500, "particle_count": 1024, "every": 20},
    {"scene": "scenes/default.toml", "steps": 600, "particle_count": 512, "every": 30},
)

SERIES_COLUMNS = ("step", "time", "phase", "residual_mean", "residual_p99", "residual_max",
                  "residual_mean_lead", "residual_p99_lead", "cv",
                  "cv_gpu", "lost_frac", "degenerate_frac", "clipped_frac", "max_speed",
                  "speed_bound", "max_atom_speed", "max_repulsion", "alive", "nonfinite", "wall_s")


# ---------------------------------------------------------------- state

def read_state(surface):
    """All four state textures of `surface`, every channel: dict of float32
    (n, 4) arrays position, velocity, normal, repulsion (sp_surface_read).
    position[:, 3] is status + 4 * stuck: see status_of."""
    n = surface.count
    bufs = {k: np.empty((n, 4), np.float32) for k in STATE_FIELDS}
    call("sp_surface_read", surface.handle, *(fptr(bufs[k]) for k in STATE_FIELDS))
    return bufs


def status_of(w):
    """The particle status (0 ok, 1 lost, 2 degenerate, 3 clipped) of
    position.w = status + 4 * stuck."""
    return np.mod(np.asarray(w, np.float64), 4.0).astype(np.int32)


def surface_params(surface_or_desc):
    """reference.SurfaceParams of a Surface (or of its params() dict)."""
    d = surface_or_desc.params() if hasattr(surface_or_desc, "params") else dict(surface_or_desc)
    return ref.SurfaceParams(h=d["radius"], c=d["scale"], T=d["threshold"], phi=d["feedback"],
                             dt=d["dt"], max_step=d["max_step"], eps_grad=d["eps_grad"],
                             kernel=["poly6", "spiky"][int(d["kernel"])],
                             use_env=not d["no_environment"])


def _as_params(surface, params):
    if params is None:
        return surface_params(surface)
    if isinstance(params, ref.SurfaceParams):
        return params
    return surface_params(params)


def _norms(a):
    a = np.asarray(a, np.float64)
    return np.sqrt(np.einsum("ij,ij->i", a, a)) if a.size else np.zeros(0)


def speed_bound(atoms_vel, params, repulsion_limit):
    """max_j |v_atom_j| + R + max_step / dt (see the module docstring)."""
    va = float(_norms(np.asarray(atoms_vel, np.float64).reshape(-1, 3)).max(initial=0.0))
    return va + float(repulsion_limit) + float(params.max_step) / float(params.dt)


def check_invariants(surface, atoms_pos, atoms_vel, params=None, repulsion_limit=None, *,
                     lost_max=None, residual_p99_max=None, residual=True, residual_sample=None,
                     state=None, seed=0):
    """Checks the invariants of the module docstring on the current state.

    surface: a surfpart.surface.Surface; atoms_pos / atoms_vel: the (m, 3)
    atoms of the hash the last step read; params: reference.SurfaceParams,
    a Surface.params() dict or None (the surface's own); repulsion_limit: R
    of the speed bound (None: the largest stored |P_rep|); lost_max,
    residual_p99_max: bounds that become violations when exceeded (None:
    reported only); residual=False skips the float64 residual;
    residual_sample: evaluate it on that many particles (seeded) instead of
    all; state: a read_state() dict to reuse.

    Returns a dict: ok, violations (list of str), nonfinite ({field.channel:
    count}), status_counts [ok, lost, degenerate, clipped], lost_frac,
    degenerate_frac, clipped_frac, max_speed, speed_bound, max_atom_speed,
    max_repulsion, repulsion_limit, residual_mean, residual_p99,
    residual_max, n."""
    prm = _as_params(surface, params)
    st = read_state(surface) if state is None else state
    n = int(st["position"].shape[0])
    out = {"n": n, "violations": []}
    viol = out["violations"]

    nonfinite = {}
    for field in STATE_FIELDS:
        bad = ~np.isfinite(st[field])
        for c, name in enumerate(CHANNELS[field]):
            k = int(bad[:, c].sum())
            if k:
                nonfinite[f"{field}.{name}"] = k
    out["nonfinite"] = nonfinite
    out["finite"] = not nonfinite
    if nonfinite:
        viol.append(f"non-finite values in the state: {nonfinite}")

    # w = status + 4 * stuck (particle_state.glsl): a whole number >= 0,
    # stuck (consecutive steps off the surface) capped at STUCK_MAX
    w = st["position"][:, 3].astype(np.float64)
    # the adaptive count's dead texels (N-ADAPT-1): status 1 with
    # stuck DEAD_STUCK, counted apart (the budget minus the alive count)
    dead = w == 1.0 + 4.0 * DEAD_STUCK
    known = np.isfinite(w) & (w >= 0) & (w == np.floor(w)) & ((w < 4 * (STUCK_MAX + 1)) | dead)
    if not known.all():
        viol.append(f"{int((~known).sum())} particles whose position.w is not status + 4 * stuck "
                    f"(e.g. {w[~known][:3].tolist()})")
    out["dead"] = int(dead.sum())
    known &= ~dead
    n = n - out["dead"]
    status = np.where(known, np.mod(w, 4.0), -1.0)
    out["stuck_max"] = int(np.floor(w[known] / 4.0).max(initial=0))
    counts = [int((status == s).sum()) for s in range(4)]
    out["status_counts"] = counts
    out["lost_frac"] = counts[1] / n if n else 0.0
    out["degenerate_frac"] = counts[2] / n if n else 0.0
    out["clipped_frac"] = counts[3] / n if n else 0.0
    if lost_max is not None and out["lost_frac"] > lost_max:
        viol.append(f"lost fraction {out['lost_frac']:.4g} > {lost_max:g}")

    atoms_vel = np.asarray(atoms_vel, np.float64).reshape(-1, 3)
    speeds = _norms(np.where(np.isfinite(st["velocity"][:, :3]), st["velocity"][:, :3], np.inf))
    rep = _norms(np.where(np.isfinite(st["repulsion"][:, :3]), st["repulsion"][:, :3], np.inf))
    out["max_speed"] = float(speeds.max(initial=0.0))
    out["max_repulsion"] = float(rep.max(initial=0.0))
    out["max_atom_speed"] = float(_norms(atoms_vel).max(initial=0.0))
    R = out["max_repulsion"] if repulsion_limit is None else float(repulsion_limit)
    out["repulsion_limit"] = R
    bound = speed_bound(atoms_vel, prm, R)
    out["speed_bound"] = bound
    tol = bound * SPEED_RTOL + SPEED_ATOL
    if out["max_speed"] > bound + tol:
        worst = int(np.argmax(speeds))
        viol.append(f"particle {worst}: |v| = {out['max_speed']:.6g} > bound {bound:.6g} "
                    f"(max atom speed {out['max_atom_speed']:.6g} + R {R:.6g} + max_step/dt "
                    f"{prm.max_step / prm.dt:.6g}), status {int(status[worst])}")
    if repulsion_limit is not None and out["max_repulsion"] > R * (1 + SPEED_RTOL) + SPEED_ATOL:
        viol.append(f"|P_rep| = {out['max_repulsion']:.6g} > repulsion limit {R:.6g}")

    out.update(residual_mean=float("nan"), residual_p99=float("nan"), residual_max=float("nan"))
    if residual:
        keep = np.nonzero((status != 1.0) & (status >= 0.0))[0]    # neither lost, dead nor unknown
        pos = st["position"][keep, :3]
        ok_pos = np.isfinite(pos).all(axis=1)
        keep, pos = keep[ok_pos], pos[ok_pos]
        if residual_sample is not None and len(keep) > residual_sample:
            pick = np.random.default_rng(seed).choice(len(keep), int(residual_sample), replace=False)
            pos = pos[pick]
        atoms_pos = np.asarray(atoms_pos, np.float64).reshape(-1, 3)
        if len(pos) and len(atoms_pos):
            r = ref.residual(pos, atoms_pos, prm)
            out.update(residual_mean=float(r.mean()), residual_p99=float(np.percentile(r, 99)),
                       residual_max=float(r.max()))
            if residual_p99_max is not None and out["residual_p99"] > residual_p99_max:
                viol.append(f"residual p99 {out['residual_p99']:.4g} > {residual_p99_max:g}")
    out["ok"] = not viol
    return out


def assert_invariants(*args, **kwargs):
    """check_invariants, raising AssertionError with the violations."""
    inv = check_invariants(*args, **kwargs)
    if not inv["ok"]:
        raise AssertionError("invariants violated: " + "; ".join(inv["violations"]))
    return inv


# ---------------------------------------------------------------- evenness

def evenness(positions, h_p=0.7, c_rep=1.0, sample=2000, seed=0, status=None):
    """(cv of sigma, n_used) over a subsample of `sample` particles
    (measures.density_cv)."""
    return density_cv(positions, h_p, c_rep, sample=sample, seed=seed, status=status)


# ---------------------------------------------------------------- long runs

def _load(scene_path, particle_count, overrides):
    ov = dict(overrides or {})
    if particle_count is not None:
        ov["surface.particle_count"] = int(particle_count)
    return load_scene(scene_path, overrides=ov)


def long_run(scene_path, steps, particle_count=None, every=100, out=None, *, overrides=None,
             backend=None, ctx=None, evenness_sample=2000, residual_sample=None, lost_max=None,
             residual_p99_max=None, stop_on_nonfinite=True, progress=False):
    """Runs `steps` surface steps of the scene (its settle steps first, with
    the atoms still, then frames: atom steps, hash upload, surface steps),
    checking the invariants every `every` steps (after the frame that
    crosses each multiple). particle_count overrides surface.particle_count.

    Returns a dict: scene, path, steps, particle_count, every, renderer,
    wall_s, speed_bound_formula, repulsion_limit, series (one list per
    column of SERIES_COLUMNS), violations (list of "step N: ..."), summary
    (see summarise) and aborted (True when the run stopped at a non-finite
    state). With `out`, writes series.csv, plot.png and report.md there."""
    scene = _load(scene_path, particle_count, overrides)
    own_ctx = ctx is None
    if own_ctx:
        ctx = Context(backend=backend)
    every = max(1, int(every))
    steps = int(steps)
    series = {c: [] for c in SERIES_COLUMNS}
    violations = []
    aborted = False
    t_start = time.perf_counter()
    limits = {"repulsion": 0.0}
    try:
        with Pipeline(ctx, scene, timing=False) as pipe:
            prm = surface_params(pipe.surface)

            def check(phase):
                # read each time: auto sizes follow a growing or shrinking surface
                nd = pipe.neighbours.desc if pipe.neighbours is not None else None
                rep_limit = limits["repulsion"] = float(nd["max_speed"]) if nd else 0.0
                h_p = nd["radius"] if nd else 2.0 * pipe.sprite_radius
                c_rep = float(nd["strength"]) if nd else 1.0
                st = read_state(pipe.surface)
                inv = check_invariants(pipe.surface, pipe.atom_positions, pipe.atom_velocities, prm,
                                       rep_limit, lost_max=lost_max, residual_p99_max=residual_p99_max,
                                       residual_sample=residual_sample, state=st)
                cv, _ = evenness(st["position"][:, :3], h_p, c_rep, evenness_sample,
                                 seed=pipe.step_count, status=status_of(st["position"][:, 3]))
                # the particles of a frame were stepped steps_per_frame * dt past
                # the atoms' positions with P_env = the atoms' velocities: the
                # residual against the atoms advanced by that much separates the
                # tracking lag of discrete atom steps from the surface's error
                lead_mean = lead_p99 = float("nan")
                if pipe.atoms_dynamic and phase == "frames":
                    keep = status_of(st["position"][:, 3]) != 1
                    ahead = pipe.atom_positions + pipe.atom_velocities * np.float32(
                        scene.steps_per_frame * prm.dt)
                    pos = st["position"][keep, :3]
                    if residual_sample is not None and len(pos) > residual_sample:
                        pos = pos[np.random.default_rng(0).choice(len(pos), int(residual_sample), replace=False)]
                    if len(pos):
                        rl = ref.residual(pos, ahead, prm)
                        lead_mean, lead_p99 = float(rl.mean()), float(np.percentile(rl, 99))
                sig = st["repulsion"][:, 3]
                sig = sig[(sig > 0) & np.isfinite(sig)]
                cv_gpu = float(sig.std() / sig.mean()) if pipe.neighbours is not None and sig.size else float("nan")
                row = dict(step=pipe.step_count, time=pipe.step_count * prm.dt, phase=phase,
                           residual_mean=inv["residual_mean"], residual_p99=inv["residual_p99"],
                           residual_max=inv["residual_max"], residual_mean_lead=lead_mean,
                           residual_p99_lead=lead_p99, cv=cv, cv_gpu=cv_gpu,
                           lost_frac=inv["lost_frac"], degenerate_frac=inv["degenerate_frac"],
                           clipped_frac=inv["clipped_frac"], max_speed=inv["max_speed"],
                           speed_bound=inv["speed_bound"], max_atom_speed=inv["max_atom_speed"],
                           max_repulsion=inv["max_repulsion"], alive=inv["n"] - inv["dead"],
                           nonfinite=sum(inv["nonfinite"].values()),
                           wall_s=time.perf_counter() - t_start)
                for c in SERIES_COLUMNS:
                    series[c].append(row[c])
                for v in inv["violations"]:
                    violations.append(f"step {pipe.step_count} ({phase}): {v}")
                if progress:
                    print(f"  {scene.name} step {pipe.step_count}/{steps} res p99 {row['residual_p99']:.3g} "
                          f"cv {cv:.3g} lost {row['lost_frac']:.3g} |v| {row['max_speed']:.3g}/"
                          f"{row['speed_bound']:.3g} {row['wall_s']:.0f}s", file=sys.stderr, flush=True)
                return inv["finite"]

            check("start")
            settle = min(int(scene.settle_steps), steps)
            finite = True
            while finite and pipe.step_count < settle:
                pipe.step_particles(min(every, settle - pipe.step_count))
                finite = check("settle")
            next_check = (pipe.step_count // every + 1) * every
            while finite and pipe.step_count < steps:
                if "constraint" not in scene.effects:
                    break
                pipe.frame(render=False)
                if pipe.step_count >= next_check or pipe.step_count >= steps:
                    finite = check("frames")
                    next_check = (pipe.step_count // every + 1) * every
            aborted = not finite and stop_on_nonfinite
            renderer = ctx.renderer
    finally:
        if own_ctx:
            ctx.release()
    res = {"scene": scene.name, "path": str(scene_path), "steps": steps,
           "steps_run": series["step"][-1] if series["step"] else 0,
           "particle_count": scene.surface["particle_count"], "every": every,
           "effects": sorted(scene.effects), "renderer": renderer,
           "wall_s": time.perf_counter() - t_start, "repulsion_limit": limits["repulsion"],
           "max_step_over_dt": prm.max_step / prm.dt,
           "speed_bound_formula": "max|v_atom| + R + max_step/dt",
           "series": series, "violations": violations, "aborted": aborted}
    res["summary"] = summarise(res)
    if out is not None:
        write_outputs(res, out)
    return res


def _finite(xs):
    a = np.asarray([x for x in xs if x is not None], np.float64)
    return a[np.isfinite(a)]


def summarise(res):
    """Numbers of a run: per column the first/last/max value; for the
    settled part (the second half of the checks) residual p99 max and mean,
    cv mean, lost max; `growth`: the last quarter's mean over the second
    quarter's (flat: near 1) for residual p99 and cv."""
    s = res["series"]
    k = len(s["step"])
    half = k // 2
    out = {"checks": k, "violations": len(res["violations"]), "aborted": res["aborted"],
           "nonfinite_total": int(sum(s["nonfinite"]))}
    for c in ("residual_mean", "residual_p99", "cv", "lost_frac", "max_speed"):
        a = _finite(s[c])
        out[c] = {"first": float(a[0]) if a.size else float("nan"),
                  "last": float(a[-1]) if a.size else float("nan"),
                  "max": float(a.max()) if a.size else float("nan")}
    settled = {c: _finite(s[c][half:]) for c in ("residual_p99", "residual_mean", "cv", "lost_frac",
                                                "residual_mean_lead", "residual_p99_lead")}
    out["settled"] = {
        "residual_p99_max": float(settled["residual_p99"].max()) if settled["residual_p99"].size else float("nan"),
        "residual_p99_mean": float(settled["residual_p99"].mean()) if settled["residual_p99"].size else float("nan"),
        "residual_mean_mean": float(settled["residual_mean"].mean()) if settled["residual_mean"].size else float("nan"),
        "cv_mean": float(settled["cv"].mean()) if settled["cv"].size else float("nan"),
        "lost_max": float(settled["lost_frac"].max()) if settled["lost_frac"].size else float("nan"),
        "residual_mean_lead_mean": (float(settled["residual_mean_lead"].mean())
                                    if settled["residual_mean_lead"].size else float("nan")),
        "residual_p99_lead_mean": (float(settled["residual_p99_lead"].mean())
                                   if settled["residual_p99_lead"].size else float("nan")),
    }
    margin = [b - v for v, b in zip(s["max_speed"], s["speed_bound"])]
    out["speed_margin_min"] = float(min(margin)) if margin else float("nan")
    growth = {}
    for c in ("residual_p99", "cv"):
        a = np.asarray(s[c], np.float64)
        if k >= 8:
            q2 = a[k // 4:k // 2]
            q4 = a[3 * k // 4:]
            q2, q4 = q2[np.isfinite(q2)], q4[np.isfinite(q4)]
            growth[c] = float(q4.mean() / q2.mean()) if q2.size and q4.size and q2.mean() > 0 else float("nan")
        else:
            growth[c] = float("nan")
    out["growth"] = growth
    return out


def write_outputs(res, out):
    """series.csv, plot.png and report.md of one run into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = res["series"]
    write_csv(out / "series.csv", [{c: s[c][i] for c in SERIES_COLUMNS} for i in range(len(s["step"]))],
              columns=SERIES_COLUMNS)
    plot(res, out / "plot.png")
    (out / "summary.json").write_text(json.dumps(
        {k: v for k, v in res.items() if k != "series"}, indent=2, default=float))
    (out / "report.md").write_text(report_md([res]))


def plot(res, path):
    s = res["series"]
    step = np.asarray(s["step"], np.float64)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for c, lab in (("residual_mean", "mean"), ("residual_p99", "p99")):
        ax[0, 0].semilogy(step, np.maximum(np.asarray(s[c], np.float64), 1e-12), label=lab)
    if np.isfinite(np.asarray(s["residual_p99_lead"], np.float64)).any():
        ax[0, 0].semilogy(step, np.maximum(np.asarray(s["residual_p99_lead"], np.float64), 1e-12),
                          label="p99, atoms advanced (lead)", alpha=0.7)
    ax[0, 0].set_title("residual |F - T| / T (not lost)")
    ax[0, 0].legend()
    ax[0, 1].plot(step, s["cv"], label="cv sigma (reference)")
    if np.isfinite(np.asarray(s["cv_gpu"], np.float64)).any():
        ax[0, 1].plot(step, s["cv_gpu"], label="cv sigma (GPU, seen particles)", alpha=0.7)
    ax[0, 1].set_title("evenness: cv of sigma (Eq 45)")
    ax[0, 1].legend()
    ax[1, 0].plot(step, s["lost_frac"], label="lost (1)")
    ax[1, 0].plot(step, s["degenerate_frac"], label="degenerate (2)")
    ax[1, 0].plot(step, s["clipped_frac"], label="clipped (3)")
    ax[1, 0].set_title("status fractions")
    ax[1, 0].legend()
    ax[1, 1].semilogy(step, np.maximum(np.asarray(s["max_speed"], np.float64), 1e-9), label="max |v|")
    ax[1, 1].semilogy(step, s["speed_bound"], label="bound")
    ax[1, 1].semilogy(step, np.maximum(np.asarray(s["max_atom_speed"], np.float64), 1e-9),
                      label="max atom speed", alpha=0.7)
    ax[1, 1].set_title("speeds (units / s)")
    ax[1, 1].legend()
    for a in ax[1]:
        a.set_xlabel("surface step")
    fig.suptitle(f"{res['scene']}: {res['steps_run']} steps, {res['particle_count']} particles "
                 f"({res['renderer']})")
    plots.save(fig, path, dpi=90)


def _g(x, fmt=".3g"):
    return "nan" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def report_md(results, failures=()):
    lines = ["# Long runs", "",
             "Invariants checked at every sample (harness/surfpart_study/longrun.py; docs/HARD_CASES.md):",
             "finite state (16 channels), position.w = status + 4 stuck, |v| <= max|v_atom| + R + max_step/dt "
             "(R: the repulsion limit), lost fraction, residual |F - T| / T (float64 reference).", "",
             "The residual is measured against the atoms of the current frame; 'lead' against "
             "the atoms advanced by their velocity over the frame's surface steps (the particles "
             "follow P_env ahead of the discrete atom steps). Settled: the second half of the checks.",
             "",
             "| scene | particles | steps | checks | wall s | violations | non-finite | "
             "settled residual p99 (max / mean) | settled residual mean | lead mean / p99 | "
             "cv (settled mean) | lost (settled max) | min speed margin | growth p99 / cv |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        sm = r["summary"]
        st = sm["settled"]
        lines.append(
            f"| {r['scene']} | {r['particle_count']} | {r['steps_run']} | {sm['checks']} | "
            f"{r['wall_s']:.0f} | {sm['violations']} | {sm['nonfinite_total']} | "
            f"{_g(st['residual_p99_max'])} / {_g(st['residual_p99_mean'])} | "
            f"{_g(st['residual_mean_mean'])} | {_g(st['residual_mean_lead_mean'])} / "
            f"{_g(st['residual_p99_lead_mean'])} | {_g(st['cv_mean'])} | {_g(st['lost_max'])} | "
            f"{_g(sm['speed_margin_min'])} | {_g(sm['growth']['residual_p99'], '.2f')} / "
            f"{_g(sm['growth']['cv'], '.2f')} |")
    for r in results:
        lines += ["", f"## {r['scene']} ({r['path']})", "",
                  f"effects: {', '.join(r['effects'])}; renderer: {r['renderer']}; "
                  f"repulsion limit R = {r['repulsion_limit']:.4g}, max_step/dt = "
                  f"{r['max_step_over_dt']:.4g}", ""]
        s = r["series"]
        lines.append("| step | residual mean | residual p99 | cv | lost | max |v| | bound |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- |")
        k = len(s["step"])
        idx = sorted(set([0, k - 1] + list(range(0, k, max(1, k // 10))))) if k else []
        for i in idx:
            lines.append(f"| {s['step'][i]} | {_g(s['residual_mean'][i])} | {_g(s['residual_p99'][i])} | "
                         f"{_g(s['cv'][i])} | {_g(s['lost_frac'][i])} | {_g(s['max_speed'][i])} | "
                         f"{_g(s['speed_bound'][i])} |")
        if r["violations"]:
            lines += ["", "Violations (first 20):", ""] + [f"- {v}" for v in r["violations"][:20]]
        if r["aborted"]:
            lines += ["", "**The run stopped at a non-finite state.**"]
    for name, err in failures:
        lines += ["", f"## {name}: did not run", "", f"    {err}"]
    return "\n".join(lines) + "\n"


def add_arguments(p):
    """The `surfpart longrun` options."""
    p.add_argument("--full", action="store_true",
                   help="bullet and drop 10^4 steps, default 10^5 steps (see FULL)")
    p.add_argument("--quick", action="store_true", help="the reduced size of tests/study/test_longrun.py")
    p.add_argument("--scene", action="append", default=[], help="a scene file (repeatable)")
    p.add_argument("--steps", type=positive_int, default=1000)
    p.add_argument("--particles", type=positive_int, default=None, help="override surface.particle_count")
    p.add_argument("--scene-particles", action="store_true",
                   help="with --full: the scenes' own particle counts")
    p.add_argument("--every", type=positive_int, default=100)
    p.add_argument("--out", default="out/longrun")
    p.add_argument("--backend", default=None)
    p.add_argument("--quiet", action="store_true")


def main(a):
    """`surfpart longrun`: the long runs, report.md; exit 1 on a violation."""
    if a.full or a.quick:
        runs = [dict(r) for r in (FULL if a.full else QUICK)]
        if a.scene_particles:
            for r in runs:
                r["particle_count"] = None
        if a.particles:
            for r in runs:
                r["particle_count"] = a.particles
    else:
        if not a.scene:
            raise UsageError("longrun: give --full, --quick or --scene")
        runs = [{"scene": s, "steps": a.steps, "particle_count": a.particles, "every": a.every}
                for s in a.scene]
    results, failures = [], []
    out = out_dir(a.out)
    with Context(backend=a.backend) as ctx:
        for r in runs:
            name = Path(r["scene"]).stem
            print(f"{name}: {r['steps']} steps, particles {r['particle_count'] or 'scene'}, "
                  f"every {r['every']}", file=sys.stderr, flush=True)
            try:
                res = long_run(r["scene"], r["steps"], r["particle_count"], r["every"], out / name,
                               ctx=ctx, progress=not a.quiet, overrides=r.get("overrides"))
            except Exception as exc:   # a scene that does not load: reported, the others run
                failures.append((name, f"{type(exc).__name__}: {exc}"))
                print(f"{name}: FAILED: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            results.append(res)
            sm = res["summary"]
            print(f"{name}: {res['wall_s']:.0f} s, violations {sm['violations']}, settled residual p99 "
                  f"{_g(sm['settled']['residual_p99_max'])}, cv {_g(sm['settled']['cv_mean'])}, lost "
                  f"{_g(sm['settled']['lost_max'])}", file=sys.stderr, flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(report_md(results, failures))
    print(f"wrote {out / 'report.md'}")
    bad = failures or any(r["violations"] for r in results)
    return 1 if bad else 0

