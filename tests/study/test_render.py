"""Rendering against golden images: the images are a
regression guard, not a proof; correctness is shown by the reference tests.
On failure the actual image and a diff image are written to
test-output/golden/ and their paths printed. Update goldens only with
`surfpart golden update NAME` (or pytest --update-goldens), and say
why in the commit message."""
import itertools

import numpy as np
import pytest

from surfpart_study import compare
from surfpart_study.golden import cases as golden_cases
from surfpart_study.golden import store as golden


def test_testpattern_golden(ctx, request):
    golden.assert_golden("testpattern", golden_cases.testpattern(ctx), ctx.info(), request)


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


def test_each_golden_tells_its_case_from_the_others():
    """No golden would pass for another case: every pair of same-sized
    goldens differs by more than either one's stored tolerance (the three LOD
    levels were one image before)."""
    stored = {g["name"]: golden.load(g["name"]) for g in golden.list_goldens()}
    assert {f"scene_{s}" for s in golden_cases.SCENE_PRODUCERS} <= set(stored)
    for (a, (ia, ma)), (b, (ib, mb)) in itertools.combinations(sorted(stored.items()), 2):
        if ia.shape != ib.shape:
            continue
        for tol in (ma["tolerance"], mb["tolerance"]):
            assert not compare.compare_fuzzy(ia, ib, **tol).passed, (a, b)
