"""harness/surfpart_study/repro/tables.py: Tables 1-4 of the thesis (3.7.2) beside ours."""
import csv

import pytest

from surfpart_study import thesis
from surfpart_study.repro import tables as repro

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
