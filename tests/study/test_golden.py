"""surfpart_study.golden.store: the golden store, registry, pytest helper and CLI, in a tmp
folder. No GL: the 'context' is a stand-in object."""
import io
import json
import math

import numpy as np
import pytest

from surfpart_study import compare as C
from surfpart_study.golden import cli as golden_cli
from surfpart_study.golden import mutants as M
from surfpart_study.golden import pipeline_cases as P
from surfpart_study.golden import store as G

INFO = {"gl_renderer": "llvmpipe (LLVM 19.1.7, 256 bits)", "gl_version": "3.3 (Core Profile) Mesa 25.0.7",
        "backend": 2, "platform": "osmesa"}
OTHER = {"renderer": "NVIDIA H100/PCIe/SSE2", "gl_version": "3.3.0 NVIDIA 570", "backend": "egl"}


@pytest.fixture
def store(tmp_path, monkeypatch):
    gdir, odir = tmp_path / "golden", tmp_path / "test-output" / "golden"
    monkeypatch.setattr(G, "GOLDEN_DIR", gdir)
    monkeypatch.setattr(G, "OUT_DIR", odir)
    monkeypatch.setattr(G, "_REGISTRY", {})
    return gdir, odir


def _image(h=24, w=32, seed=3):
    rng = np.random.default_rng(seed)
    img = rng.integers(20, 230, size=(h, w, 4), dtype=np.uint8)
    img[..., 3] = 255
    return img


def _perturb(img, pts, by=3):
    out = img.copy()
    for x, y in pts:
        out[y, x, 0] += by
    return out


class FakeRequest:
    class _Config:
        def __init__(self, update):
            self.update = update

        def getoption(self, name, default=None):
            assert name == "--update-goldens"
            if self.update is None:  # option not registered: pytest returns default
                return default
            return self.update

    class _Node:
        nodeid = "tests/lib/test_scene.py::test_default[egl]"

    def __init__(self, update):
        self.config = self._Config(update)
        self.node = self._Node()


# ----------------------------------------------------------------- check

def test_missing_golden_raises_with_update_command(store):
    gdir, odir = store
    with pytest.raises(G.GoldenMissing) as ei:
        G.check("scene-a", _image(), INFO)
    msg = str(ei.value)
    assert isinstance(ei.value, AssertionError)
    assert ".venv/bin/surfpart golden update scene-a" in msg
    assert "never created" in msg
    assert not (gdir / "scene-a.png").exists() and not (gdir / "scene-a.json").exists()
    assert str(odir / "scene-a-actual.png") in msg
    assert (odir / "scene-a-actual.png").is_file()


def test_missing_metadata_is_missing(store):
    gdir, _ = store
    C.write_png(gdir / "lonely.png", _image())
    with pytest.raises(G.GoldenMissing, match="metadata"):
        G.check("lonely", _image(), INFO)


def test_update_then_check_passes(store):
    gdir, _ = store
    img = _image()
    ch = G.update("scene-a", img, INFO, {"max_diff": 2, "max_pixels": 4}, "made by test", note="n")
    assert ch.status == "new"
    meta = json.loads((gdir / "scene-a.json").read_text())
    assert meta["name"] == "scene-a"
    assert meta["renderer"] == INFO["gl_renderer"]
    assert meta["backend"] == "osmesa" and meta["platform"] == "osmesa"
    assert meta["gl_version"] == INFO["gl_version"]
    assert meta["tolerance"] == {"max_diff": 2, "max_pixels": 4}
    assert meta["size"] == [32, 24] and meta["command"] == "made by test" and meta["note"] == "n"
    assert len(meta["created"]) == 10 and meta["created"][4] == "-"
    assert np.array_equal(C.read_png(gdir / "scene-a.png"), img)

    r = G.check("scene-a", img, INFO)
    assert r and r.passed and r.psnr == math.inf and r.renderer_mismatch is None
    assert "renderer differs" not in r.message
    r = G.check("scene-a", _perturb(img, [(1, 1), (2, 2)], by=2), INFO)
    assert r and r.max_diff == 2 and r.diff_pixels == 2


