"""The sizing grid's field in C (csrc/field_grid.c) against its NumPy form
(surfpart_study.reference.field_grid), bit for bit: the same F gives the
same mesh, sizes and seeds (N-SEED-MESH), so the goldens that seed from the
mesh stay as they are."""
import ctypes
import ctypes.util
import os
from pathlib import Path

import numpy as np
import pytest

from surfpart import io, sizing
from surfpart_study.reference.field_grid import field_grid_numpy


def _blas_fuses():
    """Whether NumPy's matmul of an inner dimension of 3 rounds as e0 Of0
    followed by two fused multiply-adds (OpenBLAS' FMA kernels, which the C
    sum reproduces). Elsewhere the NumPy form's last bits differ and only
    closeness can be asserted."""
    fma = ctypes.CDLL(ctypes.util.find_library("m")).fma
    fma.restype, fma.argtypes = ctypes.c_double, (ctypes.c_double,) * 3
    rng = np.random.default_rng(11)
    e, o = rng.normal(size=(256, 3)), rng.normal(size=(3, 4))
    ref = np.array([[fma(e[i, 2], o[2, j], fma(e[i, 1], o[1, j], e[i, 0] * o[0, j])) for j in range(4)]
                    for i in range(256)])
    return bool(np.array_equal(e @ o, ref))


BIT_EQUAL = _blas_fuses()


def _same(atoms, **kw):
    F0, lo0, s0 = field_grid_numpy(atoms, **kw)
    F1, lo1, s1 = sizing.field_grid(atoms, **kw)
    assert F0.shape == F1.shape and np.array_equal(lo0, lo1) and s0 == s1
    if BIT_EQUAL:
        assert np.array_equal(F0, F1), f"{int((F0 != F1).sum())} voxels differ, most by {np.abs(F0 - F1).max():.3g}"
    else:
        np.testing.assert_allclose(F1, F0, rtol=1e-12, atol=1e-12 * float(np.abs(F0).max()))
    return F1


@pytest.mark.parametrize("kernel", ["poly6", "spiky"])
def test_random_atoms_bit_equal(kernel):
    rng = np.random.default_rng(7)
    atoms = rng.random((1500, 3)) * 8.0 - 4.0
    F = _same(atoms, radius=1.0, kernel=kernel)
    assert F.max() > 0.5


def test_lattice_bit_equal():
    g = np.arange(-6, 7) * 0.5
    atoms = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    _same(atoms.astype(np.float32), radius=1.5, spacing=0.25, scale=0.8)


def test_coarsened_grid_and_chunks_bit_equal():
    # more atoms than one chunk (2^21 / offsets) and a grid coarsened to max_voxels
    rng = np.random.default_rng(3)
    atoms = rng.normal(size=(12000, 3))
    _same(atoms, radius=0.6, spacing=0.05, max_voxels=1 << 18)


def test_numpy_form_is_the_plain_sum():
    # the reference itself against the kernel summed atom by atom (Eq 43, Eq 19)
    rng = np.random.default_rng(5)
    atoms = rng.random((20, 3)) * 2.0
    F, lo, s = field_grid_numpy(atoms, radius=0.7)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in F.shape], indexing="ij"), axis=-1).reshape(-1, 3)
    x = lo + idx * s
    c = 1.0 / float(sizing._kernel_w("poly6", 0.0, 0.7))
    want = sum(c * sizing._kernel_w("poly6", ((x - a) ** 2).sum(axis=1), 0.7) for a in atoms)
    np.testing.assert_allclose(F.reshape(-1), want, rtol=1e-12, atol=1e-15)


FRAME = Path(os.environ.get("SURFPART_SPH_FRAMES", "/tmp/sph-speed-frames")) / "hilbert2_18856_particles.vtk"


@pytest.mark.skipif(not FRAME.exists(), reason="the splashsurf test frame is not fetched (docs/SPH_SPEED.md)")
def test_real_frame_bit_equal():
    atoms = np.asarray(io.read_points(FRAME)["positions"], np.float32)
    _same(atoms, radius=0.1, spacing=0.025)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="radius"):
        sizing.field_grid(np.zeros((3, 3)), radius=-1.0)
    with pytest.raises(ValueError, match="atoms"):
        sizing.field_grid(np.zeros((0, 3)))
