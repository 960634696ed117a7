"""Smoke tests of the benchmark reports (harness/surfpart_study/bench/constraint.py,
pipeline.py, effects.py, tables.py, accuracy.py): each quick run writes
its CSVs, report.md and plots, well formed, finite, naming the renderer,
and the counts and measures in them hold what the method says (passes that
ran, recall growing with the image, repulsion evening the density). No test
asserts a timing or the report's own wording."""
import csv
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import backend_name
import subproc
from surfpart import errors
from surfpart.io import write_points
from surfpart_study.bench import (accuracy, constraint, effects, pipeline, splashsurf, splashsurf_frames, tables,
                                  tangential)

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _check(ctx, out, csvs, pngs):
    """The files are there and well formed, every number in them is finite
    (no NaN leaks into a report), and the report names the renderer that
    made the numbers (read here from a context of our own)."""
    for name in csvs:
        rows = _rows(out / name)
        assert rows, f"{name}: no rows"
        assert all(len(r) == len(rows[0]) for r in rows)
        for r in rows:
            for k, v in r.items():
                try:
                    x = float(v)
                except (TypeError, ValueError):
                    continue
                assert math.isfinite(x) or k.endswith("_printed"), (name, k, v)
    for name in pngs:
        assert (out / name).read_bytes()[:8] == PNG, name
    text = (out / "report.md").read_text()
    assert ctx.renderer in text
    return text


def _num(v):
    x = float(v)
    assert math.isfinite(x)
    return x


def _run(mod, out):
    try:
        assert mod.run(out=out, backend=backend_name(), quick=True) == 0
    except Exception as exc:  # a missing backend skips, as the GL tests do
        if isinstance(exc, errors.BackendUnavailableError):
            pytest.skip(f"backend {backend_name()} unavailable: {exc}")
        raise


def test_constraint_report(ctx, tmp_path):
    _run(constraint, tmp_path)
    _check(ctx, tmp_path, ["constraint.csv"], ["constraint.png"])
    rows = {r["key"]: r for r in _rows(tmp_path / "constraint.csv")}
    assert {"constraint", "render", "both", "render_tiny", "render_one"} <= set(rows)


def test_pipeline_report(ctx, tmp_path):
    """Per particle count: the distribution rows ran the search passes, a
    larger position image stores more particles and finds more pairs (fewer
    pixel collisions, 3.6.4), and repulsion leaves the density far more even
    than the constraint alone (Eq 45's cv, float64 reference)."""
    _run(pipeline, tmp_path)
    _check(ctx, tmp_path, ["pipeline.csv"], ["pipeline.png"])
    rows = _rows(tmp_path / "pipeline.csv")
    base = {r["particles"]: r for r in rows if not r["sizes"]}       # the constraint alone
    by_n = {}
    for r in rows:
        if r["sizes"] == "thesis":
            by_n.setdefault(r["particles"], {})[r["resolution"]] = r
    assert by_n and set(by_n) == set(base)
    for n, rs in by_n.items():
        assert set(rs) == {"256", "512"}, n
        assert "repulsion" not in base[n]["passes_per_frame"]
        for res in ("256", "512"):
            assert "positions" in rs[res]["passes_per_frame"] and "repulsion" in rs[res]["passes_per_frame"]
            assert 0.0 <= _num(rs[res]["recall"]) <= 1.0
            assert _num(rs[res]["density_cv"]) < 0.5 * _num(base[n]["density_cv"])
        assert _num(rs["512"]["stored_fraction"]) > _num(rs["256"]["stored_fraction"])
        assert _num(rs["512"]["recall"]) > _num(rs["256"]["recall"])
    dist = [r for r in rows if r["sizes"]]
    assert {r["sizes"] for r in dist} == {"thesis", "auto", "lod_1", "lod_2", "lod_3"}
    # auto sizes follow the count: 4x the particles, half the spacing, the sprite radius halved
    auto = {int(r["particles"]): _num(r["sprite_radius"]) for r in dist if r["sizes"] == "auto"}
    assert auto[4096] == pytest.approx(2 * auto[16384], rel=1e-6)
    lod = {r["sizes"]: r for r in dist if r["sizes"].startswith("lod_")}
    assert [int(lod[f"lod_{i}"]["particles"]) for i in (1, 2, 3)] == [4096, 1024, 1024]
    # the scatter pass and its variants side by side, profiled per pass
    search = {r["config"]: r for r in _rows(tmp_path / "search.csv")}
    assert set(search) == {c[0] for c in pipeline.SEARCH_CONFIGS}
    assert {r["particles"] for r in search.values()} == {"4096"}
    for r in search.values():
        assert _num(r["pass1_ms"]) > 0 and _num(r["pass2_ms"]) > 0 and _num(r["pass2_fragments"]) > 4096
        assert (_num(r["integrate_ms"]) == 0.0) == (r["search"] == "gather")
    # the gather pass reaches the particles hidden in pass 1, the scatter pass only the stored ones
    sc, ga = search["scatter K1"], search["gather K1"]
    assert _num(ga["receiving_fraction"]) > _num(sc["receiving_fraction"])
    assert _num(sc["receiving_fraction"]) <= _num(sc["stored_fraction"]) + 1e-9
    # peeled layers and the larger image store more particles than the faithful image
    for k in ("scatter K2", "scatter K1 x1.41"):
        assert _num(search[k]["stored_fraction"]) > _num(sc["stored_fraction"]), k
    assert _num(search["scatter K1 x1.41"]["resolution"]) > _num(sc["resolution"])


