"""Atom-file sequences played as one run (surfpart.sequence): a
folder as a sequence, velocities from files or differences matched by id,
frames whose atom count changes, the measured run report, the dam break
scene and the `atoms` / `run FOLDER` commands."""
import json
import sys

import numpy as np
import pytest

from surfpart.sequence import (BUDGET_MARGIN, count_for_area, frame_velocities, sequence_scene, surface_seeds,
                               write_atom_frames)
from surfpart.io import read_points, write_points
from surfpart.pipeline import Pipeline
from surfpart.scene import SceneError, atom_frame_data, load_scene, parse_scene
from surfpart import paths

from subproc import run

R = 0.05


def _blob(n_side=6, r=R, seed=0):
    """A jittered lattice block of spacing 2 r."""
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g - (n_side - 1) / 2) * 2 * r
    return (x + np.random.default_rng(seed).uniform(-0.01, 0.01, x.shape) * r).astype(np.float32)


# ---------------------------------------------------------------- folders

def test_folder_is_a_sequence_in_frame_number_order(tmp_path):
    x = _blob(3)
    for f in (0, 1, 2, 10):
        write_points(tmp_path / f"frame_{f}.vtk", x + f)
    sc = sequence_scene(tmp_path, R)
    assert sc.atoms["sequence"] and sc.frames == 4
    assert [p.rsplit("_", 1)[1] for p in sc.atoms["paths"]] == ["0.vtk", "1.vtk", "2.vtk", "10.vtk"]
    np.testing.assert_allclose(atom_frame_data(sc, 3)["positions"], x + 10)


@pytest.mark.parametrize("files, expected", [
    (["a_1.vtk", "a_2.ply"], "of 2 kinds"),
    (["a_1.vtk", "b_01.vtk"], "the same frame number 1"),
    (["a.vtk"], "has no frame number"),
    ([], "holds no atom files"),
])
def test_bad_folders(tmp_path, files, expected):
    for f in files:
        write_points(tmp_path / f, _blob(2))
    with pytest.raises(SceneError, match=expected):
        sequence_scene(tmp_path, R)


def test_more_frames_than_files_and_no_radius(tmp_path):
    write_points(tmp_path / "a_0.npz", _blob(2))
    with pytest.raises(SceneError, match=r"scene.frames = 5: must be <= 1"):
        sequence_scene(tmp_path, R, overrides={"scene.frames": 5})
    with pytest.raises(SceneError, match="atoms.particle_radius"):
        sequence_scene(tmp_path)


# ---------------------------------------------------------------- velocities

def _frame(x, v=None, ids=None):
    return {"positions": np.asarray(x, np.float32), "velocities": v, "ids": ids}


def test_differences_matched_by_id_with_atoms_added_and_removed():
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=(6, 3))
    ids0 = np.array([10, 11, 12, 13, 14, 15])
    # frame 1: atom 12 removed, 20 and 21 new, the order shuffled, everyone moved by its own offset
    keep = [5, 0, 4, 1, 3]
    off = rng.normal(size=(5, 3))
    x1 = np.vstack([x0[keep] + off, rng.normal(size=(2, 3))])
    ids1 = np.concatenate([ids0[keep], [20, 21]])
    v, matched = frame_velocities(_frame(x0, ids=ids0), _frame(x1, ids=ids1), "differences", 0.0, 0.5)
    np.testing.assert_allclose(v[:5], off / 0.5, rtol=1e-5)
    assert not v[5:].any() and matched == pytest.approx(5 / 7)


def test_differences_by_index_without_ids_and_none_when_counts_differ():
    x0 = np.zeros((4, 3))
    v, m = frame_velocities(_frame(x0), _frame(x0 + [1, 2, 3]), "differences", 0.0, 2.0)
    np.testing.assert_allclose(v, np.broadcast_to([0.5, 1.0, 1.5], (4, 3)))
    assert m == 1.0
    v, m = frame_velocities(_frame(x0), _frame(np.ones((5, 3))), "differences", 0.0, 2.0)
    assert not v.any() and m == 0.0


