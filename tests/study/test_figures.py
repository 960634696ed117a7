"""The figures command in its quick size: images are written, the report
puts each beside the thesis' caption, and the measured figures carry
scorecard rows whose verdict follows from their checks. The images of the
figures are guarded by the scene goldens (tests/study/test_render.py)."""
import csv
import json

from surfpart_study.repro import verdicts
from surfpart_study.repro.figures import repro_figures


def test_figures_quick(tmp_path, ctx):
    figs = repro_figures(tmp_path, quick=True, only={"fig22", "fig36_37"})
    numbers = {f.number for f in figs}
    assert numbers == {"22", "36", "37"}
    report = (tmp_path / "report.md").read_text()
    for f in figs:
        assert f"## Figure {f.number}" in report and f.caption in report
        for name, _ in f.images:
            assert (tmp_path / name).stat().st_size > 1000
    rows = json.loads((tmp_path / "scorecard_rows.json").read_text())
    assert [r["result"] for r in rows] == ["Figure 22", "Figure 36", "Figure 37"]
    for r in rows:
        assert set(r) == set(verdicts.ROW_KEYS) and r["verdict"] in verdicts.VERDICTS
        # the dynamic figures run both variants; Figure 22's components of F = T have none
        assert set(r["ours"]) >= ({"corrected"} if r["result"] == "Figure 22" else {"corrected", "thesis"})
    # the time series: one CSV row per sample of every run (4 runs x 2 variants)
    with open(tmp_path / "fig36_37_series.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert {"run", "t", "restless", "uncovered", "nn_cv", "density_cv"} <= set(table[0])
    assert len({r["run"] for r in table}) == 8


def test_judge_rule():
    """The verdict follows the checks: by the margin, in sign only, or not."""
    assert verdicts.judge([("a", 3.0, 1.0, 2.0)])[0] == "reproduced"
    assert verdicts.judge([("a", 1.5, 1.0, 2.0)])[0] == "reproduced in direction only"
    assert verdicts.judge([("a", 3.0, 1.0, 2.0), ("b", 0.5, 1.0, 1.0)])[0] == "not reproduced"
    assert verdicts.judge([("a", float("nan"), 1.0, 1.0)])[0] == "not reproduced"
    r = verdicts.row("Figure 0", "3.7", "x", False, "m", {"corrected": "", "thesis": ""},
                     {"corrected": [("a", 0.5, 1.0, 1.0)], "thesis": [("a", 1.5, 1.0, 2.0)]}, cause="why")
    assert r["verdict"] == "reproduced in direction only" and r["cause"].startswith("why")
