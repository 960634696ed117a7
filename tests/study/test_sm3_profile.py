"""the Shader Model 3.0 profile of the faithful path
(docs/SM3_PROFILE.md), enforced by surfpart_study.sm3_profile on the text the
C loader compiles and on the draw state the library records:

- every program the default path builds (a pipeline with every distribution
  effect on, in a context of its own) belongs to a listed pass and keeps the
  profile, and so does the hash's largest bucket (255 loop iterations);
- the approximations of 3.8 keep it too;
- each measured option outside the profile breaks exactly the rules the
  checker names for it, is marked in the code and, where a scene selects it,
  in surfpart.scene.variants.OUTSIDE_SM3_PROFILE;
- the checker fails on a deliberately bad fixture, naming each rule at its
  line, and not on what sits in comments or under #if 0."""
import numpy as np
import pytest

from conftest import settled_surface
from surfpart import approx, paths
from surfpart.neighbours import Neighbours
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart.scene.variants import OUTSIDE_SM3_PROFILE, sm3_departures
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Camera, Surface
from surfpart_study import sm3_profile as P

SMALL = {"surface.particle_count": 1024, "scene.settle_steps": 2,
         "effects.repulsion.enabled": True, "effects.repulsion.resolution": 128,
         "effects.dispersion.enabled": True, "effects.dispersion.interval": 0.05}


def _default_pipeline_records(ctx, **extra):
    scene = load_scene(paths.SCENES / "default.toml", {**SMALL, **extra})
    with Pipeline(ctx, scene, timing=False) as pipe:
        pipe.settle()
        pipe.frame(render=True)
        stats = dict(pipe.hash_stats)
        deps = pipe.summary()["sm3_profile_departures"]
    return ctx.programs(), stats, deps


def _rules(found):
    return {v.rule for v in found}


def test_default_path_keeps_the_profile(fresh_ctx):
    """Every pass of Figure 16 (constraint, passes 1-2, Eq 47, dispersion,
    render) is built and drawn, every program built is one of them, and none
    breaks a rule; the run reports no departure from the profile."""
    records, stats, deps = _default_pipeline_records(fresh_ctx)
    seen = {P.pass_of(r) for r in records}
    assert None not in seen, [f"{r['vert']} + {r['frag']}" for r in records if P.pass_of(r) is None]
    assert seen == set(P.DEFAULT_PATH)
    assert all(r["draws"] > 0 for r in records)
    found = P.check_programs(fresh_ctx, records)
    assert {k: [str(v) for v in vs] for k, vs in found.items() if vs} == {}
    assert P.check_hash(stats) == []
    assert deps == []
    # the pass-2 target really is the 16-bit one: blended draws, none into RGBA32F
    rep = next(r for r in records if r["frag"] == "repulsion.frag")
    assert rep["blend_fp32"] == 0 and rep["draws"] >= 3


def test_thesis_variant_keeps_the_profile(fresh_ctx):
    """The thesis-literal mode changes what is computed, not what hardware
    it needs: its programs (other defines) keep the profile too."""
    records, _, deps = _default_pipeline_records(fresh_ctx, **{"scene.variant": "thesis"})
    assert any("SP_COLLISION_FILTER 0" in r["defines"] for r in records)
    assert any("SP_SPEED_LIMIT 0" in r["defines"] for r in records)
    found = P.check_programs(fresh_ctx, records)
    assert {k: [str(v) for v in vs] for k, vs in found.items() if vs} == {}
    assert deps == []


@pytest.mark.parametrize("search, layers", [("gather", 1), ("scatter", 4), ("gather", 4)])
def test_gather_and_peeling_keep_the_profile(fresh_ctx, search, layers):
    """The gather and peeling options need nothing a GeForce 6 lacked: the gather
    variant of pass 2 (`search = "gather"`: float loops bounded by a
    uniform, reads at texel centres, no blending) and depth-peeled position
    images (`layers = K`: K pass-1 draws, pass 2 into K <= 4 blended FP16
    targets). Each keeps the profile; the gather pass is built instead of
    the scatter sprite and the read-back pass."""
    records, _, deps = _default_pipeline_records(fresh_ctx, **{"effects.repulsion.search": search,
                                                               "effects.repulsion.layers": layers})
    gather = [r for r in records if (r["vert"], r["frag"]) == P.GATHER_PASS]
    scatter = [r for r in records if r["frag"] in ("repulsion.frag", "repulsion_layers.frag",
                                                   "repulsion_integrate.frag")]
    if search == "gather":
        assert len(gather) == 1 and gather[0]["draws"] >= 3 and not scatter
    else:
        assert not gather and len(scatter) == 2
        assert max(r["max_targets"] for r in scatter) == layers and all(r["blend_fp32"] == 0 for r in scatter)
    peel = [r for r in records if r["frag"] == "positions_peel.frag"]
    assert len(peel) == layers - 1 and all(r["draws"] >= 3 for r in peel)
    found = P.check_programs(fresh_ctx, records)
    assert {k: [str(v) for v in vs] for k, vs in found.items() if vs} == {}
    assert deps == []