def test_file_velocities_on_the_surface_clock_and_modes():
    x = np.zeros((3, 3))
    vf = np.full((3, 3), 2.0, np.float32)
    # 0.02 s of simulation per frame, surface frame 0.3 s: v * 0.02 / 0.3
    v, m = frame_velocities(None, _frame(x, vf), "files", 0.02, 0.3)
    np.testing.assert_allclose(v, 2.0 * 0.02 / 0.3, rtol=1e-6)
    v, _ = frame_velocities(None, _frame(x, vf), "auto", 0.02, 0.3)     # auto: files with a frame time
    np.testing.assert_allclose(v, 2.0 * 0.02 / 0.3, rtol=1e-6)
    v, _ = frame_velocities(_frame(x - 1), _frame(x, vf), "auto", 0.0, 0.5)   # no frame time: differences
    np.testing.assert_allclose(v, 2.0)
    v, _ = frame_velocities(_frame(x - 1), _frame(x, vf), "none", 0.02, 0.5)
    assert not v.any()
    with pytest.raises(SceneError, match="frame_time"):
        frame_velocities(None, _frame(x), "files", 0.02, 0.3)


def test_surface_seeds_start_outside_the_volume():
    x = _blob(8).astype(np.float64)
    s = surface_seeds(x, 4 * R, 2000, R, seed=3)
    assert s.shape == (2000, 3) and np.isfinite(s).all()
    # every seed lies outside the atoms' box, about 0.97 r beyond its face
    half = np.abs(x).max(axis=0)
    out = np.max(np.abs(s) - half, axis=1)
    assert (out > 0.5 * R).mean() > 0.95 and np.median(out) < 1.5 * R
    assert np.array_equal(s, surface_seeds(x, 4 * R, 2000, R, seed=3))


# ---------------------------------------------------------------- played on the GPU

def _write_seq(folder, frames_x, ids=None):
    for f, x in enumerate(frames_x):
        write_points(folder / f"atoms_{f:04d}.vtk", x, None, None if ids is None else ids[f])


def test_played_sequence_follows_a_moving_blob_with_shuffled_ids(ctx, tmp_path):
    """A rigid translation of 0.4 r a frame; the files list the atoms in a
    different order each frame, with ids: the particles follow (their mean
    moves with the atoms) and stay on the surface."""
    x = _blob(6)
    rng = np.random.default_rng(2)
    xs, ids = [], []
    for f in range(5):
        perm = rng.permutation(len(x))
        xs.append(x[perm] + np.float32([0.4 * R * f, 0, 0]))
        ids.append(perm)
    _write_seq(tmp_path, xs, ids)
    assert sequence_scene(tmp_path, R).quality_every == 25       # a sequence's default: every 25th frame
    sc = sequence_scene(tmp_path, R, overrides={"surface.particle_count": 4096, "scene.settle_steps": 40,
                                                "scene.quality_every": 1})
    assert sc.surface["atoms_at_rest"] is False   # the pipeline forces it
    with Pipeline(ctx, sc) as p:
        assert p.surface.desc["atoms_at_rest"] == 1
        p.settle()
        m0 = p.surface.positions().mean(axis=0)
        recs = [p.frame(render=False)[1] for _ in range(5)]
        m4 = p.surface.positions().mean(axis=0)
    assert all(r["atoms"]["velocities_matched"] == 1.0 for r in recs[1:])
    assert (m4 - m0)[0] == pytest.approx(4 * 0.4 * R, abs=0.1 * R)
    assert max(r["quality"]["residual"]["mean"] for r in recs) < 1e-2
    assert all(r["quality"]["coverage"]["coverage"] > 0.95 and r["quality"]["evenness"]["cv"] < 0.5
               for r in recs)


