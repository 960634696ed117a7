"""The droplet rule (surfpart.droplets, DEVIATIONS N-DROPLET): the lone
droplet's radius and weight against a float64 root finding of splashsurf's
own kernel and against pysplashsurf's mesh, the per-atom multiplicity
against a brute-force float64 sum, and the GPU's particles on a lone
atom's droplet."""
import math

import numpy as np
import pysplashsurf
import pytest
from scipy.optimize import brentq

from surfpart import droplets, paths, sizing, sph_scale
from surfpart.io import write_points
from surfpart.pipeline import Pipeline
from surfpart.scene import load_scene
from surfpart.sequence import DROPLET_PER_LONE, field_atoms, sequence_scene

R = 0.025


def _splashsurf_cubic(dist, h):
    """splashsurf_lib's CubicSplineKernel as its source writes it (compact
    support h, q = r / h, sigma = 8 / (pi h^3)): sigma (6 (q^3 - q^2) + 1)
    for q <= 1/2, sigma 2 (1 - q)^3 for q <= 1, else 0."""
    q = dist / h
    s = 8.0 / (math.pi * h ** 3)
    if q <= 0.5:
        return s * (6.0 * (q ** 3 - q ** 2) + 1.0)
    return s * 2.0 * (1.0 - q) ** 3 if q <= 1.0 else 0.0


def _poly6(r2, h):
    """Eq 19."""
    return 315.0 / (64.0 * math.pi * h ** 9) * max(h * h - r2, 0.0) ** 3


def _block(n=6, r=R, jitter=0.01, seed=0):
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g - (n - 1) / 2) * 2 * r
    return x + np.random.default_rng(seed).uniform(-jitter, jitter, x.shape) * r


def test_lone_droplet_radius_and_weight_against_root_finding():
    """A lone particle's splashsurf colour field is W(x) / W(0) (its own
    volume m / rho = 1 / W(0)); brentq finds where it falls to 0.6 (support
    4 r, r = 1). Our lone atom counted alpha times crosses T there."""
    H = 2.0 * sph_scale.SPLASHSURF_SMOOTHING
    rho = brentq(lambda d: _splashsurf_cubic(d, H) / _splashsurf_cubic(0.0, H) - 0.6, 1e-9, H)
    assert droplets.splashsurf_lone_radius() == pytest.approx(rho, abs=1e-10)
    assert rho == pytest.approx(1.2443, abs=1e-4)
    h, T = 4.0, sph_scale.slab_threshold()
    alpha = droplets.lone_weight()
    assert alpha * _poly6(rho * rho, h) / _poly6(0.0, h) == pytest.approx(T, rel=1e-12)
    assert alpha == pytest.approx(3.519, abs=1e-3)
    # the rule's own radius: round(alpha) = 4 copies put F = T at 1.467 r
    k = round(DROPLET_PER_LONE * alpha)
    r_ours = brentq(lambda d: k * _poly6(d * d, h) / _poly6(0.0, h) - T, 0.0, h)
    assert r_ours == pytest.approx(1.467, abs=2e-3)


def test_splashsurf_draws_a_lone_particle_at_the_lone_radius():
    """pysplashsurf's own mesh of one particle: a sphere of radius
    splashsurf_lone_radius() r (within its 0.25 r cubes' interpolation)."""
    x = np.zeros((1, 3), np.float32)
    rec = pysplashsurf.reconstruct_surface(x, particle_radius=R, rest_density=1000.0,
                                           smoothing_length=sph_scale.SPLASHSURF_SMOOTHING, cube_size=0.25,
                                           iso_surface_threshold=sph_scale.SPLASHSURF_ISO)
    v = np.asarray(rec.mesh.vertices, np.float64)
    assert len(v) > 50
    assert np.median(np.linalg.norm(v, axis=1)) / R == pytest.approx(droplets.splashsurf_lone_radius(), abs=0.04)


def _brute_F(x, h):
    x = np.asarray(x, np.float64)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    return np.array([sum(_poly6(v, h) for v in row) for row in d2]) / _poly6(0.0, h)


def test_multiplicity_against_a_brute_force_sum():
    """A block, a sheet one atom thick, a pair, a row and lone atoms: F_j
    (csrc/atoms.c's Eq 14) equals the float64 double loop, and k_j =
    round(max(1, alpha / F_j)); the block (a resting fluid's lattice, its
    corners included) keeps k = 1 everywhere."""
    h = 4 * R
    rng = np.random.default_rng(3)
    block = _block(5)
    g = np.stack(np.meshgrid(np.arange(6), np.arange(6), indexing="ij"), -1).reshape(-1, 2)
    sheet = np.c_[g * 2.2 * R, np.zeros(len(g))] + [1.0, 0, 0]
    pair = np.array([[0, 1.0, 0], [1.8 * R, 1.0, 0]])
    row = np.c_[np.arange(4) * 2.5 * R, np.full(4, -1.0), np.zeros(4)]
    lone = rng.uniform(-0.1, 0.1, (5, 3)) + [0, 0, 1.0] + np.arange(5)[:, None] * [0.3, 0, 0]
    x = np.vstack([block, sheet, pair, row, lone]).astype(np.float32)
    F = _brute_F(x, h)
    assert np.abs(droplets.own_field(x, h) - F).max() < 1e-5 * F.max()
    assert np.abs(droplets.own_field(x, h, "spiky") - _spiky_F(x, h)).max() < 1e-9
    alpha = droplets.lone_weight()
    k = droplets.multiplicity(x, h, alpha)
    want = np.maximum(1, np.rint(alpha / F))
    ok = np.abs(alpha / F - np.floor(alpha / F) - 0.5) > 1e-4      # away from a rounding tie
    assert np.array_equal(k[ok], want[ok])
    assert (k[:len(block)] == 1).all()
    assert (k[-5:] == 4).all() and (k[len(block):len(block) + len(sheet)] > 1).any()
    assert (droplets.multiplicity(x, h, 0.0) == 1).all()
    # the rule's alpha (1.1 x lone_weight) leaves a whole lattice block alone: its corners have
    # F_j = 1 + 3 (3/4)^3 + 3 (1/2)^3 + (1/4)^3 = 2.656, alpha / 2.656 < 1.5
    g = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3) * 2 * R
    Fg = droplets.own_field(g, h)
    assert Fg.min() == pytest.approx(1 + 3 * 0.75 ** 3 + 3 * 0.5 ** 3 + 0.25 ** 3, rel=1e-6)
    assert (droplets.multiplicity(g, h, DROPLET_PER_LONE * alpha) == 1).all()


