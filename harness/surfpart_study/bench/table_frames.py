"""The frame-rate measure of Tables 1-4 (3.7.2), shared by `bench tables`
and `repro tables` / `repro all`: `measure(backend, quick, repeats)`.

A frame is the thesis' frame: the CPU builds the hash of the (static)
atoms and sends it (3.7.2, Theorem 2), one constraint step, a render of
the particles at 512x512. Each part is timed fenced by glFinish, and the
whole frame once more back to back; fps = 1000 / median frame ms. Every row
of every table has its own surface and all rows are timed side by side
(one frame of each per round), so a drifting machine load falls on all of
them alike. Two variants: "corrected" (the collision filter on, DEVIATIONS
N-HASH-FILTER) and "thesis" (colliding cells' atoms read, as printed),
the latter for every row in the full run and for Table 1 in --quick.

The controls of 3.7.2 (Table 2, cell 6 and 0.75: thesis 93.55 and 11.13
fps, "eliminating the atom position lookups") are measured in the same
rounds.
"""
import numpy as np

from surfpart.surface import Surface
from surfpart_study import thesis

from . import common as C

CONTROL_FPS = {6.0: thesis.fact("fps_no_lookups_cell_6"),      # 3.7.2, "eliminating the atom
               0.75: thesis.fact("fps_no_lookups_cell_0_75")}  # position lookups"
FAR_ATOM = (200.0, 200.0, 200.0)           # inside the float hash's exact range for cells >= 0.75
PARTS = ("build", "upload", "constraint", "render")
QUICK_PARTICLES, FULL_PARTICLES = 16384, 65536
NOFILTER_STEPS = 40                        # steps onto the (wrong) field of the thesis-literal lookup


def table_rows():
    """One dict per row of Tables 1-4: table, method, hash size, cell size,
    the thesis' fps."""
    out = []
    for name, (_, method) in thesis.TABLES.items():
        _, rr = thesis.table(name)
        for r in rr:
            out.append({"table": name, "method": method, "hash_size": int(r["hash_size"]),
                        "cell_size": float(r.get("cell_size", 1.5)), "fps_thesis": r["avg_fps"]})
    return out


class _Config:
    """One frame configuration: its own surface (particles copied from a
    settled one) and hash, and the four parts of the thesis' frame."""

    def __init__(self, ctx, settled, x, cam, method, hash_size, cell, steps, filt=True,
                 constraint_surf=None):
        self.h = C.make_hash(method, hash_size, cell)
        self.stats = self.h.build(x)
        self.surf = Surface(ctx, particle_count=settled.count, hash_method=method,
                            collision_filter=filt)
        self.surf.write(positions=settled.positions())
        self.surf.set_hash(self.h)
        self.surf.step(steps)
        step_s = constraint_surf or self.surf
        self.parts = {"build": lambda: self.h.build(x), "upload": lambda: self.surf.set_hash(self.h),
                      "constraint": lambda: step_s.step(1),
                      "render": lambda: self.surf.render_texture(cam, 512, 512)}

    def row(self, t):
        st = self.stats
        row = {f"{k}_ms": t[k].median for k in PARTS}
        row.update(frame_ms=t["frame"].median, frame_q1_ms=t["frame"].q1,
                   frame_q3_ms=t["frame"].q3, sum_ms=t["sum"].median, fps=t["frame"].fps,
                   fps_from_min=1e3 / min(t["frame"].samples_ms),
                   fps_no_render=1e3 / (row["build_ms"] + row["upload_ms"] + row["constraint_ms"]),
                   cpu_ms=row["build_ms"] + row["upload_ms"], hash_build_ms_c=st["build_ms"],
                   added_elements=st["added_elements"], unique_grid_cells=st["unique_grid_cells"],
                   collision_pct=st["collision_pct"],
                   avg_elts_nonempty_hash=st["avg_elts_nonempty_hash"],
                   repeats=len(t["frame"].samples_ms))
        return row


class _Nothing:
    def step(self, n):
        pass