def test_unchanged_frames_keep_the_field_and_give_what_a_rebuild_gives(ctx, tmp_path):
    """A frame whose atoms and velocities are those the field was made of
    (frame 0 after the constructor, a repeated file) builds no hash and runs
    no droplet rule again; the particles are the same, bit for bit, as when
    every frame rebuilds (the field's source forgotten before each frame)."""
    x = np.concatenate([_blob(5), np.float32([[0.0, 0.0, 12 * R]])])      # a lone atom: droplet copies
    shift = np.float32([0.3 * R, 0, 0])
    _write_seq(tmp_path, [x, x, x + shift, x + shift, x])
    sc = sequence_scene(tmp_path, R, overrides={"surface.particle_count": 1024, "scene.quality_every": 0})
    runs = []
    for forget in (False, True):
        with Pipeline(ctx, sc) as p:
            p.settle()
            recs = []
            for _ in range(5):
                if forget:
                    p._field_source = None
                recs.append(p.frame(render=False)[1])
            runs.append((p.surface.positions().copy(), recs))
    (kept, recs), (rebuilt, recs_rebuilt) = runs
    assert all(r["atoms"]["droplet_copies"] > 0 for r in recs)
    assert [r["atoms"]["droplet_copies"] for r in recs] == [r["atoms"]["droplet_copies"] for r in recs_rebuilt]
    # frames 0 and 1: as built; 2 moved; 3: the same place, but velocity 0 now; 4 moved
    assert ["hash_upload" in r["passes"] for r in recs] == [False, False, True, True, True]
    assert all("hash_upload" in r["passes"] for r in recs_rebuilt)
    assert np.array_equal(kept, rebuilt)


def test_played_sequence_with_a_changing_atom_count(ctx, tmp_path):
    """An emitter: each frame adds a layer of atoms on top (new ids); the
    run goes on, counts follow the files, the particles stay on the surface
    and none is lost."""
    base = _blob(6)
    layer = base[base[:, 2] > base[:, 2].max() - R]
    xs, ids, x, i = [], [], base, np.arange(len(base))
    for f in range(4):
        xs.append(x)
        ids.append(i)
        x = np.vstack([x, layer + np.float32([0, 0, 2 * R * (f + 1)])])
        i = np.arange(len(x))
    _write_seq(tmp_path, xs, ids)
    sc = sequence_scene(tmp_path, R, overrides={"surface.particle_count": 4096, "scene.settle_steps": 40,
                                                "scene.quality_every": 1})
    with Pipeline(ctx, sc) as p:
        p.settle()
        recs = [p.frame(render=False)[1] for _ in range(4)]
        st = p.surface.read(("position",))
    assert [r["atoms"]["count"] for r in recs[1:]] == [len(x) for x in xs[1:]]
    assert recs[-1]["quality"]["residual"]["lost"] == 0.0
    assert recs[-1]["quality"]["residual"]["median"] < 1e-2
    # the surface moved up with the new layers: particles on the column's sides and above its top
    z = st["position"][:, 2]
    assert (z > base[:, 2].max() + 2 * R).mean() > 0.05
    assert z.max() > xs[-1][:, 2].max() + 0.5 * R


# ---------------------------------------------------------------- the dam break and the commands

SMALL = ["--set", "atoms.extent=[0.3,0.25,0.2]", "--set", "atoms.center=[0.15,0.125,0.1]",
         "--set", "effects.walls.box_max=[0.6,0.5,0.2]"]


def test_dam_break_scene_is_at_a_real_scale():
    sc = load_scene(paths.SCENES / "dam_break.toml")
    assert sc.atoms["count"] == 20000 and sc.frames >= 100
    assert {"sph", "gravity", "walls"} <= set(sc.effects) and sc.surface["particle_count"] == 65536
    assert sc.atoms["kernel_radius"] == pytest.approx(4 * 0.025) and sc.atoms["spacing"] == pytest.approx(0.05)
    assert not sc.warnings


