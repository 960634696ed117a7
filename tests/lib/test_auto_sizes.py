"""The pipeline's "auto" sizes (DEVIATIONS N-SIZE-2, N-SIZE-3):
resolved from the iso-surface's area by the rule, explicit numbers kept,
re-evaluated when moving atoms grow the surface, the quality measures in
the run report, and the live neighbour search's size change."""
import json

import numpy as np
import pytest

from surfpart import errors, paths, sizing
from surfpart.neighbours import Neighbours
from surfpart.pipeline import Pipeline
from surfpart.run import run_scene
from surfpart.scene import load_scene

AUTO = {"camera.sprite_radius": "auto", "effects.repulsion.enabled": True}


def _default(**ov):
    base = {"surface.particle_count": 2048, "scene.settle_steps": 5, "camera.width": 96, "camera.height": 96}
    base.update(ov)
    return load_scene(paths.SCENES / "default.toml", overrides=base)


def test_auto_sizes_are_the_rule_for_the_scene(ctx):
    sc = _default(**AUTO)
    with Pipeline(ctx, sc) as pipe:
        area = sizing.surface_area(pipe.atom_positions)
        d = sizing.even_spacing(area, 2048)
        nb = pipe.neighbours.desc
        assert pipe.sprite_radius == pytest.approx(sizing.SPRITE_PER_D * d, rel=1e-6)   # c in float32
        assert pipe.camera().sprite_radius == pipe.sprite_radius
        assert nb["radius"] == pytest.approx(sizing.REPULSION_PER_D * d, rel=1e-6)
        assert nb["strength"] == pytest.approx(sizing.STRENGTH_NUMBER * nb["radius"] ** 5 / 0.05 ** 2, rel=1e-5)
        _, bound = pipe._bounds()
        assert nb["resolution"] == int(np.ceil(sizing.PIXELS_PER_D * 2 * bound / d))
        rep = pipe.size_report()
        assert rep["auto"] == ["radius", "resolution", "sprite_radius", "strength"]
        assert rep["rule"]["spacing"] == pytest.approx(d)
        pipe.settle()
        pipe.frame(render=True)


def test_explicit_sizes_keep_working(ctx):
    sc = _default(**{"effects.repulsion.enabled": True, "effects.repulsion.radius": 0.9,
                     "effects.repulsion.resolution": 300, "effects.repulsion.strength": 0.5})
    with Pipeline(ctx, sc) as pipe:
        nb = pipe.neighbours.desc
        assert (nb["radius"], nb["resolution"], nb["strength"]) == (pytest.approx(0.9), 300, 0.5)
        assert pipe.sprite_radius == 0.35                      # default.toml's number
        assert pipe.size_report()["auto"] == []
    # 0: 2 x an auto sprite radius
    with Pipeline(ctx, _default(**AUTO, **{"effects.repulsion.radius": 0.0})) as pipe:
        assert pipe.neighbours.desc["radius"] == pytest.approx(2 * pipe.sprite_radius, rel=1e-6)


def test_constraint_only_scene_builds_no_area(ctx):
    """A scene whose sizes are all numbers measures nothing (no grid, no
    marching cubes): default.toml as shipped."""
    with Pipeline(ctx, _default()) as pipe:
        assert pipe.sizes is None and pipe.size_report() == {"auto": [], "sprite_radius": 0.35}


def test_sizes_follow_a_growing_surface(ctx):
    """The bullet scene (auto sizes): the atoms move apart after the impact,
    the iso-surface grows, and the sizes are measured again every
    SIZING_INTERVAL of surface time; when d moved by more than the
    tolerance the neighbour search takes the new h', image and strength."""
    sc = load_scene(paths.SCENES / "bullet.toml", overrides={
        "surface.particle_count": 1024, "scene.settle_steps": 2, "camera.width": 64, "camera.height": 64,
        "effects.dispersion.enabled": False})
    with Pipeline(ctx, sc) as pipe:
        d0 = pipe.sizes.spacing
        pipe.settle()
        for _ in range(40):                                   # 2 s: the bullet passes through
            _, rec = pipe.frame(render=False)
        ups = pipe.size_updates
        assert ups, "the surface grew but the sizes did not follow"
        last = ups[-1]
        assert last["spacing"] > d0 * (1 + 0.02)
        assert last["area"] == pytest.approx(sizing.surface_area(pipe.atom_positions), rel=0.2)
        nb = pipe.neighbours.desc
        assert nb["radius"] == pytest.approx(last["repulsion_radius"], rel=1e-6)
        assert nb["resolution"] == last["resolution"]
        assert pipe.sprite_radius == pytest.approx(last["sprite_radius"])
        assert any("resize" in r["passes"] for r in pipe.report)
        assert np.isfinite(pipe.state()["position"]).all()


def test_static_atoms_measure_the_area_once(ctx, monkeypatch):
    calls = []
    real = sizing.surface_area
    monkeypatch.setattr(sizing, "surface_area", lambda *a, **k: calls.append(1) or real(*a, **k))
    with Pipeline(ctx, _default(**AUTO)) as pipe:
        pipe.settle()
        for _ in range(3):
            pipe.frame(render=False)
    assert len(calls) == 1


