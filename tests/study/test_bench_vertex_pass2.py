"""Smoke tests of `bench vertex_order` and `bench compute_pass2`
(harness/surfpart_study/bench/vertex_order.py, compute_pass2.py): each quick
run writes its CSV and report.md, well formed, finite, naming the renderer,
with a row per order (per pass-2 way) at every count and size; the compute
scatter's sums agree with the fp32 scatter pass's and the fixed point's
overflow bound holds. No timing is asserted."""
import csv
import math

import pytest

from conftest import backend_name
from surfpart import errors
from surfpart_study.bench import compute_pass2, vertex_order


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _run(mod, out, ctx):
    try:
        assert mod.run(out=out, backend=backend_name(), quick=True, repeats=1, log=lambda *a, **k: None) == 0
    except errors.BackendUnavailableError as exc:
        pytest.skip(f"backend {backend_name()} unavailable: {exc}")
    rows = _rows(out / f"{mod.__name__.rsplit('.', 1)[-1]}.csv")
    assert rows and all(len(r) == len(rows[0]) for r in rows)
    for r in rows:
        for k, v in r.items():
            try:
                assert math.isfinite(float(v)), (k, v)
            except ValueError:
                pass
    assert ctx.renderer in (out / "report.md").read_text()
    return rows


def test_vertex_order_report(ctx, tmp_path):
    rows = _run(vertex_order, tmp_path, ctx)
    got = {(r["particles"], r["sizes"], r["order"]) for r in rows}
    assert got == {(str(n), s, o) for n in vertex_order.counts_for(True) for s in ("auto", "default")
                   for o in vertex_order.ORDERS}
    assert all(r["pass1_x_seeded"] == "1.0" for r in rows if r["order"] == "seeded")


def test_compute_pass2_report(ctx, tmp_path):
    if not ctx.info()["compute"]:
        pytest.skip("the context has no GL 4.3 compute")
    rows = _run(compute_pass2, tmp_path, ctx)
    ways = {r["pass2"] for r in rows}
    assert {"scatter fp16 (faithful)", "scatter fp32", "gather", "compute, fixed point"} <= ways
    for r in rows:
        if r["pass2"].startswith("compute"):
            assert float(r["force_max_rel_vs_fp32"]) < 1e-4 and float(r["density_max_rel_vs_fp32"]) < 1e-4
            assert 0 < int(r["most_contributions"]) < int(r["max_contributors"])
