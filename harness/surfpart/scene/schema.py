"""The schema: every section's keys with their specs (type, default,
range; surfpart.scene.specs), the effects, the atom shapes, and the few
rules that more than one place applies (which effects move the atoms, the
atoms' time step, the repulsion radius that follows the sprite)."""
from ..sizing import REPULSION_PER_SPRITE
from .specs import (MAX_COUNT, AutoFloat, Bool, CAutoFloat, CAutoInt, CFloat, CInt, Choice, COptFloat,
                    CVec3, Float, Int, OptFloat, OptInt, OptStr, Str, Tables, Vec3, Points)
from .variants import VARIANTS

__all__ = ["SCHEMA", "EFFECTS", "SHAPES", "SHAPE_KEYS", "ALL_KEYS", "SPH_EFFECTS", "ATOM_EFFECTS", "SCRIPT_KEYS",
           "BLOB", "KEYFRAME", "MAX_SEED", "REPULSION_PER_SPRITE", "repulsion_radius", "atom_dt"]

MAX_SEED = (1 << 32) - 1           # sp_surface_seed / sp_neighbours_desc take a uint32

_POS = dict(lo=0.0, lo_open=True)
BLOB = {
    "center": Vec3([0.0, 0.0, 0.0], doc="the ball's centre (added to atoms.center)"),
    "count": Int(50, 1, MAX_COUNT, doc="atoms in this ball"),
    "radius": Float(8.0, **_POS, doc="the ball's radius"),
    "inner_radius": Float(0.0, lo=0.0, doc="a hollow ball: no atom closer to the centre (< radius)"),
    "velocity": Vec3([0.0, 0.0, 0.0], doc="added to atoms.initial_velocity for this ball's atoms"),
}
KEYFRAME = {
    "time": Float(0.0, doc="seconds of scripted time"),
    "offset": Vec3([0.0, 0.0, 0.0], doc="rigid translation of every atom at this time"),
}

SHAPES = ("rest_blob", "cube", "sphere", "box", "blobs", "file", "inline")

# keys that only mean something for some shapes (a warning if given for another)
SHAPE_KEYS = {
    "size": ("cube", "sphere"), "spacing": ("cube", "sphere", "box"), "blobs": ("blobs",), "extent": ("box",),
    "file": ("file",), "positions": ("inline",), "velocities": ("inline",),
}