@pytest.mark.parametrize("mode, kernel", [("ama", "centre"), ("ama", "lens"), ("multipole", "centre"),
                                          ("inverse_exact", "centre")])
def test_approximations_keep_the_profile(fresh_ctx, rest_atoms, mode, kernel):
    """3.8's approximations, options beside the exact path, are thesis
    methods and keep the profile (the lens kernel's Gauss-Legendre loop is a
    counter loop indexing constants, ps_3_0's `loop aL`)."""
    with SpatialHash(method="B", hash_size=2029, cell_size=6.0, radius=3.0) as h:
        approx.enable_cells(h)
        h.build(rest_atoms)
        surf = Surface(fresh_ctx, particle_count=256, hash_method="B")
        approx.set_approx(surf, mode, ama_kernel=kernel)
        surf.set_hash(h)
        surf.seed(rest_atoms, seed=1)
        surf.step(1)
        surf.release()
    rec = [r for r in fresh_ctx.programs() if "SP_APPROX" in r["defines"]]
    assert len(rec) == 1 and rec[0]["draws"] == 1
    assert [str(v) for v in P.check_record(fresh_ctx, rec[0])] == []


def _build_option(ctx, name, rest_atoms):
    """Builds and draws the option for real; returns its program records."""
    if name == "uint32 hash":
        with SpatialHash(method="A", hash_size=6067, cell_size=1.5, hash_function="uint32") as h:
            h.build(rest_atoms)
            s = Surface(ctx, particle_count=256, hash_function="uint32")
            s.set_hash(h)
            s.seed(rest_atoms)
            s.step(1)
            s.release()
    elif name in ("fp32 accumulation", "rgba16f state"):
        fmt = "rgba16f" if name == "rgba16f state" else "rgba32f"
        with settled_surface(ctx, rest_atoms, 256, steps=1, fmt=fmt) as s:
            nb = Neighbours(s, resolution=64, accumulate="fp32" if fmt == "rgba32f" else "fp16")
            nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
            nb.step()
            s.render_texture(Camera(eye=(0, 0, 45)), 32, 32)
            nb.release()
            s.release()
    else:
        prog = ctx.program("fullscreen.vert", "bench_lookup.frag", {"SP_LOOKUPS": 4, "SP_FETCH": 1})
        prog.release()
    return ctx.programs()


def _build_compute_option(ctx, name, rest_atoms):
    """Runs a compute option for real (pass 1 or the render)."""
    with SpatialHash(method="A", hash_size=6067, cell_size=1.5) as h:
        h.build(rest_atoms)
        s = Surface(ctx, particle_count=256)
        s.set_hash(h)
        s.seed(rest_atoms)
        s.step(1)
        nb = Neighbours(s, resolution=64, pass1="compute" if name == "compute pass 1" else "points")
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step()
        s.render_texture(Camera(eye=(0, 0, 45), rasteriser="compute" if name == "compute render" else "sprites"),
                         32, 32)
        nb.release()
        s.release()


@pytest.mark.parametrize("name", list(P.OPTIONS))
def test_each_option_outside_the_profile_breaks_its_rules(fresh_ctx, rest_atoms, name):
    """Each measured option outside the profile is built for real and breaks
    exactly the rules listed for it (so the list is true and the checker
    sees them); its code carries the mark; a scene that selects it reports
    the departure."""
    opt = P.OPTIONS[name]
    found = []
    if opt.get("compute"):
        if not fresh_ctx.info()["compute"]:
            pytest.skip("the context has no GL 4.3 compute")
        _build_compute_option(fresh_ctx, name, rest_atoms)
        for stage in range(3):
            found += P.check_source(P.compute_source(fresh_ctx, opt["compute"], stage,
                                                     "#define SP_TARGET_FORMAT rgba8\n#define SP_TILE_W 8\n"
                                                     "#define SP_TILE_H 16"), "frag")
    else:
        for r in _build_option(fresh_ctx, name, rest_atoms):
            found += P.check_record(fresh_ctx, r)
    assert _rules(found) == opt["rules"], [str(v) for v in found]
    assert P.MARK in (paths.ROOT / opt["code"]).read_text()
    if opt["scene"]:
        key, value = opt["scene"]
        assert OUTSIDE_SM3_PROFILE[key] == value
        sc = load_scene(paths.SCENES / "default.toml", {**SMALL, key: value})
        assert sm3_departures(sc) == [f'{key} = "{value}"']


