"""Image comparison: PNG I/O, exact / fuzzy / float compares, failure images.

Conventions used throughout:

* Images are NumPy arrays in RGB(A) order, shape (H, W, C) with C in 1..4
  (a 2-D (H, W) array is treated as (H, W, 1)).  8-bit images are uint8;
  float buffers (RGBA32F read-backs) are float32/float64.
* Positions are reported as (x, y) = (column, row) *of the array as given*.
  No flip is applied: if the caller passes a GL read-back in GL row order
  (row 0 = bottom), (x, y) are GL window coordinates, as in piglit probes;
  if it passes a top-down image (as stored in PNG), y counts from the top.
* "First" means first in row-major order (smallest y, then smallest x).
* Two images whose shapes differ never raise: the Result fails and says
  which sizes were seen.

OpenCV does the absolute difference of 8-bit images and the PSNR; PNG
reading and writing is the library's (surfpart.image).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from skimage.metrics import structural_similarity as _ssim

from surfpart.image import atomic_write_bytes, read_png, write_png

__all__ = [
    "Result",
    "read_png",
    "write_png",
    "compare_exact",
    "compare_fuzzy",
    "compare_over",
    "ssim",
    "compare_float",
    "psnr",
    "write_failure",
    "diff_mask_image",
    "side_by_side",
    "float_visual",
]


# --------------------------------------------------------------------- result

@dataclass
class Result:
    """Outcome of one comparison.  Truthy when the comparison passed.

    passed       bool
    max_diff     largest absolute channel difference (int for 8-bit images,
                 float for float buffers; None when the shapes differ)
    diff_pixels  8-bit: pixels with any channel difference at all;
                 float: texels with a channel out of tolerance (or NaN);
                 None when the shapes differ
    psnr         PSNR in dB (inf for identical, None when the shapes differ,
                 nan when the actual float buffer holds NaN/inf)
    first_bad    (x, y) of the first pixel that makes the compare fail, or
                 None when it passed / the shapes differ
    message      human text: expected vs observed and where
    channel      channel index of the first bad value (None if n/a)
    mask         (H, W) bool array of the pixels counted in diff_pixels
                 (used by write_failure; not shown in repr)
    files        paths written by write_failure() for this result
    """

    passed: bool
    max_diff: float | int | None = None
    diff_pixels: int | None = None
    psnr: float | None = None
    first_bad: tuple[int, int] | None = None
    message: str = ""
    channel: int | None = None
    mask: np.ndarray | None = field(default=None, repr=False, compare=False)
    files: dict = field(default_factory=dict, repr=False, compare=False)

    def __bool__(self) -> bool:
        return bool(self.passed)

    def __str__(self) -> str:
        return self.message


# ------------------------------------------------------------------ helpers

def _as_hwc(img, what: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3:
        raise ValueError(f"{what}: need an (H, W) or (H, W, C) array, got shape {a.shape}")
    return a


def _shape_text(a: np.ndarray) -> str:
    h, w, c = a.shape
    return f"{w}x{h} with {c} channel{'s' if c != 1 else ''}"


def _shape_mismatch(a: np.ndarray, e: np.ndarray, kind: str) -> Result | None:
    if a.shape == e.shape:
        return None
    return Result(
        passed=False,
        message=(f"{kind} compare failed: size mismatch: expected {_shape_text(e)}"
                 f" ({e.dtype}), observed {_shape_text(a)} ({a.dtype})"),
    )


def _px(values) -> str:
    v = np.asarray(values)
    if v.dtype.kind == "f":
        return "[" + ", ".join(f"{float(x):.9g}" for x in v) + "]"
    return "[" + ", ".join(str(int(x)) for x in v) + "]"


def _first_index(mask2d: np.ndarray) -> tuple[int, int] | None:
    flat = np.flatnonzero(mask2d)
    if flat.size == 0:
        return None
    y, x = divmod(int(flat[0]), mask2d.shape[1])
    return x, y


def _check_int_image(a: np.ndarray, what: str) -> None:
    if a.dtype.kind not in "uib":
        raise TypeError(f"{what}: integer image needed, got {a.dtype}"
                        " (use compare_float for float buffers)")


def _abs_diff_int(a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Per-channel |a - e|: cv2.absdiff for uint8, exact int64 otherwise."""
    if a.dtype == np.uint8 and e.dtype == np.uint8 and a.shape[2] <= 4:
        d = cv2.absdiff(np.ascontiguousarray(a), np.ascontiguousarray(e))
        return d.reshape(a.shape)
    return np.abs(a.astype(np.int64) - e.astype(np.int64))


