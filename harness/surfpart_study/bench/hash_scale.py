"""The hash at a simulation's scale: `surfpart bench hash_scale --frames FILE...`.

For the 4 r kernel (surfpart.scale: h = 4 r on SPH frames of particle
radius r) each hash method and cell size of the table below, on the same
frames, the same particles (seeded on the surface by the pipeline at the
count rule's count, N-COUNT-AREA), in one process:

    A         cell h/2 (the thesis' ratio, 3.7.2), 3h/4, h
    A_culled  cell h/2, 3h/4, h (an atom only in the cells its sphere reaches)
    B         cell 2 h (8 corner buckets)

Measured: added elements per atom, the CPU build (median of BUILDS), the
bytes uploaded and the upload, atoms read per particle lookup (the
library's sp_hash_query at every particle: the elements of its bucket, or
of its 8 corner buckets for B), the constraint step (median of STEPS
steps, glFinish-fenced) and the error of the GPU's F at the particles
against the float64 reference (Eq 43 by brute force over the atoms
within h, scipy cKDTree), max |F - F64| / T.

Without --frames it uses the dam break's frame 0 (bench splashsurf's cache).
"""
import time

import numpy as np
from scipy.spatial import cKDTree

from . import common as C
from .common import markdown_table, write_csv
from surfpart.sequence import sequence_scene
from surfpart.pipeline import Pipeline
from .splashsurf import dam_break_frames

CONFIGS = (("A", 0.5), ("A", 0.75), ("A", 1.0), ("A_culled", 0.5), ("A_culled", 0.75), ("A_culled", 1.0),
           ("B", 2.0))
BUILDS = 3
STEPS = 4
QUERY_SAMPLE = 2000


def f64_field(x, atoms, h):
    """Eq 43 with c = 1 / W(0, h), poly6, in float64 by brute force over the atoms within h."""
    tree = cKDTree(atoms)
    F = np.zeros(len(x))
    for i, nb in enumerate(tree.query_ball_point(x, h)):
        d = x[i] - atoms[nb]
        F[i] = (np.clip(1.0 - (d * d).sum(1) / (h * h), 0.0, None) ** 3).sum()
    return F


def measure(ctx, path, r, method, cell_per_h, steps=STEPS, builds=BUILDS):
    sc = sequence_scene(path, r, overrides={"hash.method": method, "hash.cell_size": cell_per_h * 4.0 * r,
                                             "scene.settle_steps": 3})
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        h, T = sc.surface["radius"], sc.surface["threshold"]
        x = pipe.atom_positions
        t = []
        for _ in range(builds):
            t0 = time.perf_counter()
            st = pipe.hash.build(x, pipe.atom_velocities)
            t.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            pipe.surface.set_hash(pipe.hash)
            ctx.finish()
            up = (time.perf_counter() - t0) * 1e3
        ts = []
        for _ in range(steps):
            ctx.finish()
            t0 = time.perf_counter()
            pipe.surface.step(1)
            ctx.finish()
            ts.append((time.perf_counter() - t0) * 1e3)
        # F the next step reads at the current positions, against float64
        state0 = pipe.surface.read(("position",))["position"]
        pipe.surface.step(1)
        gpu = pipe.surface.read(("position", "velocity"))
        ok = gpu["status"] != 1
        F64 = f64_field(state0[ok].astype(np.float64), x.astype(np.float64), h)
        err = np.abs(gpu["F"][ok] - F64) / T
        rng = np.random.default_rng(0)
        sample = rng.choice(np.flatnonzero(ok), min(QUERY_SAMPLE, int(ok.sum())), replace=False)
        per = [len(pipe.hash.query(state0[i])) for i in sample]
        n = pipe.surface.count
    return {"frame": path.split("/")[-1], "method": method, "cell_per_h": cell_per_h, "particles": n,
            "atoms": len(x), "elements_per_atom": st["added_elements"] / len(x),
            "build_ms": float(np.median(t)), "ns_per_element": 1e6 * float(np.median(t)) / st["added_elements"],
            "upload_mb": st["bytes"] / 2 ** 20, "upload_ms": up, "atoms_per_lookup": float(np.mean(per)),
            "step_ms": float(np.median(ts)), "err_max_T": float(err.max()), "err_p99_T": float(np.percentile(err, 99))}


def run(out, backend=None, quick=False, repeats=None, frames=None, r=0.025):
    out = C.out_dir(out)
    if not frames:
        folder, dam = dam_break_frames(quick)
        frames = [str(sorted(folder.glob("atoms_*.vtk"))[0])]
        r = dam.atoms["particle_radius"]
    configs = CONFIGS[:1] + CONFIGS[3:4] + CONFIGS[-1:] if quick else CONFIGS
    rows = []
    with C.open_context(backend) as ctx:
        for f in frames:
            for m, c in configs:
                row = measure(ctx, str(f), r, m, c)
                print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                      flush=True)
                rows.append(row)
        header = C.header(ctx, "The hash at a simulation's scale (h = 4 r)", f"frames: {', '.join(map(str, frames))}")
    write_csv(out / "hash_scale.csv", rows)
    (out / "report.md").write_text("\n".join(header + ["", markdown_table(rows), ""]))
    return 0
