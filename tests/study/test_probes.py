"""Probes for the parts of the iso-surface no particle has found (
surfpart.probes, csrc/adapt.c, DEVIATIONS N-PROBE-1): which components hold
particles is decided by the float64 reference labelling of the field
(surfpart_study.reference.components), never by the GPU's state."""
import csv
import math

import numpy as np
import pytest

from conftest import backend_name

from surfpart import errors, paths, probes, sizing
from surfpart.neighbours import Neighbours
from surfpart.pipeline import Pipeline
from surfpart.scene import SceneError, initial_atoms, load_scene
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
from surfpart_study import sm3_profile as P
from surfpart_study.bench import components
from surfpart_study.longrun import long_run
from surfpart_study.reference import SurfaceParams
from surfpart_study.reference import components as rc

REF = SurfaceParams()


def _two_blobs():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(40, 3)) * 2.0 + [-8.0, 0, 0]
    b = rng.normal(size=(10, 3)) * 1.0 + [8.0, 0, 0]
    return a.astype(np.float32), np.vstack([a, b]).astype(np.float32)


def _surface(ctx, atoms, seeds, n):
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5)
    h.build(atoms, np.zeros_like(atoms))
    s = Surface(ctx, particle_count=n, hash_method="A")
    s.set_hash(h)
    s.seed(seeds, seed=1)
    return h, s


def _counts(comp, s):
    st = s.read(("position",))
    return rc.particles_per_component(comp, st["position"][st["status"] != 1, :3])[0]


def test_probes_find_a_component_no_particle_reached(ctx):
    """Two separate blobs, particles seeded on the big one only: without
    probes the small one holds none after 40 steps; with 8 probes per step it
    holds some after 5, and none of the particles is lost or non-finite."""
    seeds, atoms = _two_blobs()
    comp = rc.label_surfaces(atoms, REF)
    assert comp.count == 2
    small = int(np.argmin(comp.areas))
    n = 1024
    d = sizing.even_spacing(comp.areas.sum(), n)
    h, s = _surface(ctx, atoms, seeds, n)
    with h, s:
        s.step(40)
        assert _counts(comp, s)[small] == 0            # the thesis' method never gets there
        probes.set_probe(s, probes_per_step=8, cell_size=probes.CELL_PER_D * d)
        s.step(5)
        c = _counts(comp, s)
        assert c[small] > 0
        st = s.read(("position",))
        assert np.isfinite(st["position"]).all()
        assert c.sum() == n                              # every particle on one of the two
        # switching them off keeps the particles where they are and stops moving them there
        probes.set_probe(s, probes_per_step=0)
        assert probes.get_probe(s)["probes_per_step"] == 0
        before = _counts(comp, s)[small]
        s.step(10)
        assert _counts(comp, s)[small] == before


def test_probes_leave_a_covered_surface_alone(ctx):
    """One blob evenly covered (repulsion with the rule's sizes): no probe
    lands where the occupancy shows no particle, so no particle jumps
    (more than 2 d in one step) in 40 steps."""
    rng = np.random.default_rng(1)
    atoms = (rng.normal(size=(40, 3)) * 2.0).astype(np.float32)
    comp = rc.label_surfaces(atoms, REF)
    n = 1024
    sz = sizing.auto_sizes(comp.areas.sum(), n, 14.0)
    h, s = _surface(ctx, atoms, atoms, n)
    with h, s, Neighbours(s, resolution=sz.resolution, radius=sz.repulsion_radius, strength=sz.strength,
                          damping=1.0) as nb:
        nb.set_bounds((0.0, 0.0, 0.0), 14.0)
        for _ in range(150):
            nb.step()
            s.step(1)
        probes.set_probe(s, probes_per_step=8, cell_size=probes.CELL_PER_D * sz.spacing)
        p0 = s.read(("position",))["position"][:, :3]
        jumps = 0
        for _ in range(40):
            nb.step()
            s.step(1)
            p = s.read(("position",))["position"][:, :3]
            jumps += int((np.linalg.norm(p - p0, axis=1) > 2 * sz.spacing).sum())
            p0 = p
        assert jumps == 0


