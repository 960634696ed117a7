"""Scenes that name their effects and a pipeline that runs only those
: every shipped scene runs without NaN; an effect turned off
removes its passes, uploads and objects (read from the run report); the
command line's exit codes; file-loaded atoms give the inline hash."""
import json
import sys

import numpy as np
import pytest

import subproc
from surfpart import _lib
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene, parse_scene

SCENES = sorted((_lib.ROOT / "scenes").glob("*.toml"))
SMALL = {"surface.particle_count": 2048, "scene.settle_steps": 10, "camera.width": 128,
         "camera.height": 128}


def small(path, **extra):
    ov = dict(SMALL)
    ov.update(extra)
    return load_scene(path, overrides=ov)


def assert_no_nan(pipe):
    st = pipe.state()
    for k, v in st.items():
        assert np.all(np.isfinite(v)), f"{k} holds NaN or Inf"


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_shipped_scene_runs_a_few_frames(ctx, path):
    scene = small(path)
    with Pipeline(ctx, scene) as pipe:
        pipe.settle()
        for _ in range(3):
            img, rec = pipe.frame(render=True)
            assert img.shape == (128, 128, 3)
            assert_no_nan(pipe)
        total = pipe.summary()
    # the passes that ran are those the scene's effects call for
    fx = set(scene.effects)
    counts = total["pass_counts"]
    assert ("constraint" in counts) == ("constraint" in fx)
    assert ("repulsion" in counts) == ("repulsion" in fx)
    if "dispersion" not in fx:
        assert "dispersion" not in counts


def _run(ctx, scene, frames=3):
    with Pipeline(ctx, scene) as pipe:
        pipe.settle()
        for _ in range(frames):
            pipe.frame(render=True)
        return pipe.summary(), pipe.report


def test_each_effect_off_removes_its_passes_and_uploads(ctx):
    """Turning an effect off removes its passes, its uploads and its GPU
    objects (the user's words: simulate only the effects a scene calls for)."""
    base = small(_lib.ROOT / "scenes" / "bullet.toml", **{"scene.settle_steps": 2})
    assert {"sph", "bullet", "constraint", "repulsion", "dispersion"} <= set(base.effects)
    full, full_frames = _run(ctx, base.with_overrides({"effects.dispersion.interval": 0.05}))
    assert full["pass_counts"].get("dispersion", 0) > 0
    assert full["pass_counts"]["hash_upload"] == 3           # atoms move: upload each frame

    no_disp, _ = _run(ctx, base.with_overrides({"effects.dispersion.enabled": False}))
    assert "dispersion" not in no_disp["pass_counts"]
    assert not no_disp["objects"]["dispersion_program"]

    no_rep, _ = _run(ctx, base.with_overrides({"effects.dispersion.enabled": False,
                                          "effects.repulsion.enabled": False}))
    for p in ("positions", "repulsion", "repulsion_integrate", "dispersion"):
        assert p not in no_rep["pass_counts"]
    assert not no_rep["objects"]["neighbours"]
    assert no_rep["draw_calls"] < no_disp["draw_calls"]

    static, static_frames = _run(ctx, base.with_overrides({
        "effects.dispersion.enabled": False, "effects.repulsion.enabled": False,
        "effects.sph.enabled": False, "effects.bullet.enabled": False}))
    # static atoms: the hash is built and uploaded once, before frame 0
    assert "hash_upload" not in static["pass_counts"]
    assert all(r["bytes_uploaded"] == 0 for r in static_frames)
    assert not static["objects"]["atoms_sph"]
    assert full_frames[1]["bytes_uploaded"] > 0


def test_constraint_off_runs_no_particle_pass(ctx):
    scene = small(_lib.ROOT / "scenes" / "default.toml",
                  **{"effects.constraint.enabled": False})
    summary, frames = _run(ctx, scene, frames=2)
    assert summary["pass_counts"] == {"render": 2}


def test_run_report_counts_draw_calls_and_bytes(ctx):
    scene = small(_lib.ROOT / "scenes" / "two_blobs.toml")
    summary, frames = _run(ctx, scene, frames=2)
    per = scene.steps_per_frame
    # per step: passes 1, 2, Eq 47 and the constraint; then one render
    assert frames[0]["draw_calls"] == per * 4 + 1
    assert frames[0]["bytes_read_back"] == 128 * 128 * 16   # the rendered frame only
    assert set(frames[0]["ms"]) >= {"constraint", "repulsion_search", "render", "frame_total"}


def test_file_loaded_atoms_give_the_inline_hash_statistics(ctx, tmp_path, rest_atoms):
    """The same positions from a .npy, a PLY and a VTK file and inline give
    the same hash statistics."""
    from surfpart import io
    np.save(tmp_path / "atoms.npy", rest_atoms)
    io.write_ply(tmp_path / "atoms.ply", rest_atoms)
    io.write_vtk(tmp_path / "atoms.vtk", rest_atoms)
    inline = "[[" + "], [".join(", ".join(repr(float(x)) for x in p) for p in rest_atoms) + "]]"
    stats = []
    for spec in ('shape = "file"\nfile = "atoms.npy"', 'shape = "file"\nfile = "atoms.ply"',
                 'shape = "file"\nfile = "atoms.vtk"', f'shape = "inline"\npositions = {inline}'):
        text = f"[atoms]\ncount = {len(rest_atoms)}\n{spec}\n[surface]\nparticle_count = 64\n[effects.constraint]\n"
        scene = parse_scene(text, path=str(tmp_path / "x.toml"), base_dir=tmp_path)
        with Pipeline(ctx, scene) as pipe:
            stats.append({k: v for k, v in pipe.hash_stats.items() if k != "build_ms"})
    assert all(s == stats[0] for s in stats[1:])


