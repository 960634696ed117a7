"""What a golden's JSON says besides the image: its tolerance (the fuzzy and the
"over" metric, surfpart_study.compare) and the renderer that made it (GL_RENDERER,
backend, GL_VERSION), read from a context or a dict in any of the spellings
the library uses. The store (surfpart_study.golden.store) reads and writes
the files; this module only normalises and compares."""
from __future__ import annotations

import numpy as np

from surfpart_study import compare as _cmp

_BACKEND_NAMES = {0: "auto", 1: "egl", 2: "osmesa"}


def normalize_tolerance(tol) -> dict:
    """The two image tolerances:

    * fuzzy (end-to-end image goldens): {"max_diff": int 0..255,
      "max_pixels": int >= 0} from a dict or a (max_diff, max_pixels) pair
      (compare_fuzzy, WPT's convention);
    * over (render goldens): {"metric": "over", "levels": [{"threshold": int
      0..255, "max_pixels": int >= 0}, ...]}: for each level at most
      max_pixels pixels differ by more than threshold (compare_over); a
      single {"threshold", "max_pixels"} is one level.
    """
    if isinstance(tol, dict) and tol.get("metric") == "over":
        levels = tol.get("levels")
        if levels is None and "threshold" in tol:
            levels = [{"threshold": tol["threshold"], "max_pixels": tol.get("max_pixels")}]
        out = []
        for lv in levels or []:
            th, mp = (lv.get("threshold"), lv.get("max_pixels")) if isinstance(lv, dict) else (None, None)
            ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (th, mp))
            if not ok or not 0 <= th <= 255 or mp < 0:
                raise ValueError(f"bad tolerance {tol!r}: each level has threshold (int 0..255) "
                                 "and max_pixels (int >= 0)")
            out.append({"threshold": int(th), "max_pixels": int(mp)})
        if not out:
            raise ValueError(f"bad tolerance {tol!r}: 'over' needs levels")
        return {"metric": "over", "levels": out}
    if isinstance(tol, dict):
        try:
            md, mp = tol["max_diff"], tol["max_pixels"]
        except KeyError as exc:
            raise ValueError(f"tolerance {tol!r} lacks {exc.args[0]!r}") from None
    else:
        try:
            md, mp = tol
        except (TypeError, ValueError):
            raise ValueError(f"tolerance must be a dict or a pair, got {tol!r}") from None
    ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (md, mp))
    if not ok or not 0 <= md <= 255 or mp < 0:
        raise ValueError(f"bad tolerance {tol!r}: max_diff is an int 0..255, "
                         "max_pixels an int >= 0")
    return {"max_diff": int(md), "max_pixels": int(mp)}


def tolerance_text(tol: dict) -> str:
    if tol.get("metric") == "over":
        return "over " + ", ".join(f"threshold={lv['threshold']} max_pixels={lv['max_pixels']}"
                                   for lv in tol["levels"])
    return f"max_diff={tol.get('max_diff')} max_pixels={tol.get('max_pixels')}"


def compare_with(image, expected, tol: dict):
    """The compare a tolerance names."""
    if tol.get("metric") == "over":
        return _cmp.compare_over(image, expected,
                                 [(lv["threshold"], lv["max_pixels"]) for lv in tol["levels"]])
    return _cmp.compare_fuzzy(image, expected, tol["max_diff"], tol["max_pixels"])


def _get(obj, *keys):
    for k in keys:
        if isinstance(obj, dict):
            v = obj.get(k)
        else:
            v = getattr(obj, k, None)
        if isinstance(v, bytes):
            v = v.decode("utf-8", "replace")
        if v not in (None, ""):
            return v
    return None


def normalize_renderer_info(info) -> dict:
    """{"renderer", "backend", "gl_version"[, "platform"]} from a dict (or an
    object with attributes) using the names of sp_context_info
    (gl_renderer, gl_version, backend, platform) or the short ones
    (renderer, version)."""
    if info is None:
        info = {}
    renderer = _get(info, "renderer", "gl_renderer", "GL_RENDERER")
    version = _get(info, "gl_version", "version", "GL_VERSION")
    backend = _get(info, "backend", "backend_name")
    platform = _get(info, "platform")
    if isinstance(backend, (int, np.integer)) and not isinstance(backend, bool):
        backend = _BACKEND_NAMES.get(int(backend), str(int(backend)))
    elif backend is not None and not isinstance(backend, str):
        backend = getattr(backend, "name", None) or str(backend)
    out = {
        "renderer": str(renderer) if renderer is not None else "unknown",
        "backend": str(backend).lower() if backend is not None else "unknown",
        "gl_version": str(version) if version is not None else "unknown",
    }
    if platform is not None:
        out["platform"] = str(platform)
    return out


def renderer_info_from(ctx) -> dict:
    """Renderer info of a GL context object, by duck typing: ctx.renderer_info
    or ctx.info (a dict, an object with attributes, or a method returning
    either), else the context's own attributes."""
    for attr in ("renderer_info", "info"):
        v = getattr(ctx, attr, None)
        if callable(v) and not isinstance(v, dict):
            try:
                v = v()
            except TypeError:
                v = None
        if v is not None:
            return normalize_renderer_info(v)
    return normalize_renderer_info(ctx)


def renderer_label(info) -> str:
    """One renderer as known_renderers names it: GL_RENDERER, backend and
    GL_VERSION (llvmpipe's EGL and OSMesa contexts have the same GL_RENDERER)."""
    i = normalize_renderer_info(info)
    return f"{i['renderer']} | {i['backend']} | {i['gl_version']}"