def _int_diff(actual, expected, kind: str):
    """The two integer images as H x W x C, their absolute difference, its
    largest channel per pixel, and a failed Result where the shapes differ (else None)."""
    a = _as_hwc(actual, "actual")
    e = _as_hwc(expected, "expected")
    _check_int_image(a, "actual")
    _check_int_image(e, "expected")
    bad = _shape_mismatch(a, e, kind)
    if bad is not None:
        return a, e, None, None, bad
    d = _abs_diff_int(a, e)
    per_pixel = d.max(axis=2) if d.size else np.zeros(a.shape[:2], np.int64)
    return a, e, d, per_pixel, None


def psnr(actual, expected, data_range: float | None = None) -> float:
    """Peak signal-to-noise ratio in dB via cv2.PSNR (MSE over all channels,
    alpha included); inf for identical input.

    The peak R is 255 for uint8, the dtype maximum for other integer types,
    and for float buffers `data_range` if given, else max |expected| over
    its finite values (1.0 if that is 0).  NaN/inf in either buffer gives
    nan.  Different shapes raise ValueError (the compare_* functions check
    shapes before calling this).
    """
    a = _as_hwc(actual, "psnr actual")
    e = _as_hwc(expected, "psnr expected")
    if a.shape != e.shape:
        raise ValueError(f"psnr: shapes differ: {a.shape} vs {e.shape}")
    if a.size == 0:
        return math.inf
    floaty = a.dtype.kind == "f" or e.dtype.kind == "f"
    if floaty:
        a64 = a.astype(np.float64)
        e64 = e.astype(np.float64)
        if not (np.isfinite(a64).all() and np.isfinite(e64).all()):
            return math.nan
        if np.array_equal(a64, e64):
            return math.inf
        if data_range is None:
            data_range = float(np.max(np.abs(e64))) or 1.0
        return float(cv2.PSNR(np.ascontiguousarray(a64), np.ascontiguousarray(e64),
                              float(data_range)))
    if np.array_equal(a, e):
        return math.inf
    if a.dtype == np.uint8 and e.dtype == np.uint8 and data_range is None:
        return float(cv2.PSNR(np.ascontiguousarray(a), np.ascontiguousarray(e)))
    if data_range is None:
        data_range = float(max(np.iinfo(a.dtype).max if a.dtype.kind != "b" else 1,
                               np.iinfo(e.dtype).max if e.dtype.kind != "b" else 1))
    return float(cv2.PSNR(np.ascontiguousarray(a.astype(np.float64)),
                          np.ascontiguousarray(e.astype(np.float64)), float(data_range)))


# ------------------------------------------------------------ image compares

