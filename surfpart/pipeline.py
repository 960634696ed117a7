"""The pipeline of Figure 16, built from a scene: only the effects the scene
names are simulated (the user's words: "simulate only the effects a scene
calls for"). An effect that is off adds no pass, no force evaluation, no
texture and no upload:

    effect            CPU work per frame            GPU objects and passes
    sph, gravity,     SPH step of the atoms         (none; atoms move, so the
    walls, bullet     (csrc/atoms.c), only the      hash is rebuilt and
                      forces switched on            uploaded each frame)
    scripted_motion   atoms moved by a formula      (as above)
    constraint        -                             constraint pass (Eq 36)
    repulsion         -                             position image, accumulation
                                                    image, passes 1-2, Eq 47
    dispersion        -                             dispersion pass (Eq 48),
                                                    compiled on first use
Static atoms (none of the atom effects on) mean the hash is built and
uploaded once.

Atom velocities (q' of Eq 36's F^q q' term, Eq 50-51, and the velocities
averaged into P_env, Eq 37) are the velocities the atoms really move with
in the scene's timeline (DEVIATIONS N-VEL-1): zero for static atoms (no
atom effect stepping them, a single file), whatever velocities the scene
loaded; zero during the settle steps, when the atoms are held; SPH's once
SPH steps them; the script's under scripted motion; the file's for a
sequence of files, or the finite difference of the positions over one
frame's time when the files carry none.

Every frame appends a record to `report`: the passes that ran, draw calls,
bytes uploaded and read back, and milliseconds per stage (GPU stages timed
with glFinish and a monotonic clock, the only honest clock on llvmpipe).
"""
import math
import time

import numpy as np

from . import _lib, approx, quality, sizing
from .atoms import Atoms
from .neighbours import Neighbours
from .spatial_hash import SpatialHash
from .scene import AUTO, atom_frame, initial_atoms
from .surface import Camera, Surface

ATOM_EFFECTS = ("sph", "gravity", "walls", "bullet")
# Moving atoms: the surface area is measured again at most this often (surface
# seconds), and the sizes change when the spacing d moved by more than
# SIZE_TOLERANCE (DEVIATIONS N-SIZE-3).
SIZING_INTERVAL = 0.5
SIZE_TOLERANCE = 0.02


def _now():
    return time.perf_counter() * 1e3