def test_accept_below_is_the_even_count_of_the_smallest_disc():
    """fill x pi (2 d)^2 / (sqrt(3) / 2 d^2): the particles an even hexagonal
    cover puts on the disc of one cell's radius; 0 means none may be there."""
    assert probes.accept_below(0.0) == 1.0
    assert probes.accept_below(1.0) == pytest.approx(4 * math.pi / (math.sqrt(3) / 2))
    assert probes.accept_below(0.5, 1.0) == pytest.approx(max(1.0, 0.5 * math.pi / (math.sqrt(3) / 2)))
    assert probes.accept_below(0.01) == 1.0


def test_probe_arguments_are_checked(ctx):
    seeds, atoms = _two_blobs()
    h, s = _surface(ctx, atoms, seeds, 256)
    with h, s:
        with pytest.raises(errors.SurfpartError, match="probes_per_step = -1"):
            probes.set_probe(s, probes_per_step=-1, cell_size=1.0)
        with pytest.raises(errors.SurfpartError, match=r"probes_per_step = 257: must be in \[0, particle_count"):
            probes.set_probe(s, probes_per_step=257, cell_size=1.0)
        for bad in (0.0, -1.0, float("nan"), float("inf")):
            with pytest.raises(errors.SurfpartError, match="cell_size"):
                probes.set_probe(s, probes_per_step=4, cell_size=bad)
        with pytest.raises(errors.SurfpartError, match="newton_steps = 65"):
            probes.set_probe(s, probes_per_step=4, cell_size=1.0, newton_steps=65)
        for bad in (0.5, 2e6, float("nan")):
            with pytest.raises(errors.SurfpartError, match="accept_below"):
                probes.set_probe(s, probes_per_step=4, cell_size=1.0, accept_below=bad)
        assert probes.get_probe(s)["probes_per_step"] == 0      # a refused call changes nothing
        probes.set_probe(s, probes_per_step=4, cell_size=1.0)
        d = probes.get_probe(s)
        assert (d["hash_size"], d["newton_steps"], d["accept_below"]) == (257, 8, 1.0)  # prime >= 256
        s.step(2)


def test_probes_keep_the_sm3_profile(fresh_ctx):
    """The occupancy pass and the SP_PROBE constraint variant break no rule
    of the Shader Model 3.0 profile (float arithmetic, fp16 blending,
    vertex texture fetch of RGBA32F)."""
    seeds, atoms = _two_blobs()
    h, s = _surface(fresh_ctx, atoms, seeds, 256)
    with h, s:
        probes.set_probe(s, probes_per_step=4, cell_size=1.0)
        s.step(3)
    records = fresh_ctx.programs()
    mine = [r for r in records if r["frag"] == "occupancy.frag" or "SP_PROBE 1" in (r["defines"] or "")]
    assert len(mine) == 2 and all(r["draws"] > 0 for r in mine)
    found = P.check_programs(fresh_ctx, mine)
    assert {k: [str(v) for v in vs] for k, vs in found.items() if vs} == {}


