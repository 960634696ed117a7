"""The pass-2 compute scatter (benchmark prototype: csrc/pass2_bench.c,
glsl/pass2_scatter.comp; docs/COMPUTE.md "Pass 2 by compute") against a
float64 NumPy reference of Eq 45-46: at every pixel that holds a particle j
in pass 1, the sum over every other particle i that is not lost with
|p_j - p_i| < h' of c 45 / (pi h'^6) (h' - r)^2 (p_j - p_i) / r and
c 15 / (pi h'^6) (h' - r)^3, by a k-d tree; on float atomics and on int32
fixed point, and the faithful fp32 scatter pass beside it. A context
without compute refuses it, naming it."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import settled_surface

from surfpart import errors
from surfpart.gl import Context
from surfpart.neighbours import Neighbours
from surfpart.surface import Surface
from surfpart_study.bench.compute_pass2 import Pass2Compute

H_P, C_STRENGTH = 0.5, 1e-3
N, RES = 4096, 256


def reference_sums(image, pos, lost, h, c):
    """(R, R, 4) float64: Eq 46's force and Eq 45's density at each stored pixel."""
    out = np.zeros(image.shape, np.float64)
    ys, xs = np.nonzero(image[..., 3] >= 0)
    j = image[ys, xs, 3].astype(np.int64)
    live = np.nonzero(~lost)[0]
    tree = cKDTree(pos[live])
    k6 = 1.0 / (np.pi * h ** 6)
    for y, x, jj in zip(ys, xs, j):
        pj = pos[jj]
        for ii in live[tree.query_ball_point(pj, h)]:
            if ii == jj:
                continue
            d = pj - pos[ii]
            r = np.sqrt(d @ d)
            if r >= h:
                continue
            q = h - r
            if r > 0:
                out[y, x, :3] += c * 45.0 * k6 * q * q / r * d
            out[y, x, 3] += c * 15.0 * k6 * q ** 3
    return out


@pytest.fixture(scope="module")
def state(ctx, rest_atoms):
    if not ctx.info()["compute"]:
        pytest.skip("the context has no GL 4.3 compute")
    with settled_surface(ctx, rest_atoms, N, seed=3, steps=30) as surf:
        nb = Neighbours(surf, resolution=RES, radius=H_P, strength=C_STRENGTH, search="scatter", accumulate="fp32")
        nb.set_bounds_from_atoms(rest_atoms, margin=4.0)
        nb.step()
        st = surf.read(("position",))
        got = nb.read()
        ref = reference_sums(got["image"], st["position"].astype(np.float64), st["status"] == 1, H_P, C_STRENGTH)
        yield nb, got, ref
        nb.release()


def _rel(a, b, sl):
    return np.abs(a[..., sl] - b[..., sl]).max() / np.abs(b[..., sl]).max()


@pytest.mark.parametrize("fixed", [False, True])
def test_compute_scatter_sums_equal_the_float64_reference(ctx, state, fixed):
    nb, got, ref = state
    assert (ref[..., 3] > 0).sum() > 500          # the reference sums something
    target = ctx.texture(RES, RES, "rgba32f")
    with Pass2Compute(nb, fixed_point=fixed, count=True) as c:
        info = c.run(target)
        sums = target.read().reshape(RES, RES, 4).astype(np.float64)
    target.release()
    assert info["float_atomics"] == (0 if fixed else info["float_atomics_available"])
    if info["float_atomics"]:
        tol = 1e-5
    else:   # one rounding of 1 / (2 scale) per term, at most most_contributions terms a pixel
        assert 0 < info["most_contributions"] < info["max_contributors"]     # no sum can have overflowed
        tol = info["most_contributions"] * 0.5 / info["scale"] / np.abs(ref).max() + 1e-5
    assert _rel(sums, ref, slice(0, 3)) < tol
    assert _rel(sums, ref, slice(3, 4)) < tol
    # the faithful scatter pass's fp32 sums, the same reference
    assert _rel(got["accum"].astype(np.float64), ref, slice(3, 4)) < 1e-5


def test_refusals(state):
    nb, _, _ = state
    with pytest.raises(errors.OutOfRangeError, match="max_contributors"):
        Pass2Compute(nb, fixed_point=True, max_contributors=-1)


def test_a_context_without_compute_refuses_it(rest_atoms):
    with Context(gl_version="3.3") as c33:
        s = Surface(c33, particle_count=256)
        nb = Neighbours(s, resolution=64)
        with pytest.raises(errors.LimitError, match="pass 2 by compute"):
            Pass2Compute(nb)
        nb.release()
        s.release()