def test_renderer_mismatch_is_mentioned(store):
    img = _image()
    G.update("scene-a", img, INFO, (0, 0), "cmd")
    r = G.check("scene-a", img, OTHER)
    assert r.passed
    assert "renderer differs" in r.message
    assert INFO["gl_renderer"] in r.message and OTHER["renderer"] in r.message
    assert r.renderer_mismatch
    r = G.check("scene-a", _perturb(img, [(0, 0)]), OTHER)
    assert not r and "renderer differs" in r.message


def test_failure_writes_images_and_prints_paths(store):
    gdir, odir = store
    exp = _image()
    G.update("scene-b", exp, INFO, {"max_diff": 3, "max_pixels": 5}, "cmd")
    pts = [(i * 3, i * 2) for i in range(10)]
    act = _perturb(exp, pts)
    r = G.check("scene-b", act, INFO)
    assert not r and r.diff_pixels == 10
    for key in ("actual", "expected", "diff", "side_by_side"):
        p = r.files[key]
        assert p.is_file() and p.parent == odir
        assert str(p) in r.message
    assert "max_diff=3 max_pixels=5 from scene-b.json" in r.message
    assert ".venv/bin/surfpart golden update scene-b" in r.message
    diff = C.read_png(r.files["diff"])
    red = (diff[..., 0] == 255) & (diff[..., 1] == 0) & (diff[..., 2] == 0)
    assert set(zip(*np.nonzero(red))) == {(y, x) for x, y in pts}
    assert np.array_equal(C.read_png(r.files["expected"]), exp)
    assert r.message in r.files["message"].read_text()
    # a later pass clears the stale failure images
    assert G.check("scene-b", exp, INFO)
    assert not r.files["diff"].exists()

    custom = odir.parent / "elsewhere"
    r = G.check("scene-b", act, INFO, out_dir=custom)
    assert r.files["diff"].parent == custom and str(custom) in r.message


def test_tolerance_comes_from_the_json(store):
    gdir, _ = store
    exp = _image()
    G.update("scene-c", exp, INFO, {"max_diff": 0, "max_pixels": 0}, "cmd")
    act = _perturb(exp, [(4, 4), (5, 5)], by=3)
    # the caller's default_tolerance does not override the stored one
    assert not G.check("scene-c", act, INFO, default_tolerance={"max_diff": 255, "max_pixels": 999})
    js = gdir / "scene-c.json"
    meta = json.loads(js.read_text())
    meta["tolerance"] = {"max_diff": 3, "max_pixels": 2}
    js.write_text(json.dumps(meta))
    r = G.check("scene-c", act, INFO)
    assert r and r.tolerance == {"max_diff": 3, "max_pixels": 2}
    meta["tolerance"] = {"max_diff": 3, "max_pixels": 1}
    js.write_text(json.dumps(meta))
    assert not G.check("scene-c", act, INFO)
    # no tolerance stored at all: default_tolerance, else exact
    del meta["tolerance"]
    js.write_text(json.dumps(meta))
    assert not G.check("scene-c", act, INFO)
    assert G.check("scene-c", act, INFO, default_tolerance=(3, 2))


def test_size_mismatch_golden_fails_cleanly(store):
    G.update("scene-d", _image(), INFO, (255, 10 ** 6), "cmd")
    r = G.check("scene-d", _image(h=20), INFO)
    assert not r and "size mismatch" in r.message and r.files["diff"].is_file()


def test_update_reports_change(store):
    img = _image()
    G.update("e", img, INFO, (1, 1), "cmd")
    ch = G.update("e", img, INFO, (1, 1), "cmd")
    assert ch.status == "unchanged"
    ch = G.update("e", img, OTHER, (1, 1), "cmd")
    assert ch.status == "metadata" and "renderer" in ch.describe()
    ch = G.update("e", _perturb(img, [(0, 0), (1, 0)], by=5), OTHER, (1, 1), "cmd")
    assert ch.status == "changed" and ch.max_diff == 5 and ch.diff_pixels == 2
    assert 0 < ch.psnr < math.inf and "max_diff 5, 2 pixels differ, PSNR" in ch.describe()
    ch = G.update("e", _image(h=10), OTHER, (1, 1), "cmd")
    assert ch.status == "changed" and ch.size_change == "32x24 -> 32x10"


