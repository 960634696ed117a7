"""surfpart.scene: loading, validation, atoms of every shape (no GL; the
rest_blob shape needs build/libsurfpart.so for its SPH relaxation)."""
import glob
import json
from pathlib import Path

import numpy as np
import pytest

from surfpart import scene as S
from surfpart.scene.lattice import lattice
from surfpart.io import write_ply, write_vtk
from surfpart.scene import EFFECTS, VARIANTS, SceneError, atom_frame, initial_atoms, load_scene, parse_overrides, parse_scene, scripted_motion

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "data"
SCENES = sorted(glob.glob(str(ROOT / "scenes" / "*.toml")))
SHIPPED = ["default", "bullet", "two_blobs", "two_blobs_dispersion", "drop", "metaballs",
           "lod_1", "lod_2", "lod_3"]


def _lib_available():
    try:
        from surfpart import atoms
        atoms.resolved_desc(1)
        return True
    except Exception:
        return False


needs_lib = pytest.mark.skipif(not _lib_available(), reason="build/libsurfpart.so not built (make)")


def _needs_lib(sc):
    return sc.atoms["shape"] == "rest_blob"


def err(text, path="scenes/x.toml", **kw):
    with pytest.raises(SceneError) as ei:
        parse_scene(text, path=path, **kw)
    return str(ei.value)


# ---------------------------------------------------------------- shipped scenes

def test_every_listed_scene_is_shipped():
    names = {Path(p).stem for p in SCENES}
    assert set(SHIPPED) <= names, set(SHIPPED) - names


@pytest.mark.parametrize("path", SCENES, ids=lambda p: Path(p).stem)
def test_shipped_scene_loads_clean(path):
    sc = load_scene(path)
    assert sc.warnings == [], sc.warnings
    assert "constraint" in sc.effects
    assert set(sc.effects) <= set(EFFECTS)
    json.dumps(sc.to_dict())                      # stats.json-ready
    text = Path(path).read_text()
    assert text.lstrip().startswith("#"), "a shipped scene starts with a comment saying what it is"
    assert sc.frames <= 100 and sc.frames * sc.steps_per_frame <= 1000, "keep shipped scenes modest"


@pytest.mark.parametrize("path", SCENES, ids=lambda p: Path(p).stem)
def test_shipped_scene_atoms(path):
    sc = load_scene(path)
    if _needs_lib(sc) and not _lib_available():
        pytest.skip("rest_blob needs build/libsurfpart.so")
    x, v = initial_atoms(sc)
    n = sc.atoms["count"]
    assert x.shape == (n, 3) and v.shape == (n, 3)
    assert x.dtype == np.float32 and v.dtype == np.float32
    assert np.isfinite(x).all() and np.isfinite(v).all()
    x2, v2 = initial_atoms(load_scene(path))
    assert x.tobytes() == x2.tobytes() and v.tobytes() == v2.tobytes()


def test_shipped_scene_facts():
    d = load_scene(ROOT / "scenes" / "default.toml")
    assert (d.name, d.frames, d.settle_steps, d.atom_steps_per_frame) == ("thesis-default", 1, 150, 0)
    assert list(d.effects) == ["constraint"]
    assert d.atoms["shape"] == "rest_blob" and d.atoms["count"] == 100
    assert (d.hash["method"], d.hash["hash_size"], d.hash["cell_size"]) == ("A", 6067, 1.5)
    assert (d.surface["particle_count"], d.surface["radius"]) == (65536, 3.0)
    assert (d.camera["width"], d.camera["height"]) == (512, 512)

    b = load_scene(ROOT / "scenes" / "bullet.toml")
    assert set(b.effects) == {"sph", "bullet", "constraint", "repulsion", "dispersion"}
    speed = np.linalg.norm(b.effects["bullet"]["velocity"])
    assert 30 <= speed <= 50
    # 2.5 s after an impact no later than t = 0.5 s
    assert b.frames * b.atom_steps_per_frame * b.atom_dt >= 0.5 + 2.5 - 1e-9
    # through the blob's centre: the line of flight passes the origin
    p, vel = np.asarray(b.effects["bullet"]["position"]), np.asarray(b.effects["bullet"]["velocity"])
    assert np.linalg.norm(np.cross(p, vel)) / speed < 1.0

    tb = load_scene(ROOT / "scenes" / "two_blobs.toml")
    tbd = load_scene(ROOT / "scenes" / "two_blobs_dispersion.toml")
    assert set(tb.effects) == {"constraint", "repulsion"}
    assert set(tbd.effects) == {"constraint", "repulsion", "dispersion"}
    assert tb.atoms == tbd.atoms
    blobs = tb.atoms["blobs"]
    assert len(blobs) == 2 and blobs[0]["radius"] != blobs[1]["radius"]
    c0, c1 = (np.asarray(bb["center"]) for bb in blobs)
    gap = np.linalg.norm(c1 - c0) - blobs[0]["radius"] - blobs[1]["radius"]
    assert gap > 2 * tb.surface["radius"], "the blobs' implicit functions must not touch"

    dr = load_scene(ROOT / "scenes" / "drop.toml")
    assert set(dr.effects) == {"sph", "gravity", "walls", "constraint", "repulsion"}
    x, _ = initial_atoms(dr)
    w = dr.effects["walls"]
    assert (x > np.asarray(w["box_min"])).all() and (x < np.asarray(w["box_max"])).all()

    m = load_scene(ROOT / "scenes" / "metaballs.toml")
    assert set(m.effects) == {"scripted_motion", "constraint", "repulsion"}
    assert m.effects["scripted_motion"]["kind"] == "orbit" and not m.enabled("sph")

    lods = [load_scene(ROOT / "scenes" / f"lod_{i}.toml") for i in (1, 2, 3)]
    assert [s.surface["particle_count"] for s in lods] == [65536, 16384, 4096]
    # the levels are made on the sizing rule (multiples of d, so the
    # same coverage at every level); the thesis-rule sizes are the repro's
    for s in lods:
        assert s.camera["sprite_radius"] == "auto"
        assert all(s.effects["repulsion"][k] == "auto" for k in ("radius", "resolution", "strength"))


