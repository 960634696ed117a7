"""Long runs at a reduced size (harness/surfpart_study/longrun.py QUICK: bullet and drop 500
surface steps at 1024 particles, the default scene 600 steps at 512; about
25 s on llvmpipe): the invariants hold at every check and stay flat.

The full size (bullet and drop 10^4 steps, default 10^5) is
`.venv/bin/python -m surfpart_study.longrun --full --out out/longrun`; its numbers
are in docs/HARD_CASES.md."""
import csv

import numpy as np
import pytest

from surfpart_study import longrun
from surfpart_study.longrun import QUICK, SERIES_COLUMNS, check_invariants, long_run

# Bounds for the frames after the settle steps, from the measured runs with
# a margin: the bullet's checks fall on its dispersion events (every 20
# steps), which put particles just inside the surface (F > T) on purpose;
# the drop's atoms fall and splash at up to 25 units/s.
BOUNDS = {  # name: (residual p99 of the last quarter, residual mean of the last quarter, lost)
    "bullet": (0.5, 0.1, 0.01),
    "drop": (1.0, 0.3, 0.01),
    "thesis-default": (1e-3, 1e-3, 0.0),
}


@pytest.fixture(scope="module")
def runs(ctx):
    out = {}
    for r in QUICK:
        res = long_run(r["scene"], r["steps"], r["particle_count"], r["every"], ctx=ctx)
        out[res["scene"]] = res
    return out


NAMES = sorted(BOUNDS)


def _frames(res, col):
    s = res["series"]
    return np.asarray([v for v, ph in zip(s[col], s["phase"]) if ph == "frames"], np.float64)


def _last_quarter(a):
    return a[3 * len(a) // 4:] if len(a) >= 4 else a


@pytest.mark.parametrize("name", NAMES)
def test_every_check_keeps_the_invariants(runs, name):
    """Finite state (all 16 channels), position.w = status + 4 stuck, and
    |v| <= max|v_atom| + R + max_step / dt at every check."""
    res = runs[name]
    assert not res["aborted"]
    assert res["violations"] == []
    assert res["steps_run"] >= QUICK[[r["scene"] for r in QUICK].index(res["path"])]["steps"]
    s = res["series"]
    assert all(n == 0 for n in s["nonfinite"])
    assert all(v <= b * (1 + 1e-5) for v, b in zip(s["max_speed"], s["speed_bound"]))


@pytest.mark.parametrize("name", NAMES)
def test_invariants_stay_flat(runs, name):
    """After the settle steps: the residual of the last quarter of the frames
    within its bound and no larger than 1.5 times the second quarter's
    (no drift), the lost fraction within its bound."""
    res = runs[name]
    p99_max, mean_max, lost_max = BOUNDS[name]
    p99, mean, lost = (_frames(res, c) for c in ("residual_p99", "residual_mean", "lost_frac"))
    assert len(p99) >= 8
    q4p, q4m = _last_quarter(p99), _last_quarter(mean)
    assert q4p.max() <= p99_max, q4p
    assert q4m.max() <= mean_max, q4m
    assert lost.max() <= lost_max
    q2 = p99[len(p99) // 4:len(p99) // 2]
    assert q4p.mean() <= 1.5 * max(q2.mean(), 1e-5), (q2, q4p)


def test_default_scene_is_still(runs):
    """Static atoms, constraint only: once settled nothing changes but float
    noise - the evenness (cv of sigma) is constant to 1e-3 and the residual
    p99 stays below 1e-4."""
    res = runs["thesis-default"]
    cv = _frames(res, "cv")
    assert np.ptp(cv) <= 1e-3 * cv.mean()
    assert _frames(res, "residual_p99").max() < 1e-4


def test_outputs(ctx, tmp_path):
    """series.csv (one row per check, the SERIES_COLUMNS), plot.png,
    report.md and summary.json are written."""
    res = long_run("scenes/default.toml", 40, 256, 10, out=tmp_path, ctx=ctx)
    with open(tmp_path / "series.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == SERIES_COLUMNS
    assert len(rows) - 1 == len(res["series"]["step"]) >= 4
    assert (tmp_path / "plot.png").stat().st_size > 1000
    assert "thesis-default" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "summary.json").exists()


class _Fake:
    """The part of a Surface check_invariants reads, with a made-up state."""
    count = 4
    handle = None

    def params(self):
        from surfpart.surface import surface_defaults
        return surface_defaults()


def _state(edits=None):
    st = {k: np.zeros((4, 4), np.float32) for k in longrun.STATE_FIELDS}
    st["position"][:, :3] = [[2.4, 0, 0], [0, 2.4, 0], [0, 0, 2.4], [9, 0, 0]]
    st["position"][3, 3] = 1.0          # lost
    for (field, i, c), v in (edits or {}).items():
        st[field][i, c] = v
    return st


def test_check_invariants_reports_each_violation():
    """The checker itself: a clean state passes; NaN, Inf, a bad w, a speed
    beyond the bound and |P_rep| beyond the limit are each reported."""
    atoms = np.zeros((1, 3), np.float32)
    vel = np.float32([[1.0, 0, 0]])
    ok = check_invariants(_Fake(), atoms, vel, state=_state(), repulsion_limit=0.5)
    assert ok["ok"], ok["violations"]
    assert ok["status_counts"] == [3, 1, 0, 0] and ok["lost_frac"] == 0.25
    assert ok["speed_bound"] == pytest.approx(1.0 + 0.5 + 0.5 / 0.05)
    cases = {
        ("velocity", 0, 3): np.nan,       # F
        ("normal", 1, 3): np.inf,         # |F^x|
        ("repulsion", 2, 3): -np.inf,     # sigma
        ("position", 0, 3): 2.5,          # not status + 4 stuck
        ("velocity", 1, 0): 12.0,         # > 11.5
        ("repulsion", 2, 1): 0.75,        # > R = 0.5
    }
    for key, value in cases.items():
        inv = check_invariants(_Fake(), atoms, vel, state=_state({key: value}), repulsion_limit=0.5)
        assert not inv["ok"] and inv["violations"], key
    lost = check_invariants(_Fake(), atoms, vel, state=_state(), lost_max=0.1)
    assert not lost["ok"] and "lost fraction" in lost["violations"][0]
