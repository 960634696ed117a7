"""depth-peeled position images (`layers = K`, DEVIATIONS
N-NEIGH-PEEL). Layer k holds the front-most particle of each pixel that the
layers before it did not store; checked on the settled 3.7.1 blob (many
pixel collisions) against the float64 projection, and the forces and
densities of both pass-2 variants against the float64 brute force over the
pairs the K layers make visible."""
import numpy as np
import pytest

from surfpart import errors, paths
from surfpart._lib import call, fptr
from surfpart.neighbours import Neighbours, project_pixels
from surfpart.scene import SceneError, load_scene
from surfpart.spatial_hash import SpatialHash
from surfpart.surface import Surface
from surfpart_study import reference as ref
from test_distribution import _surface_with, assert_finite

H_P = 0.5
N = 8192


def _settled(ctx, atoms):
    h = SpatialHash(method="A", hash_size=6067, cell_size=1.5)
    h.build(atoms)
    surf = Surface(ctx, particle_count=N, hash_method="A")
    surf.set_hash(h)
    surf.seed(atoms, seed=3)
    surf.step(30)
    return surf, h


def _stored(layers, n):
    idx = layers[..., 3]
    stored = np.zeros(n, bool)
    stored[idx[idx >= 0].astype(np.int64)] = True
    return stored, idx


@pytest.mark.parametrize("K", [1, 2, 4])
def test_layers_hold_the_front_most_particles_of_each_pixel(ctx, rest_atoms, K):
    """Each stored particle appears once in all K layers; a layer is empty
    where the one before it is; depth grows from layer to layer; at every
    pixel the layers hold the min(K, m) front-most of the m particles the
    float64 projection puts there (particles within 1e-4 px of a pixel edge,
    which the rasteriser may snap across, excepted)."""
    surf, h = _settled(ctx, rest_atoms)
    nb = Neighbours(surf, resolution=256, radius=H_P, layers=K)
    nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
    nb.step()
    L = nb.read_layers()
    m = nb.read()["matrix"]
    p = surf.read(("position",))["position"].astype(np.float64)
    nb.release(); surf.release(); h.release()
    assert L.shape == (K, 256, 256, 4)
    stored, idx = _stored(L, N)
    flat = idx[idx >= 0].astype(np.int64)
    assert len(flat) == len(np.unique(flat))                    # once each
    for k in range(1, K):
        assert np.all(idx[k - 1][idx[k] >= 0] >= 0)             # no hole above a layer
    px, clip = project_pixels(p, m, 256)
    depth = clip[:, 2]
    for k in range(1, K):
        both = (idx[k] >= 0) & (idx[k - 1] >= 0)
        assert np.all(depth[idx[k][both].astype(int)] >= depth[idx[k - 1][both].astype(int)])
    w = (clip[:, :2] * 0.5 + 0.5) * 256
    snap = 1.0 / 256.0            # twice the rasteriser's 1/512-pixel snap
    safe = np.all(np.abs(w - np.round(w)) > snap, axis=1)
    key = px[:, 1] * 256 + px[:, 0]
    # the pixels an edge particle may land in
    reach = {int(np.floor(y) * 256 + np.floor(x)) for i in np.nonzero(~safe)[0]
             for x in (w[i, 0] - snap, w[i, 0] + snap) for y in (w[i, 1] - snap, w[i, 1] + snap)}
    order = np.lexsort((np.arange(N), depth, key))
    rank = np.empty(N, np.int64)
    ks = key[order]
    starts = np.r_[0, np.nonzero(np.diff(ks))[0] + 1]
    run = np.repeat(starts, np.diff(np.r_[starts, N]))
    rank[order] = np.arange(N) - run
    clean = safe & np.isin(key, list(reach), invert=True)       # pixels no edge particle may reach
    assert clean.mean() > 0.9
    assert np.array_equal(stored[clean], rank[clean] < K)
    if K > 1:
        assert stored.mean() > 0.6