def test_frames_override():
    sc = load_scene(ROOT / "scenes" / "bullet.toml", overrides={"scene.frames": 2, "scene.seed": 3})
    assert sc.frames == 2 and sc.seed == 3
    assert sc.overrides == {"scene.frames": 2, "scene.seed": 3}
    sc2 = sc.with_overrides({"effects.dispersion.enabled": False})
    assert sc2.frames == 2 and not sc2.enabled("dispersion") and sc.enabled("dispersion")


# ---------------------------------------------------------------- defaults and resolution

def test_minimal_scene_defaults():
    sc = parse_scene("[atoms]\n[effects.constraint]\n", path="scenes/min.toml")
    assert sc.name == "min" and sc.seed == 1 and sc.frames == 1
    assert sc.atoms["shape"] == "rest_blob" and sc.atoms["count"] == 100
    assert sc.hash == {"method": "A", "hash_size": 6067, "cell_size": 1.5, "offset": 0.0,
                       "function": "float"}
    assert sc.surface["kernel"] == "poly6" and sc.surface["collision_filter"] is True
    assert sc.camera["eye"] == [0.0, 0.0, 60.0] and sc.camera["auto_frame"] is True
    assert sc.effects == {"constraint": {"enabled": True, "environment": True}}
    assert sc.enabled("constraint") and not sc.enabled("sph")
    with pytest.raises(KeyError):
        sc.enabled("gravty")


def test_effect_defaults_filled_and_only_enabled_kept():
    sc = parse_scene("[atoms]\n[effects.repulsion]\nstrength = 2\n[effects.constraint]\n"
                     "[effects.sph]\nenabled = false\n[effects.gravity]\n", overrides={"scene.atom_steps_per_frame": 1})
    assert list(sc.effects) == ["gravity", "constraint", "repulsion"]      # canonical order
    r = sc.effects["repulsion"]
    assert r == {"enabled": True, "strength": 2.0, "radius": "auto", "damping": 1.0, "resolution": "auto",
                 "tangential": True, "rotate_projection": True, "speed_limit": True, "own_pixel": True,
                 "accumulate": "fp16", "layers": 1, "search": "scatter", "pass1": "points"}
    assert sc.effects["gravity"]["g"] == [0.0, -9.8, 0.0]
    assert not sc.enabled("sph")


def test_effect_bool_shorthand():
    sc = parse_scene("[atoms]\n[effects]\nconstraint = true\nsph = false\n")
    assert list(sc.effects) == ["constraint"]
    sc = parse_scene("[atoms]\n[effects.constraint]\n", overrides={"effects.repulsion": True})
    assert sc.enabled("repulsion")


def test_hash_b_cell_default():
    sc = parse_scene("[atoms]\n[hash]\nmethod = \"B\"\n[surface]\nradius = 2.5\n[effects.constraint]\n")
    assert sc.hash["cell_size"] == 5.0
    assert parse_scene("[atoms]\n[hash]\nmethod = \"B\"\n[effects.monopole]\n[effects.constraint]\n"
                       ).enabled("monopole")


def test_repulsion_radius_follows_sprite():
    sc = parse_scene("[atoms]\n[camera]\nsprite_radius = 1.4\n[effects.constraint]\n[effects.repulsion]\n"
                     "radius = 0\n")
    assert sc.effects["repulsion"]["radius"] == 2.8
    sc = parse_scene("[atoms]\n[effects.constraint]\n[effects.repulsion]\nradius = 1.0\n")
    assert sc.effects["repulsion"]["radius"] == 1.0


