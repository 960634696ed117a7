"""The measures behind the still figures (repro.static_measures) against
analytic values, and their scorecard rules on known numbers."""
import numpy as np

from surfpart_study import reference as ref
from surfpart_study.repro import static_measures as sm


def test_residual_of_points_on_a_lone_atoms_surface_is_zero():
    """For one atom and poly6 with c = 1 / W(0, h), F(r) = (1 - r^2 / h^2)^3,
    so F = T at r = h sqrt(1 - T^(1/3)); points there have residual 0 and one
    atom within h; a point beyond h (F = 0, lost) is dropped."""
    h, T = 3.0, 0.05
    params = ref.SurfaceParams(h=h, c=ref.default_c(h), T=T, kernel="poly6")
    r = h * np.sqrt(1.0 - T ** (1.0 / 3.0))
    d = np.random.default_rng(0).normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = np.vstack([r * d, [[2 * h, 0.0, 0.0]]])
    res, near = sm.residuals(pts, np.zeros((1, 3)), params)
    assert len(res) == 50 and np.all(near == 1)
    assert np.max(res) < 1e-9


def test_figure_rows_follow_their_numbers():
    assert sm.fig22_row({0.7: (60, 1e-5), 1.5: (20, 1e-5), 3.0: (3, 1e-3)})["verdict"] == "reproduced"
    assert sm.fig22_row({0.7: (3, 1e-5), 1.5: (3, 1e-5), 3.0: (3, 1e-3)})["verdict"] == "not reproduced"
    r29, r30 = sm.fig29_30_rows({"random": 0.5, "corrected": 0.1, "thesis": 0.4},
                                {"corrected": (0.0, 0.01), "thesis": (0.0, 0.2)})
    assert r29["verdict"] == "reproduced" and "thesis: reproduced in direction only" in r29["ours"]["verdicts"]
    assert r30["verdict"] == "reproduced" and "thesis: not reproduced" in r30["ours"]["verdicts"]
    near = np.r_[np.full(50, 10), np.full(50, 2)]
    works_dense = (np.r_[np.full(50, 0.1), np.full(50, 1.0)], near)
    exact = (np.full(100, 1e-3), near)
    assert sm.fig44_45_row(works_dense, exact)["verdict"] == "reproduced"
    fails_dense = (np.r_[np.full(50, 1.0), np.full(50, 0.1)], near)
    assert sm.fig44_45_row(fails_dense, exact)["verdict"] == "not reproduced"
