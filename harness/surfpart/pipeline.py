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

from . import _lib, approx, params, probes, quality, seeding, sequence, sizing, vertex_order
from .camera_framing import bounding_sphere, frame_camera
from .errors import InvalidArgumentError
from .neighbours import Neighbours
from .spatial_hash import SpatialHash
from .scene import (AUTO, SceneError, atom_frame_data, initial_atoms, repulsion_radius, scripted_motion,
                    sm3_departures)
from .surface import Camera, Surface

# Moving atoms: the surface area is measured again at most this often (surface
# seconds), and the sizes change when the spacing d moved by more than
# SIZE_TOLERANCE (DEVIATIONS N-SIZE-3).
SIZING_INTERVAL = 0.5
SIZE_TOLERANCE = 0.02
# The library's row (surfpart.params) of each size that may be "auto": its
# default (the thesis' value, 3.7.1-3.7.3) stands in where F = T has no
# surface to size by, and its bounds hold the rule's value.
_SIZE_ROWS = {"sprite_radius": ("sp_camera", "sprite_radius"), "radius": ("sp_neighbours_desc", "radius"),
              "resolution": ("sp_neighbours_desc", "resolution"), "strength": ("sp_neighbours_desc", "strength")}
_SIZE_KEYS = {"sprite_radius": "camera.sprite_radius", "radius": "effects.repulsion.radius",
              "resolution": "effects.repulsion.resolution", "strength": "effects.repulsion.strength"}