def test_sizes_default_to_auto_and_numbers_keep_working():
    """the sizes default to "auto" (resolved by the pipeline from
    the surface, surfpart.sizing); numbers are validated as before; 0 for
    the repulsion radius with an auto sprite radius stays 0 (2 x the
    resolved sprite radius)."""
    sc = parse_scene("[atoms]\n[effects.constraint]\n[effects.repulsion]\n")
    assert sc.camera["sprite_radius"] == "auto"
    assert {k: sc.effects["repulsion"][k] for k in ("radius", "resolution", "strength")} == \
        {"radius": "auto", "resolution": "auto", "strength": "auto"}
    sc = parse_scene("[atoms]\n[camera]\nsprite_radius = \"auto\"\n[effects.constraint]\n"
                     "[effects.repulsion]\nradius = 0\nresolution = 300\nstrength = 0.5\n")
    assert sc.effects["repulsion"]["radius"] == 0.0 and sc.effects["repulsion"]["resolution"] == 300
    for text, msg in (("[camera]\nsprite_radius = \"big\"\n", 'camera.sprite_radius = "big": must be a number or "auto"'),
                      ("[camera]\nsprite_radius = -1\n", 'camera.sprite_radius = -1.0: must be > 0'),
                      ("[effects.repulsion]\nresolution = 8\n",
                       'effects.repulsion.resolution = 8: must be in [16, 16384] or "auto"'),
                      ("[effects.repulsion]\nresolution = \"Auto\"\n",
                       'effects.repulsion.resolution = "Auto": must be an integer or "auto"')):
        with pytest.raises(SceneError) as ei:
            parse_scene("[atoms]\n" + text)
        assert msg in str(ei.value), str(ei.value)


def test_integral_float_accepted_for_int():
    sc = parse_scene("[atoms]\n[scene]\nframes = 3.0\n[effects.constraint]\n")
    assert sc.frames == 3 and isinstance(sc.frames, int)


def test_to_dict_round_trips_json():
    sc = parse_scene("[atoms]\nshape = \"cube\"\n[effects.constraint]\n[effects.walls]\n",
                     overrides={"scene.frames": 2})
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["frames"] == 2 and d["atoms"]["count"] == 125 and "walls" in d["effects"]
    assert d["overrides"] == {"scene.frames": 2}


def test_parse_overrides():
    o = parse_overrides(["scene.seed=3", "surface.kernel=spiky", "camera.eye=[0, 0, 90]",
                         "effects.sph.enabled=false", "surface.radius = 2.5"])
    assert o == {"scene.seed": 3, "surface.kernel": "spiky", "camera.eye": [0, 0, 90],
                 "effects.sph.enabled": False, "surface.radius": 2.5}
    with pytest.raises(SceneError):
        parse_overrides(["scene.seed"])


# ---------------------------------------------------------------- warnings

def test_warnings():
    w = parse_scene("[atoms]\n").warnings
    assert any("no [effects.constraint]" in m for m in w)
    w = parse_scene("[atoms]\n[scene]\natom_steps_per_frame = 0\n[effects.sph]\n[effects.constraint]\n").warnings
    assert any("atoms are static" in m and "effects.sph" in m for m in w)
    w = parse_scene("[atoms]\nspacing = 3.0\n[scene]\natom_steps_per_frame = 0\n[effects.constraint]\n").warnings
    assert any("atoms.spacing is ignored" in m for m in w)
    w = parse_scene("[atoms]\n[effects.sph]\n[effects.constraint]\n[surface]\ndt = 0.01\n").warnings
    assert any("time per frame differs" in m for m in w)
    w = parse_scene("[atoms]\n[effects.bullet]\nstart_frame = 5\n[effects.constraint]\n").warnings
    assert any("never fires" in m for m in w)


# ---------------------------------------------------------------- invalid scenes