class Pipeline(_lib.Releasable):
    """Runs one scene in one context. `scene` is a surfpart.scene.Scene."""

    def __init__(self, ctx, scene, seed=None, timing=True):
        self.ctx = ctx
        self.scene = scene
        self.seed = scene.seed if seed is None else int(seed)
        self.frame_index = 0
        self.time = 0.0
        self.report = []
        self.totals = {}
        fx = scene.effects
        self.effects = sorted(fx)
        pos, vel = initial_atoms(scene)
        self.atom_positions = np.ascontiguousarray(pos, np.float32)
        self.atom_positions0 = self.atom_positions.copy()
        # what the hash carries: the atoms are held until the first frame moves them
        self.atom_velocities = np.zeros_like(self.atom_positions)

        # -- atoms: an SPH object only when an atom effect is on and steps them
        self.atoms = None
        on = [e for e in ATOM_EFFECTS if e in fx] if scene.atom_steps_per_frame > 0 else []
        if on:
            a = scene.atoms
            kw = {k: a[k] for k in ("kernel_radius", "rest_density", "mass", "stiffness", "viscosity", "dt")
                  if a.get(k)}
            if a.get("integrator") == "semi_implicit":
                kw["integrator"] = 1
            if "gravity" in fx:
                kw["gravity"] = fx["gravity"]["g"]
            if "walls" in fx:
                kw["box_min"] = fx["walls"]["box_min"]
                kw["box_max"] = fx["walls"]["box_max"]
                kw["wall_stiffness"] = fx["walls"]["stiffness"]
            if "bullet" in fx:
                b = fx["bullet"]
                # start_frame: the C bullet's clock starts with the atoms, so a
                # later start is the same flight begun further back
                t0 = b.get("start_frame", 0) * scene.atom_dt * scene.atom_steps_per_frame
                kw["bullet_position"] = [p - v * t0 for p, v in zip(b["position"], b["velocity"])]
                kw["bullet_velocity"] = b["velocity"]
                kw["bullet_radius"] = b["radius"]
            self.atoms = Atoms(self.atom_positions, vel, effects=set(on), **kw)
        self.scripted = fx.get("scripted_motion") if scene.atom_steps_per_frame > 0 else None
        self.sequence = bool(scene.atoms.get("sequence")) and scene.frames > 1
        self.atoms_dynamic = bool(self.atoms is not None or self.scripted or self.sequence)

        # -- hash (always: the constraint and the bounds need the atoms)
        hs = scene.hash
        radius = scene.surface["radius"]
        cell = hs.get("cell_size") or (2 * radius if hs["method"] == "B" else 1.5)
        self.hash = SpatialHash(method=hs["method"], hash_size=hs["hash_size"], cell_size=cell,
                                offset=hs.get("offset", 0.0), radius=radius,
                                hash_function=hs.get("function", "float"))

        # -- surface particles
        sp = scene.surface
        params = {k: sp[k] for k in ("radius", "threshold", "feedback", "dt", "max_step") if k in sp}
        if params.get("feedback") == 0:
            params["feedback"] = 1e-30   # 0 selects the C default; a requested 0 is no feedback
        self.surface = Surface(ctx, particle_count=sp["particle_count"], hash_method=hs["method"],
                               kernel=sp.get("kernel", "poly6"), fmt=sp.get("format", "rgba32f"),
                               collision_filter=sp.get("collision_filter", True),
                               reseed_lost=sp.get("reseed_lost", False), seed=self.seed,
                               use_environment=fx.get("constraint", {}).get("environment", True),
                               timing=timing, hash_function=hs.get("function", "float"), **params)
        self.dt = self.surface.params()["dt"]
        if "monopole" in fx:   # issue 8: the Adaptive Monopole Approximation (3.8.4), hash method B
            approx.enable_cells(self.hash)
            approx.set_approx(self.surface, "ama")

        # -- sizes: the "auto" ones from the surface's area (surfpart.sizing)
        self.sizes = None
        self.size_updates = []
        self.warnings = []
        self._sizes_time = 0.0
        self._auto = self._auto_keys()
        if self._auto:
            self.sizes = self._measure_sizes()
        self.sprite_radius = self._resolved("sprite_radius")

        # -- distribution: objects exist only when the effect is on
        self.neighbours = None
        self.disperse_every = None
        if "repulsion" in fx:
            r = fx["repulsion"]
            disp = fx.get("dispersion", {})
            self.neighbours = Neighbours(
                self.surface, resolution=self._resolved("resolution"), radius=self._resolved("radius"),
                strength=self._resolved("strength"), damping=r["damping"],
                tangential=r.get("tangential", True), rotate_projection=r.get("rotate_projection", True),
                dispersion_factor=disp.get("factor", 0.5), seed=self.seed)
            if "dispersion" in fx:
                self.disperse_every = max(1, int(round(disp["interval"] / self.dt)))
        self.step_count = 0
        self.settle_record = None
        self.raycaster = None
        self.quality_records = []

        self._upload_atoms(force=True)
        self.surface.seed(self.atom_positions, seed=self.seed)
        self._last_stats = self._gpu_counters()

    # ------------------------------------------------------------------ sizes

    def _auto_keys(self):
        """The sizes the scene leaves "auto" (those of effects it runs)."""
        keys = set()
        if self.scene.camera["sprite_radius"] == AUTO:
            keys.add("sprite_radius")
        r = self.scene.effects.get("repulsion")
        if r is not None:
            keys |= {k for k in ("radius", "resolution", "strength") if r[k] == AUTO}
            if r["radius"] == 0.0 and "sprite_radius" in keys:
                keys.add("radius")      # 2 x an auto sprite radius
        return keys

    def _bounds(self):
        """The sphere of pass 1 (3.6.4): the atoms' bounding sphere grown by
        h + 1 (Neighbours.set_bounds_from_atoms)."""
        a = self.atom_positions.astype(np.float64)
        lo, hi = a.min(axis=0), a.max(axis=0)
        return (lo + hi) / 2, max(float(np.linalg.norm(hi - lo) / 2 + self.scene.surface["radius"] + 1.0), 1e-3)

    def _measure_sizes(self):
        """The iso-surface's area (surfpart.sizing.surface_area, from the
        field) and the rule's sizes for this particle count; None (and a
        warning) when F = T has no surface."""
        p = self.surface.params()
        area = sizing.surface_area(self.atom_positions, p["radius"], p["threshold"], p["scale"],
                                   self.scene.surface.get("kernel", "poly6"))
        if area <= 0.0:
            w = ("auto sizes: F = T has no surface (F < T everywhere), so the thesis' sizes are used "
                 "(sprite radius 0.35, h' 0.7, resolution 512, strength 1)")
            if w not in self.warnings:
                self.warnings.append(w)
            return None
        return sizing.auto_sizes(area, self.surface.count, self._bounds()[1], dt=self.dt,
                                 max_resolution=self.ctx.max_texture_size)

    def _resolved(self, key):
        """The value of a size: the scene's number, or the rule's for "auto"
        (the thesis' defaults when there is no surface to size by)."""
        fallback = {"sprite_radius": 0.35, "radius": 0.7, "resolution": 512, "strength": 1.0}
        if key == "sprite_radius":
            v = self.scene.camera["sprite_radius"]
        else:
            v = self.scene.effects["repulsion"][key]
        if key == "radius" and v == 0.0:
            return 2.0 * self._resolved("sprite_radius")
        if v != AUTO:
            return v
        if self.sizes is None:
            return fallback[key]
        if key == "resolution":
            # and pass 2's sprite of side 2 ceil(h' R / (2 bound)) + 2 within the
            # point size limit, whatever h' is (an explicit one may be large)
            bound = self._bounds()[1]
            most = ((self.ctx.info()["max_point_size"] - 2.0) / 2.0 - 1.0) * 2.0 * bound / self._resolved("radius")
            return int(max(sizing.MIN_RESOLUTION, min(self.sizes.resolution, math.floor(most))))
        return {"sprite_radius": self.sizes.sprite_radius, "radius": self.sizes.repulsion_radius,
                "strength": self.sizes.strength}[key]

    def _update_sizes(self):
        """Moving atoms: the area is measured again every SIZING_INTERVAL s
        of surface time; the sizes follow when d changed by more than
        SIZE_TOLERANCE or the position image would need another resolution
        (DEVIATIONS N-SIZE-3). Returns True when they changed."""
        if not self._auto or self.time - self._sizes_time < SIZING_INTERVAL - 1e-9:
            return False
        self._sizes_time = self.time
        new = self._measure_sizes()
        old = self.sizes
        if new is None or (old is not None and abs(new.spacing / old.spacing - 1.0) <= SIZE_TOLERANCE
                           and ("resolution" not in self._auto or new.resolution == old.resolution)):
            return False
        self.sizes = new
        self.sprite_radius = self._resolved("sprite_radius")
        if self.neighbours is not None:
            self.neighbours.set_sizes(
                radius=self._resolved("radius") if "radius" in self._auto else None,
                resolution=self._resolved("resolution") if "resolution" in self._auto else None,
                strength=self._resolved("strength") if "strength" in self._auto else None)
        self.size_updates.append({"frame": self.frame_index, **new.to_dict()})
        return True

    # ------------------------------------------------------------------ atoms

    def _upload_atoms(self, force=False):
        """Builds the hash of the atoms and uploads it (3.6.3): only when the
        atoms changed, or on the first frame."""
        if not (force or self.atoms_dynamic):
            return False
        self.hash_stats = self.hash.build(self.atom_positions, self.atom_velocities)
        self.surface.set_hash(self.hash)
        if self.neighbours is not None:
            self.neighbours.set_bounds(*self._bounds())
        return True

    def _move_atoms(self, n_steps):
        s = self.scripted
        if self.atoms is not None and n_steps > 0:
            self.atoms.step(n_steps)
            self.atom_positions = self.atoms.positions
            self.atom_velocities = self.atoms.velocities
            return True
        if s and n_steps > 0:
            dt = s.get("dt", self.dt) * n_steps
            t = self.time
            kind = s["kind"]
            if kind == "velocity":
                v = np.asarray(s["velocity"], np.float32)
                self.atom_positions = self.atom_positions + v * dt
                self.atom_velocities = np.broadcast_to(v, self.atom_positions.shape).copy()
            elif kind == "orbit":
                axis = np.asarray(s["axis"], np.float64)
                axis /= np.linalg.norm(axis)
                c = np.asarray(s["center"], np.float64)
                w = float(s["angular_speed"])
                ang = w * (t + dt)
                x0 = self.atom_positions0.astype(np.float64) - c
                # Rodrigues' rotation of the initial positions about the axis
                cos, sin = math.cos(ang), math.sin(ang)
                cr = np.cross(axis, x0)
                x = x0 * cos + cr * sin + np.outer(x0 @ axis, axis) * (1 - cos)
                self.atom_positions = (x + c).astype(np.float32)
                self.atom_velocities = (w * np.cross(axis, x)).astype(np.float32)
            elif kind == "keyframes":
                kf = s["keyframes"]
                times = np.array([k["time"] for k in kf])
                offs = np.array([k["offset"] for k in kf], np.float64)
                tt = t + dt
                off = np.array([np.interp(tt, times, offs[:, i]) for i in range(3)])
                i = int(np.clip(np.searchsorted(times, tt) - 1, 0, len(times) - 2)) if len(times) > 1 else 0
                vel = ((offs[i + 1] - offs[i]) / (times[i + 1] - times[i])
                       if len(times) > 1 and times[0] <= tt <= times[-1] else np.zeros(3))
                self.atom_positions = (self.atom_positions0 + off).astype(np.float32)
                self.atom_velocities = np.broadcast_to(vel, self.atom_positions.shape).astype(np.float32)
            return True
        return False

    def _sequence_frame(self):
        """One file per frame: the velocities the file gives, else the finite
        difference of the positions over one frame's time (backward from
        frame 1 on; forward into frame 1 for frame 0, whose atoms have no
        past). Frame 0 keeps its positions and uploads its velocities."""
        k, span = self.frame_index, self.dt * self.scene.steps_per_frame
        cur, vel = atom_frame(self.scene, k, velocities=True)
        if vel is None:
            if k == 0:
                vel = (atom_frame(self.scene, 1) - cur) / np.float32(span)
            else:
                vel = (cur - self.atom_positions) / np.float32(span)
        self.atom_velocities = np.ascontiguousarray(vel, np.float32)
        self.atom_positions = np.ascontiguousarray(cur, np.float32)
        return True

    # ------------------------------------------------------------------ GPU

    def _gpu_counters(self):
        s = self.surface.stats()
        n = self.neighbours.stats() if self.neighbours is not None else {}
        return {"draw_calls": s["draw_calls"], "bytes_uploaded": s["bytes_uploaded"],
                "bytes_read_back": s["bytes_read_back"] + self.surface.image_bytes_read,
                "constraint_ms": s["constraint_ms"],
                "render_ms": s["render_ms"], "upload_ms": s["upload_ms"],
                "search_ms": n.get("search_ms", 0.0), "integrate_ms": n.get("integrate_ms", 0.0),
                "dispersion_ms": n.get("dispersion_ms", 0.0)}

    def step_particles(self, n):
        """n surface steps: repulsion (passes 1-2, Eq 47), constraint (Eq 36)
        and dispersion when due (Figure 14 with Figure 15's step 2)."""
        passes = []
        if "constraint" not in self.scene.effects:
            return passes
        for _ in range(int(n)):
            if self.neighbours is not None:
                self.neighbours.step()
                passes += ["positions", "repulsion", "repulsion_integrate"]
            self.surface.step(1)
            passes.append("constraint")
            self.step_count += 1
            if self.disperse_every and self.step_count % self.disperse_every == 0:
                self.neighbours.disperse()
                passes.append("dispersion")
        return passes

    def settle(self, steps=None):
        """Surface steps before frame 0 (the seeds find the surface); their
        cost is kept apart from the frames' in summary()["settle"]."""
        steps = self.scene.settle_steps if steps is None else int(steps)
        t0 = _now()
        self.step_particles(steps)
        cur = self._gpu_counters()
        self.settle_record = {"steps": steps, "wall_ms": _now() - t0,
                              **{k: cur[k] - self._last_stats[k] for k in cur}}
        self._last_stats = cur

    def camera(self):
        c = dict(self.scene.camera)
        eye, target = c["eye"], c["target"]
        if c.get("auto_frame", True):
            a = self.atom_positions0.astype(np.float64)
            lo, hi = a.min(axis=0), a.max(axis=0)
            centre = (lo + hi) / 2
            rad = np.linalg.norm(hi - lo) / 2 + self.scene.surface["radius"]
            view = np.asarray(eye, np.float64) - np.asarray(target, np.float64)
            view = view / (np.linalg.norm(view) or 1.0)
            dist = rad / math.tan(math.radians(c["fov_y_degrees"]) / 2) * 1.05
            eye, target = tuple(centre + view * dist), tuple(centre)
        # an all-zero colour selects the C default (white): a requested black is 1e-6
        bg = tuple(c["background"]) if any(c["background"]) else (1e-6, 1e-6, 1e-6)
        return Camera(eye=tuple(eye), target=tuple(target), up=tuple(c["up"]),
                      fov_y_degrees=c["fov_y_degrees"], sprite_radius=self.sprite_radius,
                      mode=c["mode"], background=bg, density_ref=c.get("density_ref") or 1.0)

    def render(self):
        c = self.scene.camera
        return self.surface.render(self.camera(), c["width"], c["height"])

    def frame(self, render=True):
        """One frame: atoms, hash upload if they moved, the particle steps,
        the render. Returns (image or None, record)."""
        t0 = _now()
        moved = self._move_atoms(self.scene.atom_steps_per_frame)
        if self.sequence:
            moved = self._sequence_frame()
        t1 = _now()
        uploaded = self._upload_atoms() if moved else False
        resized = self._update_sizes() if moved else False
        t2 = _now()
        passes = (["hash_upload"] if uploaded else []) + (["resize"] if resized else []) + \
            self.step_particles(self.scene.steps_per_frame)
        image = None
        if render:
            image = self.render()
            passes.append("render")
        t3 = _now()
        cur = self._gpu_counters()
        delta = {k: cur[k] - self._last_stats[k] for k in cur}
        self._last_stats = cur
        rec = {"frame": self.frame_index, "passes": passes,
               "pass_counts": {p: passes.count(p) for p in dict.fromkeys(passes)},
               "draw_calls": delta["draw_calls"], "bytes_uploaded": delta["bytes_uploaded"],
               "bytes_read_back": delta["bytes_read_back"],
               "ms": {"atoms_cpu": t1 - t0, "hash_build_and_upload": t2 - t1,
                      "constraint": delta["constraint_ms"], "repulsion_search": delta["search_ms"],
                      "repulsion_integrate": delta["integrate_ms"],
                      "dispersion": delta["dispersion_ms"], "render": delta["render_ms"],
                      "frame_total": t3 - t0}}
        self.report.append(rec)
        q = self.scene.quality_every
        if q and ((self.frame_index + 1) % q == 0 or self.frame_index + 1 == self.scene.frames):
            # after the frame's clock and counters: its readbacks and passes
            # are the measure's, not the frame's
            qrec = {"frame": self.frame_index, **self.quality()}
            after = self._gpu_counters()
            qrec["bytes_read_back"] = after["bytes_read_back"] - cur["bytes_read_back"]
            self._last_stats = after
            self.quality_records.append(qrec)
        self.frame_index += 1
        self.time += self.dt * self.scene.steps_per_frame
        return image, rec

    def summary(self):
        """Totals over the frames run so far."""
        tot = {"frames": len(self.report), "draw_calls": 0, "bytes_uploaded": 0, "bytes_read_back": 0,
               "pass_counts": {}, "ms": {}}
        for r in self.report:
            for k in ("draw_calls", "bytes_uploaded", "bytes_read_back"):
                tot[k] += r[k]
            for p, c in r["pass_counts"].items():
                tot["pass_counts"][p] = tot["pass_counts"].get(p, 0) + c
            for k, v in r["ms"].items():
                tot["ms"][k] = tot["ms"].get(k, 0.0) + v
        tot["effects"] = self.effects
        tot["objects"] = {"atoms_sph": self.atoms is not None, "neighbours": self.neighbours is not None,
                          "dispersion_program": bool(self.neighbours is not None
                                                     and self.neighbours.stats()["dispersion_events"])}
        tot["hash"] = dict(self.hash_stats)
        tot["settle"] = self.settle_record
        tot["sizes"] = self.size_report()
        if self.quality_records:
            tot["quality"] = list(self.quality_records)
        if self.warnings:
            tot["warnings"] = list(self.warnings)
        return tot

    def size_report(self):
        """The sizes in use, which are "auto", the rule's values and their
        updates (for stats.json)."""
        out = {"auto": sorted(self._auto), "sprite_radius": self.sprite_radius}
        if self.neighbours is not None:
            d = self.neighbours.desc
            out.update(repulsion_radius=d["radius"], resolution=d["resolution"], strength=d["strength"],
                       max_speed=d["max_speed"])
        if self.sizes is not None:
            out["rule"] = self.sizes.to_dict()
            out["updates"] = list(self.size_updates)
        return out

    def quality(self, want=("coverage", "evenness", "residual")):
        """Coverage of the visible iso-surface, nearest-neighbour evenness
        and residual of the current state at the scene's camera
        (surfpart.quality; readbacks, only when asked)."""
        if "coverage" in want and self.raycaster is None:
            self.raycaster = quality.Raycaster(self.surface)
        c = self.scene.camera
        return quality.measure(self.surface, self.raycaster, self.camera(), c["width"], c["height"],
                               self.atom_positions, want)

    def state(self):
        """Particle and atom arrays (a readback: for --dump and measures)."""
        st = self.surface.read()
        st["atom_positions"] = self.atom_positions.copy()
        st["atom_velocities"] = self.atom_velocities.copy()
        return st

    def release(self):
        for o in (self.raycaster, self.neighbours, self.surface, self.hash, self.atoms):
            if o is not None:
                o.release()
        self.raycaster = self.neighbours = self.surface = self.atoms = None
