"""`surfpart bench compute_pass2`: pass 2 of 3.6.4 (Eq 45-46) three ways on
the same settled particles, side by side (docs/COMPUTE.md "Pass 2 by
compute"):

- the faithful scatter pass: a blended point sprite per base particle into
  an RGBA16F target (repulsion.*), and the same into RGBA32F (the float sums
  the compute scatter is compared with);
- the gather pass (repulsion_gather.frag, N-NEIGH-GATHER): each particle
  reads its own disc, Eq 47 included;
- a compute scatter (benchmark prototype: csrc/pass2_bench.c,
  glsl/pass2_scatter.comp, GL 4.3, outside the Shader Model 3.0 profile):
  each base particle adds its terms over its disc into per-pixel sums by
  atomicAdd, on floats where GL_NV_shader_atomic_float is present, and in
  int32 fixed point (a power-of-two scale, the overflow bound stated).

All on the same pass-1 image size and h'; samples round-robin. Pass times:
the neighbour search's fenced per-pass timers (pass2_ms) and the prototype's
fenced stages.
"""
import ctypes as C_

import numpy as np

from surfpart import _lib, sizing
from surfpart.camera_framing import bounding_sphere
from surfpart.neighbours import Neighbours
from . import common as C
from .common import markdown_table, time_interleaved

RESOLUTION = 512


def counts_for(quick):
    return (4096,) if quick else (16384, 65536, 262144)


class Pass2Compute(_lib.Owned):
    """The prototype on one Neighbours (its last pass-1 image, h', c)."""

    DESTROY = "sp_pass2_bench_destroy"

    def __init__(self, nb, fixed_point=False, count=False, max_contributors=0):
        d = _lib.Pass2BenchDesc(int(fixed_point), int(count), int(max_contributors))
        h = C_.c_void_p()
        _lib.call("sp_pass2_bench_create", nb.handle if hasattr(nb, "handle") else nb._h, C_.byref(d),
                  C_.byref(h))
        self._handle = h
        self.last = None

    def run(self, target):
        info = _lib.Pass2BenchInfo()
        _lib.call("sp_pass2_bench_run", self._handle, target.handle, C_.byref(info))
        self.last = _lib.struct_dict(info)
        return self.last


def sum_errors(got, ref):
    """Max and RMS error of the force (xyz) and density (w) sums, relative to
    the reference's largest |force| component and largest density."""
    out = {}
    for name, sl in (("force", slice(0, 3)), ("density", slice(3, 4))):
        a, b = got[..., sl].astype(np.float64), ref[..., sl].astype(np.float64)
        scale = max(float(np.abs(b).max()), 1e-30)
        out[f"{name}_max_rel"] = float(np.abs(a - b).max()) / scale
        out[f"{name}_rms_rel"] = float(np.sqrt(np.mean((a - b) ** 2))) / scale
    return out


def size_sets(atoms, n):
    """{name: (Neighbours keywords, (centre, radius) of the bounds, sprite
    radius)}: the
    library's defaults on a 512 image (the thesis' h' of 3.7.3), and the
    pipeline's auto sizes for n particles (N-SIZE-2: surfpart.sizing)."""
    centre, bound = bounding_sphere(atoms, C.RADIUS + 1.0)
    area = sizing.surface_area(atoms, C.RADIUS)
    a = sizing.auto_sizes(area, n, bound)
    return {"default": ({"resolution": RESOLUTION}, (centre, bound), C.SPRITE),
            "auto": ({"resolution": a.resolution, "radius": a.repulsion_radius, "strength": a.strength},
                     (centre, bound), a.sprite_radius)}