SCHEMA = {
    "scene": {
        "name": OptStr(None, doc="default: the file's stem"),
        "description": Str(""),
        "seed": Int(1, 0, MAX_SEED, doc="every random draw of the scene"),
        "frames": Int(1, 1, 100000),
        "steps_per_frame": Int(1, 1, 10000, doc="surface steps per frame"),
        "settle_steps": Int(0, 0, 100000, doc="surface steps before frame 0"),
        "atom_steps_per_frame": Int(1, 0, 10000, doc="SPH steps per frame (0: atoms static)"),
        "variant": Choice("corrected", tuple(VARIANTS),
                          doc="corrected (the default) or thesis: the printed method where it runs "
                              "as printed (VARIANTS; docs/DEVIATIONS.md)"),
        "quality_every": Int(0, 0, 100000, doc="measure coverage, evenness and residual every this many "
                                               "frames and at the last one, into stats.json (0: never)"),
    },
    "atoms": {
        "shape": Choice("rest_blob", SHAPES),
        "count": Int(100, 1, MAX_COUNT, doc="rest_blob: atoms to relax; other shapes: must match if given"),
        "center": Vec3([0.0, 0.0, 0.0], doc="translation of the whole atom set"),
        "size": Float(20.0, **_POS, doc="cube edge / sphere diameter"),
        "spacing": Float(4.8, **_POS, doc="lattice spacing for cube / sphere (4.8: 3.7.1)"),
        "blobs": Tables(BLOB),
        "file": OptStr(None, doc=".npy .npz .ply .vtk .vtu .bgeo .xyz, relative to the scene file; {frame} pattern: one per frame"),
        "positions": Points(None),
        "velocities": Points(None),
        "initial_velocity": Vec3([0.0, 0.0, 0.0], doc="velocity of atoms that come without one"),
        "kernel_radius": CFloat("sp_atoms_desc", "kernel_radius", doc="SPH h (3.7.1)"),
        "rest_density": CFloat("sp_atoms_desc", "rest_density", doc="rho0 (3.7.1)"),
        "mass": CFloat("sp_atoms_desc", "mass", doc="per atom (DEVIATIONS N-ATOMS-1)"),
        "stiffness": CFloat("sp_atoms_desc", "stiffness", doc="k of Eq 4"),
        "viscosity": CFloat("sp_atoms_desc", "viscosity", doc="mu of Eq 17"),
        "dt": CFloat("sp_atoms_desc", "dt", doc="SPH step; <= min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu)"),
        "integrator": Choice("euler", ("euler", "semi_implicit")),
    },
    "hash": {
        "method": Choice("A", ("A", "A_culled", "B")),
        "hash_size": CInt("sp_hash_desc", "hash_size", doc="buckets of Eq 53 (Table 1)"),
        "cell_size": COptFloat("sp_hash_desc", "cell_size", doc="default 1.5; method B: 2 * surface.radius"),
        "offset": CFloat("sp_hash_desc", "offset", doc="c of Eq 52"),
        "function": Choice("float", ("float", "uint32"),
                           doc="Eq 53's arithmetic: float (the thesis') or uint32 (DEVIATIONS N-HASH-UINT; "
                               "outside the Shader Model 3.0 profile)"),
    },
    "surface": {
        "particle_count": CInt("sp_surface_desc", "particle_count"),
        "radius": CFloat("sp_surface_desc", "radius", doc="h of Eq 43 (3.7.1, Figure 22)"),
        "threshold": CFloat("sp_surface_desc", "threshold", doc="T of Eq 24"),
        "feedback": CFloat("sp_surface_desc", "feedback", doc="phi of Eq 36; phi * dt < 2; 0: no feedback"),
        "dt": CFloat("sp_surface_desc", "dt"),
        "max_step": CFloat("sp_surface_desc", "max_step", doc="DEVIATIONS N-REF-4"),
        "kernel": Choice("poly6", ("poly6", "spiky")),
        "format": Choice("rgba32f", ("rgba32f", "rgba16f"),
                         doc="state textures; rgba16f is outside the Shader Model 3.0 profile (the "
                             "GeForce 6 fetched 32-bit float textures only in the vertex stage)"),
        "collision_filter": Bool(True),
        "reseed_lost": Bool(False),
        "vertex_order": Choice("seeded", ("seeded", "morton", "morton_shuffled"),
                               doc="the particles' storage order: seeded (as seeded, the default), morton "
                                   "(Morton order of their positions in the atoms' box grown by radius) or "
                                   "morton_shuffled (batches of 128 shuffled); a CPU re-sort every "
                                   "reorder_every steps, inside the Shader Model 3.0 profile "
                                   "(docs/COMPUTE.md, Vertex order)"),
        "reorder_every": CInt("sp_vertex_order_desc", "reorder_every",
                              doc="vertex_order morton*: constraint steps between re-sorts"),
    },
    "camera": {
        "eye": Vec3([0.0, 0.0, 60.0]),
        "target": Vec3([0.0, 0.0, 0.0]),
        "up": Vec3([0.0, 1.0, 0.0], nonzero=True),
        "fov_y_degrees": CFloat("sp_camera", "fov_y_degrees"),
        "width": Int(512, 1, 16384),
        "height": Int(512, 1, 16384),
        "sprite_radius": CAutoFloat("sp_camera", "sprite_radius", doc="world units; auto: SPRITE_PER_D x the "
                                                                      "even spacing d (surfpart.sizing, N-SIZE-2)"),
        "mode": Choice("shaded", ("shaded", "residual", "density"),
                       doc="density: the repulsion density sigma (Eq 45, Figure 36); needs effects.repulsion"),
        "density_ref": CFloat("sp_camera", "density_ref", doc="mode density: the sigma drawn red"),
        "background": CVec3("sp_camera", "background", doc="RGB; [0, 0, 0] is black"),
        "rasteriser": Choice("sprites", ("sprites", "compute"),
                             doc="the render: sprites (point sprites, the faithful one) or compute (GL 4.3 "
                                 "compute rasterisation, outside the Shader Model 3.0 profile; N-COMPUTE-RENDER)"),
        "auto_frame": Bool(True, doc="point the camera at the atoms' bounding sphere"),
    },
}