def test_bad_names_and_tolerances(store):
    with pytest.raises(ValueError):
        G.update("../evil", _image(), INFO, (0, 0), "cmd")
    with pytest.raises(ValueError):
        G.update("ok", _image(), INFO, {"max_diff": 300, "max_pixels": 0}, "cmd")
    with pytest.raises(ValueError):
        G.update("ok", _image(), INFO, {"max_diff": 1}, "cmd")
    with pytest.raises(TypeError):
        G.update("ok", _image().astype(np.float32), INFO, (0, 0), "cmd")


# -------------------------------------------------------------- registry

class FakeCtx:
    def __init__(self, info=INFO, seed=3):
        self._info = info
        self.seed = seed
        self.closed = False

    def info(self):
        return self._info

    def close(self):
        self.closed = True


def _register_two():
    @G.register("reg-a", tolerance={"max_diff": 1, "max_pixels": 3}, description="a")
    def a(ctx):
        return _image(seed=ctx.seed)

    @G.register("reg-b", description="b")
    def b(ctx):
        return _image(h=8, w=8, seed=ctx.seed)

    return a, b


def test_register_and_update_all(store):
    gdir, _ = store
    _register_two()
    assert set(G.producers()) == {"reg-a", "reg-b"}
    changes = G.update_all(FakeCtx())
    assert [c.name for c in changes] == ["reg-a", "reg-b"]
    assert all(c.status == "new" for c in changes)
    meta = json.loads((gdir / "reg-a.json").read_text())
    assert meta["tolerance"] == {"max_diff": 1, "max_pixels": 3}
    assert meta["command"] == ".venv/bin/surfpart golden update reg-a"
    assert meta["renderer"] == INFO["gl_renderer"]
    assert json.loads((gdir / "reg-b.json").read_text())["tolerance"] == {"max_diff": 0, "max_pixels": 0}

    changes = G.update_all(FakeCtx(seed=4), ["reg-a"], renderer_info=OTHER)
    assert len(changes) == 1 and changes[0].status == "changed"
    assert changes[0].max_diff > 0 and changes[0].psnr < math.inf
    text = G.format_changes(changes)
    assert "reg-a: changed" in text and "PSNR" in text and OTHER["renderer"] in text
    with pytest.raises(KeyError, match="reg-zzz"):
        G.update_all(FakeCtx(), ["reg-zzz"])


def test_duplicate_registration_rejected(store):
    _register_two()
    with pytest.raises(ValueError, match="already registered"):
        @G.register("reg-a")
        def other(ctx):
            return _image()


def test_producer_failure_is_reported_and_others_still_run(store):

    @G.register("ok-one", tolerance=(0, 0))
    def ok(ctx):
        return _image()

    @G.register("broken")
    def broken(ctx):
        raise RuntimeError("shader exploded")

    with pytest.raises(G.GoldenUpdateError, match="shader exploded") as ei:
        G.update_all(FakeCtx())
    assert [c.name for c in ei.value.changes] == ["ok-one"]
    assert "broken" in ei.value.errors


# ------------------------------------------------------------ assert_golden

