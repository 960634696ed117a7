"""harness/surfpart_study/repro/tables.py: Tables 1-4 of the thesis (3.7.2) beside ours."""
import csv
import json
import re

import numpy as np
import pytest
from scipy.stats import spearmanr

from surfpart_study import thesis
from surfpart_study.repro import collisions, run_all, tables_fps
from surfpart_study.repro import scorecard as sc
from surfpart_study.repro import scorecard_rows as sr
from surfpart_study.repro import tables as repro
from surfpart_study.repro.figure import Figure

TABLES = ("table1", "table2", "table3", "table4")


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    a = tmp_path_factory.mktemp("repro_a")
    b = tmp_path_factory.mktemp("repro_b")
    return (a, repro.repro_tables(a, seed=0)), (b, repro.repro_tables(b, seed=0))


def test_files_well_formed(runs):
    """table1.csv .. table4.csv have one row per thesis row (3.7.2, Tables
    1-4), the configuration (method, hash size, cell size, radius 3, 100
    atoms), thesis / ours / difference columns, blank fps of ours; Table 2's
    added elements equal atoms * (2r/s + 1)^3 as printed; report.md holds the
    distance at rest beside 4.8 and an explanation line for each flagged
    difference."""
    (out, res), _ = runs
    for name in TABLES:
        rows = _read(out / f"{name}.csv")
        method = thesis.TABLES[name][1]
        _, ref_rows = thesis.table(name)
        assert len(rows) == len(ref_rows)
        for r, t in zip(rows, ref_rows):
            assert r["method"] == method
            assert int(r["hash_size"]) == int(t["hash_size"])
            assert float(r["radius"]) == 3.0 and int(r["atoms"]) == 100
            assert r["avg_fps_ours"] == ""
            assert float(r["avg_fps_thesis"]) == pytest.approx(t["avg_fps"])
            for m, _ in repro.METRICS:
                assert r[f"{m}_ours"] != ""
            u_t, u_o = float(r["unique_grid_cells_thesis"]), float(r["unique_grid_cells_ours"])
            assert float(r["unique_grid_cells_diff_pct"]) == pytest.approx(
                100 * (u_o - u_t) / u_t, abs=1e-3)
        if name == "table2":
            for r in rows:
                assert int(r["added_elements_ours"]) == int(float(r["added_elements_thesis"]))
    report = (out / "report.md").read_text()
    assert "4.8" in report and "nearest-neighbour" in report
    n_flag = sum(1 for rows in res["tables"].values() for r in rows
                 for c in ("unique_grid_cells", "collision_pct")
                 if r[f"{c}_thesis"] is not None and
                 (r[f"{c}_diff_pct"] is None or abs(r[f"{c}_diff_pct"]) > repro.FLAG_PCT))
    section = report.split("## Differences above 10 percent")[1].split("\n## ")[0]
    assert sum(1 for l in section.splitlines() if l.startswith("- ")) == n_flag
    for line in section.splitlines():
        if line.startswith("- "):
            # each line states what our atoms cover and whether the thesis'
            # value lies within the spread of our blobs
            assert "our" in line and ("lies within" in line or "lies outside" in line or
                                      "lies below" in line or "lies above" in line), line
    d = res["distances"]
    # N-ATOMS-1: 4.8 read as the mean over pairs closer than h at the default mass
    assert d["thesis"] == 4.8 and d["within_h"] == pytest.approx(4.8, rel=0.05)
    assert d["nearest_neighbour"] < 2.0


def test_mass_readings_in_report(runs):
    """The report compares the two readings of 3.7.1's 4.8 (mass 8.3: the
    nearest-neighbour mean; mass 1.75, the default: the mean over pairs
    closer than h, and the thesis' cell counts) and records that the
    ERRATA's "about 5.6 whatever the mass" does not hold for our atoms."""
    (out, res), _ = runs
    report = (out / "report.md").read_text()
    by_mass = {r["mass"]: r for r in res["mass_readings"]}
    assert by_mass[8.3]["nn"] == pytest.approx(4.8, rel=0.05)
    assert by_mass[8.3]["unique_a15"] > 3 * 1807
    assert by_mass[1.75]["within_h"] == pytest.approx(4.8, rel=0.05)
    assert 1704 * 0.9 <= by_mass[1.75]["unique_a15"] <= 1807 * 1.1
    assert "| 8.3 | nearest neighbour (former default) |" in report
    assert "| 1.75 | pairs < 7 (default) |" in report
    assert "5.6 whatever" in report and "contradicts" in report
    mid = [r["within_h"] for r in res["mass_readings"] if 1.25 <= r["mass"] <= 2.5]
    assert max(mid) < 5.3  # far from the ERRATA's 5.6