@pytest.mark.parametrize("text, expected", [
    # unknown keys, sections, effects, with suggestions
    ("[atoms]\n[surface]\nraduis = 2.0\n",
     "scenes/x.toml: unknown key 'surface.raduis' (did you mean 'surface.radius'?)"),
    ("[atoms]\n[surface]\nwidth = 3\n", "unknown key 'surface.width' (did you mean 'camera.width'?)"),
    ("frames = 3\n[atoms]\n", "unknown key 'frames' (did you mean 'scene.frames'?)"),
    ("[atom]\n", "unknown section '[atom]' (did you mean '[atoms]'?)"),
    ("[atoms]\n[effects.gravty]\n", "unknown effect 'effects.gravty' (did you mean 'effects.gravity'?)"),
    ("[atoms]\n[effects.repulsion]\nstrenght = 1.0\n",
     "unknown key 'effects.repulsion.strenght' (did you mean 'effects.repulsion.strength'?)"),
    ("[atoms]\nshape = \"blobs\"\nblobs = [{center = [0, 0, 0], count = 5, radus = 2.0}]\n",
     "unknown key 'atoms.blobs[0].radus' (did you mean 'atoms.blobs[0].radius'?)"),
    # ranges, naming key and bound
    ("[atoms]\n[surface]\nradius = -1.0\n", "scenes/x.toml: surface.radius = -1.0: must be in [0.001, 10000]"),
    ("[atoms]\n[scene]\nframes = 0\n", "scene.frames = 0: must be in [1, 100000]"),
    ("[atoms]\n[scene]\nseed = -1\n", "scene.seed = -1: must be in [0, 4294967295]"),
    ("[atoms]\ncount = 16777216\n", "atoms.count = 16777216: must be in [1, 16777215]"),
    ("[atoms]\nkernel_radius = 0.0\n", "atoms.kernel_radius = 0.0: must be > 0"),
    ("[atoms]\n[camera]\nfov_y_degrees = 180\n", "camera.fov_y_degrees = 180.0: must be in (0, 180)"),
    ("[atoms]\n[camera]\nbackground = [0.0, 1.5, 0.0]\n", "camera.background[1] = 1.5: must be in [0, 1]"),
    ("[atoms]\n[effects.repulsion]\nresolution = 8\n", "effects.repulsion.resolution = 8: must be in [16, 16384]"),
    ("[atoms]\n[effects.dispersion]\nfactor = 0\n[effects.repulsion]\n",
     "effects.dispersion.factor = 0.0: must be > 0"),
    ("[atoms]\n[surface]\nfeedback = -0.5\n", "surface.feedback = -0.5: must be >= 0"),
    ("[atoms]\n[surface]\nfeedback = 50.0\n", "must be < 2 (Euler stability of Eq 33)"),
    ("[atoms]\ndt = 1.0\n[effects.sph]\n", "atoms.dt = 1.0: must be <= 0.6125"),
    # types
    ("[atoms]\n[surface]\nradius = \"3\"\n", "surface.radius = \"3\": must be a number, not a string"),
    ("[atoms]\n[scene]\nframes = 2.5\n", "scene.frames = 2.5: must be an integer"),
    ("[atoms]\n[scene]\nframes = true\n", "scene.frames = true: must be an integer, not a boolean"),
    ("[atoms]\n[surface]\nradius = true\n", "surface.radius = true: must be a number, not a boolean"),
    ("[atoms]\n[surface]\ncollision_filter = 1\n", "surface.collision_filter = 1: must be true or false"),
    ("[atoms]\n[surface]\nkernel = \"Poly6\"\n",
     "surface.kernel = \"Poly6\": must be one of \"poly6\", \"spiky\" (did you mean \"poly6\"?)"),
    ("[atoms]\n[camera]\neye = [0, 1]\n", "camera.eye = [0, 1]: must be an array of 3 numbers, not 2 items"),
    ("[atoms]\n[camera]\neye = [0, \"1\", 2]\n", "camera.eye[1] = \"1\": must be a number, not a string"),
    ("[atoms]\n[camera]\neye = 5\n", "camera.eye = 5: must be an array of 3 numbers"),
    ("[atoms]\n[scene]\nframes = 1979-05-27\n", "must be an integer, not a date/time"),
    ("surface = 3\n[atoms]\n", "surface = 3: must be a table"),
    ("[atoms]\n[effects]\nsph = 1\n", "effects.sph = 1: must be a table"),
    # NaN / inf
    ("[atoms]\n[surface]\nradius = nan\n", "surface.radius = nan: must be finite"),
    ("[atoms]\n[surface]\nthreshold = inf\n", "surface.threshold = inf: must be finite"),
    ("[atoms]\n[camera]\neye = [0, -inf, 0]\n", "camera.eye[1] = -inf: must be finite"),
    ("[atoms]\n[scene]\nframes = nan\n", "scene.frames = nan: must be a finite integer"),
    # combinations
    ("[atoms]\n[effects.dispersion]\n[effects.constraint]\n", "effects.dispersion needs effects.repulsion"),
    ("[atoms]\n[effects.monopole]\n", "effects.monopole needs hash.method = \"B\""),
    ("[atoms]\n[hash]\nmethod = \"B\"\ncell_size = 3.0\n",
     "hash.cell_size = 3.0: must be >= 2 * surface.radius = 6"),
    ("[atoms]\n[effects.walls]\nbox_min = [0, 0, 0]\nbox_max = [1, 0, 1]\n",
     "effects.walls.box_min[1] = 0.0: must be < effects.walls.box_max[1] = 0.0"),
    ("[atoms]\n[effects.walls]\nbox_min = [0, 0, 2]\nbox_max = [1, 1, 1]\n",
     "effects.walls.box_min[2] = 2.0: must be < effects.walls.box_max[2] = 1.0"),
    ("[atoms]\n[effects.scripted_motion]\nkind = \"keyframes\"\n"
     "keyframes = [{time = 0.0, offset = [0, 0, 0]}, {time = 1.0}, {time = 1.0}]\n",
     "effects.scripted_motion.keyframes[2].time = 1.0: must be > keyframes[1].time = 1.0 (times strictly increasing)"),
    ("[atoms]\n[effects.scripted_motion]\nkind = \"keyframes\"\n", "needs keyframes"),
    ("[atoms]\n[effects.gravity]\ng = [0, 0, 0]\n", "effects.gravity.g = [0, 0, 0]: must not be the zero vector"),
    ("[atoms]\n[camera]\ntarget = [0, 0, 60]\n", "camera.target = [0.0, 0.0, 60.0]: must differ from camera.eye"),
    ("[atoms]\n[camera]\nmode = \"density\"\n", "camera.mode = \"density\" draws the particle densities"),
    ("[atoms]\n[camera]\nmode = \"depth\"\n", "must be one of \"shaded\", \"residual\", \"density\""),
    ("[atoms]\n[camera]\nup = [0, 0, 2]\n", "camera.up = [0.0, 0.0, 2.0]: must not be parallel"),
    # atoms
    ("[scene]\nframes = 2\n", "missing section [atoms]"),
    ("[atoms]\nshape = \"cube\"\ncount = 3\n", "atoms.count = 3: a cube of size 20 at spacing 4.8 holds 125 atoms"),
    ("[atoms]\nshape = \"cube\"\nspacing = 0.0001\n", "more than 16777215 atoms"),
    ("[atoms]\nshape = \"blobs\"\n", "atoms.shape = \"blobs\" needs atoms.blobs"),
    ("[atoms]\nshape = \"inline\"\n", "atoms.shape = \"inline\" needs atoms.positions"),
    ("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0], [1, 1]]\n",
     "atoms.positions[1] = [1, 1]: must be an array of 3 numbers"),
    ("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0]]\nvelocities = [[0, 0, 0], [1, 1, 1]]\n",
     "atoms.velocities holds 2 vectors, atoms.positions 1"),
    ("[atoms]\nshape = \"inline\"\npositions = []\n", "atoms.positions holds no atoms"),
    ("[atoms]\nshape = \"file\"\n", "atoms.shape = \"file\" needs atoms.file"),
    ("[atoms]\nshape = \"sphre\"\n", "atoms.shape = \"sphre\": must be one of"),
    ("[atoms]\nshape = \"file\"\nfile = \"a.txt\"\n", "extension '.txt'"),
    ("[atoms]\nshape = \"file\"\nfile = \"f_{step}.ply\"\n", "not a valid frame pattern"),
    ("[atoms]\nshape = \"file\"\nfile = \"f_{frame:q}.ply\"\n", "not a valid frame pattern"),
])
def test_invalid(text, expected):
    assert expected in err(text)