@pytest.mark.parametrize("search", ["scatter", "gather"])
def test_peeled_forces_equal_brute_force(ctx, rest_atoms, search):
    """K = 3 layers. Scatter (fp32 target): every particle stored in a layer
    receives the terms of all its neighbours within h' (each base particle
    splats into every layer), the rest none (sigma -1). Gather: every
    particle receives the terms of its neighbours stored in any layer. Both
    within a relative 1e-4 of the sum of the terms' magnitudes."""
    surf, h = _settled(ctx, rest_atoms)
    p0 = surf.read(("position",))["position"].astype(np.float64)
    dt = surf.params()["dt"]
    nb = Neighbours(surf, resolution=256, radius=H_P, strength=1.0, damping=0.0, tangential=False,
                    speed_limit=False, search=search, layers=3,
                    accumulate="fp32" if search == "scatter" else "fp16")
    nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
    nb.step()
    L = nb.read_layers()
    st = assert_finite(surf)
    nb.release(); surf.release(); h.release()
    stored, _ = _stored(L, N)
    pr = ref.true_pairs(p0, H_P)
    directed = np.r_[pr, pr[:, ::-1]]                            # (receiver, contributor)
    if search == "scatter":
        directed = directed[stored[directed[:, 0]]]
    else:
        directed = directed[stored[directed[:, 1]]]
    f_ref, s_ref = ref.repulsion_density_pairs(p0, H_P, 1.0, directed, directed=True)
    d = p0[directed[:, 0]] - p0[directed[:, 1]]
    mag = np.zeros(N)
    np.add.at(mag, directed[:, 0], np.linalg.norm(ref.grad_W_spiky(d, H_P), axis=1))
    force = st["repulsion"] / dt
    receives = stored if search == "scatter" else np.ones(N, bool)
    assert np.all(np.linalg.norm(force - f_ref, axis=1)[receives] <= 1e-4 * mag[receives] + 1e-6 * mag.max())
    assert np.all(np.abs(st["sigma"] - s_ref)[receives] <= 1e-4 * s_ref[receives])
    if search == "scatter":
        assert np.all(st["sigma"][~stored] == -1.0) and np.all(force[~stored] == 0)


def test_layers_bounds_and_scene(ctx, rest_atoms):
    surf, h = _settled(ctx, rest_atoms)
    for bad in (0.5, 5, -1):
        with pytest.raises((errors.OutOfRangeError, errors.InvalidArgumentError), match="layers"):
            Neighbours(surf, layers=bad)
    with pytest.raises(errors.InvalidArgumentError, match="front_particle_reads = 1 with layers = 2"):
        Neighbours(surf, layers=2, own_pixel=False)
    nb = Neighbours(surf, resolution=64, layers=2)
    img = np.empty((64, 64, 4), np.float32)
    with pytest.raises(errors.OutOfRangeError, match=r"layer = 2: must be in \[0, 1\]"):
        call("sp_neighbours_read_layer", nb._h, 2, fptr(img), None)
    nb.release(); surf.release(); h.release()
    with pytest.raises(SceneError, match="effects.repulsion.layers"):
        load_scene(paths.SCENES / "default.toml", {"effects.repulsion.enabled": True, "effects.repulsion.layers": 5})
    with pytest.raises(SceneError, match="effects.repulsion.own_pixel"):
        load_scene(paths.SCENES / "default.toml", {"effects.repulsion.enabled": True, "effects.repulsion.layers": 2,
                                                  "effects.repulsion.own_pixel": False})


@pytest.mark.parametrize("search", ["scatter", "gather"])
def test_peeled_all_particles_in_one_pixel(ctx, search):
    """500 particles at one point, K = 4: the four layers hold four distinct
    particles; scatter gives those four the terms of all 499 others at r = 0
    (sigma = 500 c W(0, h'), no force) and the rest nothing (-1); gather
    gives every particle the stored ones' terms (sigma = 5 or, for a stored
    one, 4 c W(0, h')); nothing NaN, dispersion runs."""
    p = np.zeros((500, 3), np.float32)
    surf, h = _surface_with(ctx, p)
    nb = Neighbours(surf, resolution=64, radius=0.7, layers=4, search=search)
    nb.set_bounds((0, 0, 0), 5.0)
    nb.step()
    L = nb.read_layers()
    idx = L[..., 3][L[..., 3] >= 0].astype(int)
    assert len(idx) == 4 and len(set(idx.tolist())) == 4
    st = assert_finite(surf)
    w0 = 15.0 / (np.pi * 0.7 ** 3)
    assert np.all(st["repulsion"] == 0)
    stored = np.zeros(500, bool)
    stored[idx] = True
    if search == "scatter":
        # RGBA16F sums: within the bound of the half-precision rounding (ref.accumulation_bound)
        _, s_bound = ref.accumulation_bound(p, 0.7, 1.0)
        assert np.all(np.abs(st["sigma"][stored] - 500 * w0) <= 1e-4 * 500 * w0 + s_bound[stored])
        assert np.all(st["sigma"][stored] > 400 * w0)
        assert np.all(st["sigma"][~stored] == -1.0)
    else:
        assert st["sigma"][stored] == pytest.approx(np.full(4, 4 * w0), rel=1e-5)
        assert st["sigma"][~stored] == pytest.approx(np.full(496, 5 * w0), rel=1e-5)
    nb.disperse()
    assert_finite(surf)
    nb.release(); surf.release(); h.release()