def test_collision_model():
    """Eq 53 is linear: the shortest colliding offset satisfies d . p = 0
    mod h, and a ball narrower than it has no collision (ball model of the
    report), while a ball wider than a short offset has many."""
    for h in (689, 2029, 4049, 6067):
        length, d = repro.shortest_collision_offset(h)
        assert (d[0] * 11113 + d[1] * 12979 + d[2] * 13513) % h == 0
        assert length == pytest.approx((d[0] ** 2 + d[1] ** 2 + d[2] ** 2) ** 0.5)
    assert repro.ball_collision_pct(18, 2029) == (0.0, 0.0, 0.0)      # 3.3 cells < 9.2
    assert repro.ball_collision_pct(1770, 689)[1] > 80.0              # 15 cells >> 3.2
    assert repro.shortest_collision_offset(16061) is None


def test_deterministic(runs):
    """The same seed gives byte-identical files (no timings are written)."""
    (a, _), (b, _) = runs
    for f in [f"{n}.csv" for n in TABLES] + ["report.md"]:
        assert (a / f).read_bytes() == (b / f).read_bytes()


def test_table3_printed_reduction_is_flagged_beside_its_own_columns(runs):
    """Table 3's printed added-element reduction against the
    thesis' own columns, 1 - added (Table 3) / added (Table 2) at one cell,
    recomputed here from data/thesis independently of the report: table3.csv
    carries the recomputed value, and the rows where it differs from the
    printed one by a point or more (cells 6 and 3: 17 % against 12, 24 %
    against 22) are the ones the report flags."""
    (out, res), _ = runs
    t2 = {r["cell_size"]: r["added_elements"] for r in thesis.table("table2")[1]}
    rows = _read(out / "table3.csv")
    bad = []
    for r, t in zip(rows, thesis.table("table3")[1]):
        want = 100.0 * (1.0 - t["added_elements"] / t2[t["cell_size"]])
        assert float(r["added_reduction_pct_thesis_recomputed"]) == pytest.approx(want, abs=1e-3)
        if abs(want - t["added_elements_reduction_pct"]) >= 1.0:
            bad.append(t["cell_size"])
    assert bad == [6, 3]
    text = (out / "report.md").read_text()
    for cell in bad:
        assert f"% at cell {cell:g} (printed" in text
    # the calibrated columns and those that test Eq 53 are marked in every table
    assert text.count("| *what it tests* |") == 4
    assert all(repro.ROLES[c] for c in ("unique_grid_cells", "nonempty_buckets", "collision_pct"))


# ---------------------------------------------------------------- the scorecard (repro all)

def _claims_csv():
    return {r["key"]: r for r in thesis._read(thesis.DATA / "claims.csv")[1]}


def test_claims_carried_with_citation():
    """data/thesis/claims.csv cites the thesis like the other data files,
    and holds one text per key."""
    comments, rows = thesis._read(thesis.DATA / "claims.csv")
    assert comments[0].startswith("Source: K. van Kooten")
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) and all(r["text"].strip() for r in rows)


def test_verdict_rules():
    """The scorecard's rules on made-up numbers (each side of every bound)."""
    assert sc.verdict_ratio(0.18, 0.177) == "reproduced"
    assert sc.verdict_ratio(0.5, 0.177) == "reproduced in direction only"   # slower, but not a sixth
    assert sc.verdict_ratio(1.3, 0.177) == "not reproduced"
    assert sc.verdict_ratio(5.8, 4.8, pivot=None) == "not reproduced"
    assert sc.verdict_ratio(None, 1.0) == "not measured"
    assert sc.verdict_values([100, 210, 290], [100, 200, 300]) == "reproduced"
    assert sc.verdict_values([10, 50, 90], [100, 200, 300]) == "reproduced in direction only"
    assert sc.verdict_values([90, 50, 10], [100, 200, 300]) == "not reproduced"
    assert sc.verdict_values([0.6, 0.0], [0.0, 0.4], percent=True) == "reproduced"
    assert sc.verdict_shape(0.9, 0.1) == "reproduced"
    assert sc.verdict_shape(0.9, 0.3) == "reproduced in direction only"
    assert sc.verdict_shape(-0.2, 0.1) == "not reproduced"
    cells = [6, 3, 2, 1.5, 1, 0.75]
    assert sc.verdict_optimum(2, 1.5, cells, 10, 40) == "reproduced"
    assert sc.verdict_optimum(6, 1.5, cells, 10, 40) == "reproduced in direction only"
    assert sc.verdict_optimum(6, 1.5, cells, 40, 40) == "not reproduced"