def test_assert_golden_check_and_update_modes(store):
    gdir, _ = store
    img = _image()
    with pytest.raises(G.GoldenMissing) as ei:
        G.assert_golden("t-a", img, INFO, FakeRequest(update=False))
    assert ("-m pytest 'tests/lib/test_scene.py::test_default[egl]' --update-goldens"
            in str(ei.value))
    assert "--update-goldens" in str(ei.value)
    with pytest.raises(G.GoldenMissing):   # option not registered at all
        G.assert_golden("t-a", img, INFO, FakeRequest(update=None))
    with pytest.raises(G.GoldenMissing):   # no request
        G.assert_golden("t-a", img, INFO)

    ch = G.assert_golden("t-a", img, INFO, FakeRequest(update=True), default_tolerance=(2, 2))
    assert ch.status == "new"
    meta = json.loads((gdir / "t-a.json").read_text())
    assert meta["tolerance"] == {"max_diff": 2, "max_pixels": 2}
    assert "--update-goldens" in meta["command"] and "test_default" in meta["command"]
    assert G.assert_golden("t-a", img, INFO, FakeRequest(update=False))

    bad = _perturb(img, [(0, 0)] , by=9)
    with pytest.raises(G.GoldenMismatch) as ei:
        G.assert_golden("t-a", bad, INFO, FakeRequest(update=False))
    assert isinstance(ei.value, AssertionError) and "diff:" in str(ei.value)
    assert ei.value.result.files["diff"].is_file()
    # update mode keeps the stored tolerance when no producer is registered
    G.assert_golden("t-a", bad, INFO, FakeRequest(update=True))
    assert json.loads((gdir / "t-a.json").read_text())["tolerance"] == {"max_diff": 2, "max_pixels": 2}
    # ... and uses the registered one when there is a producer

    @G.register("t-a", tolerance=(4, 8))
    def t_a(ctx):
        return img

    G.assert_golden("t-a", img, INFO, FakeRequest(update=True))
    assert json.loads((gdir / "t-a.json").read_text())["tolerance"] == {"max_diff": 4, "max_pixels": 8}


# ------------------------------------------------------------------- CLI

def _run(argv, **kw):
    out, err = io.StringIO(), io.StringIO()
    rc = golden_cli.main(argv, stdout=out, stderr=err, **kw)
    return rc, out.getvalue(), err.getvalue()


def test_cli_list_update_check(store):
    gdir, odir = store
    _register_two()
    ctxs = []

    def make(seed=3):
        c = FakeCtx(seed=seed)
        ctxs.append(c)
        return c

    rc, out, err = _run(["list"])
    assert rc == 0 and "reg-a" in out and "no golden yet" in out
    rc, out, err = _run(["update"], make_context=make)
    assert rc == 0, err
    assert "reg-a: new golden" in out and "reg-b: new golden" in out
    assert ctxs[-1].closed
    rc, out, err = _run(["list"])
    assert rc == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("reg-a"))
    assert "32x24" in line and "max_diff=1" in line and "max_pixels=3" in line
    assert INFO["gl_renderer"] in line and "osmesa" in line

    rc, out, err = _run(["check"], make_context=make)
    assert rc == 0 and "PASS reg-a" in out and "2 passed, 0 failed" in out
    rc, out, err = _run(["check", "reg-a"], make_context=lambda: make(seed=9))
    assert rc == 1 and "FAIL" in out and str(odir / "reg-a-diff.png") in out
    rc, out, err = _run(["update", "reg-a"], make_context=lambda: make(seed=9))
    assert rc == 0 and "reg-a: changed" in out and "PSNR" in out
    rc, out, err = _run(["update", "nope"], make_context=make)
    assert rc == 2 and "nope" in err

    def no_gl():
        raise RuntimeError("no display")

    rc, out, err = _run(["update"], make_context=no_gl)
    assert rc == 2 and "no display" in err
    rc, out, err = _run(["list", "--bogus"])
    assert rc == 2


# ------------------------------------------------ render and pipeline kinds

def test_compare_over_counts_pixels_over_the_threshold():
    exp = _image()
    act = _perturb(exp, [(1, 1), (2, 2)], by=2)          # rounding: under the threshold
    act = _perturb(act, [(3, 3), (4, 4), (5, 5)], by=40)  # three flipped pixels
    r = C.compare_over(act, exp, 2, 3)
    assert r.passed and r.diff_pixels == 3 and r.max_diff == 40
    r = C.compare_over(act, exp, 2, 2)
    assert not r.passed and r.first_bad == (3, 3) and "SSIM" in r.message
    assert C.compare_over(act, exp, 1, 4).diff_pixels == 5
    # levels: both must hold
    assert C.compare_over(act, exp, [(1, 5), (30, 3)]).passed
    r = C.compare_over(act, exp, [(1, 5), (30, 2)])
    assert not r.passed and r.diff_pixels == 5 and "3 over 30 > 2" in r.message
    assert C.ssim(exp, exp) == pytest.approx(1.0) and C.ssim(act, exp) < 1.0
    with pytest.raises(ValueError):
        C.compare_over(act, exp, 300, 0)


