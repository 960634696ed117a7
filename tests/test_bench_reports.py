"""Smoke tests of the benchmark reports (surfpart_study/bench/constraint.py,
pipeline.py, effects.py, tables.py, accuracy.py): each quick run writes
its CSVs, report.md and plots, well-formed, naming the renderer. No test
asserts a timing."""
import csv
import math
import os
import sys
from pathlib import Path

import pytest

from conftest import backend_name
import subproc
from surfpart_study.bench import accuracy, constraint, effects, pipeline, tables

ROOT = Path(__file__).resolve().parent.parent
PNG = b"\x89PNG\r\n\x1a\n"


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _check(out, csvs, pngs, must=()):
    for name in csvs:
        rows = _rows(out / name)
        assert rows, f"{name}: no rows"
        assert all(len(r) == len(rows[0]) for r in rows)
    for name in pngs:
        assert (out / name).read_bytes()[:8] == PNG, name
    text = (out / "report.md").read_text()
    assert "Renderer:" in text and "Timing method:" in text and "Machine:" in text
    for m in must:
        assert m in text, m
    return text


def _num(v):
    x = float(v)
    assert math.isfinite(x)
    return x


def _run(mod, out):
    try:
        assert mod.run(out=out, backend=backend_name(), quick=True) == 0
    except Exception as exc:  # a missing backend skips, as the GL tests do
        from surfpart import errors
        if isinstance(exc, errors.BackendUnavailableError):
            pytest.skip(f"backend {backend_name()} unavailable: {exc}")
        raise


def test_constraint_report(tmp_path):
    _run(constraint, tmp_path)
    text = _check(tmp_path, ["constraint.csv"], ["constraint.png"], ["46.38", "fixed per frame"])
    rows = {r["key"]: r for r in _rows(tmp_path / "constraint.csv")}
    assert {"constraint", "render", "both", "render_tiny", "render_one"} <= set(rows)
    assert all(_num(r["median_ms"]) > 0 for r in rows.values())
    assert "llvmpipe" in text or "Renderer: " in text


def test_pipeline_report(tmp_path):
    _run(pipeline, tmp_path)
    _check(tmp_path, ["pipeline.csv"], ["pipeline.png"], ["24 fps"])
    rows = _rows(tmp_path / "pipeline.csv")
    dist = [r for r in rows if r["sizes"]]
    assert {r["resolution"] for r in dist if r["sizes"] == "thesis"} == {"256", "512"}
    assert {r["sizes"] for r in dist} == {"thesis", "auto", "lod_1", "lod_2", "lod_3"}
    for r in dist:
        assert 0.0 <= _num(r["recall"]) <= 1.0
        assert _num(r["density_cv"]) >= 0.0
        assert _num(r["repulsion_search_ms"]) > 0.0
    # auto sizes follow the count: 4x the particles, half the spacing, the sprite radius halved
    auto = {int(r["particles"]): _num(r["sprite_radius"]) for r in dist if r["sizes"] == "auto"}
    assert auto[4096] == pytest.approx(2 * auto[16384], rel=1e-6)
    lod = {r["sizes"]: r for r in dist if r["sizes"].startswith("lod_")}
    assert [int(lod[f"lod_{i}"]["particles"]) for i in (1, 2, 3)] == [4096, 1024, 1024]


def test_distribution_report(tmp_path):
    """bench distribution --quick: the thesis and auto sizes (with and
    without dispersion) and the constraint alone at 1024 and 4096 particles, evenness and coverage
    series written; the report states the targets."""
    from surfpart_study.bench import distribution
    _run(distribution, tmp_path)
    _check(tmp_path, ["distribution.csv", "series.csv", "sweep.csv"], ["distribution.png"], ["Targets"])
    sw = _rows(tmp_path / "sweep.csv")
    assert [(float(r["hp_over_d"]), float(r["strength_number"])) for r in sw] == [(1.8, 0.0015)]
    rows = _rows(tmp_path / "distribution.csv")
    assert {(int(r["particles"]), r["config"]) for r in rows} == \
        {(n, c) for n in (1024, 4096) for c in ("constraint", "thesis", "auto", "auto+dispersion")}
    for r in rows:
        assert 0.0 < _num(r["cv_last"]) < 2.0 and 0.0 <= _num(r["coverage_last"]) <= 1.0
    auto = {int(r["particles"]): r for r in rows if r["config"] == "auto"}
    assert _num(auto[1024]["spacing_d"]) == pytest.approx(2 * _num(auto[4096]["spacing_d"]), rel=1e-6)
    series = _rows(tmp_path / "series.csv")
    assert {int(s["frame"]) for s in series} == {0, 5, 10}