def test_atoms_command_and_run_folder(tmp_path):
    """`surfpart atoms` writes the small dam break's frames (velocities, ids,
    atoms inside the walls); `surfpart run FOLDER --particle-radius` plays
    them and reports residual and time per frame."""
    exe = [sys.executable, "-m", "surfpart"]
    r = run(exe + ["atoms", str(paths.SCENES / "dam_break.toml"), "--out", str(tmp_path / "atoms"),
                   "--frames", "4", "--quiet"] + SMALL, timeout=300)
    assert r.returncode == 0, r.stderr
    files = sorted((tmp_path / "atoms").glob("atoms_*.vtk"))
    assert len(files) == 4
    d0, d3 = read_points(files[0]), read_points(files[3])
    assert np.array_equal(d3["ids"], np.arange(len(d0["positions"])))
    assert (d3["positions"].min(axis=0) > -0.01).all() and np.abs(d3["velocities"]).max() > 0
    assert not np.array_equal(d0["positions"], d3["positions"])
    r = run(exe + ["run", str(tmp_path / "atoms"), "--particle-radius", "0.025", "--out", str(tmp_path / "run"),
                   "--quiet", "--set", "surface.particle_count=4096", "--set", "scene.settle_steps=30",
                   "--set", "scene.quality_every=1"], timeout=300)
    assert r.returncode == 0, r.stderr
    st = json.loads((tmp_path / "run" / "stats.json").read_text())
    assert len(st["frames"]) == 4 and (tmp_path / "run" / "frame_0003.png").is_file()
    for f in st["frames"]:
        assert f["quality"]["residual"]["mean"] < 0.05 and 0.0 <= f["quality"]["coverage"]["coverage"] <= 1.0
    # no radius: an input error naming the key
    r = run(exe + ["run", str(tmp_path / "atoms"), "--out", str(tmp_path / "run2")], timeout=120)
    assert r.returncode == 2 and "atoms.particle_radius" in r.stderr


def test_write_atom_frames_rejects_scripted_motion(tmp_path):
    sc = parse_scene('[atoms]\nshape = "cube"\nsize = 4.0\nspacing = 2.0\n[effects.scripted_motion]\n'
                     'velocity = [1.0, 0.0, 0.0]\n')
    with pytest.raises(SceneError, match="SPH effects only"):
        write_atom_frames(sc, tmp_path)
    with pytest.raises(SceneError, match="--format"):
        write_atom_frames(sc, tmp_path, ".vtu")


# ---------------------------------------------------------------- the count rule (N-COUNT-AREA)

def test_count_rule_follows_the_surface_area(tmp_path):
    """No surface.particle_count: the count packs frame 0's area at d =
    SPACING_PER_R r. The block of 6^3 atoms of spacing 2 r has its surface
    about 0.97 r outside the outer atoms (N-SCALE-T): a box of side
    10 r + 2 x 0.97 r, rounded at its edges (so a little less area). An
    explicit count wins; a surface that grows over the sequence gets the
    adaptive count with frame 0's count alive and the largest frame's count
    (with the margin) as the budget."""
    x = _blob(6)
    write_points(tmp_path / "one.vtk", x)
    one = sequence_scene(tmp_path / "one.vtk", R)
    n = one.surface["particle_count"]
    assert one.effects["repulsion"]["search"] == "gather" and "probes" not in one.effects
    box = count_for_area(6 * (10 * R + 2 * 0.97 * R) ** 2, R)
    assert 0.8 * box < n <= 1.02 * box
    assert sequence_scene(tmp_path / "one.vtk", R, overrides={"surface.particle_count": 999}) \
        .surface["particle_count"] == 999
    seq = tmp_path / "seq"
    seq.mkdir()
    xs = [x]
    for f in range(1, 3):                  # a second, third block beside the first: 2x, 3x the area
        xs.append(np.vstack([xs[-1], x + np.float32([16 * R * f, 0, 0])]))
    for f, xf in enumerate(xs):
        write_points(seq / f"frame_{f}.vtk", xf)
    sc = sequence_scene(seq, R)
    pr = sc.effects["probes"]
    assert pr["adapt"] and pr["initial_count"] == pytest.approx(n, rel=0.01)
    assert sc.surface["particle_count"] == pytest.approx(3 * n * BUDGET_MARGIN, rel=0.02)
    assert sc.hash["method"] == "A_culled" and sc.quality_every == 25
    assert sc.effects["repulsion"]["search"] == "gather"        # the sequence scene's search, adaptive too