def test_uniform_hash_model_against_monte_carlo():
    """collisions.uniform_nonempty (occupancy mean and standard deviation)
    against throwing the cells into buckets at random."""
    rng = np.random.default_rng(3)
    for n, h in ((1770, 689), (18, 2029), (815, 4049)):
        ne = [len(np.unique(rng.integers(0, h, n))) for _ in range(4000)]
        mean, sd = collisions.uniform_nonempty(n, h)
        assert mean == pytest.approx(np.mean(ne), rel=2e-3, abs=0.02)
        assert sd == pytest.approx(np.std(ne), rel=0.06, abs=0.01)


def test_median_atoms_read_against_brute_force():
    """tables_fps.median_atoms_read (3.7.2's 12 read / 5 influencing)
    against a brute force over every atom's box of cells and Eq 53 in
    Python integers."""
    rng = np.random.default_rng(5)
    atoms = rng.normal(scale=4.0, size=(30, 3))
    parts = rng.normal(scale=5.0, size=(200, 3))
    cell, r, h = 1.5, 3.0, 97
    box = lambda a: {(i, j, k) for i in range(int(np.floor((a[0] - r) / cell)), int(np.floor((a[0] + r) / cell)) + 1)
                     for j in range(int(np.floor((a[1] - r) / cell)), int(np.floor((a[1] + r) / cell)) + 1)
                     for k in range(int(np.floor((a[2] - r) / cell)), int(np.floor((a[2] + r) / cell)) + 1)}
    boxes = [box(a) for a in atoms]
    allcells = set().union(*boxes)
    hsh = lambda c: (c[0] * 11113 + c[1] * 12979 + c[2] * 13513) % h
    own, bucket, infl = [], [], []
    for p in parts:
        c = tuple(int(v) for v in np.floor(p / cell))
        own.append(sum(c in b for b in boxes))
        same = [d for d in allcells if hsh(d) == hsh(c)]
        bucket.append(sum(d in b for d in same for b in boxes))
        infl.append(int((np.linalg.norm(atoms - p, axis=1) < r).sum()))
    got = tables_fps.median_atoms_read(parts, atoms, cell=cell, radius=r, hash_size=h)
    assert got["read_corrected"] == np.median(own)
    assert got["read_thesis"] == np.median(bucket)
    assert got["influencing"] == np.median(infl)
    assert got["read_thesis"] >= got["read_corrected"]


def test_figure_rows_defensive():
    """A figure with rows passes them through (an unknown verdict becomes
    'not measured'); a figure without rows, or one not run, gets one row
    'not measured'; "about ten seconds" gets a row where no figure covers it."""
    f22 = Figure("22", "x")
    f22.rows = [{"result": "Figure 22", "section": "3.7.1", "claim": "c", "quoted": False, "measure": "m",
                 "ours": {"corrected": "1"}, "verdict": "reproduced", "cause": ""},
                {"result": "Figure 22b", "section": "3.7.1", "claim": "c", "quoted": False, "measure": "m",
                 "ours": {}, "verdict": "fine", "cause": None}]
    rows = sr.figure_rows([f22, Figure("26", "y")])
    by = {}
    for r in rows:
        by.setdefault(r["result"], []).append(r)
    assert by["Figure 22"][0]["verdict"] == "reproduced"
    assert by["Figure 22b"][0]["verdict"] == "not measured"
    assert by["Figure 26"][0]["verdict"] == "not measured" and "no measure" in by["Figure 26"][0]["measure"]
    assert by["Figure 27"][0]["verdict"] == "not measured"
    assert sum("ten seconds" in r["result"] for r in rows) == 1
    assert len(sr.figure_rows([], ran=())) == len(sr.FIGURES) + 1


def test_figure_rows_quote_only_carried_claims():
    """A figure row that puts a claim in quotation marks keeps them only when
    the claim is one of the thesis' sentences carried in claims.csv; an
    invented quotation is printed as a paraphrase."""
    carried = sc.claims()["gaps_remain"]["text"]
    f = Figure("28", "x")
    f.rows = [{"result": "Figure 28", "section": "3.7.3", "claim": carried, "quoted": True, "measure": "m",
               "ours": {}, "verdict": "reproduced", "cause": ""},
              {"result": "Figure 28b", "section": "3.7.3", "claim": "words the thesis never printed",
               "quoted": True, "measure": "m", "ours": {}, "verdict": "reproduced", "cause": ""}]
    by = {r["result"]: r for r in sr.figure_rows([f])}
    assert by["Figure 28"]["quoted"] and not by["Figure 28b"]["quoted"]