def test_scene_marks_match_the_checker():
    """The scene's list of out-of-profile values and the checker's options
    name the same switches, both ways."""
    assert {o["scene"] for o in P.OPTIONS.values() if o["scene"]} == set(OUTSIDE_SM3_PROFILE.items())


def test_checker_fails_on_a_bad_fixture_naming_each_rule(ctx):
    """glsl/test_sm3_bad.{frag,vert} leave the profile once per rule: the
    checker names each rule at its file and line (includes expanded,
    defines applied), and nothing in comments or under #if 0 counts; the
    int counter loop it also holds is allowed."""
    frag = {(v.rule, v.where) for v in P.check_source(ctx.shader_source("test_sm3_bad.frag"), "frag")}
    vert = {(v.rule, v.where) for v in P.check_source(ctx.shader_source("test_sm3_bad.vert"), "vert")}
    assert frag == {("interpolation", "test_sm3_bad.frag:7"), ("integer-types", "test_sm3_bad.frag:26"),
                    ("integer-ops", "test_sm3_bad.frag:27"),
                    ("integer-texture-access", "test_sm3_bad.frag:28"),
                    ("integer-types", "test_sm3_bad.frag:28"), ("vertex-id", "test_sm3_bad.frag:29"),
                    ("render-targets", "test_sm3_bad.frag:12"),
                    ("loop-nesting", "test_sm3_bad.frag:24")}
    assert vert == {("vertex-id", "test_sm3_bad.vert:13"), ("integer-types", "test_sm3_bad.vert:13"),
                    ("varyings", "test_sm3_bad.vert:10"), ("vertex-samplers", "test_sm3_bad.vert:8")}
    assert {r for r, _ in frag | vert} == set(P.SOURCE_RULES) - {"samplers"}
    # one more sampler than ps_3_0 had, and a define switching the bad code off
    text = "".join(f"uniform sampler2D s{i};\n" for i in range(17)) + "out vec4 o;\nvoid main() { o = vec4(0.0); }\n"
    assert _rules(P.check_source(text, "frag")) == {"samplers"}
    guarded = "#if SP_BAD\nint i = 1 << 2;\n#endif\nout vec4 o;\nvoid main() { o = vec4(0.0); }\n"
    assert P.check_source(guarded, "frag") == []
    assert _rules(P.check_source("#define SP_BAD 1\n" + guarded, "frag")) == {"integer-ops", "integer-types"}


def test_draw_state_rules_on_records():
    """The draw-state rules read the library's record of each program."""
    base = {"vert": "a.vert", "frag": "b.frag", "defines": "", "builds": 1, "draws": 1,
            "max_targets": 4, "blend_fp32": 0, "points_fp16_textures": 0}

    class NoSource:
        def shader_source(self, file, defines=None):
            return "void main() {}\n"
    assert P.check_record(NoSource(), base) == []
    bad = {**base, "max_targets": 5, "blend_fp32": 2, "points_fp16_textures": 1}
    assert _rules(P.check_record(NoSource(), bad)) == {"render-targets", "blend-fp16", "vertex-texture-format"}
    assert P.check_hash({"max_bucket_elements": 255}) == []
    assert _rules(P.check_hash({"max_bucket_elements": 256})) == {"loop-iterations"}


def test_program_records_count_builds_and_draws(fresh_ctx):
    """sp_context_get_programs: one record per distinct (vert, frag,
    defines), builds and draws counted, the most targets one draw wrote."""
    a = fresh_ctx.program("fullscreen.vert", "test_constant.frag")
    b = fresh_ctx.program("fullscreen.vert", "test_constant.frag")
    c = fresh_ctx.program("fullscreen.vert", "test_constant.frag", {"SP_X": 1})
    t = fresh_ctx.texture(4, 4)
    a["value"] = (1.0, 2.0, 3.0, 4.0)
    b["value"] = (1.0, 2.0, 3.0, 4.0)
    fresh_ctx.draw(a, t)
    fresh_ctx.draw(b, t, blend="add")
    recs = fresh_ctx.programs()
    assert [(r["defines"], r["builds"], r["draws"], r["max_targets"], r["blend_fp32"]) for r in recs] == \
        [("", 2, 2, 1, 1), ("#define SP_X 1\n", 1, 0, 0, 0)]
    assert np.all(t.read() == 2 * np.array([1.0, 2.0, 3.0, 4.0], np.float32))
    for o in (a, b, c, t):
        o.release()