def measure(backend=None, quick=False, repeats=None):
    """Times every row of Tables 1-4 and the controls. Returns {"rows",
    "controls", "particles", "repeats", "settle", "header" (report lines),
    "positions_a" (the settled particles of method A, cell 1.5)}; each row
    has fps (corrected), fps_thesis_variant (None where not measured), the
    ms of the four parts and fps_no_render."""
    n = QUICK_PARTICLES if quick else FULL_PARTICLES
    reps = C.repeats_for(quick, repeats, full=9, fast=2)
    x = C.rest_atoms()
    rows = table_rows()
    with C.open_context(backend) as ctx:
        cam = C.camera_for(x)
        settle = 40 if quick else C.SETTLE
        base = {"A": C.settled(ctx, x, n, "A", 6067, 1.5, settle)[0],
                "A_culled": C.settled(ctx, x, n, "A_culled", 6067, 1.5, settle)[0],
                "B": C.settled(ctx, x, n, "B", 2029, 6.0, settle)[0]}
        positions_a = base["A"].positions()
        cfg = {}
        for i, r in enumerate(rows):
            cfg[i] = _Config(ctx, base[r["method"]], x, cam, r["method"], r["hash_size"],
                             r["cell_size"], 5)
            if not quick or r["table"] == "table1":
                # the thesis-literal lookup: colliding atoms of other cells are read too;
                # the particles move onto the surface of that (wrong) field first
                cfg[("nofilter", i)] = _Config(ctx, base[r["method"]], x, cam, r["method"],
                                               r["hash_size"], r["cell_size"],
                                               10 if quick else NOFILTER_STEPS, filt=False)
        controls = []
        for cell, fps_t in CONTROL_FPS.items():
            i = next(i for i, r in enumerate(rows) if r["table"] == "table2" and r["cell_size"] == cell)
            blank = Surface(ctx, particle_count=n, hash_method="A")
            e = C.make_hash("A", rows[i]["hash_size"], cell)
            est = e.build(np.array([FAR_ATOM], np.float32))
            blank.set_hash(e)
            blank.write(positions=positions_a)
            blank.step(1)
            lost = float(np.mean(blank.read(("position",))["status"] == 1))
            cfg[("removed", i)] = _Config(ctx, base["A"], x, cam, "A", rows[i]["hash_size"], cell,
                                          5, constraint_surf=blank)
            cfg[("off", i)] = _Config(ctx, base["A"], x, cam, "A", rows[i]["hash_size"], cell, 5,
                                      constraint_surf=_Nothing())
            controls += [{"control": "atom lookups removed", "cell_size": cell, "i": i,
                          "hash_size": rows[i]["hash_size"], "fps_thesis": fps_t,
                          "empty_table_nonempty_buckets": est["nonempty_buckets"],
                          "lost_after_step": lost},
                         {"control": "surface simulation off (no constraint pass)", "i": i,
                          "cell_size": cell, "hash_size": rows[i]["hash_size"], "fps_thesis": ""}]
        print(f"{len(cfg)} configurations, {reps} rounds", flush=True)
        T = C.time_frames_interleaved(ctx, {k: c.parts for k, c in cfg.items()}, reps)
        for i, r in enumerate(rows):
            r.update(cfg[i].row(T[i]), particles=n)
            r["fps_thesis_variant"] = r["constraint_ms_thesis_variant"] = None
            if ("nofilter", i) in cfg:
                m = cfg[("nofilter", i)].row(T[("nofilter", i)])
                r["fps_thesis_variant"], r["constraint_ms_thesis_variant"] = m["fps"], m["constraint_ms"]
            print(f"{r['table']} hash {r['hash_size']} cell {r['cell_size']}: {r['fps']:.2f} fps "
                  f"(thesis {r['fps_thesis']})", flush=True)
        for c in controls:
            i = c.pop("i")
            key = ("removed" if c["control"] == "atom lookups removed" else "off", i)
            c.update(fps_normal_thesis=rows[i]["fps_thesis"], fps_normal_ours=rows[i]["fps"],
                     fps_normal_no_render=rows[i]["fps_no_render"], **cfg[key].row(T[key]))
        head = C.header(ctx, "Tables 1-4 (3.7.2): frame rates beside the thesis'",
                        f"{n} particles, default rest atoms (seed 0, 100 atoms), radius 3, "
                        f"distribution off, collision filter on (the corrected variant; off: the "
                        f"thesis variant, {'Table 1 only' if quick else 'every row'}), {settle} "
                        f"settle steps per method (positions copied into one surface per row, 5 "
                        f"more steps with its hash), render 512x512 sprite radius {C.SPRITE}; "
                        f"every row has its own surface and all rows are timed side by side: "
                        f"{reps} rounds of one frame per row after 2 warm-up rounds")
    return {"rows": rows, "controls": controls, "particles": n, "repeats": reps, "settle": settle,
            "header": head, "positions_a": positions_a, "quick": bool(quick)}
