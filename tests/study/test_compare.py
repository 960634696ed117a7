"""surfpart_study.compare: PNG I/O, exact/fuzzy/float compares, failure images. No GL."""
import math

import numpy as np
import pytest

from surfpart_study import compare as C


def _image(h=32, w=48, c=4, seed=1):
    rng = np.random.default_rng(seed)
    img = rng.integers(10, 240, size=(h, w, c), dtype=np.uint8)
    if c == 4:
        img[..., 3] = 255
    return img


# ------------------------------------------------------------------- PNG I/O

@pytest.mark.parametrize("c", [3, 4])
def test_png_round_trip_keeps_rgb_order(tmp_path, c):
    img = _image(c=c)
    img[0, 0, :3] = (255, 0, 0)  # pure red stays red (no BGR swap)
    p = C.write_png(tmp_path / "sub" / "dir" / "x.png", img)
    assert p.is_file()
    back = C.read_png(p)
    assert back.dtype == np.uint8 and back.shape == img.shape
    assert np.array_equal(back, img)
    assert tuple(back[0, 0, :3]) == (255, 0, 0)


def test_png_grey_round_trip(tmp_path):
    g = _image(c=1)[:, :, 0]
    back = C.read_png(C.write_png(tmp_path / "g.png", g))
    assert back.shape == g.shape and np.array_equal(back, g)
    assert C.compare_exact(back, g[:, :, None])


def test_png_red_matches_cv2_bgr(tmp_path):
    import cv2
    img = np.zeros((2, 2, 3), np.uint8)
    img[..., 0] = 200  # red
    C.write_png(tmp_path / "r.png", img)
    bgr = cv2.imread(str(tmp_path / "r.png"), cv2.IMREAD_UNCHANGED)
    assert bgr[0, 0, 2] == 200 and bgr[0, 0, 0] == 0


def test_read_png_missing_and_write_png_rejects_float(tmp_path):
    with pytest.raises(FileNotFoundError):
        C.read_png(tmp_path / "nope.png")
    with pytest.raises(TypeError):
        C.write_png(tmp_path / "f.png", np.zeros((2, 2, 4), np.float32))


# ------------------------------------------------------------------ identical

def test_identical_images_pass_everything():
    img = _image()
    for r in (C.compare_exact(img, img.copy()), C.compare_fuzzy(img, img.copy(), 0, 0),
              C.compare_fuzzy(img, img.copy(), 5, 5)):
        assert r and r.passed
        assert r.max_diff == 0 and r.diff_pixels == 0 and r.first_bad is None
        assert r.psnr == math.inf
    assert C.psnr(img, img.copy()) == math.inf
    f = img.astype(np.float32) / 255
    r = C.compare_float(f, f.copy(), 0, 0)
    assert r and r.diff_pixels == 0 and r.psnr == math.inf


# --------------------------------------------------------------------- fuzzy

def _perturb(img, points, by=3):
    out = img.copy()
    for (x, y) in points:
        out[y, x, 1] = np.uint8(int(out[y, x, 1]) + by)
    return out


def test_one_pixel_by_three():
    exp = _image()
    act = _perturb(exp, [(5, 7)])
    r = C.compare_exact(act, exp)
    assert not r and r.first_bad == (5, 7) and r.channel == 1
    assert r.max_diff == 3 and r.diff_pixels == 1
    assert "(5, 7)" in r.message and "expected" in r.message and "observed" in r.message
    assert str(list(int(v) for v in exp[7, 5])).replace(" ", "") in r.message.replace(" ", "")
    assert 0 < r.psnr < math.inf

    assert C.compare_fuzzy(act, exp, 3, 1)
    r2 = C.compare_fuzzy(act, exp, 2, 1)
    assert not r2 and r2.first_bad == (5, 7) and "3 > 2" in r2.message
    r3 = C.compare_fuzzy(act, exp, 3, 0)
    assert not r3 and r3.first_bad == (5, 7) and "1 of 1536 pixels differ > 0" in r3.message