def compare_fuzzy(actual, expected, max_diff: int, max_pixels: int) -> Result:
    """Fuzzy compare of two integer (normally uint8 RGB(A)) images, following
    the web-platform-tests reftest fuzzy convention
    (https://web-platform-tests.org/writing-tests/reftests.html#fuzzy-matching):

    * the per-channel absolute difference |actual - expected| is taken for
      every channel, alpha included;
    * maxDifference = the largest channel difference over the whole image;
    * totalPixels   = the number of pixels where *any* channel differs *at
      all* (a difference of 1 counts, even when it is within max_diff);
    * the compare passes when maxDifference <= max_diff AND
      totalPixels <= max_pixels.

    In WPT syntax fuzzy(max_diff, max_pixels) here is
    ``maxDifference=0-<max_diff>;totalPixels=0-<max_pixels>`` (both ranges
    start at 0, so an exact match always passes; WPT's bare-number form,
    which demands *exactly* that difference, is not offered).  Two places
    where we are stricter than wptrunner: alpha is compared (wptrunner
    converts to RGB), and a pixel counts as different when any channel
    differs (wptrunner counts nonzero pixels of the luma of the
    difference, which can miss a difference of 1 in blue).

    compare_fuzzy(a, e, 0, 0) is an exact compare.  The Result's first_bad
    is the first pixel over max_diff when the magnitude fails, else the
    first differing pixel when only the count fails.
    """
    if int(max_diff) != max_diff or max_diff < 0:
        raise ValueError(f"max_diff must be an integer >= 0, got {max_diff!r}")
    if int(max_pixels) != max_pixels or max_pixels < 0:
        raise ValueError(f"max_pixels must be an integer >= 0, got {max_pixels!r}")
    max_diff, max_pixels = int(max_diff), int(max_pixels)
    kind = "exact" if (max_diff, max_pixels) == (0, 0) else f"fuzzy({max_diff}, {max_pixels})"

    a, e, d, per_pixel, bad = _int_diff(actual, expected, kind)
    if bad is not None:
        return bad
    differs = per_pixel > 0
    n_diff = int(np.count_nonzero(differs))
    worst = int(per_pixel.max()) if per_pixel.size else 0
    p = psnr(a, e)
    total = a.shape[0] * a.shape[1]

    if n_diff == 0:
        return Result(True, 0, 0, p, None, f"{kind} compare passed: images identical "
                      f"({_shape_text(a)})", mask=differs)

    too_big = worst > max_diff
    too_many = n_diff > max_pixels
    passed = not (too_big or too_many)
    summary = (f"max channel difference {worst} {'>' if too_big else '<='} {max_diff}, "
               f"{n_diff} of {total} pixels differ {'>' if too_many else '<='} {max_pixels}, "
               f"PSNR {p:.2f} dB")
    if passed:
        return Result(True, worst, n_diff, p, None,
                      f"{kind} compare passed: {summary}", mask=differs)

    if too_big:
        where = per_pixel > max_diff
        what = "first pixel over the channel tolerance"
    else:
        where = differs
        what = "first differing pixel"
    x, y = _first_index(where)
    ch = int(np.argmax(d[y, x]))
    msg = (f"{kind} compare failed: {summary}; "
           f"{what}: pixel ({x}, {y}) channel {ch}: expected {_px(e[y, x])}, "
           f"observed {_px(a[y, x])}")
    return Result(False, worst, n_diff, p, (x, y), msg, channel=ch, mask=differs)


def compare_over(actual, expected, threshold, max_pixels=None) -> Result:
    """Counts of pixels over thresholds, for images whose renderers differ
    in rounding and at disc rims (the render goldens, docs/GOLDENS.md).

    compare_over(a, e, threshold, max_pixels), or compare_over(a, e, levels)
    with levels [(threshold, max_pixels), ...]: a pixel is over a threshold
    when any channel differs by more than it; the compare passes when, for
    every level, at most max_pixels pixels are over its threshold. A low
    threshold (2) drops rounding and catches a colour change over many
    pixels; a high one (64) counts only what flips between a disc and the
    background or a much darker disc (a disc too large, a cull, a lost
    particle drawn), which the renderers' rim differences rarely do. The
    Result's diff_pixels is the count over the first level's threshold,
    max_diff the largest channel difference, mask the pixels over the first
    failing (else the first) level; the message gives every level's count
    and the SSIM (scikit-image, reported, not tested)."""
    levels = [(threshold, max_pixels)] if max_pixels is not None else list(threshold)
    if not levels:
        raise ValueError("compare_over needs at least one (threshold, max_pixels) level")
    for t, n in levels:
        if int(t) != t or not 0 <= t <= 255:
            raise ValueError(f"threshold must be an integer 0..255, got {t!r}")
        if int(n) != n or n < 0:
            raise ValueError(f"max_pixels must be an integer >= 0, got {n!r}")
    levels = [(int(t), int(n)) for t, n in levels]
    kind = "over(" + "; ".join(f"{t}, {n}" for t, n in levels) + ")"
    a, e, d, per_pixel, bad = _int_diff(actual, expected, kind)
    if bad is not None:
        return bad
    worst = int(per_pixel.max()) if per_pixel.size else 0
    p = psnr(a, e)
    total = a.shape[0] * a.shape[1]
    counts = [int(np.count_nonzero(per_pixel > t)) for t, _ in levels]
    fails = [i for i, ((_, n), c) in enumerate(zip(levels, counts)) if c > n]
    passed = not fails
    parts = [f"{c} over {t} {'>' if c > n else '<='} {n}" for (t, n), c in zip(levels, counts)]
    summary = (f"of {total} pixels: {', '.join(parts)} (max channel difference {worst}, "
               f"PSNR {p:.2f} dB, SSIM {ssim(a, e):.5f})")
    lvl = fails[0] if fails else 0
    mask = per_pixel > levels[lvl][0]
    if passed:
        return Result(True, worst, counts[0], p, None, f"{kind} compare passed: {summary}", mask=mask)
    x, y = _first_index(mask)
    ch = int(np.argmax(d[y, x]))
    msg = (f"{kind} compare failed: {summary}; first pixel over {levels[lvl][0]}: ({x}, {y}) "
           f"channel {ch}: expected {_px(e[y, x])}, observed {_px(a[y, x])}")
    return Result(False, worst, counts[0], p, (x, y), msg, channel=ch, mask=mask)


