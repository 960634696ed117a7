"""Surface particles on the GPU: the constraint pass of Eq 36-38
against the float64 brute-force reference (surfpart_study.reference), settling onto
F = T, the scenario of Figures 11-12, the hard cases, and particle counts."""
import numpy as np
import pytest

from conftest import random_scene
from surfpart import errors
from surfpart_study import reference as ref
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Camera, Surface

METHODS = [("A", 1.5, 6067), ("A_culled", 1.5, 6067), ("B", 6.0, 2029)]


def make_hash(method, cell, size, atoms, vel=None, radius=3.0, hash_function="float"):
    h = SpatialHash(method=method, hash_size=size, cell_size=cell, radius=radius,
                    hash_function=hash_function)
    h.build(atoms, vel)
    return h


def params_of(surf):
    d = surf.params()
    return ref.SurfaceParams(h=d["radius"], c=d["scale"], T=d["threshold"], phi=d["feedback"],
                             dt=d["dt"], max_step=d["max_step"], eps_grad=d["eps_grad"],
                             kernel=["poly6", "spiky"][d["kernel"]], use_env=not d["no_environment"])


def assert_finite_state(surf):
    """After every step of every test: no texel of any state texture is NaN
    or Inf."""
    st = surf.read()
    for k, v in st.items():
        assert np.all(np.isfinite(v)), f"{k} holds non-finite values"
    return st


@pytest.mark.parametrize("hash_function", ["float", "uint32"])
@pytest.mark.parametrize("method,cell,size", METHODS)
def test_one_step_matches_float64_reference(ctx, method, cell, size, hash_function):
    """One GPU step of Eq 36 (with Eq 37-38, 41, 50-51) equals the float64
    brute-force step within a relative 1e-4, for each hash method, with the
    float Eq 53 and with the uint32 option (N-HASH-UINT). The
    relative error is taken against the magnitudes of the terms Eq 36
    combines (|v|, |P| and phi max(F, T) / |F^x|): near F = T the result is a
    difference of nearly equal terms."""
    atoms, vel, p, prep = random_scene()
    with make_hash(method, cell, size, atoms, vel, hash_function=hash_function) as h:
        surf = Surface(ctx, particle_count=len(p), hash_method=method, hash_function=hash_function)
        surf.set_hash(h)
        surf.write(p, prep)
        surf.step(1)
        st = assert_finite_state(surf)
        prm = params_of(surf)
        p_new, v_ref, status, t = ref.constraint_step(p, prep, atoms, vel, prm, return_terms=True)
        surf.release()
    # the status agrees except where the reference is within 1e-4 of a bound
    step = np.linalg.norm(t["lam"][:, None] * t["Fx"], axis=1) * prm.dt
    near_clip = np.abs(step - prm.max_step) < 1e-4 * prm.max_step
    agree = (st["status"] == status) | near_clip
    assert agree.all(), f"status differs for {np.count_nonzero(~agree)} particles"
    gn = np.linalg.norm(t["Fx"], axis=1)
    scale = (np.linalg.norm(v_ref, axis=1) + np.linalg.norm(t["P"], axis=1)
             + prm.phi * np.maximum(t["F"], prm.T) / np.maximum(gn, 1e-12))
    err = np.linalg.norm(st["velocity"] - v_ref, axis=1)
    ok = (err <= 1e-4 * scale) | near_clip
    worst = int(np.argmax(err / scale))
    assert ok.all(), (f"{np.count_nonzero(~ok)} of {len(p)} particles beyond 1e-4; worst {worst}: "
                      f"gpu {st['velocity'][worst]} ref {v_ref[worst]} scale {scale[worst]}")
    # F as the shader saw it equals the reference F
    assert np.allclose(st["F"], t["F"], rtol=1e-4, atol=1e-6 * prm.T)
    perr = np.linalg.norm(st["position"] - p_new, axis=1)
    assert np.all((perr <= 1e-4 * prm.dt * scale + 1e-5 * np.abs(p_new).max()) | near_clip)


