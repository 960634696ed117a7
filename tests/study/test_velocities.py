"""Atom velocities follow the atoms' actual motion (DEVIATIONS
N-VEL-1): the velocities uploaded to the hash, which enter Eq 37 (P_env)
and Eq 36's F^q q' term (Eq 50-51), are zero for static atoms whatever the
scene loaded, zero while the settle steps hold the atoms, the SPH's once
SPH steps them, the script's under scripted motion and the files' (or the
positions' finite differences) for a sequence of files."""
import numpy as np
import pytest

from surfpart import io, paths
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene, parse_scene
from surfpart_study import measures
from surfpart_study.reference import SurfaceParams

DEFAULT = paths.SCENES / "default.toml"


def hash_velocities(pipe):
    """The velocities in the uploaded hash's velocity pool (xyz; w is the
    cell key), one row per pool entry that holds an atom."""
    pools = pipe.hash.textures()
    pos, vel = pools["position_pool"].reshape(-1, 4), pools["velocity_pool"].reshape(-1, 4)
    used = pipe.hash_stats["added_elements"]
    return vel[:used, :3], pos[:used, 3].astype(np.int64)


def near_surface_fraction(pipe, tol=0.01):
    """Fraction of the particles within tol * T of T, F from the float64
    reference field (Eq 43) at the positions read back."""
    st = pipe.surface.read(("position",))
    p = pipe.surface.params()
    prm = SurfaceParams(h=p["radius"], c=p["scale"], T=p["threshold"])
    return measures.surface_residual(st["position"], pipe.atom_positions, prm, tol=tol)["frac_below"]