@pytest.fixture(scope="module")
def scorecard(tmp_path_factory):
    """`repro all --quick` without the figures (those have their own test):
    the fps measure, the tables and the scorecard."""
    out = tmp_path_factory.mktemp("repro_all")
    rows = run_all.repro_all(out, quick=True, figures=())
    return out, rows


def test_scorecard_quotes_only_carried_claims(scorecard):
    """Every claim the scorecard puts in quotation marks is one of the
    thesis' sentences carried in data/thesis/claims.csv (the scorecard
    cannot invent a quotation); every row has the row keys and a verdict of
    the four."""
    out, rows = scorecard
    texts = {r["text"] for r in _claims_csv().values()}
    for r in rows:
        assert set(r) == {"result", "section", "claim", "quoted", "measure", "ours", "verdict", "cause"}
        assert r["verdict"] in sc.VERDICTS
        if r["quoted"]:
            assert r["claim"] in texts, r["claim"]
    # the rows written to scorecard.json are the rows returned
    assert json.loads((out / "scorecard.json").read_text())["rows"] == rows


def test_scorecard_covers_every_table_column(scorecard):
    """One row per printed column of Tables 1-4 (the data files' columns
    but the configuration and the fraction as printed), the fps column of
    Tables 1-3 by shape, and the stated numbers of 3.7.1-3.7.2."""
    out, rows = scorecard
    results = [r["result"] for r in rows]
    skip = {"hash_size", "cell_size", "collision_printed", "avg_fps"}
    for name, (fname, _) in thesis.TABLES.items():
        cols = [c for c in thesis.table(name)[1][0] if c not in skip]
        n = sum(1 for x in results if x.startswith(f"Table {name[-1]}: ") and "FPS" not in x)
        assert n == len(cols), (name, cols)
    for name in ("Table 1", "Table 2", "Table 3"):
        assert f"{name}: Avg. FPS (Figure {22 + int(name[-1])})" in results
    keys = _claims_csv()
    for key in ("mean_distance", "hash_above_2029", "hash_32003", "control_93_55", "control_11_13",
                "method_b_sixth", "culling_gain", "shift_1_5", "shift_1", "median_12_5", "ten_seconds"):
        assert any(r["quoted"] and r["claim"] == keys[key]["text"] for r in rows), key


def test_fps_columns_filled_and_normalised(scorecard):
    """repro tables with the fps measure fills every fps row of Tables 1-4;
    each row over its table's best row, for the thesis recomputed here from
    data/thesis; the rank correlation from the CSV's columns with scipy."""
    out, _ = scorecard
    for name in TABLES:
        rows = _read(out / "tables" / f"{name}.csv")
        ref = [r["avg_fps"] for r in thesis.table(name)[1]]
        ours = [float(r["avg_fps_ours"]) for r in rows]
        assert all(v > 0 for v in ours)
        for r, t in zip(rows, ref):
            assert float(r["avg_fps_norm_thesis"]) == pytest.approx(t / max(ref))
            assert float(r["avg_fps_norm_ours"]) == pytest.approx(float(r["avg_fps_ours"]) / max(ours))
        if len(rows) >= 3:
            rho = spearmanr(ours, ref).statistic
            assert np.isfinite(rho) and -1 <= rho <= 1


def test_collision_rows_are_the_flagged_unexplained(scorecard):
    """The collision section has a row for each printed percentage that
    differs from ours by more than 10 % and lies outside both Eq 53 models,
    each 'not reproduced' with a cause; Table 4's 2 collisions among 18
    cells of 6 cannot come from the linear Eq 53 on a compact blob (its
    shortest colliding offset is longer than such a blob)."""
    out, rows = scorecard
    coll = [r for r in rows if r["section"].endswith("Eq 53 does not reproduce")]
    assert len(coll) == 8
    assert all(r["verdict"] == "not reproduced" and r["cause"] for r in coll)
    assert collisions.shortest_offset(2029) > 2 * (3 * 18 / (4 * 3.141592653589793)) ** (1 / 3)
    t4 = next(r for r in coll if r["result"].startswith("Table 4"))
    assert "not reproducible" in t4["cause"]


def test_tables_report_quotes_are_carried(runs):
    """Every text the tables report puts in quotation marks is the thesis'
    words carried in data/thesis/claims.csv (a part of one), except the
    one it attributes to the ERRATA."""
    (out, _), _ = runs
    texts = [r["text"] for r in _claims_csv().values()]
    report = (out / "report.md").read_text()
    quotes = re.findall(r'"([^"\n]+)"', report)
    assert quotes
    for q in quotes:
        if "ERRATA" in report[max(0, report.find(f"\"{q}\"") - 100):report.find(f"\"{q}\"")]:
            continue
        assert any(q in t for t in texts), q