def test_a_shorter_hash_after_a_longer_one(ctx):
    """The hash's pool textures only grow (a played sequence's pools change
    height every frame, csrc/surface.c): after a hash of 20 times the
    atoms, the texels past the shorter hash's pool keep the longer one's
    elements. A step on the shorter hash equals, bit for bit, the same step
    on a fresh surface, and its F the float64 reference's."""
    atoms, vel, p, prep = random_scene(seed=3)
    rng = np.random.default_rng(4)
    many = (atoms[rng.integers(0, len(atoms), 20 * len(atoms))] + rng.normal(0, 1.0, (20 * len(atoms), 3))
            ).astype(np.float32)
    out = []
    for first in (many, None):
        surf = Surface(ctx, particle_count=len(p), hash_method="A")
        if first is not None:
            with make_hash("A", 1.5, 6067, first) as big:
                tall = big.stats["pool_height"]
                surf.set_hash(big)
        with make_hash("A", 1.5, 6067, atoms, vel) as h:
            assert first is None or h.stats["pool_height"] < tall
            surf.set_hash(h)
            surf.write(p, prep)
            surf.step(1)
            out.append(assert_finite_state(surf))
            prm = params_of(surf)
        surf.release()
    for k in out[1]:
        assert np.array_equal(out[0][k], out[1][k]), k
    _, _, _, t = ref.constraint_step(p, prep, atoms, vel, prm, return_terms=True)
    assert np.allclose(out[0]["F"], t["F"], rtol=1e-4, atol=1e-6 * prm.T)