def test_tangential_report(ctx, tmp_path):
    """bench tangential --quick (N-REF-6 with auto sizes): both settings at
    1024 particles with and without dispersion, stepped in turn."""
    _run(tangential, tmp_path)
    _check(ctx, tmp_path, ["tangential.csv", "series.csv"], [])
    rows = _rows(tmp_path / "tangential.csv")
    assert {(r["dispersion"], r["setting"]) for r in rows} == \
        {(d, s) for d in ("False", "True") for s in ("tangential", "raw")}
    for r in rows:
        assert 0.0 < _num(r["residual_mean"]) < 1.0 and 0.0 < _num(r["nn_cv"]) < 2.0
        assert 0.0 <= _num(r["coverage"]) <= 1.0


def test_distribution_report(ctx, tmp_path):
    """bench distribution --quick: the thesis and auto sizes (with and
    without dispersion) and the constraint alone at 1024 and 4096 particles,
    evenness and coverage series written; auto sizes follow the count."""
    from surfpart_study.bench import distribution
    _run(distribution, tmp_path)
    _check(ctx, tmp_path, ["distribution.csv", "series.csv", "sweep.csv"], ["distribution.png"])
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


def test_effects_report(ctx, tmp_path):
    """The effects switch on one at a time: each row adds its passes and GPU
    objects, and only moving atoms upload the hash every frame (counts, not
    timings)."""
    _run(effects, tmp_path)
    _check(ctx, tmp_path, ["effects.csv"], ["effects.png"])
    rows = _rows(tmp_path / "effects.csv")
    assert [r["variant"] for r in rows] == [v for v, _ in effects.VARIANTS]
    assert "repulsion" not in rows[0]["passes_per_frame"] and rows[0]["objects"] == "-"
    assert "repulsion" in rows[1]["passes_per_frame"] and rows[1]["objects"] == "neighbours"
    assert "dispersion_program" in rows[2]["objects"] and "dispersion_program" not in rows[1]["objects"]
    assert _num(rows[2]["bytes_uploaded_per_frame"]) == 0.0
    assert _num(rows[3]["bytes_uploaded_per_frame"]) > 0.0 and "hash_upload" in rows[3]["passes_per_frame"]


@pytest.mark.slow
def test_tables_report(ctx, tmp_path):
    _run(tables, tmp_path)
    text = _check(ctx, tmp_path, ["table1.csv", "table2.csv", "table3.csv", "table4.csv", "frames.csv",
                                  "controls.csv"],
                  ["figure23.png", "figure24.png", "figure25.png", "parts.png"])
    assert "filled by bench tables) |" not in text     # every fps column measured
    for name, n in (("table1", 10), ("table2", 6), ("table3", 6), ("table4", 1)):
        rows = _rows(tmp_path / f"{name}.csv")
        assert len(rows) == n
        assert all(r["avg_fps_ours"] != "" for r in rows)
        assert "unique_grid_cells_ours" in rows[0]   # repro's structural columns stay
    ctl = _rows(tmp_path / "controls.csv")
    removed = [r for r in ctl if r["control"] == "atom lookups removed"]
    assert [float(r["cell_size"]) for r in removed] == [6.0, 0.75]
    assert all(float(r["lost_after_step"]) == 1.0 for r in removed)   # no atom was read