def test_toml_syntax_error_names_file_and_line():
    msg = err("[atoms]\ncount = 100\n[surface\nradius = 3\n")
    assert msg.startswith("scenes/x.toml: line 3, column")
    assert "TOML syntax error" in msg and "[surface" in msg
    msg = err("[atoms]\n[scene]\nname = \"unterminated\n")
    assert msg.startswith("scenes/x.toml: line 3")
    msg = err("[atoms]\ncount = 1\ncount = 2\n")
    assert "line 3" in msg


def test_override_errors_say_so():
    msg = err("[atoms]\n", overrides={"surface.radius": 0})
    assert "surface.radius = 0.0: must be in [0.001, 10000] (set by an override)" in msg
    msg = err("[atoms]\n", overrides={"surface.raduis": 1.0})
    assert "unknown key 'surface.raduis' (did you mean 'surface.radius'?)" in msg
    msg = err("[atoms]\n[scene]\nframes = 2\n", overrides={"scene.frames.x": 1})
    assert "'scene.frames' is an integer, not a table" in msg


def test_invalid_disabled_effect_is_still_an_error():
    # enabled = false does not make a bad value acceptable
    assert "effects.repulsion.strength = -1.0: must be in (0, 1000000]" in err(
        "[atoms]\n[effects.repulsion]\nenabled = false\nstrength = -1.0\n")


def test_scene_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe[atoms]\n")
    with pytest.raises(SceneError, match="not UTF-8"):
        load_scene(p)
    p = tmp_path / "x.toml"
    p.write_text("[atoms]\n[surface]\nradius = -2\n")
    with pytest.raises(SceneError) as ei:
        load_scene(p)
    assert str(ei.value) == f"{p}: surface.radius = -2.0: must be in [0.001, 10000]"
    assert ei.value.key == "surface.radius" and ei.value.path == str(p)
    assert isinstance(ei.value, ValueError)


# ---------------------------------------------------------------- atoms of every shape

def _scene(text, tmp_path=None, **kw):
    base = str(tmp_path) if tmp_path is not None else None
    return parse_scene(text, path=str(tmp_path / "s.toml") if tmp_path else "<string>", base_dir=base, **kw)


