"""The checks across keys, once every key has its value: each a named
function of the resolved sections (res), the keys the file gave (given),
the enabled effects and their given keys; a check raises SceneError
(through ctx) or appends to warnings, and a few resolve a default that
depends on other keys (hash.cell_size, effects.repulsion.radius = 0).
CHECKS runs them in order; the first error wins."""
import numpy as np

from ..atoms import max_dt as atom_max_dt
from ..spatial_hash import resolved_desc as hash_desc
from .atom_files import check_atom_range
from .messages import bnum, fmt
from .schema import ATOM_EFFECTS, REPULSION_PER_SPRITE, SCRIPT_KEYS, SPH_EFFECTS, atom_dt, repulsion_radius
from .specs import AUTO

__all__ = ["CHECKS", "run_checks"]


def hash_cell_size(ctx, res, **_):
    """hash.cell_size: the library's default for the method when not given
    (1.5, or 2 * surface.radius for B); method B needs >= 2 radius (3.7.2)."""
    h, s = res["hash"], res["surface"]
    if h["cell_size"] is None:
        h["cell_size"] = hash_desc(h["method"], radius=s["radius"])["cell_size"]
    elif h["method"] == "B" and h["cell_size"] < 2.0 * s["radius"]:
        raise ctx.bad("hash.cell_size", h["cell_size"],
                      f"must be >= 2 * surface.radius = {bnum(2.0 * s['radius'])} for hash.method = \"B\" "
                      f"(8 corner queries, 3.7.2)")


def loaded_atoms_in_range(ctx, res, loaded, **_):
    """The atoms read at load (a file's first frame, inline positions) lie
    where the library's hash takes them (csrc/hash.c), before any Python
    pass (sizes, framing, seeding, hash sizing) reads them."""
    if loaded is not None:
        key, source, x = loaded
        check_atom_range(ctx, key, x, res["hash"], res["surface"]["radius"], source)


def surface_stability(ctx, res, given, warnings, **_):
    """Euler stability of Eq 33 (csrc/surface.c); a hand-set threshold >= 1."""
    a, s = res["atoms"], res["surface"]
    if s["feedback"] * s["dt"] >= 2.0:
        raise ctx.bad("surface.feedback", s["feedback"],
                      f"surface.feedback * surface.dt = {bnum(s['feedback'] * s['dt'])}: must be < 2 "
                      f"(Euler stability of Eq 33)")
    # A threshold the slab rule derived (atoms.particle_radius) is above 1 by
    # design (DEVIATIONS N-SCALE-T; for atom files the droplet rule,
    # N-DROPLET, counts isolated atoms more than once so that they have a
    # surface, measured by bench splashsurf); one set by hand is probably a mistake.
    if s["threshold"] >= 1.0 and (a["particle_radius"] is None or "threshold" in given["surface"]):
        warnings.append(f"surface.threshold = {fmt(s['threshold'])}: with c = 1 / W(0, h) a lone atom "
                        f"peaks at F = 1, so only overlapping atoms have a surface")


def camera_view(ctx, res, **_):
    """A view direction (eye and target differ as the library gets them, in
    float32: csrc/render.c), and an up vector not along it."""
    cam = res["camera"]
    eye, tgt, up = (np.asarray(cam[k]) for k in ("eye", "target", "up"))
    view = tgt - eye
    if not np.any(np.float32(tgt).astype(np.float64) - np.float32(eye)):
        raise ctx.bad("camera.target", cam["target"], "must differ from camera.eye (in float32)")
    if np.linalg.norm(np.cross(view, up)) <= 1e-6 * np.linalg.norm(view) * np.linalg.norm(up):
        raise ctx.bad("camera.up", cam["up"], "must not be parallel to camera.target - camera.eye")


def effect_needs(ctx, res, effects, **_):
    """The effects that need another one (or a hash method)."""
    h, cam = res["hash"], res["camera"]
    if "dispersion" in effects and "repulsion" not in effects:
        raise ctx.error("effects.dispersion", "effects.dispersion needs effects.repulsion (the densities of "
                                              "Eq 48 come from its neighbour search): add [effects.repulsion] "
                                              "or disable effects.dispersion")
    if "probes" in effects and "constraint" not in effects:
        raise ctx.error("effects.probes", "effects.probes needs effects.constraint (a probe runs inside the "
                                          "constraint pass): add [effects.constraint] or disable effects.probes")
    probes(ctx, res, effects)
    if "monopole" in effects and h["method"] != "B":
        raise ctx.error("effects.monopole", f"effects.monopole needs hash.method = \"B\" (the Adaptive "
                                            f"Monopole Approximation, 3.8.4, works on cells of "
                                            f"2 * radius); hash.method = \"{h['method']}\"")
    if cam["mode"] == "density" and "repulsion" not in effects:
        raise ctx.error("camera.mode", "camera.mode = \"density\" draws the particle densities of the "
                                       "repulsion pass (Eq 45): it needs effects.repulsion")