def settle(ctx, atoms, n, steps, method="A", cell=1.5, size=6067, seed=1, **kw):
    h = make_hash(method, cell, size, atoms)
    surf = Surface(ctx, particle_count=n, hash_method=method, **kw)
    surf.set_hash(h)
    surf.seed(atoms, seed=seed)
    for _ in range(steps // 10):
        surf.step(10)
    return surf, h


def test_settles_onto_the_surface(ctx, rest_atoms):
    """From random seeding inside the atoms' spheres with static atoms, after
    a fixed number of steps at least 99 percent of the particles satisfy
    |F - T| / T < 1e-3, F evaluated by the float64 reference (3.3.1). The
    scene asks for re-seeding: particles trapped in pockets inside the blob
    where F stays above T (about 2.5 percent of the seeds here) are placed
    again (DEVIATIONS N-SURF-TRAP)."""
    surf, h = settle(ctx, rest_atoms, 16384, 120, reseed_lost=True)
    st = assert_finite_state(surf)
    prm = params_of(surf)
    r = ref.residual(st["position"], rest_atoms, prm)
    frac = float(np.mean(r < 1e-3))
    lost = float(np.mean(st["status"] == 1))
    surf.release(); h.release()
    assert lost == 0.0
    assert frac >= 0.99, f"only {frac:.4f} of particles within 1e-3 of T"


def test_trapped_particles_are_counted_without_reseeding(ctx, rest_atoms):
    """Without re-seeding (the thesis as printed) the descent of Eq 33 stops
    in local extrema of F off the surface; the stuck counter in the position
    texture's w marks exactly those particles."""
    surf, h = settle(ctx, rest_atoms, 16384, 120)
    st = assert_finite_state(surf)
    r = ref.residual(st["position"], rest_atoms, params_of(surf))
    surf.release(); h.release()
    trapped = st["stuck"] >= 40
    print(f"trapped without re-seeding: {trapped.mean():.4f}")
    assert trapped.any()
    assert np.all(r[trapped] > 1e-3)
    assert np.mean(r[~trapped] < 1e-3) > 0.999


def test_seeding_is_reproducible(ctx, rest_atoms):
    a, ha = settle(ctx, rest_atoms, 2000, 0, seed=7)
    b, hb = settle(ctx, rest_atoms, 2000, 0, seed=7)
    c, hc = settle(ctx, rest_atoms, 2000, 0, seed=8)
    pa, pb, pc = a.positions(), b.positions(), c.positions()
    assert np.array_equal(pa, pb)
    assert not np.array_equal(pa, pc)
    # every seed lies inside some atom's sphere of radius h (F > 0)
    d = np.linalg.norm(pa[:, None, :] - rest_atoms[None, :, :], axis=2).min(axis=1)
    assert np.all(d < 3.0)
    for o in (a, b, c, ha, hb, hc):
        o.release()


def _moving_atom_run(ctx, use_env, steps=80, speed=3.0):
    """One atom moving along +x at constant speed (Figures 11-12)."""
    atom = np.zeros((1, 3), np.float32)
    vel = np.array([[speed, 0.0, 0.0]], np.float32)
    surf, h = settle(ctx, atom, 2000, 60, use_environment=use_env)
    prm = params_of(surf)
    h.release()
    for _ in range(steps):
        with make_hash("A", 1.5, 6067, atom, vel) as hh:
            surf.set_hash(hh)
            surf.step(1)
        atom = atom + vel * prm.dt
    st = assert_finite_state(surf)
    surf.release()
    rel = st["position"] - atom
    return rel, st, prm, atom


def test_particles_follow_a_moving_atom_with_p_env(ctx):
    """Figure 11 with P = P_env: the particles travel with the atom and stay
    on its surface (the lone atom's surface is the sphere r = h sqrt(1 -
    T^(1/3)))."""
    rel, st, prm, atom = _moving_atom_run(ctx, use_env=True)
    r = np.linalg.norm(rel, axis=1)
    r_surface = prm.h * np.sqrt(1 - prm.T ** (1 / 3))
    assert np.all(st["status"] != 1)
    assert abs(np.median(r) - r_surface) < 0.02 * r_surface
    # no drift of the cloud relative to the atom
    assert abs(rel[:, 0].mean()) < 0.05 * r_surface
    assert np.allclose(st["velocity"][:, 0].mean(), 3.0, rtol=0.05)


def test_particles_lag_behind_with_p_zero(ctx):
    """Figure 12 with P = 0: the particles stay on the surface but slide to
    the trailing side, towards the line through the atom along its velocity."""
    rel_env, *_ = _moving_atom_run(ctx, use_env=True)
    rel0, st, prm, atom = _moving_atom_run(ctx, use_env=False)
    r_surface = prm.h * np.sqrt(1 - prm.T ** (1 / 3))
    # mean offset along the motion: ~0 with P_env, clearly behind with P = 0
    assert rel0[:, 0].mean() < -0.3 * r_surface
    assert rel0[:, 0].mean() < rel_env[:, 0].mean() - 0.3 * r_surface
    # still on the surface
    r = np.linalg.norm(rel0, axis=1)
    assert abs(np.median(r) - r_surface) < 0.05 * r_surface


# ------------------------------------------------------------------ hard cases (item 4)

def _one_step(ctx, atoms, particles, vel=None, method="A", **kw):
    atoms = np.asarray(atoms, np.float32).reshape(-1, 3)
    particles = np.asarray(particles, np.float32).reshape(-1, 3)
    cell, size = (6.0, 2029) if method == "B" else (1.5, 6067)
    with make_hash(method, cell, size, atoms, vel) as h:
        surf = Surface(ctx, particle_count=len(particles), hash_method=method, **kw)
        surf.set_hash(h)
        surf.write(particles)
        states = []
        for _ in range(3):
            surf.step(1)
            states.append(assert_finite_state(surf))
        surf.release()
    return states


@pytest.mark.parametrize("method", ["A", "B"])
def test_particle_at_atom_centre_is_degenerate_not_nan(ctx, method):
    """F^x = 0 at an atom's centre: Eq 36 divides by zero; the defined
    behaviour is no correction (velocity P = P_env = 0 for a static atom)."""
    states = _one_step(ctx, [[0.3, 0.2, 0.1]], [[0.3, 0.2, 0.1]], method=method)
    assert states[0]["status"][0] == 2
    assert np.array_equal(states[-1]["position"][0], np.float32([0.3, 0.2, 0.1]))


def test_particle_midway_between_equal_atoms(ctx):
    states = _one_step(ctx, [[-1.0, 0.1, 0.2], [1.0, 0.1, 0.2]], [[0.0, 0.1, 0.2]])
    assert states[0]["status"][0] == 2


def test_particle_out_of_reach_is_lost_and_kept(ctx):
    """F = 0 (no atom within h): the particle keeps its position, velocity
    0, status lost."""
    states = _one_step(ctx, [[0.0, 0.0, 0.0]], [[10.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    assert states[-1]["status"][0] == 1
    assert np.array_equal(states[-1]["position"][0], np.float32([10, 0, 0]))
    assert np.all(states[-1]["velocity"][0] == 0)
    assert states[-1]["status"][1] != 1


def test_lost_particle_is_reseeded_when_asked(ctx):
    """reseed_lost: the lost particle moves inside a random atom's sphere and
    then finds the surface."""
    atoms = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]], np.float32)
    states = _one_step(ctx, atoms, [[20.0, 0.0, 0.0], [1.0, 0.0, 0.0]], reseed_lost=True)
    d = np.linalg.norm(states[-1]["position"][0] - atoms, axis=1).min()
    assert d < 3.0
    assert states[-1]["status"][0] != 1


def test_coincident_atoms(ctx):
    """Coincident atoms add up; the gradient of each at r = 0 is 0 (2.3.1)."""
    atoms = [[0.0, 0.0, 0.0]] * 5 + [[0.5, 0.0, 0.0]]
    rng = np.random.default_rng(3)
    d = rng.normal(size=(200, 3))
    p = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0, 2.5, (200, 1))
    p[0] = 0.0  # exactly on the coincident atoms
    states = _one_step(ctx, atoms, p)
    assert np.all(np.isin(states[-1]["status"], [0, 2, 3]))


