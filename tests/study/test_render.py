"""Rendering and simulation against the goldens (docs/GOLDENS.md): the
images and stored states are a regression guard, not a proof; correctness
is shown by the reference tests (and by the pipeline goldens' residual
against the float64 field). Three kinds:

* render goldens: a stored particle state through the render pass alone
  (one image holds on llvmpipe EGL/OSMesa and softpipe);
* pipeline goldens: the particles after N steps, in state space;
* image goldens: end to end (simulation + render), known to pass on
  llvmpipe only (the steps run on the renderer and rounding grows).

On failure the actual, expected and diff images go to test-output/golden/
with a report page (report.html) written at the end of this module. Update
goldens only with `surfpart golden update NAME` (or pytest --update-goldens),
and say why in the commit message."""
import itertools

import numpy as np
import pytest

from surfpart_study import compare
from surfpart_study.golden import cases as golden_cases
from surfpart_study.golden import pipeline_cases, render_cases, report
from surfpart_study.golden import store as golden


@pytest.fixture(scope="module", autouse=True)
def report_page():
    """The golden tests' report page (test-output/golden/report.html)."""
    del golden.SESSION_RESULTS[:]
    yield
    if golden.SESSION_RESULTS:
        report.write(golden.OUT_DIR, golden.SESSION_RESULTS, "pytest", "pytest tests/study/test_render.py")


def test_testpattern_golden(ctx, request):
    golden.assert_golden("testpattern", golden_cases.testpattern(ctx), ctx.info(), request)


@pytest.mark.parametrize("name", sorted(render_cases.RENDER_PRODUCERS) + ["render_mesh"])
def test_render_golden(ctx, request, name):
    """A stored state (or mesh) through one render path."""
    img = golden.producers()[name].fn(ctx)
    assert img.shape == (render_cases.SIZE, render_cases.SIZE, 3)
    golden.assert_golden(name, img, ctx.info(), request)


def test_render_golden_hides_lost_particles(ctx):
    """Independent of the stored image: the particles the state marks lost
    (status 1) are not drawn. Drawing the same state with those particles
    moved far off screen gives the same image."""
    surf, meta = render_cases.states.state_surface(ctx, "default")
    try:
        cam = render_cases.states.camera_of(meta)
        a = surf.render(cam, 128, 128)
        tex, _ = render_cases.states.load_state("default")
        pos = tex["position"].reshape(-1, 4)
        lost = np.mod(pos[:meta["particle_count"], 3], 4.0) == 1.0
        assert lost.sum() == meta["lost_marked"] > 0
        pos[:meta["particle_count"]][lost, :3] = 1e6
        render_cases.states.write_textures(surf, tex)
        assert np.array_equal(surf.render(cam, 128, 128), a)
    finally:
        surf.release()


@pytest.mark.parametrize("name", sorted(pipeline_cases.PIPELINE_PRODUCERS))
def test_pipeline_golden(ctx, name):
    """The particles after the golden's steps, in state space: residual
    against the float64 reference, displacement from the stored state in
    units of d, cv / coverage / lost within bounds."""
    state = pipeline_cases.PIPELINE_PRODUCERS[name](ctx)
    res = pipeline_cases.check(name, state, ctx.info())
    golden.SESSION_RESULTS.append((name, "pipeline", res, None))
    assert res.passed, res.message


def test_default_scene_golden(ctx, request):
    img = golden_cases.default_scene(ctx)
    assert img.shape == (512, 512, 3)
    # something is drawn, over the plain background
    assert np.count_nonzero(np.any(img != 255, axis=2)) > 20000
    golden.assert_golden("default_scene", img, ctx.info(), request)


def test_same_scene_same_image(ctx):
    """Determinism: seeded numbers and a fixed step give the same image
    twice on the same renderer."""
    a = golden_cases.default_scene(ctx)
    b = golden_cases.default_scene(ctx)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("stem", sorted(golden_cases.SCENE_PRODUCERS))
def test_shipped_scene_golden(ctx, request, stem):
    """One frame of each shipped scene against its golden."""
    img = golden_cases.SCENE_PRODUCERS[stem](ctx)
    golden.assert_golden(f"scene_{stem}", img, ctx.info(), request)


def _image_goldens():
    return {g["name"]: golden.load(g["name"]) for g in golden.list_goldens()
            if g.get("kind", "image") != "pipeline"}


def test_each_golden_tells_its_case_from_the_others():
    """No golden would pass for another case: every pair of same-sized
    image goldens differs by more than either one's stored tolerance (the
    three LOD levels were one image before; RGBA8 and RGBA32F give the same
    bytes, so their render goldens use two views)."""
    stored = _image_goldens()
    assert {f"scene_{s}" for s in golden_cases.SCENE_PRODUCERS} <= set(stored)
    assert set(render_cases.RENDER_PRODUCERS) | {"render_mesh"} <= set(stored)
    for (a, (ia, ma)), (b, (ib, mb)) in itertools.combinations(sorted(stored.items()), 2):
        if ia.shape != ib.shape:
            continue
        for tol in (ma["tolerance"], mb["tolerance"]):
            assert not golden.compare_with(ia, ib, golden.normalize_tolerance(tol)).passed, (a, b)


def test_each_pipeline_golden_tells_its_case_from_the_others():
    """A pipeline golden's stored state fails every other pipeline golden
    of the same particle count (displacement or statistics out of bounds)."""
    stored = {n: pipeline_cases.load(n) for n in pipeline_cases.PIPELINE_CASES}
    for a, b in itertools.permutations(sorted(stored), 2):
        (sa, ma), (sb, mb) = stored[a], stored[b]
        metrics = dict(mb["metrics"])
        if sa["position"].shape == sb["position"].shape:
            disp = np.linalg.norm(sa["position"].astype(float) - sb["position"], axis=1) / metrics["spacing_d"]
            metrics.update(disp_median_d=float(np.median(disp)), disp_p99_d=float(np.percentile(disp, 99)))
        # a's statistics judged by b's bounds around b's stored values
        checks = pipeline_cases.evaluate({**ma["metrics"], **{k: v for k, v in metrics.items()
                                                             if k.startswith("disp")}},
                                         mb["metrics"], mb["tolerance"]["bounds"])
        assert not all(c[3] for c in checks), (a, b)


def test_render_tolerances_follow_the_measured_spread():
    """Each render golden stores the tolerance made from its measured
    cross-renderer spread (render_cases.SPREAD x MARGIN, per threshold),
    and it stays tight: the geometry level (over 64) allows under 1 % of the
    pixels (a disc 3 % larger flips about 4,000 there, docs/GOLDENS.md)."""
    for name in render_cases.SPREAD:
        img, meta = golden.load(name)
        assert meta["kind"] == "render"
        assert meta["tolerance"] == render_cases.render_tolerance(name)
        levels = meta["tolerance"]["levels"]
        assert [lv["threshold"] for lv in levels] == list(render_cases.THRESHOLDS)
        for lv, spread in zip(levels, render_cases.SPREAD[name]):
            assert lv["max_pixels"] >= spread
        assert levels[1]["max_pixels"] < 0.01 * img.shape[0] * img.shape[1]
