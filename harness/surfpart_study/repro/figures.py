"""`surfpart repro figures --out DIR`: regenerates the thesis
figures the project can reproduce, and writes report.md that puts each image
beside the thesis' caption and the configuration that made it.

Sizes: the constraint-only figures use the thesis' 65536 particles; the
figures with repulsion use 16384 (the image-space search costs ~0.5 s a step
at 65536 particles on llvmpipe; see `bench pipeline`). --quick shrinks all
of them for the test suite's smoke run.
"""
import time
from pathlib import Path

import numpy as np

from surfpart.gl import Context
from surfpart.image import write_png
from surfpart_study import measures
from surfpart_study import reference as ref
from surfpart_study.reference import W_spiky

from .figure import Figure, pipe as _pipe, run_for as _run_for, scene as _scene
from .figures_approx import fig44_45

def preset_sizes(sprite_radius=0.35):
    """The sizes the reproduction keeps (the shipped scenes size
    themselves from the surface, "auto"; the figures keep the project's
    thesis presets): sprite radius 0.35 (x 2 per level of detail, Figures
    33-35), h' = 2 x the sprite radius (3.7.3), a 512-pixel position image,
    strength 1."""
    return {"camera.sprite_radius": sprite_radius, "effects.repulsion.radius": 0.0,
            "effects.repulsion.resolution": 512, "effects.repulsion.strength": 1.0}


def fig22(ctx, out, q):
    f = Figure("22", "Three choices for the radius used at visualisation of the atoms: 0.7, 1.5 and "
                     "3.0 units (3.7.1); the default is 3.0.")
    n = 8192 if q else 65536
    for r in (0.7, 1.5, 3.0):
        sc = _scene("default.toml", **{"surface.radius": r, "surface.particle_count": n,
                                       "camera.sprite_radius": 0.35 * min(1.0, r / 3.0) ** 0.5})
        with _pipe(ctx, sc) as p:
            p.settle()
            img, _ = p.frame()
        name = f"fig22_radius_{r}.png"
        write_png(out / name, img)
        f.images.append((name, f"radius {r}"))
    f.config = f"scenes/default.toml, surface.radius 0.7 / 1.5 / 3.0, {n} particles, constraint only"
    return f


def _repulsion_scene(q, strength, **extra):
    n = 4096 if q else 16384
    ov = {"surface.particle_count": n, "surface.reseed_lost": True,
          "camera.sprite_radius": 0.35 * (2.0 if q else 1.0)}
    ov.update(extra)
    sc = _scene("default.toml", **ov)
    # add the repulsion effect to the default scene
    # damping stays the scene's (1/s corrected, 0 in the thesis variant)
    return _with_effects(sc, {"repulsion": {"strength": strength, "radius": 0.0,
                                             "resolution": 256 if q else 512}})


def _evenness(p):
    """'cv of sigma x, lost y': the density evenness (Eq 45, float64 brute
    force over the particles not lost) and the lost fraction, for labels."""
    st = p.surface.read(("position",))
    ok = st["status"] != 1
    _, sigma = ref.repulsion_density(st["position"][ok], p.neighbours.desc["radius"], 1.0)
    return f"cv of sigma {measures.density_evenness(sigma)['cv']:.3f}, lost {1 - ok.mean():.3f}"


VARIANT_NOTE = ("Thesis variant (scene.variant = \"thesis\", docs/DEVIATIONS.md): the method as printed "
                "where it runs as printed: Eq 47 undamped, raw and unclamped, one projection direction, the "
                "front particle's sums, dispersion onto the tangent plane, colliding cells read, the "
                "correction unbounded; E-1 and E-2 stay fixed. cv: std / mean of sigma over the particles "
                "not lost (lower is more even).")


def _with_effects(scene, add, drop=()):
    """A copy of `scene` with effects added (name -> params) or switched off,
    through the scene loader's overrides, so defaults and validation apply."""
    ov = {}
    for name, params in add.items():
        ov[f"effects.{name}.enabled"] = True
        for k, v in params.items():
            ov[f"effects.{name}.{k}"] = v
    for name in drop:
        ov[f"effects.{name}.enabled"] = False
    return scene.with_overrides(ov)