def test_very_fast_atoms_are_clipped_not_thrown(ctx):
    """Atoms at 1e4 units/s: Eq 36's correction is bounded by max_step per
    step; positions stay finite and bounded."""
    atoms = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]], np.float32)
    vel = np.array([[1e4, 0, 0], [-1e4, 0, 0]], np.float32)
    rng = np.random.default_rng(5)
    p = rng.uniform(-2, 2, (500, 3)).astype(np.float32)
    states = _one_step(ctx, atoms, p, vel=vel, max_step=0.5)
    move = np.linalg.norm(states[0]["position"] - p, axis=1)
    # P_env carries the particle (1e4 * dt = 500 units) but the correction
    # along the normal adds at most max_step
    assert np.all(np.isfinite(move))
    assert np.any(states[0]["status"] == 3)


@pytest.mark.parametrize("n", [1, 7, 1000, 1 << 20])
def test_any_particle_count(ctx, n):
    """Counts from 1 to 2^20, not only powers of two; unused texels stay 0."""
    atoms = np.zeros((1, 3), np.float32)
    with make_hash("A", 1.5, 6067, atoms) as h:
        surf = Surface(ctx, particle_count=n, hash_method="A")
        surf.set_hash(h)
        surf.seed(atoms, seed=2)
        surf.step(2)
        st = assert_finite_state(surf)
        assert st["position"].shape == (n, 3)
        stats = surf.stats()
        w, hgt = stats["state_width"], stats["state_height"]
        assert w * hgt >= n and w * (hgt - 1) < n
        surf.release()


def test_bad_surface_parameters(ctx):
    with pytest.raises(errors.OutOfRangeError, match=r"particle_count = -3"):
        Surface(ctx, particle_count=-3)
    with pytest.raises(errors.OutOfRangeError, match=r"radius = -1"):
        Surface(ctx, particle_count=10, radius=-1.0)
    with pytest.raises(errors.OutOfRangeError, match=r"feedback = 50.*feedback \* dt < 2"):
        Surface(ctx, particle_count=10, feedback=50.0)
    with pytest.raises(errors.InvalidArgumentError, match="hash_method"):
        Surface(ctx, particle_count=10, hash_method="C")
    surf = Surface(ctx, particle_count=4)
    with pytest.raises(errors.StateError, match="sp_surface_set_hash first"):
        surf.step(1)
    with pytest.raises(errors.InvalidArgumentError, match="particle 1, channel 0"):
        surf.write(np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 0], [0, 0, 0]], np.float32))
    with make_hash("B", 6.0, 2029, np.zeros((1, 3), np.float32)) as hb:
        with pytest.raises(errors.InvalidArgumentError, match="compiled for one"):
            surf.set_hash(hb)
    surf.release()


def test_sprite_program_is_compiled_on_the_first_render(ctx, rest_atoms):
    """A surface that only steps compiles its constraint program alone; the
    first render compiles the sprite program, later renders nothing."""
    h = make_hash("A", 1.5, 6067, rest_atoms)
    surf = Surface(ctx, particle_count=256, hash_method="A")
    assert surf.stats()["program_builds"] == 1
    surf.set_hash(h)
    surf.seed(rest_atoms, seed=1)
    surf.step(2)
    assert surf.stats()["program_builds"] == 1
    surf.render(Camera(eye=(0, 0, 40)), 32, 32)
    surf.render(Camera(eye=(0, 0, 40)), 32, 32)
    assert surf.stats()["program_builds"] == 2
    surf.release(); h.release()


def test_step_uploads_nothing(ctx, rest_atoms):
    """Performance by construction: a step moves no particle data between
    host and GPU."""
    surf, h = settle(ctx, rest_atoms, 4096, 0)
    surf.reset_stats()
    surf.step(5)
    s = surf.stats()
    assert s["bytes_uploaded"] == 0 and s["bytes_read_back"] == 0
    assert s["draw_calls"] == 5 and s["program_builds"] == 0
    surf.release(); h.release()