_ON = {"enabled": Bool(True)}
EFFECTS = {
    "sph": dict(_ON),
    "gravity": {**_ON, "g": CVec3("sp_atoms_desc", "gravity", nonzero=True)},
    "walls": {**_ON, "box_min": Vec3([-20.0, -20.0, -20.0]), "box_max": Vec3([20.0, 20.0, 20.0]),
              "stiffness": CFloat("sp_atoms_desc", "wall_stiffness")},
    "bullet": {**_ON, "position": Vec3([-40.0, 0.0, 0.0]), "velocity": Vec3([40.0, 0.0, 0.0]),
               "radius": CFloat("sp_atoms_desc", "bullet_radius"),
               "start_frame": Int(0, 0, doc="the frame at whose start the bullet is at `position`")},
    "scripted_motion": {**_ON, "kind": Choice("velocity", ("velocity", "orbit", "keyframes")),
                        "velocity": Vec3([0.0, 0.0, 0.0]), "axis": Vec3([0.0, 1.0, 0.0], nonzero=True),
                        "center": Vec3([0.0, 0.0, 0.0]), "angular_speed": Float(0.5),
                        "keyframes": Tables(KEYFRAME), "dt": Float(0.05, **_POS)},
    "constraint": {**_ON, "environment": Bool(True, doc="P_env of Eq 37 (off: P = P_repulsion, Figure 12)")},
    "repulsion": {**_ON, "strength": CAutoFloat("sp_neighbours_desc", "strength",
                                                doc="c of Eq 45-46; auto: STRENGTH_NUMBER h'^5 / dt^2"),
                  "radius": AutoFloat(0.0, doc="h' of Eq 45-46; 0: 2 x camera.sprite_radius; auto: "
                                               "REPULSION_PER_D x d"),
                  "damping": CFloat("sp_neighbours_desc", "damping", doc="per second (N-REF-5); 0: Eq 47 exactly"),
                  "resolution": CAutoInt("sp_neighbours_desc", "resolution",
                                         doc="pass-1 image side; auto: PIXELS_PER_D pixels per d"),
                  "tangential": Bool(True, doc="only the tangential part of P_repulsion (N-REF-6)"),
                  "rotate_projection": Bool(True, doc="a new projection direction each step (N-NEIGH-2)"),
                  "speed_limit": Bool(True, doc="|P_repulsion| <= h'/4 per step (N-NEIGH-3)"),
                  "own_pixel": Bool(True, doc="a particle reads only its own pass-2 sums (N-NEIGH-1); "
                                              "false: its projected pixel's, 3.6.4 as printed"),
                  "accumulate": Choice("fp16", ("fp16", "fp32"),
                                       doc="pass 2's blend target: fp16 (RGBA16F, the faithful one) or "
                                           "fp32 (outside the Shader Model 3.0 profile)"),
                  "layers": CInt("sp_neighbours_desc", "layers",
                                 doc="depth-peeled pass-1 layers K (N-NEIGH-PEEL): the K front-most particles "
                                     "of every pixel found"),
                  "search": Choice("scatter", ("scatter", "gather"),
                                   doc="pass 2: scatter (3.6.4's blended sprites, the faithful one) or "
                                       "gather (each particle sums its neighbours in the pass-1 image "
                                       "itself, Eq 47 in the same pass; N-NEIGH-GATHER)"),
                  "pass1": Choice("points", ("points", "compute"),
                                  doc="pass 1: points (3.6.4's GL_POINTS pass, the faithful one) or compute "
                                      "(the same image by GL 4.3 compute atomics, outside the Shader Model 3.0 "
                                      "profile; N-COMPUTE-PASS1; layers = 1)")},
    "dispersion": {**_ON, "interval": Float(0.5, **_POS),
                   "factor": CFloat("sp_neighbours_desc", "dispersion_factor", doc="Eq 48 (Figure 36)"),
                   "tilt_inward": Bool(True, doc="the new place tilted into the surface (N-DISP-1); "
                                                 "false: j's tangent plane, Figure 37 as printed"),
                   "placement": Choice("boundary", ("boundary", "exact"),
                                       doc="the new place: on the comparison particle's influence boundary "
                                           "(Figure 37, the default) or exactly onto it (3.3.3's original "
                                           "placement that Figure 37 improves on)")},
    "monopole": dict(_ON),
    # 4.2, beyond the thesis: probes for the parts of the surface
    # no particle has found (surfpart.probes, csrc/adapt.c, N-PROBE-1)
    "probes": {**_ON, "per_step": Int(16, 1, doc="expected probes per constraint step"),
               "cell_per_d": Float(2.0, **_POS, doc="the occupancy cell in units of the even spacing d"),
               "newton_steps": Int(8, 1, 64, doc="Newton steps of a probe onto F = T"),
               "fill": Float(0.0, lo=0.0, hi=1.0, doc="0: a probe lands only where no particle is; f > 0: "
                                                       "also where fewer than f x the even count are "
                                                       "(surfpart.probes.accept_below)"),
               # the adaptive count (N-ADAPT-1): surface.particle_count is the budget
               "adapt": Bool(False, doc="fission and death: the count follows the surface at the spacing d "
                                        "of initial_count particles (needs effects.repulsion)"),
               "initial_count": Int(0, 0, doc="adapt: the particles alive at the start, whose even spacing d "
                                              "the sizes keep; 0: half the budget"),
               "fission": Float(0.8, **_POS, doc="adapt: split where sigma < this x the even density"),
               "death": Float(1.5, **_POS, doc="adapt: die where sigma > this x the even density"),
               "rate": Float(0.2, lo=0.0, hi=1.0, lo_open=True, doc="adapt: probability per step of a "
                                                                    "fission or death")},
}
# effects the SPH object (csrc/atoms.c) steps the atoms with: only these
# need atoms.dt, its stability bound and an sp_atoms object
SPH_EFFECTS = ("sph", "gravity", "walls", "bullet")
# effects that move the atoms (they need atom steps)
ATOM_EFFECTS = SPH_EFFECTS + ("scripted_motion",)
SCRIPT_KEYS = {"velocity": ("velocity",), "orbit": ("axis", "center", "angular_speed"),
                "keyframes": ("keyframes",)}