def test_effects_report(tmp_path):
    _run(effects, tmp_path)
    _check(tmp_path, ["effects.csv"], ["effects.png"])
    rows = _rows(tmp_path / "effects.csv")
    assert [r["variant"] for r in rows] == [v for v, _ in effects.VARIANTS]
    # the effects switch passes on, one at a time (counts, not timings)
    assert _num(rows[0]["repulsion_search_ms"]) == 0.0
    assert _num(rows[1]["repulsion_search_ms"]) > 0.0
    assert _num(rows[2]["dispersion_ms_per_event"]) > 0.0
    assert _num(rows[2]["bytes_uploaded_per_frame"]) == 0.0
    assert _num(rows[3]["bytes_uploaded_per_frame"]) > 0.0


@pytest.mark.slow
def test_tables_report(tmp_path):
    _run(tables, tmp_path)
    text = _check(tmp_path, ["table1.csv", "table2.csv", "table3.csv", "table4.csv", "frames.csv",
                             "controls.csv"],
                  ["figure23.png", "figure24.png", "figure25.png", "parts.png"],
                  ["93.55", "11.13", "## The shape"])
    assert "filled by bench tables) |" not in text
    for name, n in (("table1", 10), ("table2", 6), ("table3", 6), ("table4", 1)):
        rows = _rows(tmp_path / f"{name}.csv")
        assert len(rows) == n
        assert all(_num(r["avg_fps_ours"]) > 0 and _num(r["avg_fps_thesis"]) > 0 for r in rows)
        assert "unique_grid_cells_ours" in rows[0]   # repro's structural columns stay
    ctl = _rows(tmp_path / "controls.csv")
    removed = [r for r in ctl if r["control"] == "atom lookups removed"]
    assert [float(r["cell_size"]) for r in removed] == [6.0, 0.75]
    assert all(float(r["lost_after_step"]) == 1.0 for r in removed)   # no atom was read


@pytest.mark.slow
def test_accuracy_report(tmp_path):
    _run(accuracy, tmp_path)
    text = _check(tmp_path, ["accuracy.csv", "marching_cubes.csv", "hash_function.csv"],
                  [f"accuracy_{k}.png" for k in ("particle_count", "position_image", "hash",
                                                  "re-seeding", "state_format", "collision_filter",
                                                  "hash_function", "approximation_issue_8",
                                                  "steps_per_frame", "time_step")],
                  ["uint32 option", "Marching cubes", "float / uint32 pairs"])
    rows = _rows(tmp_path / "accuracy.csv")
    knobs = {r["knob"] for r in rows}
    assert knobs == {"particle count", "position image", "hash", "re-seeding", "state format",
                     "collision filter", "hash function", "approximation (issue 8)",
                     "steps per frame", "time step"}
    for r in rows:
        assert _num(r["residual_mean"]) >= 0 and 0 <= _num(r["coverage"]) <= 1
        assert _num(r["frame_ms"]) > 0
    assert {r["label"] for r in rows if r["knob"] == "approximation (issue 8)"} == {"exact", "ama",
                                                                                   "ama_lens"}
    hf = _rows(tmp_path / "hash_function.csv")
    assert [r["float_contract"] for r in hf] == ["inside", "inside", "beyond"]   # --quick: 0, 0, 1e6
    for r in hf:
        assert _num(r["float_step_ms"]) > 0 and _num(r["uint32_step_ms"]) > 0
        assert int(r["uint32_nonempty_buckets"]) > 0
    mc = _rows(tmp_path / "marching_cubes.csv")
    assert all(_num(r["vertex_residual_mean"]) > 0 for r in mc)
    assert "Target (particles >= 10x" in text


def test_field_grid_matches_reference():
    """The marching-cubes peer's grid evaluation is Eq 43 of surfpart_study.reference."""
    import numpy as np
    from surfpart_study import reference as ref
    rng = np.random.default_rng(3)
    atoms = rng.uniform(-4, 4, (12, 3))
    lo, sp = np.array([-8.0, -8.0, -8.0]), 0.43
    shape = (38, 38, 38)
    F = accuracy.field_grid(atoms, lo, sp, shape)
    idx = rng.integers(0, 38, (500, 3))
    want, _ = ref.field(lo + sp * idx, atoms)
    assert np.allclose(F[tuple(idx.T)], want, rtol=0, atol=1e-12)


def test_bench_cli_constraint(tmp_path):
    env = dict(os.environ, SURFPART_BACKEND=backend_name())
    p = subproc.run([sys.executable, "-m", "surfpart", "bench", "constraint", "--out",
                     str(tmp_path), "--quick", "--repeats", "2"], cwd=ROOT, env=env, timeout=120)
    if p.returncode == 1 and "backend unavailable" in p.stderr:
        pytest.skip(p.stderr.strip())
    assert p.returncode == 0, p.stderr
    assert _rows(tmp_path / "constraint.csv")