@pytest.mark.parametrize("velocity", [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
def test_static_atoms_with_velocities_settle_on_the_surface(ctx, velocity):
    """The issue's reproduction: scenes/default.toml with initial_velocity =
    [1, 0, 0] under [atoms] (atoms not stepped). The velocities are ignored
    (the scene says so) and uploaded as zero; after the 150 settle steps
    >= 99 % of the particles are within 1 % of T, as without the velocity
    (before the fix: 0.9 %)."""
    sc = load_scene(DEFAULT, overrides={"atoms.initial_velocity": velocity,
                                        "surface.particle_count": 8192})
    moving = any(velocity)
    assert any("atoms.initial_velocity is ignored: the atoms are static" in w
               for w in sc.warnings) == moving
    with Pipeline(ctx, sc) as pipe:
        assert not np.any(hash_velocities(pipe)[0])
        pipe.settle()
        frac = near_surface_fraction(pipe)
        pipe.frame(render=False)
        assert not np.any(pipe.atom_velocities) and not np.any(hash_velocities(pipe)[0])
    assert frac >= 0.99, frac


def test_single_file_and_inline_velocities_of_static_atoms_are_ignored(tmp_path):
    x = np.array([[0, 0, 0], [2, 0, 0]], np.float32)
    io.write_ply(tmp_path / "a.ply", x, np.ones_like(x))
    sc = load_scene(_write(tmp_path / "s.toml", "[scene]\natom_steps_per_frame = 0\n"
                                                "[atoms]\nshape = \"file\"\nfile = \"a.ply\"\n"
                                                "[effects.constraint]\n"))
    assert any(w.startswith(f"the velocities in {tmp_path / 'a.ply'} is ignored") for w in sc.warnings)
    sc = parse_scene("[scene]\natom_steps_per_frame = 0\n[atoms]\nshape = \"inline\"\n"
                     "positions = [[0, 0, 0]]\nvelocities = [[0, 1, 0]]\n[effects.constraint]\n")
    assert any(w.startswith("atoms.velocities is ignored: the atoms are static") for w in sc.warnings)
    # SPH stepping the atoms uses them: no warning
    sc = parse_scene("[atoms]\nshape = \"inline\"\npositions = [[0, 0, 0]]\nvelocities = [[0, 1, 0]]\n"
                     "[effects.sph]\n[effects.constraint]\n")
    assert not any("ignored" in w for w in sc.warnings)
    # scripted motion gives its own velocities
    sc = parse_scene("[atoms]\ninitial_velocity = [1, 0, 0]\n[effects.scripted_motion]\n"
                     "kind = \"velocity\"\nvelocity = [0, 1, 0]\n[effects.constraint]\n")
    assert any("effects.scripted_motion gives the atoms' velocities" in w for w in sc.warnings)


def test_sph_velocities_after_the_held_settle(ctx):
    """SPH steps the atoms: zero velocities while the settle steps hold
    them, the SPH's from the first frame on (each pool entry carries its
    atom's velocity)."""
    sc = load_scene(paths.SCENES / "bullet.toml", overrides={
        "surface.particle_count": 1024, "scene.settle_steps": 2, "atoms.initial_velocity": [0.5, 0, 0],
        "effects.repulsion.enabled": False, "effects.dispersion.enabled": False})
    assert not any("ignored" in w for w in sc.warnings)
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        assert not np.any(hash_velocities(pipe)[0])
        pipe.frame(render=False)
        vel, atom = hash_velocities(pipe)
        sph = pipe.atoms.velocities
        assert np.abs(sph).max() > 0.1
        np.testing.assert_array_equal(vel, sph[atom])
        np.testing.assert_array_equal(pipe.atom_velocities, sph)


def test_scripted_motion_velocities(ctx):
    sc = load_scene(paths.SCENES / "metaballs.toml", overrides={
        "surface.particle_count": 1024, "scene.settle_steps": 2, "effects.repulsion.enabled": False})
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        assert not np.any(hash_velocities(pipe)[0])
        pipe.frame(render=False)
        vel, atom = hash_velocities(pipe)
        m = sc.effects["scripted_motion"]
        axis = np.asarray(m["axis"], np.float64) / np.linalg.norm(m["axis"])
        expect = m["angular_speed"] * np.cross(axis, pipe.atom_positions.astype(np.float64) - m["center"])
        np.testing.assert_allclose(vel, expect[atom], rtol=0, atol=1e-4 * np.abs(expect).max())


def _write(p, text):
    p.write_text(text)
    return p


@pytest.mark.parametrize("with_file_velocities", [False, True])
def test_two_frame_sequence(ctx, tmp_path, with_file_velocities):
    """Two files, the second the first moved by v T (T: one frame's surface
    time). The atoms rest during a frame and jump between frames: without
    velocities in the files the hash carries zero in frame 0 (no jump led
    into it) and v in frame 1 (the difference); with them (and the files'
    frame time, which converts them to the surface clock), the files' own
    velocities in both frames (here 2 v, to tell them apart)."""
    x0 = np.array([[0, 0, 0], [2.5, 0, 0], [0, 2.5, 0]], np.float32)
    T = 0.05 * 2
    v = np.float32([1.0, -0.5, 0.25])
    x1 = x0 + v * np.float32(T)
    fv = np.broadcast_to(2 * v, x0.shape) if with_file_velocities else None
    io.write_ply(tmp_path / "a_0.ply", x0, fv)
    io.write_ply(tmp_path / "a_1.ply", x1, fv)
    sc = load_scene(_write(tmp_path / "s.toml", "[scene]\nframes = 2\nsteps_per_frame = 2\n"
                                                "atom_steps_per_frame = 0\nsettle_steps = 2\n"
                                                "[atoms]\nshape = \"file\"\nfile = \"a_{frame}.ply\"\n"
                                                f"frame_time = {T}\n"
                                                "[surface]\nparticle_count = 256\n[effects.constraint]\n"))
    expects = (2 * v, 2 * v) if with_file_velocities else (0 * v, v)
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        assert not np.any(hash_velocities(pipe)[0])
        for k, x in enumerate((x0, x1)):
            pipe.frame(render=False)
            np.testing.assert_array_equal(pipe.atom_positions, x)
            vel, _ = hash_velocities(pipe)
            expect = expects[k]
            np.testing.assert_allclose(vel, np.broadcast_to(expect, vel.shape), rtol=1e-5, atol=1e-6)