def _spiky_F(x, h):
    x = np.asarray(x, np.float64)
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    return (np.clip(1.0 - d / h, 0.0, None) ** 3).sum(1)


def test_droplet_atoms_make_the_lone_sphere_and_leave_the_block():
    """with_droplets: copies follow the file's atoms (whose indices stay);
    the F = T mesh of the field atoms has the block's surface as before and
    a sphere of the rule's radius around a lone atom."""
    block = _block(6).astype(np.float32)
    lone = np.array([[0.5, 0.0, 0.0]], np.float32)
    x = np.vstack([block, lone])
    v = np.arange(3 * len(x), dtype=np.float32).reshape(-1, 3)
    h, T = 4 * R, sph_scale.slab_threshold()
    x2, v2, k = droplets.with_droplets(x, v, h, droplets.lone_weight())
    assert np.array_equal(x2[:len(x)], x) and len(x2) == len(x) + 3
    assert (x2[len(x):] == lone).all() and (v2[len(x):] == v[-1]).all()
    vb, _, a_block = sizing.surface_mesh(block, h, T, None, "poly6", R / 4)
    va, _, a_all = sizing.surface_mesh(x2, h, T, None, "poly6", R / 4)
    r_ours = h * math.sqrt(1.0 - (T / 4.0) ** (1.0 / 3.0))
    d = np.linalg.norm(va - lone, axis=1)
    drop = d < 3 * R
    assert np.abs(d[drop] / r_ours - 1.0).max() < 0.01           # marching cubes' vertices on the sphere
    assert len(va) - drop.sum() == len(vb)                       # the block's surface as before
    # its area, a little under the sphere's (the chords of marching cubes)
    assert 0.97 < (a_all - a_block) / (4 * math.pi * r_ours ** 2) < 1.0


def test_sequence_scene_sets_the_rule_and_scene_files_keep_it_off(tmp_path):
    """An atom file at a particle radius gets alpha = DROPLET_PER_LONE x
    lone_weight, an override wins, and the count rule's area includes the
    droplet; the thesis' and the project's scene files keep the rule off."""
    block = _block(6).astype(np.float32)
    write_points(tmp_path / "block.vtk", block)
    write_points(tmp_path / "drop.vtk", np.vstack([block, [[0.5, 0, 0]]]).astype(np.float32))
    sc = sequence_scene(tmp_path / "drop.vtk", R)
    assert sc.surface["droplet_weight"] == pytest.approx(DROPLET_PER_LONE * droplets.lone_weight())
    off = sequence_scene(tmp_path / "drop.vtk", R, overrides={"surface.droplet_weight": 0.0})
    assert off.surface["droplet_weight"] == 0.0
    base = sequence_scene(tmp_path / "block.vtk", R).surface["particle_count"]
    assert off.surface["particle_count"] == base < sc.surface["particle_count"]
    assert field_atoms(off, block)[2] == 0
    for name in ("dam_break.toml", "default.toml"):
        assert load_scene(paths.SCENES / name).surface["droplet_weight"] == 0.0


def test_gpu_particles_on_a_lone_atoms_droplet(ctx, tmp_path):
    """A block and a lone atom 8 r away, played as a file: particles reach
    the lone atom's sphere of the rule's radius and stay on it (the GPU's F
    sums the copies); the block's particles stay on its surface."""
    block = _block(6).astype(np.float32)
    lone = np.array([[0.35, 0.0, 0.0]], np.float32)
    write_points(tmp_path / "drop.vtk", np.vstack([block, lone]))
    sc = sequence_scene(tmp_path / "drop.vtk", R, overrides={"scene.quality_every": 1})
    T = sc.surface["threshold"]
    with Pipeline(ctx, sc) as p:
        p.settle()
        _, rec = p.frame(render=False)
        st = p.surface.read(("position", "velocity"))
        assert p.droplet_copies == 3 and len(p.atom_positions) == len(block) + 4
    x = st["position"][st["status"] != 1]
    d = np.linalg.norm(x - lone, axis=1)
    near = d < 3 * R
    r_ours = 4 * R * math.sqrt(1.0 - (T / 4.0) ** (1.0 / 3.0))
    assert near.sum() >= 8
    assert np.median(d[near]) == pytest.approx(r_ours, abs=0.05 * R)
    assert rec["quality"]["residual"]["median"] < 1e-2