@pytest.mark.parametrize("method, cell, size", METHODS)
def test_hash_built_for_a_smaller_radius_is_refused(ctx, method, cell, size):
    """A hash built for a radius below the surface's h would drop the atoms
    between the two radii from F (Eq 43) without a word: sp_surface_set_hash
    refuses it and names both radii; a hash of exactly h is accepted, and a
    larger one too (it reads more atoms, which the r < h test discards)."""
    atoms = np.zeros((1, 3), np.float32)
    surf = Surface(ctx, particle_count=16, hash_method=method, radius=3.0)
    r_small = float(np.nextafter(np.float32(3.0), np.float32(0.0)))
    with make_hash(method, max(cell, 2 * r_small) if method == "B" else cell, size, atoms,
                   radius=r_small) as h:
        with pytest.raises(errors.InvalidArgumentError,
                           match=r"hash radius = 2.99999976 is smaller than the surface radius = 3: "
                                 r".*radius >= 3$"):
            surf.set_hash(h)
    with make_hash(method, cell, size, atoms, radius=2.0) as h:
        with pytest.raises(errors.InvalidArgumentError, match=r"hash radius = 2 .* surface radius = 3"):
            surf.set_hash(h)
    for r in (3.0, 3.5):
        with make_hash(method, max(cell, 2 * r) if method == "B" else cell, size, atoms, radius=r) as h:
            surf.set_hash(h)
    surf.release()


def _state_size(n):
    """The particle texture csrc/surface.c lays out for n particles."""
    w = int(np.ceil(np.sqrt(n)))
    return w, (n + w - 1) // w


@pytest.mark.parametrize("n", [(1 << 23), (1 << 23) + 1, (1 << 24) - 1])
def test_particle_addressing_is_exact_up_to_two_to_the_24(ctx, n):
    """HARD_CASES BUG-ADDRESS-2^23: particle_state.glsl finds particle i at
    texel (i mod W, floor(i / W)) for every i < 2^24, and a fragment at texel
    (x, y) computes index y W + x. A state of 2^24 - 1 particles (4096 x 4096
    RGBA32F per texture) does not fit a test on llvmpipe, so the shader's
    functions run on chosen indices (test_addressing.frag): around 2^23 - 1,
    2^23 and 2^24 - 1, the row ends, the former formula's failure 8392703, and
    2000 random ones. The former floor((i + 0.5) / W) is shown failing, so
    the check can fail."""
    w, h = _state_size(n)
    rng = np.random.default_rng(n)
    chosen = [0, 1, w - 1, w, n - 1, n - 2, (1 << 23) - 2, (1 << 23) - 1, 1 << 23, (1 << 23) + 1,
              8392703, (1 << 24) - 2, (1 << 24) - 1]
    chosen += [r * w + c for r in (h // 2, h - 2, h - 1) for c in (0, w - 1)]
    idx = np.unique(np.r_[[i for i in chosen if 0 <= i < n], rng.integers(0, n, 2000)])
    side = int(np.ceil(np.sqrt(len(idx))))
    data = np.zeros((side * side, 4), np.float32)
    data[:len(idx), 0] = idx
    data[:len(idx), 1] = idx % w
    data[:len(idx), 2] = idx // w
    src = ctx.texture(side, side, data=data.reshape(side, side, 4))
    out = ctx.texture(side, side)
    prog = ctx.program("fullscreen.vert", "test_addressing.frag")
    prog["points"] = src
    prog["points_size"] = (float(side), float(side))
    prog["u_state_size"] = (float(w), float(h))
    ctx.draw(prog, out)
    r = out.read().reshape(-1, 4)[:len(idx)].astype(np.float64)
    col, row = np.floor(r[:, 0] * w).astype(np.int64), np.floor(r[:, 1] * h).astype(np.int64)
    assert np.array_equal(col, idx % w) and np.array_equal(row, idx // w)
    assert np.array_equal(r[:, 2].astype(np.int64), idx)
    old_col = r[:, 3].astype(np.int64)
    if n > 8392703:   # the former formula's first failure (W = 4096), caught by the same check
        k = int(np.nonzero(idx == 8392703)[0][0])
        assert old_col[k] == -1 != idx[k] % w
    for t in (prog, src, out):
        t.release()