def test_run_reports_quality_in_stats_json(ctx, tmp_path):
    """scene.quality_every: coverage, evenness and residual every N frames
    and at the last, in stats.json, their readbacks apart from the frames'."""
    sc = _default(**AUTO, **{"scene.frames": 3, "scene.quality_every": 2, "scene.settle_steps": 30})
    summary = run_scene(sc, tmp_path / "out", backend=None)
    stats = json.loads((tmp_path / "out" / "stats.json").read_text())
    q = stats["total"]["quality"]
    assert [r["frame"] for r in q] == [1, 2]
    for r in q:
        assert 0.9 <= r["coverage"]["coverage"] <= 1.0 and r["coverage"]["iso_pixels"] > 1000
        assert 0.0 < r["evenness"]["cv"] < 1.0 and r["evenness"]["n"] > 2000 * 0.95
        assert 0.0 <= r["residual"]["within"] <= 1.0
        assert r["bytes_read_back"] > 0
    # the frames' own readback is the rendered image only
    assert all(f["bytes_read_back"] == 96 * 96 * 16 for f in stats["frames"])
    assert stats["total"]["sizes"]["rule"]["count"] == 2048
    assert summary["total"]["frames"] == 3


def test_neighbours_set_sizes(settled, rest_atoms):
    with settled(rest_atoms, 1024, seed=2, steps=20) as s:
        nb = Neighbours(s, resolution=128, radius=0.7, strength=1.0)
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step()
        rep = s.read(("repulsion",))["repulsion"]
        ms = nb.desc["max_speed"]
        nb.set_sizes(radius=1.4, resolution=256)
        assert (nb.desc["radius"], nb.resolution, nb.desc["strength"]) == (pytest.approx(1.4), 256, 1.0)
        assert nb.desc["max_speed"] == pytest.approx(2 * ms)          # the limit keeps its ratio to h'
        assert np.array_equal(s.read(("repulsion",))["repulsion"], rep)  # P_repulsion kept
        assert nb.read()["image"].shape == (256, 256, 4)
        nb.step()
        nb.set_sizes(strength=3.0)
        assert nb.desc["strength"] == 3.0 and nb.resolution == 256
        for kw, msg in ((dict(resolution=8), "resolution = 8: must be in [16"),
                        (dict(radius=-1.0), "radius = -1.0: must be in [0.001, 10000]"),
                        (dict(strength=float("nan")), "strength = nan")):
            with pytest.raises((errors.OutOfRangeError, errors.InvalidArgumentError), match=msg.replace("[", r"\[")):
                nb.set_sizes(**kw)
        with pytest.raises(errors.OutOfRangeError):
            nb.set_sizes(radius=0)
        nb.release()
        s.release()


def test_auto_sizes_without_a_surface_fall_back_with_a_warning(ctx):
    """T above a lone atom's peak F: no iso-surface to size by. The run
    says so in its report and uses the preset sizes; nothing is NaN."""
    sc = load_scene(paths.SCENES / "default.toml", overrides={
        **AUTO, "atoms.shape": "inline", "atoms.positions": [[0.0, 0.0, 0.0]], "atoms.count": 1,
        "surface.threshold": 1.5, "surface.particle_count": 256, "scene.settle_steps": 3,
        "camera.width": 32, "camera.height": 32})
    with Pipeline(ctx, sc) as pipe:
        assert pipe.sizes is None
        assert any("F = T has no surface" in w for w in pipe.warnings)
        assert pipe.sprite_radius == 0.35 and pipe.neighbours.desc["radius"] == pytest.approx(0.7)
        pipe.settle()
        pipe.frame(render=True)
        assert np.isfinite(pipe.state()["position"]).all()
        assert pipe.summary()["warnings"] == pipe.warnings


@pytest.mark.parametrize("dispersion", [False, True])
def test_auto_sizes_even_the_default_blob(ctx, dispersion):
    """The issue's set-up at a reduced size (bench distribution runs the
    full one): the default blob with repulsion and auto sizes at 4096
    particles, 60 frames after settling: the nearest-neighbour cv falls
    and ends <= 0.25 (<= 0.1 with dispersion), the particles stay on the
    surface (>= 95 % within 1 % of T) and cover it (>= 0.99)."""
    sc = load_scene(paths.SCENES / "default.toml", overrides={
        **AUTO, "surface.particle_count": 4096, "camera.width": 256, "camera.height": 256,
        "effects.dispersion.enabled": dispersion})
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        q0 = pipe.quality(("evenness",))
        for _ in range(60):
            pipe.frame(render=False)
        q = pipe.quality()
    print(f"cv {q0['evenness']['cv']:.3f} -> {q['evenness']['cv']:.3f}, within {q['residual']['within']:.3f}, "
          f"coverage {q['coverage']['coverage']:.4f}")
    assert q["evenness"]["cv"] < q0["evenness"]["cv"]
    assert q["evenness"]["cv"] <= (0.1 if dispersion else 0.25)
    assert q["residual"]["within"] >= 0.95
    assert q["coverage"]["coverage"] >= 0.99