def ssim(actual, expected) -> float:
    """Mean structural similarity of two 8-bit images (scikit-image, one
    value over the colour channels); 1.0 for identical images."""
    a = _as_hwc(actual, "actual")
    e = _as_hwc(expected, "expected")
    if a.shape != e.shape:
        return float("nan")
    return float(_ssim(a, e, channel_axis=2, data_range=255))


def compare_exact(actual, expected) -> Result:
    """Bit-exact compare of two integer images; same as compare_fuzzy(a, e, 0, 0)."""
    return compare_fuzzy(actual, expected, 0, 0)


# ------------------------------------------------------------ float compare

def compare_float(actual, expected, atol: float = 0.0, rtol: float = 0.0) -> Result:
    """Elementwise tolerance compare of float buffers (e.g. RGBA32F read-backs).

    A value passes when |a - e| <= atol + rtol * |e| (computed in float64,
    both bounds inclusive) or when a == e exactly (so equal infinities
    pass).  NaN in `actual` always fails, whatever `expected` holds; NaN in
    `expected` fails too (nothing compares equal to it).  The Result reports
    the first bad texel in piglit probe style:
    ``texel (x, y) channel c: expected E, observed A``.
    diff_pixels counts texels with at least one bad channel; max_diff is the
    largest finite |a - e|.
    """
    if not (atol >= 0 and rtol >= 0):
        raise ValueError(f"atol and rtol must be >= 0, got atol={atol!r} rtol={rtol!r}")
    kind = f"float(atol={atol:g}, rtol={rtol:g})"
    a = _as_hwc(actual, "actual")
    e = _as_hwc(expected, "expected")
    for arr, what in ((a, "actual"), (e, "expected")):
        if arr.dtype.kind not in "fiub":
            raise TypeError(f"{what}: numeric buffer needed, got {arr.dtype}")
    bad = _shape_mismatch(a, e, kind)
    if bad is not None:
        return bad

    a64 = a.astype(np.float64)
    e64 = e.astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.abs(a64 - e64)
        ok = (a64 == e64) | (diff <= atol + rtol * np.abs(e64))
    ok &= ~np.isnan(a64)
    finite = np.isfinite(diff)
    max_diff = float(diff[finite].max()) if finite.any() else (0.0 if diff.size == 0 else math.inf)
    bad_texels = ~ok.all(axis=2)
    n_bad = int(np.count_nonzero(bad_texels))
    p = psnr(a64, e64)
    n_nan = int(np.count_nonzero(np.isnan(a64)))
    total = a.shape[0] * a.shape[1]
    summary = f"max |diff| {max_diff:.6g}, {n_bad} of {total} texels out of tolerance"
    if n_nan:
        summary += f", {n_nan} NaN values in actual"
    if n_bad == 0:
        return Result(True, max_diff, 0, p, None, f"{kind} compare passed: {summary}",
                      mask=bad_texels)
    x, y = _first_index(bad_texels)
    c = int(np.flatnonzero(~ok[y, x])[0])
    ev, av = e[y, x, c], a[y, x, c]
    tol = atol + rtol * abs(float(ev)) if not np.isnan(ev) else math.nan
    why = "NaN" if np.isnan(av) else f"|diff| {abs(float(av) - float(ev)):.9g} > {tol:.9g}"
    msg = (f"{kind} compare failed: texel ({x}, {y}) channel {c}: expected {float(ev):.9g}, "
           f"observed {float(av):.9g} ({why}); expected texel {_px(e[y, x])}, "
           f"observed texel {_px(a[y, x])}; {summary}")
    return Result(False, max_diff, n_bad, p, (x, y), msg, channel=c, mask=bad_texels)


