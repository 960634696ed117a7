"""The float spatial hash (3.6.2-3.6.3, Eq 52-53) at its edges, seen from the
GPU: atoms exactly on cell faces, coordinates at and beyond the exact range
|Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24 (glsl/hash.glsl), cells beyond
+-2^24, hash sizes of 1 and near 2^24.

The CPU side of the same edges is tests/study/test_hash.py (test_cell_boundaries_exact,
test_float_hash_equals_exact_in_range, test_hash_always_in_range,
test_contract_needs_the_partial_sums, test_bad_input_errors)."""
import numpy as np
import pytest

from surfpart_study.reference import hash as hr
from surfpart import errors
from surfpart_study import reference as ref
from surfpart import spatial_hash as hg
from surfpart.spatial_hash import SpatialHash

from .helpers import Run

TWO24 = 1 << 24


def _shell(atoms, n, seed=0, lo=0.3, hi=2.95):
    rng = np.random.default_rng(seed)
    k = rng.integers(0, len(atoms), n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (atoms[k].astype(np.float64) + d * rng.uniform(lo, hi, (n, 1))).astype(np.float32)


def _f_matches(ctx, atoms, p, method="A", rtol=1e-4, **kw):
    """One step; the F each particle saw on the GPU against the float64
    reference at the same float32 position. Returns the mismatching mask."""
    with Run(ctx, atoms, p, method=method, **kw) as r:
        r.step(1)
        F_gpu = r.last()["F"].astype(np.float64)
        F_ref, _ = ref.field(p, atoms, r.params.h, r.params.c)
    scale = np.maximum(F_ref, r.params.T)
    return np.abs(F_gpu - F_ref) > rtol * scale + 1e-6, F_gpu, F_ref


@pytest.mark.parametrize("method", ["A", "A_culled", "B"])
def test_atoms_exactly_on_cell_faces(ctx, method):
    """Atoms at x = k s exactly (on the faces of Eq 52's cells, s = 1.5 for
    A, 6 for B), particles around them: every particle's F on the GPU equals
    the float64 sum over all atoms within h (no atom is lost to a face on
    either side), and the step keeps the invariants."""
    s = 6.0 if method == "B" else 1.5
    k = np.arange(-2, 3)
    g = np.stack(np.meshgrid(k, k, k[:3], indexing="ij"), -1).reshape(-1, 3) * s
    atoms = g.astype(np.float32)
    assert np.array_equal(hr.cells_exact(atoms, s, 0.0), (g / s).astype(np.int64))
    p = _shell(atoms, 3000, seed=1)
    bad, F_gpu, F_ref = _f_matches(ctx, atoms, p, method, cell=s)
    assert not bad.any(), f"{bad.sum()} particles: gpu {F_gpu[bad][:5]} ref {F_ref[bad][:5]}"


def _margin(atoms, h=6067, cell=1.5, radius=3.0):
    """The largest |Bx| p1 + |By| p2 + |Bz| p3 + h over the cells of the
    atoms' boxes (the cells a particle within h of an atom reads)."""
    out = 0
    for d in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
        cells = hr.cells_exact(atoms + np.float32(radius) * d.astype(np.float32), cell, 0.0)
        out = max(out, int(hr.exact_range_margin(cells, h).max()))
    return out


def _shift_to_edge(a, sign, h=6067):
    """The blob `a` moved along x by whole cells as far as the contract allows."""
    lo, hi = 0, 20000
    while lo < hi:
        k = (lo + hi + 1) // 2
        if _margin((a + np.float32([sign * 1.5 * k, 0, 0])).astype(np.float32), h) <= TWO24:
            lo = k
        else:
            hi = k - 1
    return (a + np.float32([sign * 1.5 * lo, 0, 0])).astype(np.float32)


@pytest.mark.parametrize("sign", [1, -1])
def test_at_the_edge_of_the_exact_range(ctx, rest_atoms, sign):
    """The rest blob moved so that its atoms' boxes reach the last cells of
    the exact range along x (the largest |Bx| p1 + |By| p2 + |Bz| p3 + h of
    their boxes' cells within p1 of 2^24, x ~ +-2100):
    the GPU finds every atom within h of every particle (F equals the float64
    reference, 1e-4) and as many particles settle as at the origin
    (residual < 2e-3: the float32 spacing there is 2.4e-4 units)."""
    a = (rest_atoms - rest_atoms.mean(0)).astype(np.float32)
    atoms = _shift_to_edge(a, sign)
    assert TWO24 - 2 * hg.P1 < _margin(atoms) <= TWO24
    p = _shell(atoms, 3000, seed=2)
    bad, F_gpu, F_ref = _f_matches(ctx, atoms, p)
    assert not bad.any(), f"{bad.sum()} particles: gpu {F_gpu[bad][:5]} ref {F_ref[bad][:5]}"
    fractions = []
    for blob in (a, atoms):
        with Run(ctx, blob, count=3000, seed=3) as r:
            r.step(150)
            assert np.all(r.last()["status"] != 1)
            fractions.append(float(np.mean(r.residual() < 2e-3)))
    # as many settled as at the origin (a few trapped ones take longer there too)
    assert fractions[1] >= fractions[0] - 0.01 and fractions[1] > 0.97, fractions


@pytest.mark.parametrize("offset", [1e5, 1e6, 4e6])
def test_beyond_the_exact_range_stays_finite(ctx, rest_atoms, offset):
    """Far beyond the exact range (cells 10^5 to 3e6 from the origin, partial
    products of Eq 53 up to 3e10) the hash is still an integer in [0, h) on
    both sides; the CPU and the GPU may disagree on a bucket and the float32
    spacing (0.008 units at 1e5, 0.25 at 4e6) is close to the surface's
    tolerance. Defined behaviour: the invariants hold (finite state, speed
    bound), particles that miss their atoms are lost (status 1, kept) and
    the residual degrades with the spacing. Measured on llvmpipe: lost
    0 / 0.1 / 0.85 %, residual p99 0.08 / 0.5 / 0.9."""
    a = rest_atoms[:30] - rest_atoms[:30].mean(0)
    atoms = (a + np.float32([offset, offset / 3, -offset / 7])).astype(np.float32)
    with Run(ctx, atoms, count=1000, seed=3) as r:
        r.step(100)
        st = r.last()
        lost = float(np.mean(st["status"] == 1))
        res = r.residual()[st["status"] != 1]
    assert lost < 0.05
    spacing = float(np.spacing(np.float32(offset)))
    assert np.percentile(res, 50) < 1e-3 + 10 * spacing


@pytest.mark.parametrize("offset", [2e4, 1e6, 4e6])
def test_uint32_hash_finds_every_atom_beyond_the_float_range(ctx, rest_atoms, offset):
    """The uint32 option (N-HASH-UINT) is exact for every cell the build
    accepts, so far beyond the float hash's range each particle's F still
    equals the float64 reference at its float32 position (1e-4), and no
    particle is lost for a bucket the CPU and the GPU disagree on. The float
    hash's count is printed beside it (measured on llvmpipe, 3000 particles:
    0 at 2e4, 2772 at 1e6, 2990 at 4e6 differ: there the float sum of Eq 53
    rounds by more than the gaps between the keys of one atom's box cells,
    which then share bucket and key, and the atom counts once per cell: F is
    3x the reference (median of the differing) at 1e6, 7x at 4e6)."""
    a = rest_atoms[:30] - rest_atoms[:30].mean(0)
    atoms = (a + np.float32([offset, offset / 3, -offset / 7])).astype(np.float32)
    p = _shell(atoms, 3000, seed=2)
    bad, F_gpu, F_ref = _f_matches(ctx, atoms, p, hash_function="uint32")
    assert not bad.any(), f"{bad.sum()} particles: gpu {F_gpu[bad][:5]} ref {F_ref[bad][:5]}"
    bad_float, _, _ = _f_matches(ctx, atoms, p)
    print(f"[hash edges] offset {offset:g}: F differs from float64 for {int(bad_float.sum())} of "
          f"{len(p)} particles with the float hash, 0 with uint32")


def test_cells_beyond_2_24_are_rejected_naming_the_atom(ctx):
    """An atom whose cells lie beyond +-2^24 (|x| >= 2^24 cell sizes, e.g.
    1e30 or 2.6e7 at cell 1.5) cannot be hashed in float: sp_hash_build
    fails with OUT_OF_RANGE naming the atom and the axis."""
    for bad in (1e30, -2.6e7, 3.4e38):
        x = np.zeros((5, 3), np.float32)
        x[3, 2] = bad
        with SpatialHash() as h:
            with pytest.raises(errors.OutOfRangeError, match=r"positions\[3\]\[2\]"):
                h.build(x)


def _one_step_state(ctx, atoms, p, **kw):
    with Run(ctx, atoms, p, **kw) as r:
        r.step(2)
        return r.last()


def test_hash_size_one(ctx, rest_atoms):
    """A hash of one bucket: every atom of every cell collides into it; with
    the collision filter (N-HASH-3) each particle still reads exactly the
    atoms of its own cell, so two steps give the result of the default hash
    (6067 buckets) up to the order of the float sums (1e-5)."""
    p = _shell(rest_atoms, 500, seed=4)
    one = _one_step_state(ctx, rest_atoms, p, size=1)
    ref_ = _one_step_state(ctx, rest_atoms, p, size=6067)
    assert np.array_equal(one["status"], ref_["status"])
    assert np.allclose(one["F"], ref_["F"], rtol=1e-5, atol=1e-7)
    assert np.allclose(one["position"], ref_["position"], rtol=0, atol=1e-5)


def test_hash_size_one_without_the_filter_overcounts(ctx, rest_atoms):
    """The thesis as printed (no collision filter): with one bucket a
    particle reads every pool entry, and an atom inserted for k cells is
    summed k times (method A adds it to every cell of its box): F is
    overcounted but finite, and the invariants hold."""
    p = _shell(rest_atoms, 300, seed=5)
    st = _one_step_state(ctx, rest_atoms, p, size=1, collision_filter=False)
    F_ref, _ = ref.field(p, rest_atoms)
    assert np.all(st["F"] >= F_ref * (1 - 1e-5))
    assert np.mean(st["F"] > 2 * F_ref) > 0.5


def test_prime_near_2_24_on_the_cpu():
    """Hash size 16777213 (the largest prime below 2^24) and 16777215 (the
    largest accepted): Eq 53 in float equals the exact residue inside the
    contract (cells here: |Bx| p1 + |By| p2 + |Bz| p3 + h <= 2^24)."""
    rng = np.random.default_rng(7)
    for h in (16777213, 16777215):
        lim = 1  # (2^24 - h) / (p1 + p2 + p3) < 1: only the origin's neighbours fit
        cells = rng.integers(-lim, lim + 1, size=(2000, 3))
        cells = cells[hr.exact_range_margin(cells, h) <= TWO24]
        pts = ((cells + 0.5) * 1.5).astype(np.float32)
        got = hg.hash_indices(pts, 1.5, 0.0, h).astype(np.int64)
        assert np.array_equal(got, hr.hash_indices_exact(pts, 1.5, 0.0, h))
        far = rng.normal(size=(2000, 3)).astype(np.float32) * 1e4
        g = hg.hash_indices(far, 1.5, 0.0, h)
        assert np.all((g >= 0) & (g < h))


@pytest.mark.slow
def test_prime_near_2_24_on_the_gpu(ctx, rest_atoms):
    """A table of 16777213 buckets (4096 x 4096 texels, 268 MB, ~5 s to build
    and upload): two steps give the default hash's result (the collision
    filter makes the bucket count irrelevant to which atoms are read)."""
    p = _shell(rest_atoms, 500, seed=6)
    big = _one_step_state(ctx, rest_atoms, p, size=16777213)
    ref_ = _one_step_state(ctx, rest_atoms, p, size=6067)
    assert np.array_equal(big["status"], ref_["status"])
    assert np.allclose(big["F"], ref_["F"], rtol=1e-5, atol=1e-7)