def test_wpt_convention_counts_any_difference():
    exp = _image()
    # 4 pixels differ by 1 (within max_diff=3) -- they still count as differing
    act = _perturb(exp, [(0, 0), (1, 0), (2, 0), (3, 0)], by=1)
    r = C.compare_fuzzy(act, exp, 3, 3)
    assert not r and r.diff_pixels == 4 and r.max_diff == 1
    assert C.compare_fuzzy(act, exp, 1, 4)
    # a difference only in alpha counts
    a = exp.copy()
    a[3, 3, 3] = 254
    assert not C.compare_exact(a, exp)
    assert C.compare_exact(a, exp).first_bad == (3, 3)


def test_ten_pixels_fail_fuzzy_3_5_and_diff_marks_exactly_them(tmp_path):
    exp = _image()
    pts = [(i * 4 + 1, i * 3 % 32) for i in range(10)]
    act = _perturb(exp, pts)
    r = C.compare_fuzzy(act, exp, 3, 5)
    assert not r and r.diff_pixels == 10 and r.max_diff == 3
    assert r.first_bad == min(pts, key=lambda p: (p[1], p[0]))
    assert C.compare_fuzzy(act, exp, 3, 10)

    paths = C.write_failure(tmp_path / "out", "ten px", act, exp, r)
    for key in ("actual", "expected", "diff", "side_by_side"):
        assert paths[key].is_file(), key
    assert paths["actual"].name == "ten_px-actual.png"
    assert np.array_equal(C.read_png(paths["actual"]), act)
    assert np.array_equal(C.read_png(paths["expected"]), exp)
    diff = C.read_png(paths["diff"])
    assert diff.shape[:2] == exp.shape[:2]
    red = (diff[..., 0] == 255) & (diff[..., 1] == 0) & (diff[..., 2] == 0)
    want = np.zeros(exp.shape[:2], bool)
    for (x, y) in pts:
        want[y, x] = True
    assert np.array_equal(red, want)
    # elsewhere a dimmed grey copy of the expected image
    assert (diff[~want][:, 0] == diff[~want][:, 1]).all() and diff[~want].max() <= 130
    sbs = C.read_png(paths["side_by_side"])
    w = exp.shape[1]
    assert sbs.shape[0] == exp.shape[0] and sbs.shape[1] == 3 * w + 2 * 4
    assert np.array_equal(sbs[:, :w], exp[..., :3])
    assert np.array_equal(sbs[:, w + 4:2 * w + 4], act[..., :3])
    assert np.array_equal(sbs[:, 2 * w + 8:], diff)
    assert r.files["diff"] == paths["diff"]


def test_diff_of_one_is_marked(tmp_path):
    exp = _image(c=3)
    act = _perturb(exp, [(10, 10)], by=1)
    r = C.compare_exact(act, exp)
    diff = C.read_png(C.write_failure(tmp_path, "one", act, exp, r)["diff"])
    assert tuple(diff[10, 10]) == (255, 0, 0)
    assert int(((diff[..., 0] == 255) & (diff[..., 1] == 0)).sum()) == 1


def test_size_mismatch_is_a_failed_result_not_an_exception(tmp_path):
    exp = _image(32, 48)
    for act in (_image(32, 47), _image(31, 48), _image(32, 48, c=3)):
        for r in (C.compare_exact(act, exp), C.compare_fuzzy(act, exp, 255, 10 ** 6),
                  C.compare_float(act.astype(np.float32), exp.astype(np.float32), 1, 1)):
            assert not r and "size mismatch" in r.message
            assert "48x32" in r.message
            assert r.first_bad is None and r.max_diff is None
    r = C.compare_exact(_image(32, 47), exp)
    assert "observed 47x32" in r.message
    paths = C.write_failure(tmp_path, "sz", _image(30, 40), exp, r)
    diff = C.read_png(paths["diff"])
    assert diff.shape[:2] == (32, 48)
    assert (diff[30:, :, 0] == 255).all() and (diff[:, 40:, 0] == 255).all()