def test_over_tolerance_is_stored_and_applied(store):
    gdir, _ = store
    exp = _image()
    tol = {"metric": "over", "threshold": 2, "max_pixels": 1}
    G.update("r-a", exp, INFO, tol, "cmd", kind="render")
    meta = json.loads((gdir / "r-a.json").read_text())
    assert meta["tolerance"] == {"metric": "over", "levels": [{"threshold": 2, "max_pixels": 1}]}
    assert meta["kind"] == "render"
    assert meta["known_renderers"] == [G.renderer_label(INFO)]
    assert G.check("r-a", _perturb(exp, [(0, 0), (1, 1)], by=2), INFO)      # rounding only
    assert G.check("r-a", _perturb(exp, [(0, 0)], by=9), INFO)              # one pixel over
    r = G.check("r-a", _perturb(exp, [(0, 0), (1, 1)], by=9), INFO)
    assert not r and "over threshold=2 max_pixels=1" in r.message
    with pytest.raises(ValueError):
        G.normalize_tolerance({"metric": "over", "threshold": 2})
    with pytest.raises(ValueError):
        G.normalize_tolerance({"metric": "over", "levels": []})


def test_record_pass_adds_a_renderer_once(store):
    gdir, _ = store
    G.update("k-a", _image(), INFO, (0, 0), "cmd")
    assert G.record_pass("k-a", OTHER)
    assert not G.record_pass("k-a", OTHER)
    known = json.loads((gdir / "k-a.json").read_text())["known_renderers"]
    assert known == [G.renderer_label(INFO), G.renderer_label(OTHER)]
    # new pixels: only the renderer that made them is known
    G.update("k-a", _perturb(_image(), [(0, 0)]), INFO, (0, 0), "cmd")
    assert json.loads((gdir / "k-a.json").read_text())["known_renderers"] == [G.renderer_label(INFO)]


def test_cli_check_writes_the_report_page(store):
    gdir, odir = store
    _register_two()
    assert _run(["update"], make_context=FakeCtx)[0] == 0
    rc, out, err = _run(["check"], make_context=lambda: FakeCtx(seed=9))
    assert rc == 1
    page = odir / "report.html"
    assert str(page) in out and page.is_file()
    text = page.read_text()
    for name in ("reg-a", "reg-b"):
        assert f"id={name}>" in text
        for key in ("expected", "actual", "diff"):
            assert f"{name}-{key}.png" in text and (odir / f"{name}-{key}.png").is_file()
    assert "max_diff=1 max_pixels=3" in text
    assert json.loads((odir / "results.json").read_text()) == {
        "reg-a": {"kind": "image", "passed": False}, "reg-b": {"kind": "image", "passed": False}}
    rc, out, err = _run(["check", "--record"], make_context=FakeCtx)
    assert rc == 0 and "2 passed, 0 failed" in out and "id=reg-a>" not in page.read_text()
    assert G.renderer_label(INFO) in json.loads((gdir / "reg-a.json").read_text())["known_renderers"]


def test_pipeline_bounds():
    bounds = {"residual_p99_max": 1e-3, "cv_margin": 0.01}
    ok = P.evaluate({"residual_p99": 5e-4, "cv": 0.305}, {"cv": 0.3}, bounds)
    assert all(c[3] for c in ok) and len(ok) == 2
    bad = P.evaluate({"residual_p99": 2e-3, "cv": 0.32}, {"cv": 0.3}, bounds)
    assert not any(c[3] for c in bad)
    # a missing metric is NaN and fails
    assert not P.evaluate({}, {"cv": 0.3}, {"cv_margin": 1.0})[0][3]


def test_mutants_file_is_well_formed():
    ms = M.load_mutants()
    assert len(ms) >= 12
    for m in ms:
        assert m["find"] != m["replace"] and m["breaks"] and m["path"] in ("render", "simulation")
        assert m["file"].startswith(("glsl/", "csrc/"))