def _cli(*args, cwd=None):
    return subproc.run([sys.executable, "-m", "surfpart", *args], cwd=cwd or _lib.ROOT, timeout=600)


def test_run_command_writes_frames_and_stats(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((_lib.ROOT / "scenes" / "two_blobs.toml").read_text())
    out = tmp_path / "out"
    r = _cli("run", str(_lib.ROOT / "scenes" / "default.toml"), "--frames", "2", "--out", str(out),
             "--dump", "--quiet")
    if r.returncode == 1 and "unavailable" in r.stderr:
        pytest.skip(r.stderr)
    assert r.returncode == 0, r.stderr
    assert (out / "frame_0000.png").exists() and (out / "frame_0001.png").exists()
    stats = json.loads((out / "stats.json").read_text())
    assert stats["total"]["frames"] == 2 and stats["renderer"]
    assert np.load(out / "particles_0001.npy").shape[1] == 4
    assert np.load(out / "atoms_0001.npy").shape == (100, 3)


@pytest.mark.parametrize("text,needle", [
    ("[atoms]\ncount = 10\n[surface]\nraduis = 3.0\n", "surface.radius"),
    ("[atoms]\ncount = 10\n[surface]\nradius = -1.0\n", "surface.radius"),
    ('[atoms]\nshape = "file"\nfile = "missing.ply"\n', "missing.ply"),
])
def test_invalid_scene_exits_2_with_message(tmp_path, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    r = _cli("run", str(p), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert needle in r.stderr and "Traceback" not in r.stderr


def test_malformed_ply_exits_2(tmp_path):
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\n"
                                      "property float y\nproperty float z\nend_header\n1 2 3\n")
    p = tmp_path / "s.toml"
    p.write_text('[atoms]\nshape = "file"\nfile = "bad.ply"\n[effects.constraint]\n')
    r = _cli("run", str(p), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2, r.stderr
    assert "bad.ply" in r.stderr


def test_scene_selects_the_uint32_hash(ctx):
    """`[hash] function = "uint32"` builds the hash and compiles the shader
    with the integer Eq 53 (N-HASH-UINT); the surface it holds is the float
    hash's (the same atoms are read, summed in another order): mean
    residuals within 1e-4 of each other."""
    from surfpart_study import measures
    res = {}
    for fn in ("float", "uint32"):
        scene = small(_lib.ROOT / "scenes" / "default.toml", **{"hash.function": fn})
        with Pipeline(ctx, scene) as pipe:
            assert pipe.hash.desc["hash_function"] == {"float": 0, "uint32": 1}[fn]
            assert pipe.surface.desc["hash_function"] == pipe.hash.desc["hash_function"]
            pipe.settle()
            assert_no_nan(pipe)
            res[fn] = measures.surface_residual(pipe.surface.positions(),
                                                pipe.atom_positions.astype(np.float64))["mean"]
    assert abs(res["float"] - res["uint32"]) < 1e-4, res
    with pytest.raises(Exception, match='hash.function.*"float", "uint32"'):
        small(_lib.ROOT / "scenes" / "default.toml", **{"hash.function": "int"})


THESIS_SCENES = [p for p in SCENES if "[effects.repulsion]" in p.read_text()]


@pytest.mark.parametrize("path", THESIS_SCENES, ids=[p.stem for p in THESIS_SCENES])
def test_shipped_scene_runs_as_the_thesis_variant(ctx, path):
    """`scene.variant = "thesis"` on every shipped scene with
    repulsion: the printed method's settings reach the C objects (collision
    filter off, unbounded correction, Eq 47 undamped, raw force, no speed
    limit, one projection, front-particle reads, Figure 37's placement) and
    a few frames run without NaN however restless the printed method is."""
    scene = small(path, **{"scene.variant": "thesis"})
    with Pipeline(ctx, scene) as pipe:
        s, n = pipe.surface.desc, pipe.neighbours.desc
        assert s["no_collision_filter"] == 1 and s["max_step"] == 1e6
        assert n["damping"] < 1e-20 and n["keep_normal"] == 1 and n["fixed_projection"] == 1
        assert n["no_speed_limit"] == 1 and n["front_particle_reads"] == 1
        assert n["tangent_plane_dispersion"] == int("dispersion" in scene.effects)
        pipe.settle()
        for _ in range(3):
            pipe.frame(render=True)
            assert_no_nan(pipe)
        assert pipe.summary()["variant"] == "thesis"
    with Pipeline(ctx, small(path)) as pipe:   # the corrected default
        s, n = pipe.surface.desc, pipe.neighbours.desc
        assert s["no_collision_filter"] == 0 and n["damping"] > 0 and n["keep_normal"] == 0
        assert n["no_speed_limit"] == 0 and n["front_particle_reads"] == 0
        assert n["tangent_plane_dispersion"] == 0