def fig26_28(ctx, out, q):
    figs = []
    caps = {"26": "A high repulsion force causes a restless fluid surface, with particles moving quickly.",
            "27": "A lower repulsion force than Figure 26; after five and after fifteen seconds.",
            "28": "The lowest repulsion force of the three; after five and after fifteen seconds."}
    for num, strength in (("26", 8.0), ("27", 1.0), ("28", 0.15)):
        f = Figure(num, caps[num])
        with _pipe(ctx, _repulsion_scene(q, strength)) as p:
            p.settle()
            t = 0.0
            for when in ((1.0, 3.0) if q else (5.0, 15.0)):
                _run_for(p, when - t)
                t = when
                name = f"fig{num}_{when:g}s.png"
                write_png(out / name, p.render())
                f.images.append((name, f"{when:g} s"))
        f.config = f"default scene + repulsion strength {strength}, h' = 0.7, damping 1/s"
        figs.append(f)
    return figs


def fig29_30(ctx, out, q):
    f29 = Figure("29", "Left: particles moving at random speed across the surface. Right: particles "
                       "distributed evenly by repulsion. The fluid atoms do not move.")
    f30 = Figure("30", "The same fluid as Figure 29, the camera switched to the back.")
    secs = 2.0 if q else 10.0
    # left: random motion at a fixed speed (P_repulsion set to random vectors;
    # the constraint keeps the particles on the surface)
    sc = _repulsion_scene(q, 1.0)
    sc_rand = _with_effects(sc, {}, drop=("repulsion",))
    with _pipe(ctx, sc_rand) as p:
        p.settle()
        rng = np.random.default_rng(29)
        for _ in range(int(secs / p.dt) // 10):
            v = rng.normal(size=(p.surface.count, 3)).astype(np.float32)
            v *= 1.0 / np.linalg.norm(v, axis=1, keepdims=True)
            p.surface.write(p.surface.positions(), v)
            p.step_particles(10)
        write_png(out / "fig29_random.png", p.render())
    with _pipe(ctx, _repulsion_scene(q, 1.0, **{"scene.variant": "thesis"})) as p:
        p.settle()
        _run_for(p, secs)
        write_png(out / "fig29_repulsion_thesis.png", p.render())
        thesis_label = f"thesis variant, {secs:g} s: {_evenness(p)}"
    with _pipe(ctx, sc) as p:
        p.settle()
        _run_for(p, secs)
        write_png(out / "fig29_repulsion.png", p.render())
        corrected_label = f"repulsion, {secs:g} s: {_evenness(p)}"
        cam = p.camera()
        c = np.asarray(cam.target)
        cam.eye = tuple(c - (np.asarray(cam.eye) - c))
        cam.light_dir = tuple(-np.asarray(cam.light_dir))  # the light moves with the camera
        write_png(out / "fig30_back.png", p.surface.render(cam, p.scene.camera["width"], p.scene.camera["height"]))
    f29.images = [("fig29_random.png", "random motion, 1 unit/s"), ("fig29_repulsion.png", corrected_label),
                  ("fig29_repulsion_thesis.png", thesis_label)]
    f29.notes = VARIANT_NOTE
    f30.images = [("fig30_back.png", "from the back")]
    f29.config = f30.config = "default scene, reseeding on; left: P_repulsion random unit vectors re-drawn every 10 steps"
    return [f29, f30]


def fig31_32_38_39(ctx, out, q):
    f31 = Figure("31", "The fluid surface after a bullet has hit the fluid.")
    f32 = Figure("32", "The fluid surface moving away from the viewer.")
    f38 = Figure("38", "A bullet hitting the surface, 1 s and 2.5 s after impact, global distribution off.")
    f39 = Figure("39", "The same, global distribution on.")
    n = 4096 if q else 16384
    base = _scene("bullet.toml", **{"surface.particle_count": n, "scene.settle_steps": 60 if q else 300,
                                    **preset_sizes()})
    impact = 0.4  # s: the bullet's front reaches the blob (scenes/bullet.toml)
    for fig, disp in ((f38, False), (f39, True)):
        sc = base if disp else _with_effects(base, {}, drop=("dispersion",))
        with _pipe(ctx, sc) as p:
            p.settle()
            frame_dt = p.dt * sc.steps_per_frame
            t = 0.0
            for when in (impact + 1.0, impact + 2.5):
                while t < when - 1e-9:
                    p.frame(render=False)
                    t += frame_dt
                name = f"fig{fig.number}_{when - impact:g}s.png"
                write_png(out / name, p.render())
                fig.images.append((name, f"{when - impact:g} s after impact"))
        fig.config = f"scenes/bullet.toml, {n} particles, dispersion {'on' if disp else 'off'}"
    f31.images = [f38.images[0]]
    f32.images = [f38.images[1]]
    f31.config = f32.config = f38.config
    return [f31, f32, f38, f39]


def fig33_35(ctx, out, q):
    figs = []
    for k, (num, name) in enumerate((("33", "lod_1.toml"), ("34", "lod_2.toml"), ("35", "lod_3.toml"))):
        sizes = preset_sizes(0.35 * 2 ** k)     # 4x fewer particles, 2x the size (3.7.3)
        sc = _scene(name, **sizes)
        if q:
            sc = _scene(name, **{"surface.particle_count": max(1024, sc.surface["particle_count"] // 16),
                                 "scene.settle_steps": 40, **sizes})
        with _pipe(ctx, sc) as p:
            p.settle()
            p.frame(render=False)
            ctx.finish()
            t0 = time.perf_counter()
            frames = 3
            for _ in range(frames):
                img, _ = p.frame(render=True)
            ctx.finish()
            fps = frames / (time.perf_counter() - t0)
        fname = f"fig{num}.png"
        write_png(out / fname, img)
        thesis_fps = {"33": 12, "34": 22, "35": 30}[num]
        f = Figure(num, f"Level of detail {int(num) - 32}: 4x fewer, larger particles each step. "
                        f"The thesis' frame rate: {thesis_fps} fps.", [(fname, f"ours: {fps:.1f} fps")])
        f.config = f"scenes/{name}, {sc.surface['particle_count']} particles, sprite radius {sc.camera['sprite_radius']}"
        figs.append(f)
    return figs


def fig36(ctx, out, q):
    f = Figure("36", "Density of the fluid after two seconds of distribution: global distribution off; "
                     "on with the threshold c W(0, h'); on with 0.5 c W(0, h').")
    ref_density = [None]
    for label, factor, variant in (("off", None, "corrected"), ("1.0", 1.0, "corrected"),
                                   ("0.5", 0.5, "corrected"), ("0.5_thesis", 0.5, "thesis")):
        sc = _repulsion_scene(q, 1.0, **{"scene.variant": variant})
        if factor is not None:
            sc = _with_effects(sc, {"dispersion": {"interval": 0.25, "factor": factor}})
        with _pipe(ctx, sc) as p:
            p.settle()
            _run_for(p, 2.0)
            cam = p.camera()
            cam.mode = "density"
            sigma = p.surface.read(("repulsion",))["sigma"]
            known = sigma[sigma >= 0]
            # red at twice the median density of the dispersion-off run: clusters
            # show red, sparse areas blue (the same scale for all three panels)
            if ref_density[0] is None:
                ref_density[0] = float(2.0 * np.median(known)) if known.size else float(W_spiky(0.0, 0.7))
            cam.density_ref = ref_density[0]
            name = f"fig36_{label}.png"
            write_png(out / name, p.surface.render(cam, p.scene.camera["width"], p.scene.camera["height"]))
            what = "dispersion off" if factor is None else f"threshold {factor} c W(0, h')"
            f.images.append((name, f"{what}{', thesis variant' if variant == 'thesis' else ''}: "
                                   f"{_evenness(p)}"))
    f.config = ("default scene + repulsion (+ dispersion every 0.25 s); colour: sigma from 0 (blue) to twice "
                "the median sigma without dispersion (red); grey: hidden in pass 1 (density unknown); the "
                "last panel is the thesis variant of the third")
    f.notes = VARIANT_NOTE
    return f


FIGURES = (fig22, fig26_28, fig29_30, fig31_32_38_39, fig33_35, fig36, fig44_45)


def repro_figures(out, backend=None, quick=False, only=None):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs = []
    with Context(backend=backend) as ctx:
        for fn in FIGURES:
            if only and fn.__name__ not in only:
                continue
            r = fn(ctx, out, quick)
            figs.extend(r if isinstance(r, list) else [r])
        renderer = ctx.renderer
    lines = ["# Thesis figures, reproduced", "",
             f"Renderer: {renderer}. {'Quick (reduced) sizes.' if quick else ''}", ""]
    for f in sorted(figs, key=lambda f: int(f.number)):
        lines += [f"## Figure {f.number}", "", f"> {f.caption}", "",
                  " ".join(f"![{lab}]({name})" for name, lab in f.images), "",
                  " | ".join(lab for _, lab in f.images), "", f"Configuration: {f.config}", ""]
        if f.notes:
            lines += [f.notes, ""]
    (out / "report.md").write_text("\n".join(lines))
    return figs
