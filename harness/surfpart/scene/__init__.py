"""Scene files: what is in the world and which effects act on it.

A scene is a TOML file (scenes/*.toml). The user's rule: simulate only the
effects a scene calls for. An effect is on when its table is present under
[effects] and its `enabled` is not false; everything else stays off.

    scene = load_scene("scenes/bullet.toml", overrides={"scene.frames": 2})
    x, v = initial_atoms(scene)               # float32 (N, 3) each
    if scene.enabled("repulsion"):
        params = scene.effects["repulsion"]   # every key present, defaults filled
    json.dump(scene.to_dict(), f)

Sections (all optional except [atoms]): [scene], [atoms], [hash], [surface],
[camera], [effects.<name>] for name in EFFECTS. Every key has a default and
a range (SCHEMA, surfpart.scene.schema; for every key the C library also takes, both come
from the library's parameter table, surfpart.params, so the two cannot
disagree). Validation is strict:
an unknown key, a wrong type (a string or a boolean where a number goes, a
non-integral float where an integer goes), NaN / inf, an array of the wrong
length, a value out of range, or an inconsistent combination raises
SceneError naming the file, the dotted key and the bound:

    scenes/x.toml: surface.radius = -1.0: must be > 0
    scenes/x.toml: unknown key 'surface.raduis' (did you mean 'surface.radius'?)

so a scene never starts with an invalid value. The atoms it reads (a file,
inline positions; the frames of a sequence and frame 0 of every shape when
built) are held to the coordinate range of the library's spatial hash
before any Python pass reads them. Things that are legal but
probably not meant (no constraint effect, so the particles never move) go
into Scene.warnings.

Resolved values (filled in at load, so the pipeline need not repeat the
rules): atoms.count is the number of atoms for every shape; atoms.path is
the absolute atom file (or pattern) for shape "file", atoms.sequence whether
it is one file per frame; hash.cell_size is 1.5 (A, A_culled) or
2 * surface.radius (B) when not given; effects.repulsion.radius is
2 * camera.sprite_radius when given as 0 (and the sprite radius is a
number; schema.repulsion_radius, the one statement of that rule). A 0 given for surface.feedback, effects.repulsion.damping or
camera.background is that value (no feedback, Eq 47 undamped, black), not
"the default".

Sizes that follow the surface: camera.sprite_radius and
effects.repulsion.radius, .resolution and .strength default to "auto", a
documented multiple of the particles' even spacing on the iso-surface
(surfpart.sizing, DEVIATIONS N-SIZE-2), which the pipeline resolves (and
re-evaluates when the surface grows or shrinks); a number keeps working
as before. The thesis presets (scenes/default.toml, the reproductions)
give numbers.

The package, one job a module (each imported from here as before):
  messages     SceneError, where a value came from, values as TOML writes them
  specs        the small type system: a Spec per key (type, default, range)
  variants     [scene] variant ("corrected", "thesis") and the SM 3.0 profile
  schema       the sections, keys and effects; rules used in several places
  lattice      the cube, sphere and box lattices, counted before being built
  atom_files   atom files and sequences, and the library's coordinate range
  build_atoms  the atom keys resolved at load, frame 0's atoms, scripted motion
  checks       the named checks across keys
  loader       load_scene, parse_scene, overrides, Scene
"""
from .atom_files import atom_frame, atom_frame_data
from .build_atoms import initial_atoms, scripted_motion
from .loader import Scene, camera_kwargs, load_scene, parse_overrides, parse_scene
from .messages import SceneError
from .schema import ALL_KEYS, ATOM_EFFECTS, EFFECTS, SCHEMA, SHAPES, SPH_EFFECTS, repulsion_radius
from .specs import (AUTO, MAX_COUNT, AutoFloat, Bool, CAutoFloat, CAutoInt, CFloat, Choice, CInt, COptFloat, CVec3,
                    Float, Int, OptFloat, OptInt, OptStr, Points, Spec, Str, Tables, Vec3)
from .variants import OUTSIDE_SM3_PROFILE, VARIANTS, sm3_departures

__all__ = ["SceneError", "Scene", "load_scene", "parse_scene", "initial_atoms", "atom_frame", "atom_frame_data",
           "parse_overrides", "scripted_motion", "SCHEMA", "EFFECTS", "SHAPES", "ALL_KEYS", "ATOM_EFFECTS",
           "SPH_EFFECTS", "AUTO", "MAX_COUNT", "camera_kwargs", "repulsion_radius",
           "VARIANTS", "OUTSIDE_SM3_PROFILE", "sm3_departures",
           "Spec", "Int", "Float", "OptFloat", "CFloat", "COptFloat", "CInt", "OptInt", "AutoFloat", "CAutoFloat",
           "CAutoInt", "Bool", "Str", "OptStr", "Choice", "Vec3", "CVec3", "Points", "Tables"]
