"""Smoke tests of the lookup and scaling benchmarks (harness/surfpart_study/bench/lookups.py,
scaling.py): the quick runs write well-formed files and say which renderer
made them. No test asserts a timing; the lookup shader's read-back check
against NumPy is a correctness check and is asserted."""
import csv
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import backend_name
import subproc
from surfpart_study.bench import lookups, scaling

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _is_png(path):
    return path.read_bytes()[:8] == PNG


# ------------------------------------------------------------------ pure parts

@pytest.mark.parametrize("order", lookups.ORDERS)
@pytest.mark.parametrize("n_bits", [4, 8, 13, 20])
def test_permutation_is_a_bijection(order, n_bits):
    params = lookups.permutation_params(n_bits, order)
    k = np.arange(1 << n_bits)
    a = lookups.perm(k, n_bits, params)
    assert np.array_equal(np.sort(a), k.astype(np.uint64))
    if order == "hash":
        assert np.array_equal(a, k.astype(np.uint64))


@pytest.mark.parametrize("order", lookups.ORDERS)
def test_chain_texels_point_to_the_sequence_F_ahead(order):
    count, frags = 1 << 12, 256
    tex, params = lookups.chain_texels(count, frags, order)
    n = 12
    k = np.arange(count)
    a = lookups.perm(k, n, params).astype(np.int64)
    nxt = lookups.perm((k + frags) % count, n, params).astype(np.int64)
    dec = tex[a, 0] + 2048.0 * tex[a, 1] + 2048.0 ** 2 * tex[a, 2]
    assert np.array_equal(dec.astype(np.int64), nxt)
    # every channel an integer below 2048 (or the small payload): exact in half floats
    assert np.all(tex[:, :3] == np.float16(tex[:, :3]).astype(np.float32))
    assert np.all(tex[:, 3] == np.float16(tex[:, 3]).astype(np.float32))


def test_cache_sizes_parse():
    c = lookups.cache_sizes()
    for lvl, typ, b, _ in c:
        assert lvl >= 1 and b > 0 and isinstance(typ, str)


def test_lattice_blob_count_spacing_and_density():
    s = scaling.rest_spacing()
    for n in (100, 1000):
        x = scaling.lattice_blob(n, s).astype(np.float64)
        assert x.shape == (n, 3)
        d = np.sqrt(((x[:200, None] - x[None]) ** 2).sum(-1))
        d[d == 0] = np.inf
        assert np.isclose(d.min(), s, rtol=1e-5)
    # constant density: the ball's volume grows with n
    r1 = np.linalg.norm(scaling.lattice_blob(1000, s), axis=1).max()
    r2 = np.linalg.norm(scaling.lattice_blob(8000, s), axis=1).max()
    assert 1.7 < r2 / r1 < 2.3


def test_growth_exponent_recovers_a_power_law():
    xs = [2 ** k for k in range(10, 21)]
    ys = [5.0 + 1e-3 * x ** 1.0 for x in xs]      # fixed overhead below, linear above
    k, used, x0 = scaling.growth_exponent(xs, ys)
    assert used == 6 and x0 == 2 ** 15
    assert 0.9 < k <= 1.0
    k2, _, _ = scaling.growth_exponent(xs, [3.0 * x ** 0.5 for x in xs])
    assert math.isclose(k2, 0.5, rel_tol=1e-9)


# ------------------------------------------------------------------ quick runs

def test_lookups_quick_run(ctx, tmp_path):
    rc = lookups.run(tmp_path, backend=backend_name(), quick=True)
    assert rc == 0
    for name in ("lookups.csv", "lookups_per_n.csv", "checks.csv", "constraint.csv", "report.md",
                 "ns_per_lookup_vs_footprint.png", "time_vs_lookups.png", "constraint_vs_floor.png"):
        assert (tmp_path / name).is_file(), name
    for name in ("ns_per_lookup_vs_footprint.png", "time_vs_lookups.png", "constraint_vs_floor.png"):
        assert _is_png(tmp_path / name)
    rows = _rows(tmp_path / "lookups.csv")
    variants = {(r["format"], r["addressing"], r["dependent"], r["order"]) for r in rows}
    assert len(variants) == 16
    assert len(rows) == 16 * len(lookups.FOOTPRINTS_QUICK)
    for r in rows:
        assert math.isfinite(float(r["ns_per_lookup"]))
        assert int(r["footprint_bytes"]) == int(r["texels"]) * lookups.TEXEL_BYTES[r["format"]]
    per_n = _rows(tmp_path / "lookups_per_n.csv")
    assert {int(r["lookups"]) for r in per_n} == set(lookups.LOOKUPS_QUICK)
    assert all(r["method"] == "glFinish + perf_counter" for r in per_n)
    checks = _rows(tmp_path / "checks.csv")
    assert checks and all(r["ok"] == "True" for r in checks), checks
    cons = _rows(tmp_path / "constraint.csv")
    assert len(cons) == 2 and all(float(r["median_ms"]) > 0 for r in cons)
    rep = (tmp_path / "report.md").read_text()
    assert ctx.renderer in rep
    assert "glFinish + perf_counter" in rep
    assert "Machine:" in rep and "L" in rep
    assert "real / floor" in rep and ("met" in rep)
    assert "CPU count" in rep and "equal" in rep    # the pass read what the CPU counted


def test_scaling_quick_run_via_cli(ctx, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subproc.run([sys.executable, "-m", "surfpart", "bench", "scaling", "--out", str(tmp_path), "--quick",
                     "--backend", backend_name()], cwd=ROOT, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    for name in ("scaling.csv", "exponents.csv", "report.md", "scaling.png", "scaling_cpu.png"):
        assert (tmp_path / name).is_file(), name
    assert _is_png(tmp_path / "scaling.png") and _is_png(tmp_path / "scaling_cpu.png")
    rows = _rows(tmp_path / "scaling.csv")
    parts = {int(r["particles"]) for r in rows if r["sweep"] == "particles"}
    atoms = {int(r["atoms"]) for r in rows if r["sweep"] == "atoms"}
    assert parts == set(scaling.PARTICLES_QUICK) and atoms == set(scaling.ATOMS_QUICK)
    stages = {r["stage"] for r in rows}
    assert {"sph_step", "hash_build", "hash_upload", "constraint", "render"} <= stages
    assert all(int(r["n"]) >= 1 for r in rows)
    fits = _rows(tmp_path / "exponents.csv")
    assert {(f["sweep"], f["stage"]) for f in fits} >= {("particles", "constraint"), ("atoms", "hash_build")}
    for f in fits:
        assert math.isfinite(float(f["exponent"])) and math.isfinite(float(f["exponent_cpu"]))
    rep = (tmp_path / "report.md").read_text()
    assert ctx.renderer in rep