# ---------------------------------------------------------------- atoms at a simulation's own scale
# A simulation's own scale, box lattices and atom-file sequences: the keys
# this block adds (resolved by _resolve_scale and _resolve_sequence).
SCHEMA["atoms"].update({
    "particle_radius": OptFloat(None, **_POS, doc="the simulation's particle radius r: derives atoms.spacing, "
                                                 "kernel_radius, mass, surface.radius, threshold, max_step and "
                                                 "hash.cell_size (surfpart.sph_scale); each can still be set"),
    "extent": Vec3([1.0, 1.0, 1.0], comp=Float(1.0, **_POS),
                   doc="box: the block's edges; round(extent / spacing) atoms along each, cell-centred"),
    "frame_time": Float(0.0, 0.0, doc="sequences: simulation seconds between two files (0: unknown); "
                                      "converts the files' velocities to the surface clock"),
    "velocities_from": Choice("auto", ("auto", "files", "differences", "none"),
                              doc="sequences: the files' velocities (needs frame_time) or differences of "
                                  "positions between frames, matched by id; auto: files when they carry "
                                  "velocities and frame_time > 0"),
})
SCHEMA["surface"]["atoms_at_rest"] = Bool(False, doc="the atoms rest during the surface steps (they jump once "
                                                     "a frame): Eq 36 without F^q q' (always so for a file "
                                                     "sequence; DEVIATIONS N-SEQ-VELOCITY)")
SCHEMA["surface"]["droplet_weight"] = Float(0.0, 0.0, 1000.0, doc="alpha of DEVIATIONS N-DROPLET: an atom whose own F "
                                                   "is below alpha enters F round(alpha / F) times (droplets, "
                                                   "thin sheets); 0 (or <= 1): off; atom-file scenes with "
                                                   "atoms.particle_radius get surfpart.droplets' rule")
SCHEMA["scene"]["distribution_steps_per_frame"] = OptInt(None, 0, 10000, doc="of a frame's steps, the first this "
                                                       "many also run the distribution passes (repulsion, "
                                                       "dispersion); default: all")

ALL_KEYS = [f"{s}.{k}" for s, sch in SCHEMA.items() for k in sch] + \
           [f"effects.{e}.{k}" for e, sch in EFFECTS.items() for k in sch]



# ---------------------------------------------------------------- rules used in more than one place

def repulsion_radius(radius, sprite_radius):
    """effects.repulsion.radius as used: a number, or for 0 the drawn disc's
    diameter, sizing.REPULSION_PER_SPRITE x the sprite radius (3.7.3; both
    numbers here: an "auto" one is resolved by the pipeline first)."""
    return REPULSION_PER_SPRITE * sprite_radius if radius == 0.0 else radius


def atom_dt(atoms, effects):
    """The time of one atom step: effects.scripted_motion.dt for scripted
    atoms without SPH, else atoms.dt."""
    if "scripted_motion" in effects and "sph" not in effects:
        return effects["scripted_motion"]["dt"]
    return atoms["dt"]