@pytest.mark.slow
def test_accuracy_report(ctx, tmp_path):
    _run(accuracy, tmp_path)
    _check(ctx, tmp_path, ["accuracy.csv", "marching_cubes.csv", "hash_function.csv",
                           "accumulation_plane.csv", "accumulation_timing.csv", "pareto_front.csv"],
           [f"accuracy_{k}.png" for k in ("particle_count", "position_image", "hash",
                                           "re-seeding", "state_format", "collision_filter",
                                           "hash_function", "approximation_3_8",
                                           "steps_per_frame", "time_step", "accumulation",
                                           "variant", "summary")])
    rows = _rows(tmp_path / "accuracy.csv")
    knobs = {r["knob"] for r in rows}
    assert knobs == {"particle count", "position image", "hash", "re-seeding", "state format",
                     "collision filter", "hash function", "approximation (3.8)",
                     "steps per frame", "time step", "accumulation", "variant"}
    assert {r["label"] for r in rows if r["knob"] == "variant"} == {"corrected", "thesis"}
    assert {r["label"] for r in rows if r["knob"] == "accumulation"} == {"fp16", "fp32"}
    plane = {r["accumulate"]: r for r in _rows(tmp_path / "accumulation_plane.csv")}
    # fp16 accumulation: within its derived bound, and visibly coarser than fp32
    assert _num(plane["fp16"]["within_derived_bound"]) == 1.0
    assert _num(plane["fp16"]["sigma_rel_err_max"]) > 10 * _num(plane["fp32"]["sigma_rel_err_max"])
    front = _rows(tmp_path / "pareto_front.csv")
    assert {r["measure"] for r in front} == {"residual_mean", "residual_p99", "density_cv", "uncovered"}
    for r in rows:
        assert _num(r["residual_mean"]) >= 0 and 0 <= _num(r["coverage"]) <= 1
    assert {r["label"] for r in rows if r["knob"] == "approximation (3.8)"} == {"exact", "ama",
                                                                                   "ama_lens"}
    # the AMA is the approximation: its residual is far above the exact method's (3.8.4)
    approx = {r["label"]: r for r in rows if r["knob"] == "approximation (3.8)"}
    assert _num(approx["ama"]["residual_mean"]) > 10 * _num(approx["exact"]["residual_mean"])
    hf = _rows(tmp_path / "hash_function.csv")
    assert [r["float_contract"] for r in hf] == ["inside", "inside", "beyond"]   # --quick: 0, 0, 1e6
    for r in hf:
        assert int(r["uint32_nonempty_buckets"]) > 0
    # far beyond the float contract the float hash collapses into few buckets (DEVIATIONS N-HASH-UINT)
    assert int(hf[2]["float_nonempty_buckets"]) < int(hf[2]["uint32_nonempty_buckets"])
    mc = _rows(tmp_path / "marching_cubes.csv")
    assert all(_num(r["vertex_residual_mean"]) > 0 for r in mc)


def test_pareto_front_is_the_brute_force_front():
    """bench/pareto.pareto_front keeps exactly the points no other point
    dominates (at least as fast and as accurate, better in one), compared
    with an O(n^2) brute force on random and tied points."""
    import numpy as np
    from surfpart_study.bench import pareto
    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 60):
        pts = np.round(rng.uniform(0, 5, (n, 2)), 1)      # ties on both axes
        want = set()
        for i, p in enumerate(pts):
            dominated = any(np.all(q <= p) and np.any(q < p) for q in pts)
            first_copy = not any(np.all(pts[j] == p) for j in range(i))
            if not dominated and first_copy:
                want.add(i)
        got = pareto.pareto_front(pts)
        assert set(got) == want, (pts, got, want)
        assert list(pts[got, 0]) == sorted(pts[got, 0])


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
    assert {r["key"] for r in _rows(tmp_path / "constraint.csv")} >= {"constraint", "render", "both"}


def test_splashsurf_report(ctx, tmp_path, monkeypatch):
    """bench splashsurf --quick: both tools on every frame of the small dam
    break (cached under a temporary root), agreement on every second frame,
    the images side by side."""
    monkeypatch.setattr(splashsurf.paths, "ROOT", tmp_path / "repo")
    _run(splashsurf, tmp_path)
    _check(ctx, tmp_path, ["frames.csv", "steps.csv"], ["frame_0000.png", "frame_0007.png"])
    rows = _rows(tmp_path / "frames.csv")
    assert [int(r["frame"]) for r in rows] == list(range(8))
    assert (tmp_path / "repo" / "out" / "cache").is_dir()
    for r in rows:
        assert int(r["splashsurf_0.5_triangles"]) > 0
        if r["dist_median_r"]:
            # the particles lie on splashsurf's surface to within a particle radius
            assert 0 <= _num(r["dist_median_r"]) < 1.0 and 0 < _num(r["area_within_r"]) <= 1.0
            # the outer surface is the mesh less its voids: its covered fraction is the rest's
            v = _num(r["void_fraction"])
            assert 0 <= v < 1 and _num(r["area_within_r_outer"]) * (1 - v) <= _num(r["area_within_r"]) + 1e-9
        assert _num(r["residual"]) < 0.05


def test_splashsurf_frames_rows(ctx, tmp_path):
    """bench splashsurf --frames: one row per SPH file with the first and
    played frame beside splashsurf and the agreement (a 6^3 block: the
    particles within a particle radius of splashsurf's surface over most of
    its area)."""
    r = 0.05
    g = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    write_points(tmp_path / "block.vtk", ((g - 2.5) * 2 * r).astype(np.float32))
    rows = splashsurf_frames.frame_rows(ctx, [str(tmp_path / "block.vtk")], r, splashsurf.splashsurf_mesh,
                                        (0.5,), repeats=1)
    (row,) = rows
    assert row["file"] == "block.vtk" and row["atoms"] == 216 and row["particles"] >= 256
    assert row["first_ratio"] == pytest.approx(row["first_ms"] / row["splashsurf_0.5_ms"])
    assert row["dist_median_r"] < 0.5 and row["dist_p95_r"] < 1.5 and row["area_within_r"] > 0.9
    lines = splashsurf_frames.report_lines(rows, (0.5,), (3.0, 1.0, 0.5, 1.5, 0.95))
    assert lines[0].startswith("| file |") and "block.vtk" in lines[2]
