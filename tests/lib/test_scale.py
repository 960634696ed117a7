"""A simulation's own scale (surfpart.sph_scale): the sizes the
particle radius r derives, and the slab rule for the threshold, checked
against an independent root-finding computation, against splashsurf's own
mesh of a slab, and against the GPU's particles on the same slab."""
import math

import numpy as np
import pysplashsurf
import pytest
from scipy.optimize import brentq

from surfpart import sequence, sph_scale
from surfpart.sequence import hash_size_for
from surfpart.pipeline import Pipeline
from surfpart.scene import parse_scene


def _slab_lattice(n_lat, layers, d=2.0):
    ij = np.arange(-n_lat, n_lat + 1)
    g = np.stack(np.meshgrid(ij, ij, -np.arange(layers), indexing="ij"), -1).reshape(-1, 3).astype(float)
    return g * d


def test_slab_rule_against_root_finding():
    """The iso heights by brentq on each vertical line (r = 1, spacing 2):
    splashsurf's colour field (cubic spline of support 4, volumes m / rho_j
    per layer from a deep lattice) at 0.6, and ours (poly6 over W(0), h = 4)
    at slab_threshold(); their means over the lattice cell agree."""
    H, h = 4.0, 4.0
    deep = _slab_lattice(4, 20)
    top = _slab_lattice(4, 6)
    vol = [1.0 / sph_scale.cubic_spline(np.linalg.norm(deep - [0, 0, -2.0 * k], axis=1), H).sum() for k in range(6)]
    w = np.array(vol)[np.round(-top[:, 2] / 2).astype(int)]
    offs = [(u, v) for u in (0.1, 0.5, 0.9) for v in (0.1, 0.5, 0.9)]

    def phi(x):
        return (w * sph_scale.cubic_spline(np.linalg.norm(top - x, axis=1), H)).sum()

    def F(x, T):
        return sph_scale.surface_kernel(((top - x) ** 2).sum(1), h).sum() - T

    z_ss = np.mean([brentq(lambda z: phi(np.array([u, v, z])) - 0.6, 0, 3) for u, v in offs])
    T = sph_scale.slab_threshold()
    z_ours = np.mean([brentq(lambda z: F(np.array([u, v, z]), T), 0, 4) for u, v in offs])
    assert z_ss == pytest.approx(sph_scale.slab_heights()[0], abs=2e-3)
    assert z_ours == pytest.approx(z_ss, abs=5e-3)
    assert 0.9 < z_ss < 1.05            # about one radius above the top atoms' centres
    assert T == pytest.approx(2.593, abs=2e-3)


def test_slab_threshold_grows_with_the_radius_and_checks_its_bound():
    ts = [sph_scale.slab_threshold(h) for h in (3.0, 4.0, 5.0)]
    assert ts[0] < ts[1] < ts[2]
    assert sph_scale.slab_threshold(4.0, "spiky") < ts[1]
    with pytest.raises(ValueError, match="must be in"):
        sph_scale.slab_threshold(0.5)


def test_splashsurf_mesh_of_a_slab_lies_at_the_computed_height():
    """pysplashsurf's own reconstruction of a 24 x 24 x 6 lattice slab:
    its top face, away from the edges, lies where slab_heights() says."""
    r = 0.01
    x = _slab_lattice(12, 6, d=2 * r)
    rec = pysplashsurf.reconstruct_surface(x.astype(np.float32), particle_radius=r, rest_density=1000.0,
                                           smoothing_length=2.0, cube_size=0.25, iso_surface_threshold=0.6)
    v = np.asarray(rec.mesh.vertices)
    mid = (np.abs(v[:, 0]) < 12 * r) & (np.abs(v[:, 1]) < 12 * r) & (v[:, 2] > 0)
    assert mid.sum() > 1000
    assert np.mean(v[mid, 2]) / r == pytest.approx(sph_scale.slab_heights()[0], abs=0.03)


def test_gpu_particles_on_a_slab_lie_at_splashsurf_height(ctx):
    """The constraint pass with the derived sizes on a box of atoms: the
    particles over the middle of the top face sit at splashsurf's height."""
    r = 0.01
    text = f"""
[scene]
settle_steps = 80
atom_steps_per_frame = 0
[atoms]
shape = "box"
particle_radius = {r}
extent = [0.4, 0.4, 0.12]
[surface]
particle_count = 16384
feedback = 20.0
[effects.constraint]
"""
    sc = parse_scene(text)
    assert sc.atoms["count"] == 20 * 20 * 6
    with Pipeline(ctx, sc) as p:
        p.settle()
        st = p.surface.read(("position", "velocity"))
        top = p.atom_positions[:, 2].max()
    x = st["position"]
    mid = (np.abs(x[:, 0]) < 0.1) & (np.abs(x[:, 1]) < 0.1) & (x[:, 2] > top)
    assert mid.sum() > 200
    T = sc.surface["threshold"]
    assert np.median(np.abs(st["F"][mid] - T) / T) < 1e-3
    # the lattice is jittered by 1 % of a spacing, so allow 0.05 r
    assert np.mean(x[mid, 2] - top) / r == pytest.approx(sph_scale.slab_heights()[0], abs=0.05)


def test_derived_sizes_are_the_documented_multiples():
    d = sph_scale.derived(0.025, method="A", rest_density=1000.0)
    assert d["spacing"] == pytest.approx(0.05) and d["kernel_radius"] == pytest.approx(0.1)
    assert d["surface_radius"] == pytest.approx(0.1) and d["cell_size"] == pytest.approx(0.05)
    assert d["max_step"] == pytest.approx(0.1 / 6) and d["mass"] == pytest.approx(0.125)
    assert sph_scale.derived(0.025, method="B")["cell_size"] == pytest.approx(0.2)
    assert sph_scale.derived(0.025, surface_radius=0.075)["threshold"] == pytest.approx(sph_scale.slab_threshold(3.0))
    with pytest.raises(ValueError, match="particle radius"):
        sph_scale.derived(-1.0)


