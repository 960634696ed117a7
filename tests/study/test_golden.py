"""surfpart_study.golden.store: the golden store, registry, pytest helper and CLI, in a tmp
folder. No GL: the 'context' is a stand-in object."""
import io
import json
import math

import numpy as np
import pytest

from surfpart_study import compare as C
from surfpart_study.golden import cli as golden_cli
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
