"""The motion measures of the dynamic figures (3.7.3-3.7.4) against
analytic values and float64 references, and dispersion's exact placement
(Figure 37's comparison) against the comparison particle's position."""
import numpy as np
import pytest

from surfpart.neighbours import Neighbours
from surfpart.surface import Surface
from surfpart_study import measures
from surfpart_study.repro.figures_repulsion import time_to_even
from surfpart_study.reference import W_spiky, repulsion_density


def test_tangential_speed_of_a_rigid_rotation():
    """Points on a sphere of radius R turned by a small angle w dt about z
    move along the surface at w R sin(theta): the mean over the sphere is
    w R pi / 4 (the mean of sin theta over a uniform sphere); a radial move
    adds no tangential speed, a common drift is removed."""
    rng = np.random.default_rng(3)
    p = rng.normal(size=(200000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    R, w, dt = 5.0, 0.8, 1e-4
    p *= R
    c, s = np.cos(w * dt), np.sin(w * dt)
    q = p @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    n = p / R
    v = measures.tangential_speed(p, q * 1.001 + [1.0, 2.0, 3.0], n, dt, drift=[1.0, 2.0, 3.0])
    # the radial 0.1 % is removed by the projection only to first order: it is R 0.001 / dt along n
    assert v["mean"] == pytest.approx(w * R * np.pi / 4, rel=5e-3)
    lost = np.zeros(len(p), int)
    lost[::2] = 1
    assert measures.tangential_speed(p, q, n, dt, status=lost)["n"] == len(p) // 2


def test_density_at_matches_eq45_at_the_particles():
    rng = np.random.default_rng(1)
    p = rng.uniform(-2, 2, size=(300, 3))
    _, sigma = repulsion_density(p, 0.9, 2.0)
    got = measures.density_at(p, p, 0.9, 2.0, exclude=np.arange(len(p)))
    np.testing.assert_allclose(got, sigma, rtol=1e-12)


def test_dispersion_change_of_one_move():
    """A particle i moved from a cluster onto a lone particle j: before,
    Delta sigma = sigma(x) - sigma(y); after, sigma(y) (i and j together)
    - sigma(x) (the cluster without i), by hand with W_spiky."""
    h = 1.0
    x = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])          # i = 0 in a cluster
    j = np.array([[5.0, 0, 0]])
    before = np.vstack([x, j])
    after = before.copy()
    after[0] = j[0]                                                 # exactly onto j
    W = lambda r: float(W_spiky(r, h))                              # noqa: E731
    s_x = W(0) + 2 * W(0.1)                    # a particle at x: self + the two cluster mates
    s_y_before = W(0) + W(0)                   # at y: self + j at distance 0
    s_y_after = W(0) + W(0)
    s_x_after = W(0) + 2 * W(0.1)
    got = measures.dispersion_change(before, after, h)
    assert got["moved"] == 1
    assert got["before"] == pytest.approx(s_x - s_y_before)
    assert got["after"] == pytest.approx(abs(s_y_after - s_x_after))


def _neighbours_on_plane(ctx, placement):
    """A plane of particles (measures.plane_particles) with one dense
    cluster, so that Eq 48 moves some of them; returns (before, after)."""
    p = measures.plane_particles(n_side=16, spacing=0.31, seed=2).astype(np.float64)
    p[:40, :2] = p[:40, :2] * 0.05          # a cluster near the origin
    s = Surface(ctx, particle_count=len(p), seed=1)
    s.write(p.astype(np.float32))
    nb = Neighbours(s, resolution=256, radius=0.6, strength=1.0, dispersion_factor=0.5, seed=5,
                    dispersion_placement=placement)
    nb.set_bounds(np.zeros(3), 4.0)
    nb.step()
    before = s.positions().astype(np.float64)
    nb.disperse()
    after = s.positions().astype(np.float64)
    nb.release()
    s.release()
    return before, after


def test_exact_placement_lands_on_a_particle(ctx):
    """placement "exact": every moved particle lands on the place another
    particle had before the event (its comparison particle j), within float
    rounding; "boundary": at none of them, but at h' = 0.6 from one (the
    default, Figure 37; N-DISP-1 tilts it into the surface, the distance
    stays h')."""
    for placement in ("exact", "boundary"):
        before, after = _neighbours_on_plane(ctx, placement)
        moved = np.nonzero(np.linalg.norm(after - before, axis=1) > 1e-6)[0]
        assert moved.size > 0
        d = np.linalg.norm(after[moved][:, None, :] - before[None, :, :], axis=2)
        d[np.arange(moved.size), moved] = np.inf              # not its own old place
        nearest = d.min(axis=1)
        if placement == "exact":
            assert nearest.max() < 1e-5
        else:
            assert nearest.min() > 1e-3
            at_h = np.abs(d - 0.6).min(axis=1)     # some old place (j's) at exactly h'
            assert at_h.max() < 1e-5


def test_placement_is_checked(ctx):
    s = Surface(ctx, particle_count=16, seed=1)
    with pytest.raises(Exception, match="dispersion_placement"):
        Neighbours(s, dispersion_placement="onto")
    s.release()


def test_time_to_even_of_an_exponential_fall():
    """3.7.4's "about ten seconds" row reads the first sample within 10 % of
    the cv's fall: for cv(t) = 0.1 + 0.5 exp(-t / 3) sampled each second that
    is ceil(3 ln 10) = 7 s; a series that never falls reads its first sample."""
    class Rec:
        def __init__(self, rows):
            self.rows = rows

        def at(self, t):
            return min(self.rows, key=lambda r: abs(r["t"] - t))

    falling = Rec([{"t": float(t), "nn_cv": 0.1 + 0.5 * np.exp(-t / 3.0)} for t in range(16)])
    assert time_to_even(falling, 15.0) == 7.0
    flat = Rec([{"t": float(t), "nn_cv": 0.2} for t in range(16)])
    assert time_to_even(flat, 15.0) == 0.0