def test_scene_particle_radius_derives_what_is_not_set():
    base = '[scene]\natom_steps_per_frame = 0\n[atoms]\nshape = "box"\nparticle_radius = 0.02\nextent = [0.2, 0.2, 0.2]\n[effects.constraint]\n'
    sc = parse_scene(base)
    assert sc.atoms["spacing"] == pytest.approx(0.04) and sc.atoms["count"] == 125
    assert sc.atoms["kernel_radius"] == pytest.approx(0.08)
    assert sc.atoms["mass"] == pytest.approx(sc.atoms["rest_density"] * 0.04 ** 3)
    assert sc.surface["radius"] == pytest.approx(0.08) and sc.surface["max_step"] == pytest.approx(0.08 / 6)
    assert sc.surface["threshold"] == pytest.approx(sph_scale.slab_threshold())
    assert sc.hash["cell_size"] == pytest.approx(0.04) and sc.hash["hash_size"] is None
    assert not sc.warnings
    # every derived value can be set by hand
    sc = parse_scene(base, overrides={"surface.radius": 0.06, "surface.threshold": 0.5, "hash.cell_size": 0.1,
                                      "hash.hash_size": 101, "atoms.kernel_radius": 0.1, "atoms.spacing": 0.05})
    assert sc.surface["radius"] == 0.06 and sc.surface["threshold"] == 0.5 and sc.hash["cell_size"] == 0.1
    assert sc.hash["hash_size"] == 101 and sc.atoms["kernel_radius"] == 0.1 and sc.atoms["count"] == 64
    # the threshold follows a hand-set radius
    sc = parse_scene(base, overrides={"surface.radius": 0.06})
    assert sc.surface["threshold"] == pytest.approx(sph_scale.slab_threshold(3.0))


def _collisions(cells, h):
    """Cells minus distinct buckets, by Python integers: Eq 53's exact
    residue (the float hash's within its contract, N-HASH-1)."""
    return len(cells) - len({(a * 11113 + b * 12979 + c * 13513) % h for a, b, c in cells})


def _is_prime(n):
    return n > 1 and all(n % p for p in range(2, int(math.isqrt(n)) + 1))


def test_hash_size_follows_the_atoms():
    """One atom, reach 2 cells: its 5^3 = 125 cells, so a prime of at least
    4 x 125 buckets; more frames that touch more cells, more buckets."""
    h = hash_size_for([np.zeros((1, 3)) + 0.5], 1.0, 2.0)
    assert h >= 500 and _is_prime(h)
    x = np.random.default_rng(0).random((500, 3)) * 10
    small, big = hash_size_for([x], 1.0, 1.0), hash_size_for([x, x * 3], 1.0, 1.0)
    assert big > small
    assert _is_prime(small)


def test_hash_size_takes_the_prime_with_the_fewest_collisions():
    """Of the HASH_CANDIDATES primes from BUCKETS_PER_CELL x the touched
    cells on, the rule takes the first with the fewest collisions of those
    cells (checked against Eq 53 in Python integers over every candidate)."""
    rng = np.random.default_rng(7)
    g = np.stack(np.meshgrid(np.arange(24), np.arange(10), np.arange(12), indexing="ij"), -1).reshape(-1, 3)
    x = (g * 0.05 + rng.normal(0, 0.004, g.shape)).astype(np.float32)     # a block at spacing 2 r
    cell, reach = 0.075, 0.1
    k = math.ceil(reach / cell)
    c = np.floor(x.astype(np.float64) / cell).astype(int)
    cells = {(a + i, b + j, d + m) for a, b, d in c.tolist() for i in range(-k, k + 1)
             for j in range(-k, k + 1) for m in range(-k, k + 1)}
    cands, h = [], sequence.BUCKETS_PER_CELL * len(cells)
    while len(cands) < sequence.HASH_CANDIDATES:
        h += 1
        if _is_prime(h):
            cands.append(h)
    coll = [_collisions(cells, h) for h in cands]
    want = cands[coll.index(min(coll))]
    assert hash_size_for([x], cell, reach) == want
    assert max(coll) > min(coll)     # the choice matters on this block


@pytest.mark.parametrize("dense", [True, False])
def test_touched_cells_match_a_set_of_cells(dense, monkeypatch):
    """The cells hash_size_for hashes, on the boolean grid and on the
    sorted keys, against a Python set of every atom cell plus every offset
    of the (2 k + 1)^3 cube."""
    monkeypatch.setattr(sequence, "DENSE_CELLS", 1 << 26 if dense else 0)
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.random((300, 3)) * 3, rng.random((20, 3)) * 9 - 4])
    for cell, reach in ((0.4, 0.5), (0.3, 0.9), (1.0, 0.0)):
        k = math.ceil(reach / cell)
        c = np.floor(x / cell).astype(int)
        ref = {(a + i, b + j, d + m) for a, b, d in c.tolist() for i in range(-k, k + 1)
               for j in range(-k, k + 1) for m in range(-k, k + 1)}
        lo = c.min(axis=0)
        c = c - lo + k
        got = sequence._touched_cells(c, c.max(axis=0) + k + 1, k) + (lo - k)
        assert len(got) == len(ref) and set(map(tuple, got.tolist())) == ref


def test_known_thresholds_are_what_the_bisection_finds():
    for (h, kernel), t in sph_scale.KNOWN_THRESHOLDS.items():
        assert sph_scale.compute_slab_threshold(h, kernel) == pytest.approx(t, rel=1e-12)
