"""One source of truth for defaults and bounds (csrc/params.c, surfpart.params):
the table's defaults are what the sp_*_defaults functions fill, the scene
schema takes its defaults and bounds from the table, the library refuses
what the table excludes, and a caller can ask for zero where zero is a
value (damping 0 is Eq 47 exactly)."""
import math

import numpy as np
import pytest

from surfpart import atoms, errors, params, scene
from surfpart.scene import specs as scene_specs
from surfpart.neighbours import Neighbours, neighbours_defaults
from surfpart.spatial_hash import SpatialHash, resolved_desc
from surfpart.surface import Camera, Surface, surface_defaults


def _resolved(desc):
    if desc == "sp_atoms_desc":
        return atoms.resolved_desc(100)
    if desc == "sp_hash_desc":
        return resolved_desc("A")
    if desc == "sp_surface_desc":
        return surface_defaults()
    if desc == "sp_neighbours_desc":
        return neighbours_defaults()
    return {k: getattr(Camera(), k) for k in ("up", "fov_y_degrees", "near_plane", "far_plane", "sprite_radius",
                                              "background", "colour", "light_dir", "density_ref")}


def test_table_defaults_are_the_defaults_functions():
    rows = params.table()
    assert len(rows) > 40
    for (desc, name), p in rows.items():
        got = _resolved(desc)
        if name not in got or (desc, name) == ("sp_atoms_desc", "count"):   # no default: given by the caller
            continue
        want = got[name]
        if p.type == "float3":
            assert np.allclose(p.default, want, rtol=1e-6), (desc, name)
        else:
            assert p.default == pytest.approx(want, rel=1e-6), (desc, name)
    # the thesis' values, read independently of the table
    assert params.param("sp_surface_desc", "radius").default == 3.0          # 3.7.1, Figure 22
    assert params.param("sp_hash_desc", "hash_size").default == 6067         # Table 3's best row
    assert params.param("sp_atoms_desc", "kernel_radius").default == 7.0     # 3.7.1
    assert params.param("sp_neighbours_desc", "dispersion_factor").default == 0.5   # 3.7.4, Figure 36


def _c_specs():
    for section, sch in list(scene.SCHEMA.items()) + [(f"effects.{e}", s) for e, s in scene.EFFECTS.items()]:
        for key, spec in sch.items():
            if isinstance(spec, scene_specs.FromC):
                yield f"{section}.{key}", spec


def test_scene_schema_takes_defaults_and_bounds_from_the_library():
    specs = dict(_c_specs())
    assert {"surface.radius", "surface.feedback", "atoms.mass", "hash.hash_size", "camera.sprite_radius",
            "effects.repulsion.damping", "effects.repulsion.resolution"} <= set(specs)
    for key, spec in specs.items():
        p = params.param(spec.c_desc, spec.c_name)
        if not isinstance(spec, (scene_specs.COptFloat, scene_specs.Auto)):
            want = list(p.default) if p.type == "float3" else p.default
            assert spec.default == want, key
        if isinstance(spec, scene.Float):
            assert spec.lo == (p.min if math.isfinite(p.min) else None), key
            assert spec.hi == (p.max if math.isfinite(p.max) else None), key
    # the example: surface.radius was (0, 1e6] in the scene and [1e-3, 1e4] in C
    r = scene.SCHEMA["surface"]["radius"]
    assert (r.lo, r.hi, r.lo_open, r.hi_open) == (1e-3, 1e4, False, False)


@pytest.mark.parametrize("key,value", [("surface.radius", 2e4), ("surface.radius", 5e-4),
                                       ("surface.threshold", 0.0), ("effects.repulsion.strength", 2e6),
                                       ("camera.fov_y_degrees", 180.0), ("hash.hash_size", 1 << 24)])
def test_scene_and_library_refuse_the_same_values(ctx, key, value):
    """A value outside the table's bounds is a SceneError naming the key and the
    bound, and the library itself refuses it too (the same bound)."""
    over = {key: value}
    if key.startswith("effects.repulsion"):
        over["effects.repulsion.enabled"] = True
    with pytest.raises(scene.SceneError, match=key.replace(".", r"\.") + r" = .*must be"):
        scene.parse_scene("[atoms]\n", path="scenes/x.toml", overrides=over)
    field = key.split(".")[-1]
    with pytest.raises((errors.OutOfRangeError, errors.InvalidArgumentError), match=field):
        if key.startswith("surface."):
            Surface(ctx, particle_count=16, **{field: value})
        elif key.startswith("effects.repulsion"):
            Neighbours(Surface(ctx, particle_count=16), strength=value)
        elif key.startswith("camera."):
            Camera(fov_y_degrees=value).to_c() and Surface(ctx, particle_count=16).render(
                Camera(fov_y_degrees=value), 8, 8)
        else:
            SpatialHash(hash_size=value)


def test_zero_is_refused_by_name_where_it_would_select_a_default(ctx):
    with pytest.raises(errors.OutOfRangeError, match=r"radius = 0: must be in \[0.001, 10000\]"):
        Surface(ctx, particle_count=16, radius=0)
    with pytest.raises(errors.OutOfRangeError, match=r"hash_size = 0: must be in \[1, 16777215\]"):
        SpatialHash(hash_size=0)
    with pytest.raises(errors.OutOfRangeError, match=r"mass = 0: must be > 0"):
        atoms.make_desc(10, mass=0.0)


def test_zero_is_a_value_where_the_table_says_so(ctx):
    """damping 0 (Eq 47 exactly), feedback 0 (no drift correction) and a black
    background reach the library as zeros (no 1e-30 stand-ins)."""
    s = Surface(ctx, particle_count=64, feedback=0.0)
    assert s.desc["feedback"] == 0.0
    assert Surface(ctx, particle_count=64).desc["feedback"] == params.param("sp_surface_desc", "feedback").default
    n = Neighbours(s, damping=0.0)
    assert n.desc["damping"] == 0.0
    assert Neighbours(s).desc["damping"] == params.param("sp_neighbours_desc", "damping").default
    c = Camera(background=(0.0, 0.0, 0.0)).to_c()
    assert list(c.background) == [0.0, 0.0, 0.0] and c.zero_is_value


def test_black_background_renders_black(settled, rest_atoms):
    with settled(rest_atoms, 256) as s:
        img = s.render(Camera(eye=(0, 0, 300), target=(0, 0, 0), background=(0, 0, 0)), 32, 32)
        assert (img[0, 0] == 0).all()
        img = s.render(Camera(eye=(0, 0, 300), target=(0, 0, 0)), 32, 32)
        assert (img[0, 0] == 255).all()


def test_scene_zeros_reach_the_library(ctx):
    from surfpart.pipeline import Pipeline
    sc = scene.parse_scene("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0], [1, 0, 0]]\n"
                           "[scene]\natom_steps_per_frame = 0\n[surface]\nparticle_count = 64\nfeedback = 0.0\n"
                           "[camera]\nbackground = [0.0, 0.0, 0.0]\n[effects.constraint]\n"
                           "[effects.repulsion]\ndamping = 0.0\nresolution = 64\n")
    with Pipeline(ctx, sc, timing=False) as p:
        assert p.surface.desc["feedback"] == 0.0
        assert p.neighbours.desc["damping"] == 0.0
        assert list(p.camera().to_c().background) == [0.0, 0.0, 0.0]
