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

Every frame appends a record to `report`: the passes that ran, draw calls,
bytes uploaded and read back, and milliseconds per stage (GPU stages timed
with glFinish and a monotonic clock, the only honest clock on llvmpipe).
"""
import math
import time

import numpy as np

from . import _lib, approx, frames
from .framing import frame_camera
from .neighbours import Neighbours
from .spatial_hash import SpatialHash
from .scene import atom_frame_data, initial_atoms, sm3_departures
from .surface import Camera, Surface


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
        self._file_frame = None
        if scene.atoms.get("sequence"):
            # frame 0 of a sequence: its velocities in the surface clock (frames.py)
            self._file_frame = atom_frame_data(scene, 0)
            vel, _ = frames.frame_velocities(None, self._file_frame, scene.atoms["velocities_from"],
                                             scene.atoms["frame_time"], scene.seconds_per_frame)
        self.measure_each_frame = bool(scene.measure)
        self.atom_positions = np.ascontiguousarray(pos, np.float32)
        self.atom_velocities = np.ascontiguousarray(vel, np.float32)
        self.atom_positions0 = self.atom_positions.copy()

        # -- atoms: an SPH object only when an atom effect is on
        self.atoms = frames.atoms_for_scene(scene, self.atom_positions, self.atom_velocities)
        self.scripted = fx.get("scripted_motion")
        self.atoms_dynamic = bool(self.atoms is not None or self.scripted
                                  or scene.atoms.get("sequence"))

        # -- hash (always: the constraint and the bounds need the atoms)
        hs = scene.hash
        radius = scene.surface["radius"]
        size = hs["hash_size"]
        if size is None:          # atoms.particle_radius without hash.hash_size: sized from the atoms
            size = frames.scene_hash_size(scene, self.atom_positions, radius if hs["method"] != "B" else 0.0,
                                          hs["cell_size"])
        self.hash_size = size
        self.hash = SpatialHash(method=hs["method"], hash_size=size, cell_size=hs["cell_size"],
                                offset=hs["offset"], radius=radius, hash_function=hs["function"])

        # -- surface particles
        sp = scene.surface
        params = {k: sp[k] for k in ("radius", "threshold", "feedback", "dt", "max_step")}
        self.surface = Surface(ctx, particle_count=sp["particle_count"], hash_method=hs["method"],
                               kernel=sp.get("kernel", "poly6"), fmt=sp.get("format", "rgba32f"),
                               collision_filter=sp.get("collision_filter", True),
                               reseed_lost=sp.get("reseed_lost", False), seed=self.seed,
                               use_environment=fx.get("constraint", {}).get("environment", True),
                               timing=timing, hash_function=hs.get("function", "float"),
                               atoms_at_rest=bool(sp.get("atoms_at_rest") or scene.atoms.get("sequence")),
                               **params)
        self.dt = self.surface.params()["dt"]
        if "monopole" in fx:   # issue 8: the Adaptive Monopole Approximation (3.8.4), hash method B
            approx.enable_cells(self.hash)
            approx.set_approx(self.surface, "ama")

        # -- distribution: objects exist only when the effect is on
        self.neighbours = None
        self.disperse_every = None
        if "repulsion" in fx:
            r = fx["repulsion"]
            disp = fx.get("dispersion", {})
            self.neighbours = Neighbours(
                self.surface, resolution=r["resolution"], radius=r["radius"], strength=r["strength"],
                damping=r["damping"], tangential=r["tangential"], rotate_projection=r["rotate_projection"],
                dispersion_factor=disp.get("factor"), seed=self.seed, accumulate=r["accumulate"],
                speed_limit=r["speed_limit"], own_pixel=r["own_pixel"],
                dispersion_tangent_plane=not disp.get("tilt_inward", True))
            if "dispersion" in fx:
                self.disperse_every = max(1, int(round(disp["interval"] / self.dt)))
        self.step_count = 0
        self.settle_record = None

        self._upload_atoms(force=True)
        self.surface.seed(self.atom_positions, seed=self.seed)
        r = scene.atoms.get("particle_radius")
        if r is not None:     # a volume of SPH atoms: start the particles at its surface
            near = frames.surface_seeds(self.atom_positions, radius, self.surface.count, r, seed=self.seed)
            if near is not None:
                self.surface.write(positions=near)
        self._last_stats = self._gpu_counters()

    # ------------------------------------------------------------------ atoms

    def _upload_atoms(self, force=False):
        """Builds the hash of the atoms and uploads it (3.6.3): only when the
        atoms changed, or on the first frame."""
        if not (force or self.atoms_dynamic):
            return False
        self.hash_stats = self.hash.build(self.atom_positions, self.atom_velocities)
        self.surface.set_hash(self.hash)
        if self.neighbours is not None:
            self.neighbours.set_bounds_from_atoms(
                self.atom_positions, margin=self.scene.surface["radius"] + 1.0)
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

    def _next_file_frame(self):
        """Reads this frame's atom file of a sequence; returns the fraction
        of atoms whose velocity came from the file or a match."""
        sc = self.scene
        cur = atom_frame_data(sc, self.frame_index)
        vel, matched = frames.frame_velocities(self._file_frame, cur, sc.atoms["velocities_from"],
                                               sc.atoms["frame_time"], sc.seconds_per_frame)
        self._file_frame = cur
        self.atom_positions = np.ascontiguousarray(cur["positions"], np.float32)
        self.atom_velocities = np.ascontiguousarray(vel, np.float32)
        return matched

    def measure(self):
        """The per-frame measures of the run report (a readback of the
        particle state): the residual |F - T| / T of Eq 36 over the particles
        not lost (F as the constraint pass last evaluated it, the velocity
        texture's w), the lost fraction; and the place where issue 14's
        coverage and evenness measures join the record (None until then)."""
        st = self.surface.read(("position", "velocity"))
        T = float(self.surface.params()["threshold"])
        live = st["status"] != 1
        res = np.abs(st["F"][live].astype(np.float64) - T) / T
        q = np.percentile(res, [50, 95]) if len(res) else (float("nan"), float("nan"))
        return {"residual": float(res.mean()) if len(res) else float("nan"),
                "residual_median": float(q[0]), "residual_p95": float(q[1]),
                "residual_max": float(res.max()) if len(res) else float("nan"),
                "within_1e-3": float((res < 1e-3).mean()) if len(res) else 0.0,
                "lost_fraction": float(1.0 - live.mean()),
                # issue 14 (surfpart.quality): coverage of the iso-surface's visible
                # pixels and the particles' evenness join here
                "coverage": None, "evenness": None}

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

    def step_particles(self, n, distribute=None):
        """n surface steps: repulsion (passes 1-2, Eq 47), constraint (Eq 36)
        and dispersion when due (Figure 14 with Figure 15's step 2). With
        `distribute` < n, only the first `distribute` steps run the
        distribution passes; the rest are constraint steps with P_repulsion
        cleared (scene.distribution_steps_per_frame)."""
        passes = []
        if "constraint" not in self.scene.effects:
            return passes
        k = int(n) if distribute is None else min(int(distribute), int(n))
        for i in range(int(n)):
            if self.neighbours is not None and i == k and k > 0:
                self.surface.clear_repulsion()
            if self.neighbours is not None and i < k:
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
        c = self.scene.camera
        look = dict(up=tuple(c["up"]), sprite_radius=c["sprite_radius"], mode=c["mode"],
                    background=tuple(c["background"]), density_ref=c["density_ref"])
        if c["auto_frame"]:
            view = np.asarray(c["eye"], np.float64) - np.asarray(c["target"], np.float64)
            return frame_camera(self.atom_positions0, self.scene.surface["radius"], view=view,
                                fov_y_degrees=c["fov_y_degrees"], **look)
        return Camera(eye=tuple(c["eye"]), target=tuple(c["target"]), fov_y_degrees=c["fov_y_degrees"], **look)

    def render(self):
        c = self.scene.camera
        return self.surface.render(self.camera(), c["width"], c["height"])

    def frame(self, render=True):
        """One frame: atoms, hash upload if they moved, the particle steps,
        the render. Returns (image or None, record)."""
        t0 = _now()
        moved = self._move_atoms(self.scene.atom_steps_per_frame)
        matched = None
        if self.scene.atoms.get("sequence") and self.frame_index > 0:
            # one file per frame (issue 17): the count may change; velocities
            # from the files or from differences, matched by id (frames.py)
            matched = self._next_file_frame()
            moved = True
        t1 = _now()
        uploaded = self._upload_atoms() if moved else False
        t2 = _now()
        passes = (["hash_upload"] if uploaded else []) + self.step_particles(
            self.scene.steps_per_frame, self.scene.distribution_steps_per_frame)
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
        if matched is not None:
            rec["atoms"] = {"count": len(self.atom_positions), "velocities_matched": matched}
        if self.measure_each_frame:
            t4 = _now()
            rec["measures"] = self.measure()
            rec["ms"]["measure_readback"] = _now() - t4
        self.report.append(rec)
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
        tot["variant"] = self.scene.variant
        tot["sm3_profile_departures"] = sm3_departures(self.scene)   # docs/SM3_PROFILE.md
        tot["settle"] = self.settle_record
        return tot

    def state(self):
        """Particle and atom arrays (a readback: for --dump and measures)."""
        st = self.surface.read()
        st["atom_positions"] = self.atom_positions.copy()
        st["atom_velocities"] = self.atom_velocities.copy()
        return st

    def release(self):
        for o in (self.neighbours, self.surface, self.hash, self.atoms):
            if o is not None:
                o.release()
        self.neighbours = self.surface = self.atoms = None