def fallback_size(key):
    """The size `key` ("sprite_radius", "radius", "resolution", "strength")
    where there is no surface to size by: the library's default."""
    return params.param(*_SIZE_ROWS[key]).default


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
        self.profile = {}       # ms of the stages before frame 0 (summary()["first_frame"])
        t_start = _now()
        fx = scene.effects
        self.effects = sorted(fx)
        pos, vel = initial_atoms(scene)
        self._file_frame = None
        if scene.atoms["sequence"]:
            self._file_frame = atom_frame_data(scene, 0)   # the first frame() sets its velocities
        self.atom_positions = np.ascontiguousarray(pos, np.float32)
        self.atom_positions0 = self.atom_positions.copy()
        self._check_framing()
        # what the hash carries: the atoms are held until the first frame moves them
        self.atom_velocities = np.zeros_like(self.atom_positions)

        # -- atoms: an SPH object only when an atom effect is on and steps them
        steps_atoms = scene.atom_steps_per_frame > 0
        self.atoms = sequence.atoms_for_scene(scene, self.atom_positions, vel) if steps_atoms else None
        self.scripted = fx.get("scripted_motion") if steps_atoms else None
        self.sequence = scene.atoms["sequence"] and scene.frames > 1
        self.atoms_dynamic = bool(self.atoms is not None or self.scripted or self.sequence)
        # atoms that do not move by SPH steps or a script: the droplet rule's copies (N-DROPLET)
        self._droplets = self.atoms is None and not self.scripted
        self.droplet_copies = 0
        # a sequence's frame whose atoms (positions and velocities) are those
        # its field was last made of keeps that field: no droplet rule again,
        # no hash build (_next_file_frame)
        self._field_source = (self.atom_positions, self.atom_velocities) if self.sequence else None
        if self._droplets:
            self.atom_positions, _, self.droplet_copies = sequence.field_atoms(scene, self.atom_positions)
            self.atom_velocities = np.zeros_like(self.atom_positions)

        # -- hash (always: the constraint and the bounds need the atoms)
        hs = scene.hash
        radius = scene.surface["radius"]
        size = hs["hash_size"]
        if size is None:          # atoms.particle_radius without hash.hash_size: sized from the atoms
            size = sequence.scene_hash_size(scene, self.atom_positions, radius if hs["method"] != "B" else 0.0,
                                          hs["cell_size"])
        self.hash_size = size
        self.hash = SpatialHash(method=hs["method"], hash_size=size, cell_size=hs["cell_size"],
                                offset=hs["offset"], radius=radius, hash_function=hs["function"])

        # -- surface particles
        sp = scene.surface
        params = {k: sp[k] for k in ("radius", "threshold", "feedback", "dt", "max_step")}
        self.surface = Surface(ctx, particle_count=sp["particle_count"], hash_method=hs["method"],
                               kernel=sp["kernel"], fmt=sp["format"], collision_filter=sp["collision_filter"],
                               reseed_lost=sp["reseed_lost"], seed=self.seed,
                               use_environment=fx["constraint"]["environment"] if "constraint" in fx else True,
                               timing=timing, hash_function=hs["function"],
                               atoms_at_rest=sp["atoms_at_rest"] or scene.atoms["sequence"],
                               **params)
        self.dt = self.surface.params()["dt"]
        if "monopole" in fx:   # the Adaptive Monopole Approximation (3.8.4), hash method B
            approx.enable_cells(self.hash)
            approx.set_approx(self.surface, "ama")

        # -- the particles' storage order (csrc/vertex_order.c; docs/COMPUTE.md, "Vertex order")
        self.vertex_order = sp["vertex_order"]
        vertex_order.for_scene(self.surface, sp, self.atom_positions, self.seed)

        # -- sizes: the "auto" ones from the surface's area (surfpart.sizing)
        self.sizes = None
        self.size_updates = []
        self.warnings = []
        self._sizes_time = 0.0
        self._auto = self._auto_keys()
        self._grid_spacing = None
        if scene.atoms.get("particle_radius") is not None:   # the coarser grid at a simulation's scale
            self._grid_spacing = radius / sizing.SCALE_VOXELS_PER_RADIUS
        t = _now()
        if self._auto:
            self.sizes = self._measure_sizes()
        # with the mesh the count rule made in sequence_scene (the cache's) counted here
        sizing_own = _now() - t
        self.profile["sizing_ms"] = sizing_own + (sizing.LAST_MESH["ms"] if self._auto and
                                                  sizing.LAST_MESH["cached"] else 0.0)
        self.sprite_radius = self._resolved("sprite_radius")

        # -- distribution: objects exist only when the effect is on
        self.neighbours = None
        self.disperse_every = None
        if "repulsion" in fx:
            r = fx["repulsion"]
            disp = fx.get("dispersion")      # None: off (no dispersion pass, the library's factor)
            self.neighbours = Neighbours(
                self.surface, resolution=self._resolved("resolution"), radius=self._resolved("radius"),
                strength=self._resolved("strength"), damping=r["damping"], tangential=r["tangential"],
                rotate_projection=r["rotate_projection"], dispersion_factor=disp["factor"] if disp else None, seed=self.seed,
                accumulate=r["accumulate"], speed_limit=r["speed_limit"], own_pixel=r["own_pixel"],
                search=r["search"], layers=r["layers"], pass1=r["pass1"],
                dispersion_tangent_plane=bool(disp) and not disp["tilt_inward"],
                dispersion_placement=disp["placement"] if disp else "boundary")
            if "dispersion" in fx:
                self.disperse_every = max(1, int(round(disp["interval"] / self.dt)))
        # -- probes for components no particle has found (N-PROBE-1)
        if "probes" in fx:
            self._set_probe(initial=True)
        self.step_count = 0
        self.settle_record = None
        self.raycaster = None
        self.quality_records = []

        self.profile["setup_ms"] = _now() - t_start - sizing_own
        self._upload_atoms(force=True)
        self.profile["hash_build_ms"] = self.hash_stats["build_ms"]
        self.profile["hash_upload_ms"] = self._upload_ms
        t = _now()
        self.seed_method = self._seed_particles()
        self.profile["seeding_ms"] = _now() - t
        self._last_stats = self._gpu_counters()

    def _seed_particles(self):
        """The thesis' seeds (random inside the atoms, csrc/surface.c); for a
        volume of SPH atoms (atoms.particle_radius) the particles start on
        the surface instead: spread over the sizes' mesh of F = T
        (surfpart.seeding, N-SEED-MESH), else (no mesh: explicit sizes)
        next to the surface atoms (sequence.surface_seeds, N-SEED-SURFACE).
        Returns the method used."""
        self.surface.seed(self.atom_positions, seed=self.seed)
        r = self.scene.atoms.get("particle_radius")
        if r is None:
            return "atoms"
        p = self.surface.params()
        n = self.surface.count
        verts, faces, area = sizing.surface_mesh(self.atom_positions, p["radius"], p["threshold"], p["scale"],
                                                 self.scene.surface.get("kernel", "poly6"), self._grid_spacing)
        if area > 0.0:
            # the adaptive count (N-ADAPT-1) starts with size_count() alive, the first slots:
            # those are spread at their own spacing, the dead slots repeat them
            m = min(self.size_count(), n)
            near = seeding.mesh_seeds(verts, faces, m, sizing.even_spacing(area, m), seed=self.seed)
            if near is not None:
                # stored in Morton order: neighbouring texels, neighbouring particles (N-SEED-MESH)
                near = near[vertex_order.morton_permutation(near, seeding.SEED_ORDER)]
                self.surface.write(positions=np.resize(near, (n, 3)))
                return "mesh"
        near = sequence.surface_seeds(self.atom_positions, p["radius"], n, r, seed=self.seed)
        if near is None:
            return "atoms"
        self.surface.write(positions=near)
        return "surface_atoms"

    def _check_framing(self):
        """An auto-framed camera the library would refuse (eye and target
        one float32 apart: a small atom set far from the origin), refused
        before any pass reads the atoms: SceneError naming camera.auto_frame."""
        c = self.scene.camera
        if not c["auto_frame"]:
            return
        view = np.asarray(c["eye"], np.float64) - np.asarray(c["target"], np.float64)
        try:
            frame_camera(self.atom_positions0, self.scene.surface["radius"], view=view,
                         fov_y_degrees=c["fov_y_degrees"])
        except InvalidArgumentError as exc:
            raise SceneError(f"{self.scene.path}: camera.auto_frame = true: {exc}", self.scene.path,
                             "camera.auto_frame") from None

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
                keys.add("radius")      # follows an auto sprite radius (scene.repulsion_radius)
        return keys

    def _bounds(self):
        """The sphere of pass 1 (3.6.4): the atoms' bounding sphere grown by
        h + 1 (Neighbours.set_bounds_from_atoms)."""
        centre, radius = bounding_sphere(self.atom_positions, self.scene.surface["radius"] + 1.0)
        return centre, max(radius, 1e-3)

    def _measure_sizes(self):
        """The iso-surface's area (surfpart.sizing.surface_area, from the
        field) and the rule's sizes for this particle count; None (and a
        warning) when F = T has no surface."""
        p = self.surface.params()
        area = sizing.surface_area(self.atom_positions, p["radius"], p["threshold"], p["scale"],
                                   self.scene.surface["kernel"], self._grid_spacing)
        if area <= 0.0:
            w = (f"auto sizes: F = T has no surface (F < T everywhere), so the thesis' sizes are used "
                 f"(sprite radius {fallback_size('sprite_radius'):g}, h' {fallback_size('radius'):g}, "
                 f"resolution {fallback_size('resolution')}, strength {fallback_size('strength'):g})")
            if w not in self.warnings:
                self.warnings.append(w)
            return None
        sizes = sizing.auto_sizes(area, self.size_count(), self._bounds()[1], dt=self.dt,
                                  max_resolution=min(self.ctx.max_texture_size, sizing.AUTO_MAX_RESOLUTION))
        if sizes.resolution_clamped and sizes.resolution > sizing.MIN_RESOLUTION and "resolution" in self._auto:
            w = (f"auto sizes: effects.repulsion.resolution is clamped to {sizes.resolution} pixels (the rule's "
                 f"{sizing.PIXELS_PER_D:g} pixels per spacing d across the atoms' bounding sphere of radius "
                 f"{self._bounds()[1]:.4g} asks for more): the search sees the particles coarser than the rule; "
                 f"set effects.repulsion.resolution for a larger image")
            if w not in self.warnings:
                self.warnings.append(w)
        return sizes

    def adaptive(self):
        """True when effects.probes adapts the count (N-ADAPT-1)."""
        return "probes" in self.scene.effects and self.scene.effects["probes"]["adapt"]

    def size_count(self):
        """The count the sizes are made for: the particle count, or with an
        adaptive count the initial one (half the budget by default)."""
        if not self.adaptive():
            return self.surface.count
        return self.scene.effects["probes"]["initial_count"] or max(1, self.surface.count // 2)

    def _resolved(self, key):
        """The value of a size: the scene's number, or the rule's for "auto"
        (the thesis' defaults when there is no surface to size by)."""
        if key == "sprite_radius":
            v = self.scene.camera["sprite_radius"]
        else:
            v = self.scene.effects["repulsion"][key]
        if key == "radius" and v != AUTO:
            return repulsion_radius(v, self._resolved("sprite_radius"))
        if v != AUTO:
            return v
        if self.sizes is None:
            return fallback_size(key)
        return self._within_bounds(key, self._rule_size(key))

    def _within_bounds(self, key, v):
        """An "auto" size the rule gave, checked against the library's bounds
        before any object takes it: SceneError naming the scene key."""
        p = params.param(*_SIZE_ROWS[key])
        if not p.contains(v):
            name, sz = _SIZE_KEYS[key], self.sizes
            raise SceneError(f"{self.scene.path}: {name} = \"auto\": the sizing rule (N-SIZE-2) gives {v:.6g} "
                             f"for this surface (area {sz.area:.6g}, even spacing d = {sz.spacing:.6g} for "
                             f"{sz.count} particles), which {p.bound_text()}: give {name} a number",
                             self.scene.path, name)
        return v

    def _rule_size(self, key):
        """The sizing rule's value of an "auto" size (self.sizes)."""
        if key == "resolution":
            # and pass 2's sprite of side 2 ceil(h' R / (2 bound)) + 2 within the
            # point size limit, whatever h' is (an explicit one may be large)
            bound = self._bounds()[1]
            most = ((self.ctx.info()["max_point_size"] - 2.0) / 2.0 - 1.0) * 2.0 * bound / self._resolved("radius")
            return int(max(sizing.MIN_RESOLUTION, min(self.sizes.resolution, math.floor(most))))
        return {"sprite_radius": self.sizes.sprite_radius, "radius": self.sizes.repulsion_radius,
                "strength": self.sizes.strength}[key]

    def spacing(self):
        """The even spacing d the sizes follow: the rule's (auto sizes), else
        the one the sprite radius stands for (sprite = SPRITE_PER_D d)."""
        if self.sizes is not None:
            return float(self.sizes.spacing)
        return float(self.sprite_radius) / sizing.SPRITE_PER_D

    def _set_probe(self, initial=False):
        p = self.scene.effects["probes"]
        kw = {}
        if p["adapt"]:
            nd = self.neighbours.desc
            even = probes.even_density(self.spacing(), nd["radius"], nd["strength"])
            kw = dict(adapt_rate=p["rate"], death_sigma=p["death"] * even, fission_sigma=p["fission"] * even,
                      alive=self.size_count() if initial else 0)
        probes.set_probe(self.surface, probes_per_step=p["per_step"], cell_size=p["cell_per_d"] * self.spacing(),
                         newton_steps=p["newton_steps"], accept_below=probes.accept_below(p["fill"], p["cell_per_d"]),
                         **kw)

    def _update_sizes(self):
        """Moving atoms: the area is measured again every SIZING_INTERVAL s
        of surface time; the sizes follow when d changed by more than
        SIZE_TOLERANCE or the position image would need another resolution
        (DEVIATIONS N-SIZE-3). Returns True when they changed."""
        if not self._auto or self.time - self._sizes_time < SIZING_INTERVAL - 1e-9:
            return False
        if self.adaptive():     # the count follows the surface; the spacing d stays (N-ADAPT-1)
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
        if "probes" in self.scene.effects:
            self._set_probe()
        self.size_updates.append({"frame": self.frame_index, **new.to_dict()})
        return True

    # ------------------------------------------------------------------ atoms

    def _upload_atoms(self, force=False):
        """Builds the hash of the atoms and uploads it (3.6.3): only when the
        atoms changed, or on the first frame."""
        if not (force or self.atoms_dynamic):
            return False
        self.hash_stats = self.hash.build(self.atom_positions, self.atom_velocities)
        t = _now()
        self.surface.set_hash(self.hash)
        self._upload_ms = _now() - t
        if self.neighbours is not None:
            self.neighbours.set_bounds(*self._bounds())
        if self.atoms_dynamic:     # the vertex order's grid follows the atoms
            vertex_order.for_scene(self.surface, self.scene.surface, self.atom_positions, self.seed)
        return True

    def _move_atoms(self, n_steps):
        s = self.scripted
        if self.atoms is not None and n_steps > 0:
            self.atoms.step(n_steps)
            self.atom_positions = self.atoms.positions
            self.atom_velocities = self.atoms.velocities
            return True
        if s and n_steps > 0:
            # the script's formula at the end of these steps (scene.scripted_motion)
            t = self.time + s["dt"] * n_steps
            self.atom_positions, self.atom_velocities = scripted_motion(self.scene, self.atom_positions0, t)
            return True
        return False

    def _next_file_frame(self):
        """The atoms of this frame of a sequence and the velocities the hash
        carries for them (sequence.frame_velocities): the files', or the
        difference of positions from the last frame (matched by id where the
        files carry ids). The atoms rest during a frame and jump between
        frames (DEVIATIONS N-SEQ-VELOCITY), so frame 0, which no jump led
        into, carries zero velocities unless its file gives them. Returns
        (the fraction of atoms whose velocity came from a file or a match,
        whether the atoms changed): a frame whose positions and velocities
        equal, bit for bit, those the field was last made of (frame 0 after
        the constructor's upload, a resting or repeated frame) keeps the
        atoms with their droplet copies and the hash as they are, which is
        what building them again would give."""
        sc, k = self.scene, self.frame_index
        a = sc.atoms
        cur = self._file_frame if k == 0 else atom_frame_data(sc, k)
        vel, matched = sequence.frame_velocities(None if k == 0 else self._file_frame, cur, a["velocities_from"],
                                               a["frame_time"], sc.seconds_per_frame)
        self._file_frame = cur
        pos = np.ascontiguousarray(cur["positions"], np.float32)
        vel = np.ascontiguousarray(vel, np.float32)
        last = self._field_source
        if last is not None and np.array_equal(pos, last[0]) and np.array_equal(vel, last[1]):
            return matched, False
        self._field_source = (pos, vel)
        self.atom_positions, self.atom_velocities = pos, vel
        if self._droplets:
            self.atom_positions, self.atom_velocities, self.droplet_copies = sequence.field_atoms(
                sc, self.atom_positions, self.atom_velocities)
        return matched, True


    # ------------------------------------------------------------------ GPU

    def _gpu_counters(self):
        s = self.surface.stats()
        n = self.neighbours.stats() if self.neighbours is not None else {}
        return {"draw_calls": s["draw_calls"], "bytes_uploaded": s["bytes_uploaded"],
                "bytes_read_back": s["bytes_read_back"] + self.surface.image_bytes_read,
                "constraint_ms": s["constraint_ms"],
                "render_ms": s["render_ms"], "upload_ms": s["upload_ms"],
                "search_ms": n.get("search_ms", 0.0), "integrate_ms": n.get("integrate_ms", 0.0),
                "dispersion_ms": n.get("dispersion_ms", 0.0),
                "reorder_ms": vertex_order.get_vertex_order(self.surface)[1]["reorder_ms"]}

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
                passes += self.neighbours.passes
            self.surface.step(1)
            passes.append("constraint")
            self.step_count += 1
            if self.disperse_every and self.step_count % self.disperse_every == 0:
                self.neighbours.disperse()
                passes.append("dispersion")
        return passes

    def settle(self, steps=None, distribute=None):
        """Surface steps before frame 0 (the seeds find the surface); their
        cost is kept apart from the frames' in summary()["settle"]. Seeds
        spread on the mesh (N-SEED-MESH) are as even as the repulsion makes
        them, so their settle steps are constraint steps only (distribute =
        0), unless `distribute` says how many also run the repulsion."""
        steps = self.scene.settle_steps if steps is None else int(steps)
        if distribute is None and self.seed_method == "mesh":
            distribute = 0
        t0 = _now()
        self.step_particles(steps, distribute)
        cur = self._gpu_counters()
        self.settle_record = {"steps": steps, "wall_ms": _now() - t0,
                              **{k: cur[k] - self._last_stats[k] for k in cur}}
        self._last_stats = cur

    def camera(self):
        c = self.scene.camera
        look = dict(up=tuple(c["up"]), sprite_radius=self.sprite_radius, mode=c["mode"],
                    background=tuple(c["background"]), density_ref=c["density_ref"],
                    rasteriser=c["rasteriser"])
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
        if self.sequence:
            # one file per frame: the count may change; velocities
            # from the files or from differences, matched by id (surfpart.sequence)
            matched, moved = self._next_file_frame()
        t1 = _now()
        uploaded = self._upload_atoms() if moved else False
        t_sizes = _now()
        # (a sequence's sizes keep their own clock, whether its atoms changed or not)
        resized = self._update_sizes() if moved or self.sequence else False
        t2 = _now()
        passes = (["hash_upload"] if uploaded else []) + (["resize"] if resized else []) + \
            self.step_particles(self.scene.steps_per_frame, self.scene.distribution_steps_per_frame)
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
               "ms": {"atoms_cpu": t1 - t0, "hash_build_and_upload": t_sizes - t1, "sizes": t2 - t_sizes,
                      "constraint": delta["constraint_ms"], "repulsion_search": delta["search_ms"],
                      "repulsion_integrate": delta["integrate_ms"],
                      "dispersion": delta["dispersion_ms"], "vertex_order": delta["reorder_ms"],
                      "render": delta["render_ms"],
                      "frame_total": t3 - t0}}
        if matched is not None:
            rec["atoms"] = {"count": len(self.atom_positions) - self.droplet_copies, "velocities_matched": matched,
                            "droplet_copies": self.droplet_copies}
        q = self.scene.quality_every
        if q and ((self.frame_index + 1) % q == 0 or self.frame_index + 1 == self.scene.frames):
            # after the frame's clock and counters: its readbacks and passes
            # are the measure's, not the frame's
            t4 = _now()
            qrec = self.quality()
            after = self._gpu_counters()
            qrec["bytes_read_back"] = after["bytes_read_back"] - cur["bytes_read_back"]
            qrec["ms"] = _now() - t4
            self._last_stats = after
            rec["quality"] = qrec
            self.quality_records.append({"frame": self.frame_index, **qrec})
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
        tot["vertex_order"] = vertex_order.report(self.surface)
        tot["settle"] = self.settle_record
        tot["first_frame"] = self.first_frame_profile()
        tot["sizes"] = self.size_report()
        if self.quality_records:
            tot["quality"] = list(self.quality_records)
        if self.warnings:
            tot["warnings"] = list(self.warnings)
        return tot

    def first_frame_profile(self):
        """Milliseconds of the stages before frame 0 and of frame 0 itself:
        sizing (the field grid, marching cubes, the sizes), setup (objects,
        programs), hash build and upload, seeding, the settle steps split by
        pass, frame 0's passes and its quality measures (when due), and
        their sum (total_ms: the first frame's time from the scene)."""
        out = {k: self.profile.get(k, 0.0) for k in ("sizing_ms", "setup_ms", "hash_build_ms",
                                                       "hash_upload_ms", "seeding_ms")}
        out["seed_method"] = getattr(self, "seed_method", None)
        st = self.settle_record or {}
        out["settle"] = {"steps": st.get("steps", 0), "wall_ms": st.get("wall_ms", 0.0),
                         **{k: st.get(k, 0.0) for k in ("constraint_ms", "search_ms", "integrate_ms",
                                                        "dispersion_ms")}}
        total = sum(out[k] for k in ("sizing_ms", "setup_ms", "hash_build_ms", "hash_upload_ms", "seeding_ms"))
        total += out["settle"]["wall_ms"]
        if self.report:
            f0 = self.report[0]
            out["frame0_ms"] = dict(f0["ms"])
            out["frame0_quality_ms"] = f0.get("quality", {}).get("ms", 0.0)
            total += f0["ms"]["frame_total"]
        out["total_ms"] = total
        return out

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
        if self.vertex_order != "seeded":   # the seeded index of each particle (the indices were re-sorted)
            st["particle_ids"] = vertex_order.particle_ids(self.surface)
        st["atom_positions"] = self.atom_positions.copy()
        st["atom_velocities"] = self.atom_velocities.copy()
        return st

    def release(self):
        for o in (self.raycaster, self.neighbours, self.surface, self.hash, self.atoms):
            if o is not None:
                o.release()
        self.raycaster = self.neighbours = self.surface = self.atoms = None
