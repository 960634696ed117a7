"""The vertex order option (csrc/vertex_order.c, surfpart.vertex_order;
docs/COMPUTE.md "Vertex order"): the re-sort is a bijection equal to
NumPy's stable argsort of the 30-bit Morton codes computed here in float64,
it moves every per-particle texel whole (status, F, normal, P_repulsion
with it), the shuffled order permutes whole batches of that sort, it is
deterministic for a fixed seed, it runs every reorder_every steps, and bad
values are refused naming the parameter."""
import numpy as np
import pytest

from surfpart import errors, params, vertex_order as vo
from surfpart.atoms import default_rest_atoms
from surfpart.pipeline import Pipeline
from surfpart.scene import SceneError, load_scene
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface

N = 3000
KEYS = ("position", "status", "stuck", "velocity", "F", "normal", "grad_norm", "repulsion", "sigma")


def morton_reference(p, lo=None, hi=None):
    """float64: q = floor((p - lo) (1024 / (hi - lo))) clamped to [0, 1023]
    per axis (the particles' own box when lo, hi are None; a flat axis is
    0), bit b of axis k at bit 3b + k, by a plain loop over the bits."""
    p = np.asarray(p, np.float64)
    lo = p.min(axis=0) if lo is None else np.asarray(lo, np.float64)
    hi = p.max(axis=0) if hi is None else np.asarray(hi, np.float64)
    code = np.zeros(len(p), np.int64)
    for k in range(3):
        scale = 1024.0 / (hi[k] - lo[k]) if hi[k] > lo[k] else 0.0
        q = np.clip(np.floor((p[:, k] - lo[k]) * scale), 0, 1023).astype(np.int64)
        for b in range(10):
            code |= ((q >> b) & 1) << (3 * b + k)
    return code


def _surface(ctx, seed=3, steps=3, count=N):
    atoms = default_rest_atoms(0)
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5, radius=3.0)
    h.build(atoms)
    s = Surface(ctx, particle_count=count, seed=seed, reseed_lost=False)
    s.set_hash(h)
    s.seed(atoms, seed=seed)
    # a few particles far from every atom: lost (status 1) after the step
    p = s.read(("position",))["position"]
    p[::97] += 500.0
    s.write(positions=p)
    s.step(steps)
    return s, h, atoms


def test_morton_reorder_is_the_stable_argsort_of_the_float64_codes(ctx):
    s, h, atoms = _surface(ctx)
    try:
        before = s.read()
        assert (before["status"] == 1).sum() >= N // 97     # lost ones are in the state
        lo, hi = atoms.min(axis=0) - 3.0, atoms.max(axis=0) + 3.0
        vo.set_vertex_order(s, "morton", bounds=(lo, hi))
        perm = vo.reorder(s)
        ref = np.argsort(morton_reference(before["position"], np.float32(lo), np.float32(hi)), kind="stable")
        assert np.array_equal(perm, ref)
        assert np.array_equal(np.sort(perm), np.arange(N))     # a bijection
        after = s.read()
        for k in KEYS:     # every texel moved whole, bit for bit: the same set of particles
            assert np.array_equal(after[k], before[k][perm]), k
        assert np.array_equal(vo.particle_ids(s), perm)
        # a second sort of sorted particles moves none
        assert np.array_equal(vo.reorder(s), np.arange(N))
        assert vo.get_vertex_order(s)[1]["reorders"] == 2
    finally:
        s.release()
        h.release()


def test_own_box_and_shuffled_batches(ctx):
    s, h, _ = _surface(ctx, seed=5)
    try:
        before = s.read(("position",))["position"]
        vo.set_vertex_order(s, "morton_shuffled", batch=128)
        perm = vo.reorder(s)
        ref = np.argsort(morton_reference(before), kind="stable")
        assert np.array_equal(np.sort(perm), np.arange(N))
        assert not np.array_equal(perm, ref)                       # shuffled
        batches = [tuple(ref[i:i + 128]) for i in range(0, N, 128)]
        got = []
        at = 0
        while at < N:      # each run of the result is one whole batch of the sorted order
            b = next(b for b in batches if b[0] == perm[at])
            assert tuple(perm[at:at + len(b)]) == b
            got.append(b)
            at += len(b)
        assert sorted(got) == sorted(batches)
        assert np.array_equal(s.read(("position",))["position"], before[perm])
    finally:
        s.release()
        h.release()


def _run(ctx, order, every, steps):
    s, h, _ = _surface(ctx, seed=7, steps=0)
    try:
        vo.set_vertex_order(s, order, reorder_every=every)
        s.step(steps)
        return s.read(), vo.particle_ids(s), vo.get_vertex_order(s)[1]
    finally:
        s.release()
        h.release()


def test_deterministic_and_every_n_steps(ctx):
    a, ids_a, st_a = _run(ctx, "morton_shuffled", 4, 10)
    b, ids_b, st_b = _run(ctx, "morton_shuffled", 4, 10)
    for k in KEYS:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(ids_a, ids_b)
    assert st_a["reorders"] == 2 and st_b["reorders"] == 2           # after steps 4 and 8
    assert np.array_equal(np.sort(ids_a), np.arange(N))
    seeded, ids, st = _run(ctx, "seeded", 4, 10)
    assert st["reorders"] == 0 and np.array_equal(ids, np.arange(N))


