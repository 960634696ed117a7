"""The figures command in its quick size: images are
written and the report puts each beside the thesis' caption. The images of
the figures are guarded by the scene goldens (tests/study/test_render.py)."""
from surfpart_study.repro.figures import repro_figures


def test_figures_quick(tmp_path, ctx):
    figs = repro_figures(tmp_path, quick=True, only={"fig22", "fig36"})
    numbers = {f.number for f in figs}
    assert numbers == {"22", "36"}
    report = (tmp_path / "report.md").read_text()
    for f in figs:
        assert f"## Figure {f.number}" in report and f.caption in report
        for name, _ in f.images:
            assert (tmp_path / name).stat().st_size > 1000