def test_cube_lattice():
    sc = _scene("[atoms]\nshape = \"cube\"\nsize = 20.0\nspacing = 4.8\ncenter = [1, 2, 3]\n"
                "[scene]\nseed = 4\n")
    x, v = initial_atoms(sc)
    assert x.shape == (125, 3) and not v.any()
    ideal = lattice("cube", 20.0, 4.8) + [1, 2, 3]
    # jitter below 1 % of the spacing, and not zero
    d = np.abs(x.astype(np.float64) - ideal)
    assert d.max() <= 0.01 * 4.8 + 1e-5 and d.max() > 0
    assert np.ptp(ideal[:, 0]) == pytest.approx(4 * 4.8)
    x2, _ = initial_atoms(sc.with_overrides({"scene.seed": 5}))
    assert not np.array_equal(x, x2)
    assert np.array_equal(x, initial_atoms(sc)[0])


def test_jitter_moves_lattice_off_cell_boundaries():
    # spacing 3 with cell 1.5: the exact lattice lies on cell faces; the jittered one does not
    sc = _scene("[atoms]\nshape = \"cube\"\nsize = 12.0\nspacing = 3.0\n")
    x, _ = initial_atoms(sc)
    frac = np.abs(x / 1.5 - np.round(x / 1.5))
    assert (frac > 1e-6).all()


def test_sphere_lattice():
    sc = _scene("[atoms]\nshape = \"sphere\"\nsize = 28.0\nspacing = 4.8\ncenter = [0, 10, 0]\n")
    x, _ = initial_atoms(sc)
    assert sc.atoms["count"] == len(x) == 93
    r = np.linalg.norm(x - [0, 10, 0], axis=1)
    assert r.max() <= 14.0 + 0.05 and r.min() < 0.05 * 4.8     # the centre point is in


def test_blobs():
    sc = _scene("[atoms]\nshape = \"blobs\"\ncenter = [0, 0, 1]\nblobs = [{center = [-10, 0, 0], count = 30, radius = 5},"
                " {center = [10, 0, 0], count = 12, radius = 2.5}]\n[scene]\nseed = 7\n")
    assert sc.atoms["count"] == 42
    x, _ = initial_atoms(sc)
    assert np.linalg.norm(x[:30] - [-10, 0, 1], axis=1).max() <= 5 + 1e-5
    assert np.linalg.norm(x[30:] - [10, 0, 1], axis=1).max() <= 2.5 + 1e-5
    assert np.array_equal(x, initial_atoms(sc)[0])
    assert not np.array_equal(x, initial_atoms(sc.with_overrides({"scene.seed": 8}))[0])


def test_inline_and_initial_velocity():
    sc = _scene("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0], [1.5, 2, 3]]\n"
                "initial_velocity = [0, 0, -1]\n[effects.constraint]\n")
    x, v = initial_atoms(sc)
    assert x.tolist() == [[0, 0, 0], [1.5, 2, 3]] and v.tolist() == [[0, 0, -1]] * 2
    sc = _scene("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0]]\nvelocities = [[1, 2, 3]]\n")
    assert initial_atoms(sc)[1].tolist() == [[1, 2, 3]]


@needs_lib
def test_rest_blob_is_default_rest_atoms():
    from surfpart.atoms import default_rest_atoms
    sc = _scene("[atoms]\ncount = 100\n[scene]\nseed = 2\n")
    x, v = initial_atoms(sc)
    assert np.array_equal(x, default_rest_atoms(seed=2, count=100)) and not v.any()
    sc = _scene("[atoms]\ncount = 100\ncenter = [5, 0, 0]\n[scene]\nseed = 2\n")
    np.testing.assert_allclose(initial_atoms(sc)[0], default_rest_atoms(seed=2, count=100) + [5, 0, 0],
                               atol=1e-5)


def _exact_points(n=23, seed=3):
    rng = np.random.default_rng(seed)
    # values with short exact decimal forms, so the inline TOML is exact too
    return (rng.integers(-4000, 4000, size=(n, 3)) / 64.0).astype(np.float32)


@pytest.mark.parametrize("ext, writer", [(".npy", None), (".npz", None), (".ply", "ply-b"), (".ply", "ply-a"),
                                         (".vtk", "vtk-b"), (".vtk", "vtk-a")])
def test_file_atoms_equal_inline(tmp_path, ext, writer):
    x = _exact_points()
    rng = np.random.default_rng(9)
    x = np.vstack([x, rng.normal(size=(5, 3)).astype(np.float32)])   # and arbitrary float32s
    f = tmp_path / f"atoms{ext}"
    if ext == ".npy":
        np.save(f, x)
    elif ext == ".npz":
        np.savez(f, positions=x)
    elif writer.startswith("ply"):
        write_ply(f, x, binary=writer.endswith("b"))
    else:
        write_vtk(f, x, binary=writer.endswith("b"))
    from_file = load_scene(_write(tmp_path / "file.toml", f"[atoms]\nshape = \"file\"\nfile = \"atoms{ext}\"\n"))
    inline_text = "[atoms]\nshape = \"inline\"\npositions = [" + ", ".join(
        "[" + ", ".join(repr(float(c)) for c in p) + "]" for p in x) + "]\n"
    inline = parse_scene(inline_text)
    xf, vf = initial_atoms(from_file)
    xi, vi = initial_atoms(inline)
    assert xf.tobytes() == xi.tobytes() == x.tobytes()
    assert from_file.atoms["count"] == inline.atoms["count"] == len(x)
    assert np.array_equal(vf, vi)