def test_default_and_bounds_come_from_the_parameter_table(ctx):
    p = params.param("sp_vertex_order_desc", "reorder_every")
    assert p.default >= 1 and p.min == 1
    s, h, _ = _surface(ctx, steps=0, count=64)
    try:
        vo.set_vertex_order(s, "morton")
        assert vo.get_vertex_order(s)[0]["reorder_every"] == p.default
        with pytest.raises(errors.OutOfRangeError, match="vertex_order.reorder_every = -1"):
            vo.set_vertex_order(s, "morton", reorder_every=-1)
        with pytest.raises(errors.OutOfRangeError, match=r"bounds_min\[1\]"):
            vo.set_vertex_order(s, "morton", bounds=((0, 1, 0), (1, 1, 1)))
        with pytest.raises(errors.InvalidArgumentError, match="vertex_order"):
            vo.set_vertex_order(s, "hilbert")
        assert vo.get_vertex_order(s)[0]["order"] == "morton"              # unchanged by the refusals
    finally:
        s.release()
        h.release()


def test_scene_keys_refused_and_reported(ctx, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[atoms]\nshape = \"rest_blob\"\n[surface]\nparticle_count = 512\nvertex_order = \"morton\"\nreorder_every = 2\n"
                 "[scene]\nsettle_steps = 4\n[effects]\nconstraint = true\n")
    with pytest.raises(SceneError, match="surface.vertex_order"):
        load_scene(f, overrides={"surface.vertex_order": "z"})
    with pytest.raises(SceneError, match="surface.reorder_every"):
        load_scene(f, overrides={"surface.reorder_every": 0})
    sc = load_scene(f)
    with Pipeline(ctx, sc) as pipe:
        pipe.settle()
        pipe.frame(render=False)
        vr = pipe.summary()["vertex_order"]
        st = pipe.state()
    assert vr["order"] == "morton" and vr["reorders"] == 2 and vr["reorder_every"] == 2
    assert np.array_equal(np.sort(st["particle_ids"]), np.arange(512))
    assert sc.to_dict()["sm3_profile_departures"] == []          # inside the profile


def test_new_bounds_keep_the_schedule(ctx):
    """Moving atoms set new bounds every frame: the re-sorts still come every N steps."""
    s, h, atoms = _surface(ctx, steps=0, count=256)
    try:
        for k in range(6):
            lo, hi = atoms.min(axis=0) - 3.0 - k, atoms.max(axis=0) + 3.0 + k
            vo.set_vertex_order(s, "morton", reorder_every=3, bounds=(lo, hi))
            s.step(1)
        assert vo.get_vertex_order(s)[1]["reorders"] == 2
    finally:
        s.release()
        h.release()


def test_morton_permutation_of_points_equals_the_surface_re_sort(ctx):
    """sp_morton_permutation (points of one's own, no surface): the stable
    argsort of the float64 codes, and for shuffled batches the permutation
    a surface's first re-sort with the same seed makes."""
    s, h, _ = _surface(ctx, seed=6)
    try:
        p = s.read(("position",))["position"]
        assert np.array_equal(vo.morton_permutation(p, "morton"),
                              np.argsort(morton_reference(p), kind="stable"))
        lo, hi = p.min(axis=0) - 1.0, p.max(axis=0) + 2.0
        assert np.array_equal(vo.morton_permutation(p, "morton", bounds=(lo, hi)),
                              np.argsort(morton_reference(p, lo, hi), kind="stable"))
        assert np.array_equal(vo.morton_permutation(p, "seeded"), np.arange(N))
        mine = vo.morton_permutation(p, "morton_shuffled", batch=64, seed=11)
        vo.set_vertex_order(s, "morton_shuffled", batch=64, seed=11)
        assert np.array_equal(mine, vo.reorder(s))
    finally:
        s.release()
        h.release()
    assert len(vo.morton_permutation(np.zeros((0, 3)), "morton")) == 0
    with pytest.raises(errors.InvalidArgumentError, match="vertex_order"):
        vo.morton_permutation(p, "hilbert")
    with pytest.raises(errors.SurfpartError, match="bounds_min"):
        vo.morton_permutation(p, "morton", bounds=((0, 0, 0), (1, -1, 1)))


def test_mesh_seeds_are_stored_in_morton_order(ctx, tmp_path):
    """A simulation frame's particles start in Morton order of their seeds
    (N-SEED-MESH): the surface's positions before any step, read back, are
    sorted by their float64 codes."""
    from surfpart.io import write_points
    from surfpart.sequence import sequence_scene
    from surfpart import seeding
    g = np.stack(np.meshgrid(*[np.arange(8) * 0.05] * 3, indexing="ij"), -1).reshape(-1, 3)
    path = tmp_path / "block.vtk"
    write_points(str(path), g.astype(np.float32))
    sc = sequence_scene(str(path), 0.025, overrides={"scene.frames": 1, "surface.particle_count": 600})
    seen = {}
    keep = seeding.mesh_seeds
    try:
        seeding.mesh_seeds = lambda *a, **k: seen.setdefault("p", keep(*a, **k))
        with Pipeline(ctx, sc) as pipe:
            got = pipe.surface.read(("position",))["position"]
    finally:
        seeding.mesh_seeds = keep
    assert pipe.seed_method == "mesh"
    codes = morton_reference(got)
    assert np.all(np.diff(codes) >= 0)                       # sorted
    assert np.array_equal(got, seen["p"][np.argsort(morton_reference(seen["p"]), kind="stable")])
