"""Images in and out: the float RGBA render target as an 8-bit picture, and
PNG files (through OpenCV, with the RGB <-> BGR conversion it needs), written
atomically so that a reader never sees half a file and a failed write never
destroys an existing one.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np


def to_uint8(rgba_float):
    """A float RGBA image (row 0 at the bottom, GL's order) as 8-bit RGB with
    row 0 at the top, for PNG."""
    rgb = np.clip(rgba_float[::-1, :, :3], 0.0, 1.0)
    return (rgb * 255.0 + 0.5).astype(np.uint8)


_TO_BGR = {3: cv2.COLOR_RGB2BGR, 4: cv2.COLOR_RGBA2BGRA}
_FROM_BGR = {3: cv2.COLOR_BGR2RGB, 4: cv2.COLOR_BGRA2RGBA}


def read_png(path) -> np.ndarray:
    """Read a PNG as uint8 RGB or RGBA, shape (H, W, 3|4).

    A greyscale PNG comes back as (H, W) (what write_png writes for
    (H, W) and (H, W, 1) input).  16-bit PNGs are refused (ValueError):
    goldens are 8-bit.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such PNG: {path}")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable PNG")
    if img.dtype != np.uint8:
        raise ValueError(f"{path}: {img.dtype} PNG; only 8-bit PNGs are supported")
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        elif img.shape[2] in _FROM_BGR:
            img = cv2.cvtColor(img, _FROM_BGR[img.shape[2]])
        else:  # pragma: no cover - cv2 never decodes 2-channel PNGs
            raise ValueError(f"{path}: {img.shape[2]}-channel PNG not supported")
    return np.ascontiguousarray(img)


def encode_png(image, compression: int = 9) -> bytes:
    """PNG bytes of a uint8 (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) RGB(A) array."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise TypeError(f"write_png: need a uint8 image, got {img.dtype}"
                        " (use float_visual() for float buffers)")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 2:
        bgr = img
    elif img.ndim == 3 and img.shape[2] in _TO_BGR:
        bgr = cv2.cvtColor(np.ascontiguousarray(img), _TO_BGR[img.shape[2]])
    else:
        raise ValueError(f"write_png: need (H, W[, 1|3|4]), got shape {img.shape}")
    if bgr.shape[0] == 0 or bgr.shape[1] == 0:
        raise ValueError(f"write_png: empty image {img.shape}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(bgr),
                           [cv2.IMWRITE_PNG_COMPRESSION, int(compression)])
    if not ok:  # pragma: no cover
        raise OSError("cv2.imencode failed to encode a PNG")
    return buf.tobytes()


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and
    os.replace(), creating parent folders; a reader never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_png(path, image) -> Path:
    """Write a uint8 RGB(A) (or greyscale) NumPy image as PNG; creates the
    parent folders; the write is atomic.  Returns the path."""
    return atomic_write_bytes(path, encode_png(image))