def _write(p, text):
    p.write_text(text)
    return p


def test_file_velocities_used(tmp_path):
    x = _exact_points(4)
    v = x[::-1].copy()
    write_ply(tmp_path / "a.ply", x, v)
    sc = load_scene(_write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a.ply\"\n"))
    xf, vf = initial_atoms(sc)
    assert np.array_equal(vf, v)
    assert sc.atoms["path"] == str(tmp_path / "a.ply")


def test_file_relative_to_scene_file(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    np.save(tmp_path / "sub" / "a.npy", _exact_points(3))
    p = _write(tmp_path / "sub" / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a.npy\"\n")
    monkeypatch.chdir(tmp_path)
    assert load_scene("sub/s.toml").atoms["count"] == 3
    del p


def test_missing_atom_file_named(tmp_path):
    p = _write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"frames/none.ply\"\n")
    with pytest.raises(SceneError) as ei:
        load_scene(p)
    msg = str(ei.value)
    assert msg.startswith(str(p)) and str(tmp_path / "frames" / "none.ply") in msg and "not found" in msg
    assert ei.value.key == "atoms.file"


def test_malformed_atom_file_is_scene_error(tmp_path):
    x = _exact_points(10)
    write_ply(tmp_path / "a.ply", x)
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "a.ply").write_bytes(data[:-24])
    p = _write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a.ply\"\n")
    with pytest.raises(SceneError) as ei:
        load_scene(p)
    msg = str(ei.value)
    assert "atoms.file" in msg and "header says 10 vertices, file holds 8" in msg


def test_file_count_must_agree(tmp_path):
    np.save(tmp_path / "a.npy", _exact_points(5))
    p = _write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a.npy\"\ncount = 6\n")
    with pytest.raises(SceneError, match="atoms.count = 6: atom file .* holds 5 atoms"):
        load_scene(p)


# ---------------------------------------------------------------- file sequences

def test_sequence_fixture():
    sc = load_scene(DATA / "sequence.toml")
    assert sc.atoms["sequence"] and sc.atoms["count"] == 5 and sc.frames == 3
    base = np.load(DATA / "expected_positions.npy")
    x0, v0 = initial_atoms(sc)
    assert np.array_equal(x0, base) and not v0.any()
    for f in range(3):
        np.testing.assert_array_equal(atom_frame(sc, f), base + np.float32([f, 0, 0]))
    x, v = atom_frame(sc, 1, velocities=True)
    assert v is None and np.array_equal(x, atom_frame(sc, 1))
    with pytest.raises(SceneError, match=r"atoms_0003\.ply not found \(frame 3\)"):
        atom_frame(sc, 3)


def test_sequence_frames_checked_at_load(tmp_path):
    for f in (0, 1, 3):
        np.save(tmp_path / f"a_{f}.npy", _exact_points(4) + f)
    p = _write(tmp_path / "s.toml", "[scene]\nframes = 4\natom_steps_per_frame = 0\n"
                                    "[atoms]\nshape = \"file\"\nfile = \"a_{frame}.npy\"\n[effects.constraint]\n")
    with pytest.raises(SceneError) as ei:
        load_scene(p)
    assert str(tmp_path / "a_2.npy") in str(ei.value) and "frame 2" in str(ei.value)
    sc = load_scene(p, overrides={"scene.frames": 2})
    assert sc.atoms["count"] == 4
    np.save(tmp_path / "a_1.npy", _exact_points(6))            # a frame with another count
    assert atom_frame(sc, 1).shape == (6, 3)


def test_sequence_with_atom_effect_is_error(tmp_path):
    np.save(tmp_path / "a_0.npy", _exact_points(4))
    p = _write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a_{frame}.npy\"\n[effects.sph]\n")
    with pytest.raises(SceneError, match="one file per frame.*effects.sph cannot act"):
        load_scene(p)


def test_atom_frame_none_without_sequence(tmp_path):
    np.save(tmp_path / "a.npy", _exact_points(4))
    sc = load_scene(_write(tmp_path / "s.toml", "[atoms]\nshape = \"file\"\nfile = \"a.npy\"\n"))
    assert atom_frame(sc, 0) is None
    assert atom_frame(parse_scene("[atoms]\nshape = \"cube\"\n"), 0) is None


# ---------------------------------------------------------------- scripted motion