def test_scene_switch_is_off_by_default_and_checked():
    """The reproduction scenes keep the thesis' method: no probes unless the
    scene names them; bad values name the key and the bound."""
    for f in sorted(paths.SCENES.glob("*.toml")):
        assert "probes" not in load_scene(f).effects, f.name
    sc = load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.enabled": True})
    assert sc.effects["probes"] == {"enabled": True, "per_step": 16, "cell_per_d": 2.0, "newton_steps": 8,
                                    "fill": 0.0, "adapt": False, "initial_count": 0, "fission": 0.8,
                                    "death": 1.5, "rate": 0.2}
    with pytest.raises(SceneError, match="effects.probes needs effects.constraint"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.enabled": True,
                                                           "effects.constraint.enabled": False,
                                                           "effects.repulsion.enabled": False,
                                                           "effects.dispersion.enabled": False})
    with pytest.raises(SceneError, match=r"effects.probes.per_step.*particle_count = 4096"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.per_step": 5000})
    with pytest.raises(SceneError, match="effects.probes.cell_per_d"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.cell_per_d": 0.0})
    with pytest.raises(SceneError, match=r"atoms.blobs\[0\].inner_radius"):
        load_scene(paths.SCENES / "hole.toml", overrides={"atoms.blobs": [
            {"center": [0.0, 0.0, 0.0], "count": 10, "radius": 4.0, "inner_radius": 4.0}]})


def test_hollow_blob_and_blob_velocity():
    """atoms.blobs' inner_radius and velocity: the hole scene's shell has no
    atom inside 8, its core moves at (0, 0, 1), the shell rests."""
    sc = load_scene(paths.SCENES / "hole.toml")
    x, v = initial_atoms(sc)
    shell, core = slice(0, 600), slice(600, 800)
    r = np.linalg.norm(x[shell], axis=1)
    assert r.min() >= 8.0 - 1e-5 and r.max() <= 10.5 + 1e-5
    assert np.linalg.norm(x[core], axis=1).max() <= 6.0 + 1e-5
    assert (v[shell] == 0).all() and (v[core] == [0.0, 0.0, 1.0]).all()


def test_pipeline_runs_the_probes_and_sizes_their_cell(ctx):
    """A scene with effects.probes: the cell is cell_per_d x the pipeline's d."""
    sc = load_scene(paths.SCENES / "hole.toml", overrides={
        "effects.probes.enabled": True, "surface.particle_count": 1024, "scene.settle_steps": 4,
        "scene.frames": 2, "camera.width": 64, "camera.height": 64})
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        pipe.frame(render=False)
        d = probes.get_probe(pipe.surface)
        assert d["probes_per_step"] == 16
        assert d["cell_size"] == pytest.approx(2.0 * pipe.spacing(), rel=1e-6)
        assert pipe.spacing() == pytest.approx(pipe.sizes.spacing)


def test_bench_components_quick(ctx, tmp_path):
    """bench components --quick: the hole scene without and with probes; per
    frame the reference's components, none found that is not present, every
    one found in these first frames (the cavity opens later), the files well
    formed and finite."""
    try:
        assert components.run(out=tmp_path, backend=backend_name(), quick=True) == 0
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"backend {backend_name()} unavailable: {exc}")
    with open(tmp_path / "components.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with open(tmp_path / "series.csv", newline="") as f:
        series = list(csv.DictReader(f))
    assert [(r["scene"], r["config"]) for r in rows] == [("hole", "fixed"), ("hole", "probes")]
    for r in rows:
        for k in ("longest_miss", "coverage_min", "cv_max", "passes_ms"):
            assert math.isfinite(float(r[k])), (k, r[k])
        assert int(r["longest_miss"]) == 0
    assert {int(s["frame"]) for s in series} == set(range(7))
    for s in series:
        assert 1 <= int(s["present"]) and int(s["found"]) == int(s["present"]) and int(s["least"]) >= 1
    assert (tmp_path / "components.png").read_bytes()[:4] == b"\x89PNG"


def test_probe_objects_are_released(fresh_ctx):
    """The occupancy texture and program live while the probes are on:
    switched off, on again, and with the surface released, the context's
    object counts return to where they were (no GL object left behind)."""
    seeds, atoms = _two_blobs()
    base = fresh_ctx.object_counts()
    h, s = _surface(fresh_ctx, atoms, seeds, 256)
    with h, s:
        with_surface = fresh_ctx.object_counts()
        probes.set_probe(s, probes_per_step=4, cell_size=1.0)
        s.step(2)
        on = fresh_ctx.object_counts()
        assert on["textures"] == with_surface["textures"] + 1
        probes.set_probe(s, probes_per_step=0)
        assert fresh_ctx.object_counts()["textures"] == with_surface["textures"]
        probes.set_probe(s, probes_per_step=4, cell_size=1.0)
        probes.set_probe(s, probes_per_step=4, cell_size=2.0)     # the cell only: nothing rebuilt
        assert fresh_ctx.object_counts() == on
    assert fresh_ctx.object_counts() == base


def test_long_run_invariants_with_probes(ctx, tmp_path):
    """The long-run invariants (finite state, speed bound; docs/HARD_CASES.md)
    with probes acting and with the adaptive count: the emitter scene of
    bench components (a droplet appears at frame 10), 40 settle steps and
    100 steps of frames at 1024 particles (longrun --full runs the hole
    scene adaptively for 10^4 steps); with probes alone the count stays the
    budget (they move particles, never add one), with adapt it stays within
    it and grows when the droplet appears. The residual is not bounded here:
    particles trapped inside the blob since the short settling dominate its
    p99 with or without probes."""
    path = components.emitter_scene(tmp_path / "emitter")
    res = long_run(path, 140, 1024, 20, ctx=ctx, overrides={
        "effects.probes.enabled": True, "scene.settle_steps": 40})
    assert res["violations"] == [] and not res["aborted"]
    assert res["particle_count"] == 1024
    assert max(res["series"]["nonfinite"]) == 0
    assert sum(ph == "frames" for ph in res["series"]["phase"]) >= 5
    assert set(res["series"]["alive"]) == {1024}
    # the adaptive count: 512 alive of 1024 at the start, dead texels apart
    res = long_run(path, 140, 1024, 20, ctx=ctx, overrides={
        "effects.probes.enabled": True, "effects.probes.adapt": True, "scene.settle_steps": 40})
    assert res["violations"] == [] and not res["aborted"]
    alive = res["series"]["alive"][1:]          # from the first step on (the start is before it)
    assert max(res["series"]["nonfinite"]) == 0
    assert all(0 < a <= 1024 for a in alive) and alive[-1] > alive[0]    # the droplet adds particles


# ---------------------------------------------------------------- the adaptive count (N-ADAPT-1)

def _adaptive(ctx, atoms, seeds, budget, n0, area, steps, **kw):
    """A surface of `budget` texels, n0 alive, the rule's sizes for n0 on
    `area`, repulsion and the adaptive count; returns (alive positions,
    the alive count after each 20 steps, d)."""
    sz = sizing.auto_sizes(area, n0, 16.0)
    h, s = _surface(ctx, atoms, seeds, budget)
    counts = []
    with h, s, Neighbours(s, resolution=sz.resolution, radius=sz.repulsion_radius, strength=sz.strength,
                          damping=1.0) as nb:
        nb.set_bounds((0.0, 0.0, 0.0), 16.0)
        even = probes.even_density(sz.spacing, sz.repulsion_radius, sz.strength)
        probes.set_probe(s, probes_per_step=16, cell_size=probes.CELL_PER_D * sz.spacing, adapt_rate=0.2,
                         death_sigma=1.5 * even, fission_sigma=0.8 * even, alive=n0, **kw)
        for k in range(steps):
            nb.step()
            s.step(1)
            if (k + 1) % 20 == 0:
                st = s.read(("position",))
                counts.append(int((st["status"] != 1).sum()))
        st = s.read(("position",))
        assert np.isfinite(st["position"]).all()
        return st["position"][st["status"] != 1], counts, sz.spacing


def _reseeding_blob(ctx, adapt, steps, move=None, **surface_kw):
    """A blob of 40 atoms, 256 particles seeded on it with reseed_lost, the
    repulsion at the rule's sizes and, with `adapt`, the adaptive count;
    move(positions) may change the positions before the `steps` steps.
    Returns the state read after them."""
    rng = np.random.default_rng(1)
    atoms = (rng.normal(size=(40, 3)) * 2.0).astype(np.float32)
    sz = sizing.auto_sizes(rc.label_surfaces(atoms, REF).areas.sum(), 256, 16.0)
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5)
    h.build(atoms, np.zeros_like(atoms))
    s = Surface(ctx, particle_count=256, hash_method="A", reseed_lost=True, **surface_kw)
    s.set_hash(h)
    s.seed(atoms, seed=1)
    with h, s, Neighbours(s, resolution=sz.resolution, radius=sz.repulsion_radius, strength=sz.strength) as nb:
        nb.set_bounds((0.0, 0.0, 0.0), 16.0)
        if adapt:
            even = probes.even_density(sz.spacing, sz.repulsion_radius, sz.strength)
            probes.set_probe(s, probes_per_step=16, cell_size=probes.CELL_PER_D * sz.spacing, adapt_rate=0.2,
                             death_sigma=1.5 * even, fission_sigma=0.8 * even)
        if move is not None:
            p = s.read(("position",))["position"]
            move(p)
            s.write(p)
        for _ in range(steps):
            nb.step()
            s.step(1)
        return atoms, s.read(("position",))


@pytest.mark.parametrize("adapt", [False, True])
def test_a_lost_particle_dies_under_the_adaptive_count(ctx, adapt):
    """reseed_lost with the adaptive count (N-ADAPT-1): a particle out of
    every atom's reach dies (the count's births re-seed its texel where the
    surface lacks particles) instead of landing at a random point of a random
    atom's sphere, mostly inside the fluid, as it does without the count."""
    def far(p):
        p[7] = [100.0, 100.0, 100.0]
    atoms, st = _reseeding_blob(ctx, adapt, 1, far)
    assert st["status"][7] == 1
    if adapt:
        assert st["stuck"][7] == 4097                      # dead: the count's births own the texel
        assert np.array_equal(st["position"][7], np.float32([100.0, 100.0, 100.0]))
    else:
        assert st["stuck"][7] == 1                         # re-seeded in a random atom's sphere, one step counted
        assert np.linalg.norm(atoms - st["position"][7], axis=1).min() < 0.9 * REF.h + 1e-4


@pytest.mark.parametrize("adapt", [False, True])
def test_a_trapped_particle_dies_under_the_adaptive_count(ctx, adapt):
    """The same for a particle trapped off the surface (N-SURF-TRAP): with
    trap_steps 1 and trap_residual 1e-6 nearly every particle of a fresh
    seeding counts as trapped after its first step; at the second, under the
    adaptive count they die, without it they are re-seeded."""
    _, st = _reseeding_blob(ctx, adapt, 2, trap_steps=1, trap_residual=1e-6)
    dead = st["stuck"] == 4097
    if adapt:
        assert dead.mean() > 0.5, dead.mean()
    else:
        assert not dead.any()
        assert (st["status"] == 1).mean() > 0.5          # re-seeded this step


def test_even_density_of_the_hexagonal_lattice():
    """The self term W(0) and the 12 neighbours within h' = 1.8 d (6 at d,
    6 at sqrt(3) d) of Eq 45's spiky kernel."""
    def w(r, h):
        return 15.0 / (math.pi * h ** 6) * (h - r) ** 3
    h = 1.8
    assert probes.even_density(1.0, h, 2.0) == pytest.approx(2.0 * (w(0, h) + 6 * w(1, h) + 6 * w(math.sqrt(3), h)))
    assert probes.even_density(1.0, 0.9, 1.0) == pytest.approx(w(0, 0.9))


def test_adaptive_count_grows_onto_a_component_and_keeps_the_budget(ctx):
    """Two blobs, particles seeded on the big one, n0 = 600 alive of a
    budget of 2048 with the sizes for 600 particles on both surfaces: the
    crowded big blob loses particles to death, the small one gets them
    (probe births, then fission: 147 of its even 174 after 200 steps,
    measured) and the alive count rises again (420 -> 559), within the
    budget; the float64 reference labels the components."""
    seeds, atoms = _two_blobs()
    comp = rc.label_surfaces(atoms, REF)
    small = int(np.argmin(comp.areas))
    p, counts, d = _adaptive(ctx, atoms, seeds, 2048, 600, comp.areas.sum(), 200)
    on = rc.particles_per_component(comp, p)[0]
    even_small = comp.areas[small] / (math.sqrt(3) / 2 * d * d)
    assert on[small] >= 0.25 * even_small, (on, even_small)
    assert max(counts) <= 2048 and counts[-1] > counts[0]


def test_adaptive_count_holds_the_spacing_on_a_static_surface(ctx):
    """One blob, the sizes for 1024 particles, 1024 alive of 2048: the
    clumped seeds first lose some to death (823 after 20 steps, measured),
    then fission and death balance with every density between the two
    thresholds: after 200 steps the count is within 15 % of 1024 (931
    measured, on both backends), and every particle is on the surface."""
    rng = np.random.default_rng(1)
    atoms = (rng.normal(size=(40, 3)) * 2.0).astype(np.float32)
    comp = rc.label_surfaces(atoms, REF)
    p, counts, d = _adaptive(ctx, atoms, atoms, 2048, 1024, comp.areas.sum(), 200)
    assert min(counts) >= 0.7 * 1024 and max(counts) <= 1.2 * 1024, counts
    assert abs(counts[-1] / 1024 - 1) <= 0.15, counts
    assert (rc.particles_per_component(comp, p)[1] >= 0).mean() > 0.98


def test_adaptive_arguments_are_checked(ctx):
    seeds, atoms = _two_blobs()
    h, s = _surface(ctx, atoms, seeds, 256)
    with h, s:
        for kw, key in ((dict(adapt_rate=1.5, death_sigma=1.0), "adapt_rate"),
                        (dict(adapt_rate=0.2, death_sigma=0.0), "death_sigma"),
                        (dict(adapt_rate=0.2, death_sigma=1.0, fission_sigma=1.0), "fission_sigma"),
                        (dict(adapt_rate=0.2, death_sigma=1.0, alive=257), "alive = 257")):
            with pytest.raises(errors.SurfpartError, match=key):
                probes.set_probe(s, probes_per_step=4, cell_size=1.0, **kw)
    with pytest.raises(SceneError, match="effects.probes.adapt needs effects.repulsion"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.adapt": True,
                                                           "effects.dispersion.enabled": False,
                                                           "effects.repulsion.enabled": False})
    with pytest.raises(SceneError, match="effects.probes.initial_count"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.adapt": True,
                                                           "effects.probes.initial_count": 5000})
    with pytest.raises(SceneError, match="effects.probes.fission"):
        load_scene(paths.SCENES / "hole.toml", overrides={"effects.probes.adapt": True,
                                                           "effects.probes.fission": 2.0})