def measure_count(ctx, atoms, n, reps, settle, sizes="default", log=print):
    s, h = C.settled(ctx, atoms, count=n, steps=settle, timing=True)
    objs = [h, s]
    kw, bounds, _ = size_sets(atoms, n)[sizes]
    res = kw["resolution"]
    try:
        nbs = {"scatter fp16 (faithful)": Neighbours(s, search="scatter", **kw),
               "scatter fp32": Neighbours(s, search="scatter", accumulate="fp32", **kw),
               "gather": Neighbours(s, search="gather", **kw)}
        objs += list(nbs.values())
        for nb in nbs.values():
            nb.set_bounds(*bounds)
            nb.step()
        ref = nbs["scatter fp32"]
        target = ctx.texture(res, res, "rgba32f")
        objs.append(target)
        cs = {"compute, float atomics": Pass2Compute(ref), "compute, fixed point": Pass2Compute(ref, True)}
        objs += list(cs.values())
        float_ok = cs["compute, float atomics"].run(target)["float_atomics"]
        if not float_ok:
            del cs["compute, float atomics"]
        samples = {k: [] for k in cs}
        fns = {k: nb.step for k, nb in nbs.items()}
        for k, c in cs.items():
            fns[k] = (lambda c=c, k=k: samples[k].append(c.run(target)))
        before = {k: nb.stats() for k, nb in nbs.items()}
        time_interleaved(ctx, fns, reps)
        rows = []
        for k, nb in nbs.items():
            s1, s0 = nb.stats(), before[k]
            m = max(s1["steps"] - s0["steps"], 1)
            rows.append({"particles": n, "sizes": sizes, "resolution": res, "radius": nb.desc["radius"],
                         "pass2": k, "pass2_ms": (s1["pass2_ms"] - s0["pass2_ms"]) / m,
                         "integrate_ms": (s1["integrate_ms"] - s0["integrate_ms"]) / m})
        for k, smp in samples.items():
            ms = [x["ms"] for x in smp]
            st = np.median(np.array([x["stage_ms"] for x in smp]), axis=0)
            rows.append({**{x: rows[0][x] for x in ("particles", "sizes", "resolution", "radius")},
                         "pass2": k, "pass2_ms": float(np.median(ms)),
                         "integrate_ms": rows[1]["integrate_ms"],
                         "clear_ms": float(st[0]), "scatter_ms": float(st[1]), "resolve_ms": float(st[2])})
        base = rows[0]["pass2_ms"]
        gather = rows[2]["pass2_ms"]
        for r in rows:
            r["x_scatter_fp16"] = r["pass2_ms"] / base
            # with Eq 47 (the scatter path's read-back pass) against the gather pass, which includes it
            with_47 = r["pass2_ms"] + (r["integrate_ms"] if r["pass2"] != "gather" else 0.0)
            r["with_eq47_ms"] = with_47
            r["with_eq47_x_gather"] = with_47 / gather
        # the sums: one more step of the references (the same projection direction), then each compute run
        for nb in nbs.values():
            nb.step()
        acc32 = ref.read()
        acc16 = nbs["scatter fp16 (faithful)"].read()
        same_image = bool(np.array_equal(acc32["image"], acc16["image"]))
        checker = Pass2Compute(ref, fixed_point=not float_ok, count=True)
        objs.append(checker)
        info = checker.run(target)
        most = info["most_contributions"]
        for r in rows:
            if not r["pass2"].startswith("compute"):
                continue
            c = cs[r["pass2"]]
            info_r = c.run(target)
            got = target.read().reshape(res, res, 4)
            r.update({f"{k}_vs_fp32": v for k, v in sum_errors(got, acc32["accum"]).items()})
            if same_image:
                r.update({f"{k}_vs_fp16": v for k, v in sum_errors(got, acc16["accum"]).items()})
            r.update(float_atomics=info_r["float_atomics"], scale=info_r["scale"], max_term=info_r["max_term"],
                     max_contributors=info_r["max_contributors"], most_contributions=most)
        e16 = sum_errors(acc16["accum"], acc32["accum"]) if same_image else {}
        rows[0].update({f"{k}_vs_fp32": v for k, v in e16.items()})
        for r in rows:
            log(f"{n} particles, {sizes} sizes, {r['pass2']}: pass 2 {r['pass2_ms']:.1f} ms (x{r['x_scatter_fp16']:.2f} of the "
                f"faithful scatter; with Eq 47 x{r['with_eq47_x_gather']:.2f} of the gather)"
                + (f", force max rel err {r['force_max_rel_vs_fp32']:.2e}, density {r['density_max_rel_vs_fp32']:.2e}"
                   if "force_max_rel_vs_fp32" in r else ""), flush=True)
        return rows
    finally:
        for o in reversed(objs):
            o.release()


def report_lines(rows):
    keys = ["particles", "sizes", "resolution", "radius", "pass2", "pass2_ms", "x_scatter_fp16", "with_eq47_ms", "with_eq47_x_gather", "clear_ms",
            "scatter_ms", "resolve_ms", "force_max_rel_vs_fp32", "force_rms_rel_vs_fp32", "density_max_rel_vs_fp32",
            "density_rms_rel_vs_fp32", "force_max_rel_vs_fp16", "density_max_rel_vs_fp16", "scale",
            "most_contributions", "max_contributors"]
    return ["## Pass 2 by compute against the scatter and gather passes", "",
            markdown_table(rows, keys), "",
            f"sizes: default (the library's h' and c on a {RESOLUTION}x{RESOLUTION} position image) or auto "
            "(the pipeline's sizes for the particle count, N-SIZE-2; radius: h'). pass2_ms: the scatter "
            "sprites (fp16 blending: the faithful pass; fp32: the float sums), the gather pass (Eq 47 "
            "included), or the compute scatter's three fenced stages (clear, atomicAdd scatter, resolve into "
            "an RGBA32F image); with_eq47_ms adds the scatter path's read-back pass (Eq 47), so "
            "with_eq47_x_gather compares like with like. Errors: max and RMS of the difference to the fp32 "
            "scatter's sums (and the fp16's) on the same pass-1 image, relative to the largest |force| "
            "component and the largest density of the reference. Fixed point: int32, scale a power of two with "
            "max_contributors x max_term x scale < 2^31 (max_term = c max(45 / (pi h'^4), 15 / (pi h'^3)), the "
            "largest term of Eq 45-46); most_contributions: the most terms one pixel received (a counting run), "
            "so no sum can have overflowed while it stays below max_contributors.", ""]


def run(out, backend=None, quick=False, repeats=None, log=print):
    out = C.out_dir(out)
    reps = C.repeats_for(quick, repeats, full=7, fast=3)
    settle = 40 if quick else 100
    x = C.rest_atoms()
    rows = []
    with C.open_context(backend) as ctx:
        if not ctx.info()["compute"]:
            raise SystemExit(f"bench compute_pass2: the context has no GL 4.3 compute ({ctx.info()['gl_version']})")
        for n in counts_for(quick):
            for sizes in ("auto", "default"):
                rows += measure_count(ctx, x, n, reps, settle, sizes, log=log)
        L = C.header(ctx, "Pass 2 by compute (benchmark prototype)",
                     f"default rest atoms, method A, cell 1.5, hash 6067, {settle} settle steps; {reps} repeats, "
                     f"round-robin")
    C.write_csv(out / "compute_pass2.csv", rows)
    L += report_lines(rows) + [C.load_line(), ""]
    (out / "report.md").write_text("\n".join(L))
    log(f"wrote {out}/report.md")
    return 0
