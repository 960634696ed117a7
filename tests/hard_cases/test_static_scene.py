"""A scene of static SPH atoms at their own scale: an atom file with
atoms.particle_radius and [effects.constraint] alone. Nothing steps the
atoms, so atoms.dt (whose default, 0.05, is far above the SPH bound
min(0.4 h / sqrt(k), 0.125 h^2 rho0 / mu) at h = 4 r = 0.1) is neither
checked nor used: the scene loads, makes no SPH object, and its particles
settle on the iso-surface F = T of the sizes particle_radius derives,
measured against F computed in float64 from the atoms (Eq 43)."""
import numpy as np
import pytest

from surfpart import sph_scale
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene

R = 0.025          # the particle radius: lattice spacing 2 r


@pytest.fixture
def static_scene(tmp_path):
    """A 6 x 6 x 6 block of atoms at spacing 2 r (216 atoms) and the scene
    that loads it with particle_radius and the constraint only."""
    ax = np.arange(6) * sph_scale.SPACING * R
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    np.save(tmp_path / "block.npy", x)
    (tmp_path / "static.toml").write_text(
        '[scene]\nsettle_steps = 40\nframes = 2\n'
        '[atoms]\nshape = "file"\nfile = "block.npy"\nparticle_radius = 0.025\n'
        '[surface]\nparticle_count = 1024\n[camera]\nwidth = 64\nheight = 64\n'
        '[effects.constraint]\n')
    return tmp_path / "static.toml", x


def test_static_file_scene_with_particle_radius_loads_without_a_time_step(static_scene):
    """Refused before (with the default scene.atom_steps_per_frame = 1):
    atoms.dt = 0.05 (the default) must be <= 0.000125; now it loads with the
    derived sizes and says nothing about atoms.dt, with atom steps or
    without."""
    path, _ = static_scene
    for ov in (None, {"scene.atom_steps_per_frame": 0}):
        sc = load_scene(path, overrides=ov)
        assert not any("atoms.dt" in w for w in sc.warnings)
        d = sph_scale.derived(R, rest_density=sc.atoms["rest_density"])
        assert sc.surface["radius"] == pytest.approx(d["surface_radius"])
        assert sc.surface["threshold"] == pytest.approx(d["threshold"])
        assert sc.surface["max_step"] == pytest.approx(d["max_step"])
        assert sc.hash["cell_size"] == pytest.approx(d["cell_size"])
        assert sc.atoms["kernel_radius"] == pytest.approx(d["kernel_radius"])
        assert sc.atoms["dt"] == 0.05            # the default, untouched (never derived)


def test_static_file_scene_with_particle_radius_runs(ctx, static_scene):
    """It runs: no SPH object, the hash uploaded once, and after settling
    most particles lie within 1 % of T of F computed in float64 from the
    atoms (c = 1 / W(0, h): F = sum (1 - r^2 / h^2)^3 over atoms within h)."""
    path, atoms = static_scene
    sc = load_scene(path)
    with Pipeline(ctx, sc) as pipe:
        assert pipe.atoms is None and not pipe.atoms_dynamic
        pipe.settle()
        for _ in range(sc.frames):
            _, rec = pipe.frame(render=True)
            assert "hash_upload" not in rec["passes"]
        st = pipe.state()
    h, T = sc.surface["radius"], sc.surface["threshold"]
    p = st["position"][st["status"] == 0].astype(np.float64)
    assert len(p) > 0.9 * sc.surface["particle_count"]
    r2 = ((p[:, None, :] - atoms[None].astype(np.float64)) ** 2).sum(-1)
    F = (np.clip(1.0 - r2 / (h * h), 0.0, None) ** 3).sum(1)
    within = np.abs(F - T) / T < 0.01
    assert np.isfinite(st["position"]).all()
    assert within.mean() > 0.9, within.mean()