@pytest.mark.parametrize("on", [False, True], ids=["off", "on"])
def test_probes_off_build_and_draw_nothing(fresh_ctx, on):
    """Simulate only what the scene calls for: without effects.probes no
    occupancy program or SP_PROBE constraint is ever built or drawn (and the
    hole scene's frames are those of the thesis' method); with it both run."""
    sc = load_scene(paths.SCENES / "hole.toml", overrides={
        "effects.probes.enabled": on, "surface.particle_count": 1024, "scene.settle_steps": 4,
        "camera.width": 64, "camera.height": 64})
    with Pipeline(fresh_ctx, sc) as pipe:
        pipe.settle()
        pipe.frame(render=True)
    progs = fresh_ctx.programs()
    occupancy = [p for p in progs if p["vert"].startswith("occupancy")]
    probing = [p for p in progs if p["frag"] == "constraint.frag" and "SP_PROBE 1" in p["defines"]]
    constraint = [p for p in progs if p["frag"] == "constraint.frag"]
    assert constraint and sum(p["draws"] for p in constraint) > 0
    if on:
        assert occupancy and sum(p["draws"] for p in occupancy) > 0
        assert probing and sum(p["draws"] for p in probing) > 0
    else:
        assert not occupancy and not probing, (occupancy, probing)