def probes(ctx, res, effects):
    """effects.probes: per step within the particle count; the adaptive
    count (N-ADAPT-1) needs repulsion, a budget and fission < death."""
    s = res["surface"]
    if "probes" not in effects:
        return
    pr = effects["probes"]
    if pr["per_step"] > s["particle_count"]:
        raise ctx.bad("effects.probes.per_step", pr["per_step"],
                      f"must be in [1, surface.particle_count = {s['particle_count']}]")
    if pr["adapt"]:
        if "repulsion" not in effects:
            raise ctx.error("effects.probes.adapt", "effects.probes.adapt needs effects.repulsion (fission and "
                                                    "death read the densities of Eq 45)")
        if pr["initial_count"] > s["particle_count"]:
            raise ctx.bad("effects.probes.initial_count", pr["initial_count"],
                          f"must be in [0, surface.particle_count = {s['particle_count']}] (the budget)")
        if not pr["fission"] < pr["death"]:
            raise ctx.bad("effects.probes.fission", pr["fission"],
                          f"must be < effects.probes.death = {bnum(pr['death'])}")


def walls_box(ctx, effects, **_):
    """effects.walls: box_min < box_max on every axis (csrc/atoms.c's check)."""
    if "walls" in effects:
        w = effects["walls"]
        for i in range(3):
            if not w["box_min"][i] < w["box_max"][i]:
                raise ctx.bad(f"effects.walls.box_min[{i}]", w["box_min"][i],
                              f"must be < effects.walls.box_max[{i}] = {fmt(w['box_max'][i])}")


def repulsion_options(ctx, res, effects, warnings, **_):
    """effects.repulsion: the options that go together, and radius 0
    resolved (schema.repulsion_radius) when the sprite radius is a number."""
    if "repulsion" not in effects:
        return
    cam = res["camera"]
    r = effects["repulsion"]
    if r["layers"] > 1 and r["own_pixel"] is False:
        raise ctx.bad("effects.repulsion.own_pixel", False,
                      f"needs layers = 1 (a peeled image stores each particle once; layers = {r['layers']})")
    if r["search"] == "gather":
        # the gather pass has no pass-2 target and every particle sums its own terms
        for key, bad in (("accumulate", "fp32"), ("own_pixel", False)):
            if r[key] == bad:
                raise ctx.bad(f"effects.repulsion.{key}", bad,
                              "only applies to search = \"scatter\" (the gather pass has no pass-2 "
                              "target to blend or read back)")
    if r["radius"] == AUTO or cam["sprite_radius"] == AUTO:
        return    # 0 with an auto sprite radius: resolved by the pipeline (surfpart.sizing)
    disc = REPULSION_PER_SPRITE * cam["sprite_radius"]
    if r["radius"] == 0.0:
        r["radius"] = repulsion_radius(r["radius"], cam["sprite_radius"])
    elif r["radius"] < disc:
        warnings.append(f"effects.repulsion.radius = {fmt(r['radius'])} is smaller than the drawn disc "
                        f"({bnum(REPULSION_PER_SPRITE)} * camera.sprite_radius = {bnum(disc)}): particles may "
                        f"overlap when rendered (3.7.3)")


def scripted_motion(ctx, effects, effects_given, warnings, **_):
    """effects.scripted_motion: keys of another kind, keyframes in order,
    a script that moves nothing, a script beside SPH."""
    if "scripted_motion" not in effects:
        return
    m = effects["scripted_motion"]
    kind, gk = m["kind"], effects_given["scripted_motion"]
    for k in ("velocity", "axis", "center", "angular_speed", "keyframes"):
        if k in gk and k not in SCRIPT_KEYS[kind]:
            warnings.append(f"effects.scripted_motion.{k} is ignored for kind = \"{kind}\"")
    if kind == "keyframes":
        kf = m["keyframes"]
        if not kf:
            raise ctx.error("effects.scripted_motion.keyframes",
                            "effects.scripted_motion.kind = \"keyframes\" needs keyframes = "
                            "[{time = 0.0, offset = [0, 0, 0]}, {time = 1.0, offset = [...]}, ...]")
        for i in range(1, len(kf)):
            if not kf[i]["time"] > kf[i - 1]["time"]:
                raise ctx.bad(f"effects.scripted_motion.keyframes[{i}].time", kf[i]["time"],
                              f"must be > keyframes[{i - 1}].time = {fmt(kf[i - 1]['time'])} "
                              f"(times strictly increasing)")
    elif kind == "velocity" and not any(m["velocity"]):
        warnings.append("effects.scripted_motion: kind = \"velocity\" with velocity = [0, 0, 0] "
                        "moves nothing")
    elif kind == "orbit" and m["angular_speed"] == 0.0:
        warnings.append("effects.scripted_motion: kind = \"orbit\" with angular_speed = 0 moves nothing")
    if "sph" in effects:
        warnings.append("effects.scripted_motion with effects.sph: the script and the fluid dynamics "
                        "both move the atoms (metaball animation is scripted motion without sph)")