def test_scripted_motion_kinds():
    x0 = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 3.0]], np.float32)
    sc = parse_scene("[atoms]\n[effects.scripted_motion]\nkind = \"velocity\"\nvelocity = [1, 0, 0]\n")
    x, v = scripted_motion(sc, x0, 2.0)
    np.testing.assert_allclose(x, x0 + [2, 0, 0])
    np.testing.assert_allclose(v, [[1, 0, 0]] * 2)

    sc = parse_scene("[atoms]\n[effects.scripted_motion]\nkind = \"orbit\"\naxis = [0, 0, 2]\n"
                     "center = [0, 0, 0]\nangular_speed = 0.5\n")
    x, v = scripted_motion(sc, x0, np.pi)          # a quarter turn about +z
    np.testing.assert_allclose(x, [[0, 1, 0], [-2, 0, 3]], atol=1e-6)
    np.testing.assert_allclose(v, [[-0.5, 0, 0], [0, -1, 0]], atol=1e-6)

    sc = parse_scene("[atoms]\n[effects.scripted_motion]\nkind = \"keyframes\"\n"
                     "keyframes = [{time = 0.0, offset = [0, 0, 0]}, {time = 2.0, offset = [4, 0, 0]}]\n")
    x, v = scripted_motion(sc, x0, 1.0)
    np.testing.assert_allclose(x, x0 + [2, 0, 0])
    np.testing.assert_allclose(v, [[2, 0, 0]] * 2)
    x, v = scripted_motion(sc, x0, 5.0)            # held after the last keyframe
    np.testing.assert_allclose(x, x0 + [4, 0, 0])
    assert not v.any()

    x, v = scripted_motion(parse_scene("[atoms]\n"), x0, 1.0)
    np.testing.assert_array_equal(x, x0)


def test_camera_kwargs_fit_surface_camera():
    sc = parse_scene("[atoms]\n[camera]\nmode = \"residual\"\nbackground = [0.5, 0.5, 0.5]\n[effects.constraint]\n")
    kw = S.camera_kwargs(sc)
    assert kw["mode"] == "residual" and kw["background"] == (0.5, 0.5, 0.5) and kw["eye"] == (0.0, 0.0, 60.0)
    from dataclasses import fields
    try:
        from surfpart.surface import Camera
    except Exception:            # the ctypes layer is not importable without the library
        pytest.skip("surfpart.surface not importable")
    names = {f.name for f in fields(Camera)}
    assert set(kw) <= names, set(kw) - names


def test_thesis_variant_sets_the_printed_method():
    """[scene] variant = "thesis" sets every key of
    scene.VARIANTS["thesis"] over the file's values (noted in the warnings),
    only for the effects the scene switches on; an override still wins; the
    default variant is "corrected" and changes nothing."""
    text = ("[scene]\nvariant = \"thesis\"\n[atoms]\n[surface]\nmax_step = 0.5\n"
            "[effects.constraint]\n[effects.repulsion]\ndamping = 1.0\n")
    sc = parse_scene(text)
    assert sc.variant == "thesis"
    assert sc.surface["collision_filter"] is False and sc.surface["max_step"] == 1e6
    r = sc.effects["repulsion"]
    assert (r["damping"], r["tangential"], r["speed_limit"], r["rotate_projection"], r["own_pixel"]) == \
        (0.0, False, False, False, False)
    assert "dispersion" not in sc.effects               # not switched on by the variant
    assert any("sets surface.max_step = 1000000.0 (the file gives 0.5)" in w for w in sc.warnings)
    assert any("effects.repulsion.damping = 0.0 (the file gives 1.0)" in w for w in sc.warnings)
    sc = parse_scene(text, overrides={"effects.repulsion.damping": 2.0, "effects.dispersion": True})
    assert sc.effects["repulsion"]["damping"] == 2.0 and sc.effects["dispersion"]["tilt_inward"] is False
    for key in VARIANTS["thesis"]:
        sec, _, leaf = key.rpartition(".")
        table = sc.effects[sec.split(".")[1]] if sec.startswith("effects.") else getattr(sc, sec)
        assert table[leaf] == (2.0 if key == "effects.repulsion.damping" else VARIANTS["thesis"][key]), key
    plain = parse_scene(text.replace('variant = "thesis"', ""))
    assert plain.variant == "corrected" and plain.surface["max_step"] == 0.5
    assert plain.effects["repulsion"]["damping"] == 1.0 and plain.surface["collision_filter"] is True
    with pytest.raises(SceneError, match=r'scene.variant = "thesiss": must be one of "corrected", "thesis" '
                                         r'\(did you mean "thesis"\?\)'):
        parse_scene(text.replace('"thesis"', '"thesiss"'))


@pytest.mark.parametrize("value", ["[]", "3", "{ a = 1 }"])
def test_variant_of_the_wrong_type_is_a_scene_error(value):
    """A variant that is not a string is refused by the validation with the
    parameter named, not a TypeError from the variant lookup (found by the
    structured scene fuzzer)."""
    with pytest.raises(SceneError, match=r"scene.variant = .*: must be a string, one of \"corrected\", \"thesis\""):
        parse_scene(f"[atoms]\n[scene]\nvariant = {value}\n")