# ----------------------------------------------------------- failure images

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
DIFF_COLOR = (255, 0, 0)       # pixels that differ
NONFINITE_COLOR = (255, 0, 255)  # NaN/inf in float visualisations
_SEPARATOR = 4                  # pixels between side-by-side panels


def _safe_name(name: str) -> str:
    s = _SAFE.sub("_", str(name)).strip("._")
    return s or "image"


def _to_rgb8(img: np.ndarray) -> np.ndarray:
    """(H, W, C) uint8 -> (H, W, 3) uint8 for display; alpha is dropped."""
    a = _as_hwc(img, "image")
    if a.dtype != np.uint8:
        a = np.clip(a, 0, 255).astype(np.uint8)
    c = a.shape[2]
    if c == 1:
        return np.repeat(a, 3, axis=2)
    if c == 2:
        return np.concatenate([a, np.zeros(a.shape[:2] + (1,), np.uint8)], axis=2)
    return np.ascontiguousarray(a[:, :, :3])


def float_visual(buf, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """uint8 RGB visualisation of a float buffer: channels 0..2 (a single
    channel as grey, two as R,G) mapped linearly from [lo, hi] to [0, 255]
    (default: range of the finite values); NaN/inf texels are magenta."""
    f = _as_hwc(buf, "float buffer").astype(np.float64)[:, :, :3]
    finite = np.isfinite(f)
    if lo is None or hi is None:
        vals = f[finite]
        lo = float(vals.min()) if vals.size else 0.0
        hi = float(vals.max()) if vals.size else 1.0
    span = (hi - lo) or 1.0
    with np.errstate(invalid="ignore"):
        v = np.where(finite, (f - lo) / span, 0.0)
    v8 = np.clip(np.rint(v * 255.0), 0, 255).astype(np.uint8)
    rgb = _to_rgb8(v8)
    rgb[~finite.all(axis=2)] = NONFINITE_COLOR
    return rgb


def _pad_to(img: np.ndarray, h: int, w: int, fill=(0, 0, 0)) -> np.ndarray:
    out = np.empty((h, w, img.shape[2]), np.uint8)
    out[...] = np.asarray(fill, np.uint8)[: img.shape[2]]
    out[: img.shape[0], : img.shape[1]] = img
    return out


def diff_mask_image(expected_rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Error mask: a dimmed grey copy of `expected_rgb` (values 40..130, so
    never pure red) with every pixel where `mask` is True set to pure red
    (255, 0, 0) -- a difference of 1 is as visible as one of 255.  `mask`
    may be larger than the image (size mismatch); the uncovered area is
    then dark grey unless masked."""
    exp = _to_rgb8(expected_rgb)
    h, w = mask.shape
    grey = cv2.cvtColor(np.ascontiguousarray(exp), cv2.COLOR_RGB2GRAY)
    dim = (40 + (grey.astype(np.uint16) * 90) // 255).astype(np.uint8)
    base = np.full((h, w), 20, np.uint8)
    base[: dim.shape[0], : dim.shape[1]] = dim[:h, :w]
    out = np.repeat(base[:, :, None], 3, axis=2)
    out[mask] = DIFF_COLOR
    return out


def side_by_side(*panels: np.ndarray, separator: int = _SEPARATOR) -> np.ndarray:
    """Panels (any uint8 (H, W, C)) next to each other as RGB, top aligned,
    separated by white columns; alpha is dropped."""
    rgb = [_to_rgb8(p) for p in panels]
    h = max(p.shape[0] for p in rgb)
    parts = []
    for i, p in enumerate(rgb):
        if i:
            parts.append(np.full((h, separator, 3), 255, np.uint8))
        parts.append(_pad_to(p, h, p.shape[1]))
    return np.concatenate(parts, axis=1)


def _difference_mask(a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(max H, max W) mask of pixels that differ; area covered by only one
    of the two images counts as differing."""
    h, w = max(a.shape[0], e.shape[0]), max(a.shape[1], e.shape[1])
    mask = np.ones((h, w), bool)
    hh, ww = min(a.shape[0], e.shape[0]), min(a.shape[1], e.shape[1])
    ca = a[:hh, :ww]
    ce = e[:hh, :ww]
    c = min(ca.shape[2], ce.shape[2])
    with np.errstate(invalid="ignore"):
        same = (ca[:, :, :c] == ce[:, :, :c]).all(axis=2)
    if ca.shape[2] != ce.shape[2]:
        same[:] = False
    mask[:hh, :ww] = ~same
    return mask


def write_failure(out_dir, name: str, actual, expected, result: Result | None = None) -> dict:
    """Write the images that explain a failed compare into `out_dir`:

    NAME-actual.png, NAME-expected.png  the two images as they are
    NAME-diff.png                       error mask (diff_mask_image): pixels
                                        that differ in red over a dimmed grey
                                        copy of the expected image
    NAME-side-by-side.png               expected | actual | diff
    NAME-result.txt                     result.message

    For float buffers actual/expected PNGs are normalised visualisations
    (float_visual, one common range) and the raw buffers are also saved as
    NAME-actual.npy / NAME-expected.npy; the mask marks texels out of
    tolerance (result.mask) rather than any difference.

    NAME is made file-name safe.  Returns {"actual", "expected", "diff",
    "side_by_side", "message"[, "actual_npy", "expected_npy"]} -> Path, and
    stores the same dict in result.files.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = _safe_name(name)
    a = _as_hwc(actual, "actual")
    e = _as_hwc(expected, "expected")
    paths: dict[str, Path] = {}

    floaty = a.dtype.kind == "f" or e.dtype.kind == "f"
    if floaty:
        vals = np.concatenate([a.astype(np.float64)[:, :, :3].ravel(),
                               e.astype(np.float64)[:, :, :3].ravel()])
        vals = vals[np.isfinite(vals)]
        lo = float(vals.min()) if vals.size else 0.0
        hi = float(vals.max()) if vals.size else 1.0
        a_img = float_visual(a, lo, hi)
        e_img = float_visual(e, lo, hi)
        for key, arr in (("actual_npy", np.asarray(actual)), ("expected_npy", np.asarray(expected))):
            p = out_dir / f"{stem}-{key[:-4]}.npy"
            np.save(p, arr)
            paths[key] = p
    else:
        a_img, e_img = a, e

    if result is not None and result.mask is not None and result.mask.shape == a.shape[:2] \
            and a.shape == e.shape:
        mask = result.mask
    else:
        mask = _difference_mask(a, e)

    diff = diff_mask_image(e_img, mask)
    paths["actual"] = write_png(out_dir / f"{stem}-actual.png", a_img)
    paths["expected"] = write_png(out_dir / f"{stem}-expected.png", e_img)
    paths["diff"] = write_png(out_dir / f"{stem}-diff.png", diff)
    paths["side_by_side"] = write_png(out_dir / f"{stem}-side-by-side.png",
                                      side_by_side(e_img, a_img, diff))
    msg = result.message if result is not None else ""
    paths["message"] = atomic_write_bytes(out_dir / f"{stem}-result.txt",
                                          (msg + "\n").encode("utf-8"))
    if result is not None:
        result.files = dict(paths)
    return paths


def failure_paths(out_dir, name: str) -> dict:
    """The paths write_failure(out_dir, name, ...) would write (8-bit case)."""
    out_dir = Path(out_dir)
    stem = _safe_name(name)
    return {
        "actual": out_dir / f"{stem}-actual.png",
        "expected": out_dir / f"{stem}-expected.png",
        "diff": out_dir / f"{stem}-diff.png",
        "side_by_side": out_dir / f"{stem}-side-by-side.png",
        "message": out_dir / f"{stem}-result.txt",
        "actual_npy": out_dir / f"{stem}-actual.npy",
        "expected_npy": out_dir / f"{stem}-expected.npy",
    }