def test_bad_arguments():
    img = _image()
    with pytest.raises(ValueError):
        C.compare_fuzzy(img, img, -1, 0)
    with pytest.raises(TypeError):
        C.compare_exact(img.astype(np.float32), img.astype(np.float32))


# --------------------------------------------------------------------- float

def test_float_reports_first_bad_texel():
    exp = np.zeros((4, 6, 4), np.float32)
    act = exp.copy()
    act[2, 3, 1] = 0.5
    act[3, 0, 0] = 0.75
    r = C.compare_float(act, exp, atol=0.1)
    assert not r and r.first_bad == (3, 2) and r.channel == 1
    assert r.diff_pixels == 2 and r.max_diff == 0.75
    assert "texel (3, 2) channel 1: expected 0, observed 0.5" in r.message


def test_float_nan_always_fails():
    exp = np.ones((2, 2, 4), np.float32)
    act = exp.copy()
    act[1, 0, 3] = np.nan
    r = C.compare_float(act, exp, atol=1e9, rtol=1e9)
    assert not r and r.first_bad == (0, 1) and r.channel == 3
    assert "observed nan" in r.message and "NaN" in r.message
    exp2 = exp.copy()
    exp2[1, 0, 3] = np.nan
    assert not C.compare_float(act, exp2, atol=1e9)   # NaN == NaN does not pass
    assert not C.compare_float(exp, exp2, atol=1e9)   # NaN expected never matches
    inf = np.full((1, 1, 1), np.inf, np.float32)
    assert C.compare_float(inf, inf.copy())           # equal infinities pass
    assert not C.compare_float(-inf, inf, atol=1e30)


def test_float_tolerance_boundaries():
    exp = np.full((1, 1, 1), 2.0, np.float32)
    # atol: inclusive
    assert C.compare_float(exp + 0.25, exp, atol=0.25)
    assert not C.compare_float(exp + 0.375, exp, atol=0.25)
    # rtol: tol = rtol * |e| = 0.5 * 2 = 1
    assert C.compare_float(exp + 1.0, exp, rtol=0.5)
    assert C.compare_float(exp - 1.0, exp, rtol=0.5)
    assert not C.compare_float(exp + 1.125, exp, rtol=0.5)
    # both: 0.25 + 0.5 * 2 = 1.25
    assert C.compare_float(exp + 1.25, exp, atol=0.25, rtol=0.5)
    assert not C.compare_float(exp + 1.375, exp, atol=0.25, rtol=0.5)
    # rtol is relative to |expected|, not |actual|
    neg = np.full((1, 1, 1), -2.0, np.float32)
    assert C.compare_float(neg - 1.0, neg, rtol=0.5)
    assert not C.compare_float(np.full((1, 1, 1), 3.0), np.zeros((1, 1, 1)), rtol=10)
    with pytest.raises(ValueError):
        C.compare_float(exp, exp, atol=-1)


def test_float_2d_and_failure_visualisation(tmp_path):
    exp = np.linspace(-1, 1, 64, dtype=np.float32).reshape(8, 8)
    act = exp.copy()
    act[4, 5] = np.nan
    act[1, 2] += 0.5
    r = C.compare_float(act, exp, atol=1e-3)
    assert not r and r.first_bad == (2, 1) and r.diff_pixels == 2
    paths = C.write_failure(tmp_path, "flt", act, exp, r)
    for k in ("actual", "expected", "diff", "side_by_side", "actual_npy", "expected_npy"):
        assert paths[k].is_file(), k
    assert np.array_equal(np.load(paths["actual_npy"]), act, equal_nan=True)
    vis = C.read_png(paths["actual"])
    assert vis.dtype == np.uint8 and vis.shape == (8, 8, 3)
    assert tuple(vis[4, 5]) == C.NONFINITE_COLOR
    diff = C.read_png(paths["diff"])
    red = (diff[..., 0] == 255) & (diff[..., 1] == 0) & (diff[..., 2] == 0)
    assert set(zip(*np.nonzero(red))) == {(1, 2), (4, 5)}