def bullet(res, effects, warnings, **_):
    """effects.bullet: one that never fires or stands still."""
    if "bullet" not in effects:
        return
    sc, b = res["scene"], effects["bullet"]
    if b["start_frame"] >= sc["frames"]:
        warnings.append(f"effects.bullet.start_frame = {b['start_frame']} >= scene.frames = "
                        f"{sc['frames']}: the bullet never fires")
    if not any(b["velocity"]):
        warnings.append("effects.bullet.velocity = [0, 0, 0]: the bullet stands still")


def atom_motion(ctx, res, effects, warnings, **_):
    """What moves the atoms against scene.atom_steps_per_frame and a
    sequence of files; the surface and atom clocks per frame."""
    sc, a, s = res["scene"], res["atoms"], res["surface"]
    moving = [e for e in ATOM_EFFECTS if e in effects]
    if a["sequence"]:
        if moving:
            raise ctx.error(f"effects.{moving[0]}",
                            f"atoms.file is one file per frame, so the atoms' motion comes from the files: "
                            f"effects.{moving[0]} cannot act on them (disable it, or use a single file)")
        return
    if sc["atom_steps_per_frame"] == 0:
        if moving:
            warnings.append(f"scene.atom_steps_per_frame = 0: the atoms are static, so "
                            f"{', '.join('effects.' + e for e in moving)} never act")
        return
    if not moving:
        # a velocity alone moves nothing: the atoms move only under an effect (N-VEL-1)
        warnings.append(f"scene.atom_steps_per_frame = {sc['atom_steps_per_frame']} but nothing moves "
                        f"the atoms (no sph, gravity, walls, bullet or scripted_motion): set it to 0 "
                        f"to skip the atom steps")
        return
    dt = atom_dt(a, effects)
    t_atoms = sc["atom_steps_per_frame"] * dt
    t_surf = sc["steps_per_frame"] * s["dt"]
    if abs(t_atoms - t_surf) > 1e-9 * max(t_atoms, t_surf):
        warnings.append(f"time per frame differs: atoms {t_atoms:g} s (scene.atom_steps_per_frame "
                        f"* {dt:g}), surface {t_surf:g} s (scene.steps_per_frame * surface.dt): "
                        f"the surface lags or leads the atoms")


def sph_time_step(ctx, res, given, effects, **_):
    """The SPH time-step bound (csrc/atoms.c sp_atoms_max_dt), only where an
    SPH object steps the atoms (an SPH effect on, atom steps > 0, not a
    sequence): static atoms, scripted ones and sequences have no atoms.dt."""
    sc, a = res["scene"], res["atoms"]
    if a["sequence"] or sc["atom_steps_per_frame"] == 0 or not any(e in effects for e in SPH_EFFECTS):
        return
    k, mu, dt, hk = a["stiffness"], a["viscosity"], a["dt"], a["kernel_radius"]
    max_dt = atom_max_dt(count=1, kernel_radius=hk, rest_density=a["rest_density"], mass=a["mass"],
                         stiffness=k, viscosity=mu, dt=dt)   # the library's bound (csrc/atoms.c)
    if dt > max_dt * (1 + 1e-6):
        raise ctx.bad("atoms.dt", dt, f"{'(the default) ' if 'dt' not in given['atoms'] else ''}must be "
                      f"<= {max_dt:.6g} = min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu) for h = {bnum(hk)}, "
                      f"k = {bnum(k)}, rho0 = {bnum(a['rest_density'])}, mu = {bnum(mu)}")


def distribution(res, effects, warnings, **_):
    """Particles that are never constrained, dispersion more often than a step."""
    s = res["surface"]
    if "constraint" not in effects:
        warnings.append("no [effects.constraint]: the surface particles are not constrained (Eq 36) and "
                        "do not move to the surface")
        if "repulsion" in effects:
            warnings.append("effects.repulsion without effects.constraint: the particles drift off the surface")
    if "dispersion" in effects:
        if effects["dispersion"]["interval"] < s["dt"]:
            warnings.append(f"effects.dispersion.interval = {fmt(effects['dispersion']['interval'])} s is "
                            f"shorter than one surface step ({fmt(s['dt'])} s): dispersion every step")


CHECKS = (hash_cell_size, loaded_atoms_in_range, surface_stability, camera_view, effect_needs, walls_box,
          repulsion_options, scripted_motion, bullet, atom_motion, sph_time_step, distribution)


def run_checks(ctx, res, given, effects, effects_given, warnings, loaded=None):
    """Every check of CHECKS, in order."""
    for check in CHECKS:
        check(ctx=ctx, res=res, given=given, effects=effects, effects_given=effects_given, warnings=warnings,
              loaded=loaded)
