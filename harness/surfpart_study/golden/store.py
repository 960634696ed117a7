"""The golden-image store: golden/NAME.png + golden/NAME.json.

A golden is only ever written by an explicit request (update(), update_all(),
`surfpart golden update`, or pytest --update-goldens); check() on a
missing golden raises GoldenMissing and says which command creates it.

NAME.json holds:
    name        the golden's name (file stem)
    renderer    GL_RENDERER of the context that made it
    backend     the context backend ("egl", "osmesa", ...)
    gl_version  GL_VERSION
    tolerance   {"max_diff": int, "max_pixels": int}: the compare_fuzzy
                tolerance (WPT fuzzy convention, see surfpart_study.compare) that
                check() applies -- the stored one, always
    size        [width, height]
    channels    3 or 4
    created     ISO date (UTC) of the update
    command     the command that produced it
    note        free text
(platform, when the renderer info has one, is stored too.)

Goldens are regenerated through a registry of producers:

    from surfpart_study.golden.store import register

    @register("default-scene", tolerance={"max_diff": 2, "max_pixels": 40},
              description="the default scene, 256x256")
    def default_scene(ctx):
        return render(ctx, ...)          # uint8 (H, W, 3|4) RGB(A)

The shipped producers are in surfpart_study.golden.cases (importing it
registers them); the command line (surfpart_study.golden.cli) imports it.

Tests use assert_golden(name, image, renderer_info, request); under
`pytest --update-goldens` it updates instead of checking.

GOLDEN_DIR and OUT_DIR are read at call time, so tests can monkeypatch them;
every function also takes root= (golden folder) and/or out_dir=.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from surfpart import paths
from surfpart_study import compare as _cmp
from surfpart_study.compare import Result
from surfpart_study.golden.metadata import (compare_with, normalize_renderer_info, normalize_tolerance,
                                             renderer_info_from, renderer_label, tolerance_text)

GOLDEN_DIR = paths.ROOT / "golden"
OUT_DIR = paths.ROOT / "test-output" / "golden"

PYTHON = ".venv/bin/python"
CLI_UPDATE = ".venv/bin/surfpart golden update {name}"
PYTEST_UPDATE = PYTHON + " -m pytest {nodeid} --update-goldens"

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

__all__ = [
    "GOLDEN_DIR", "OUT_DIR",
    "GoldenError", "GoldenMissing", "GoldenMismatch",
    "GoldenUpdateError", "GoldenResult", "GoldenChange", "Producer",
    "check", "update", "load", "list_goldens", "golden_paths",
    "register", "producers", "update_all", "format_changes",
    "assert_golden", "renderer_info_from", "renderer_label", "record_pass",
    "normalize_tolerance", "tolerance_text", "compare_with",
]


# ----------------------------------------------------------------- errors

class GoldenError(AssertionError):
    """Base of the golden store's failures (an AssertionError, so pytest
    reports it as a test failure)."""


class GoldenMissing(GoldenError):
    """There is no golden (or no metadata) for the name; nothing was created."""


class GoldenMismatch(GoldenError):
    """assert_golden: the image does not match its golden within tolerance."""

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result


class GoldenUpdateError(RuntimeError):
    """update_all: some producers failed.  .changes holds what was written,
    .errors {name: exception} what failed."""

    def __init__(self, message, changes, errors):
        super().__init__(message)
        self.changes = changes
        self.errors = errors


# ---------------------------------------------------------------- records

@dataclass
class GoldenResult(Result):
    """check()'s Result, plus what the golden store knows."""

    name: str = ""
    golden_path: Path | None = None
    metadata: dict = field(default_factory=dict, repr=False)
    tolerance: dict = field(default_factory=dict)
    renderer_mismatch: str | None = None   # text when the renderer differs

    def __bool__(self) -> bool:
        return bool(self.passed)


@dataclass
class GoldenChange:
    """What update() did to one golden.

    status: "new" (no golden before), "changed" (pixels differ),
    "metadata" (same pixels, json changed), "unchanged" (nothing written).
    max_diff / diff_pixels / psnr compare the new image with the old golden
    (None for "new", or when the sizes differ: see size_change).
    """

    name: str
    status: str
    max_diff: int | None = None
    diff_pixels: int | None = None
    psnr: float | None = None
    size_change: str | None = None
    old_renderer: str | None = None
    renderer: str | None = None
    tolerance: dict = field(default_factory=dict)
    png: Path | None = None
    json: Path | None = None
    text: str | None = None      # a non-image golden's own description

    def describe(self) -> str:
        if self.text is not None:
            return f"{self.name}: {self.status}, {self.text}"
        tol = f"tolerance {tolerance_text(self.tolerance)}"
        if self.status == "new":
            s = f"{self.name}: new golden ({tol}) on {self.renderer!r}"
        elif self.status == "unchanged":
            s = f"{self.name}: unchanged"
        elif self.status == "metadata":
            s = f"{self.name}: pixels identical, metadata updated ({tol})"
        elif self.size_change:
            s = f"{self.name}: changed, size {self.size_change}"
        else:
            p = "inf" if self.psnr is None or math.isinf(self.psnr) else f"{self.psnr:.2f}"
            s = (f"{self.name}: changed, max_diff {self.max_diff}, {self.diff_pixels} "
                 f"pixels differ, PSNR {p} dB ({tol})")
        if self.status != "new" and self.old_renderer is not None \
                and self.old_renderer != self.renderer:
            s += f"; renderer {self.old_renderer!r} -> {self.renderer!r}"
        return s

    def __str__(self) -> str:
        return self.describe()


@dataclass
class Producer:
    name: str
    fn: Callable
    tolerance: dict | None
    description: str
    module: str
    kind: str = "image"      # "image" (end to end), "render" (stored state), "pipeline" (state space)


# ---------------------------------------------------------------- helpers

def _root(root) -> Path:
    return Path(root) if root is not None else Path(GOLDEN_DIR)


def _out(out_dir) -> Path:
    return Path(out_dir) if out_dir is not None else Path(OUT_DIR)


def _check_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"bad golden name {name!r}: use letters, digits, '_', '-', '.'"
                         " (starting with a letter or digit)")
    return name


def golden_paths(name: str, root=None) -> tuple[Path, Path]:
    """(png, json) paths of golden NAME."""
    r = _root(root)
    _check_name(name)
    return r / f"{name}.png", r / f"{name}.json"


def _read_meta(path: Path) -> dict:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise GoldenError(f"golden metadata {path} is unreadable: {exc}") from exc
    if not isinstance(meta, dict):
        raise GoldenError(f"golden metadata {path} is not a JSON object")
    return meta


def _as_image(image, what="image") -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise TypeError(f"{what}: goldens are uint8 RGB(A) images, got {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))):
        raise ValueError(f"{what}: need (H, W, 3|4) (or greyscale), got shape {a.shape}")
    return a


def _today() -> str:
    return _dt.datetime.now(_dt.timezone.utc).date().isoformat()


def _update_hint(name: str, nodeid: str | None = None) -> str:
    lines = []
    if nodeid:
        lines.append("    " + PYTEST_UPDATE.format(nodeid=shlex.quote(nodeid)))
    lines.append("    " + CLI_UPDATE.format(name=name)
                 + ("" if name in _REGISTRY else
                    "   (needs a producer registered in harness/surfpart_study/golden/cases.py)"))
    return "\n".join(lines)


# ---------------------------------------------------------------- store

def load(name: str, root=None) -> tuple[np.ndarray, dict]:
    """(image, metadata) of golden NAME; GoldenMissing when either file is absent."""
    png, js = golden_paths(name, root)
    if not png.is_file():
        raise GoldenMissing(f"golden {name!r} is missing: no {png}")
    if not js.is_file():
        raise GoldenMissing(f"golden {name!r} has no metadata: {png} exists, {js} does not")
    return _cmp.read_png(png), _read_meta(js)


def list_goldens(root=None) -> list[dict]:
    """Metadata of every golden in the store (sorted by name); entries whose
    PNG or json is missing/unreadable carry an "error" key."""
    r = _root(root)
    if not r.is_dir():
        return []
    names = sorted({p.stem for p in r.glob("*.png")} | {p.stem for p in r.glob("*.json")})
    out = []
    for n in names:
        if not _NAME_RE.match(n):
            continue
        png, js = r / f"{n}.png", r / f"{n}.json"
        entry: dict = {"name": n}
        if js.is_file():
            try:
                entry.update(_read_meta(js))
                entry["name"] = n
            except GoldenError as exc:
                entry["error"] = str(exc)
        else:
            entry["error"] = f"no metadata {js.name}"
        if entry.get("kind") == "pipeline":
            if not (r / f"{n}.npz").is_file():
                entry["error"] = f"no state {n}.npz"
        elif not png.is_file():
            entry["error"] = f"no image {png.name}"
        out.append(entry)
    return out


def check(name: str, image, renderer_info: dict | None = None, default_tolerance=None,
          out_dir=None, *, root=None, nodeid: str | None = None) -> GoldenResult:
    """Compare `image` with golden NAME using compare_fuzzy and the tolerance
    stored in NAME.json (default_tolerance only when the json has none;
    exact if neither).

    * missing golden -> raises GoldenMissing (nothing is created); the actual
      image is written to OUT_DIR/NAME-actual.png for inspection and the
      message gives the exact update command;
    * renderer differs from the stored one -> still compared, and said in
      the message (and result.renderer_mismatch);
    * mismatch -> write_failure() into out_dir (default OUT_DIR) and the
      message lists the actual / expected / diff / side-by-side paths.
    On a pass, stale failure files for NAME in out_dir are removed.
    """
    img = _as_image(image, f"golden {name!r} actual")
    png, js = golden_paths(name, root)
    out = _out(out_dir)
    cur = normalize_renderer_info(renderer_info)

    if not png.is_file() or not js.is_file():
        actual_path = _cmp.write_png(out / f"{_cmp._safe_name(name)}-actual.png", img)
        what = (f"no golden image {png}" if not png.is_file()
                else f"{png} exists but its metadata {js} does not")
        raise GoldenMissing(
            f"golden {name!r} is missing ({what}). Goldens are never created implicitly.\n"
            f"The rendered image is at {actual_path}; if it is right, create the golden with:\n"
            f"{_update_hint(name, nodeid)}")

    expected = _cmp.read_png(png)
    meta = _read_meta(js)
    if "tolerance" in meta and meta["tolerance"] is not None:
        try:
            tol = normalize_tolerance(meta["tolerance"])
        except ValueError as exc:
            raise GoldenError(f"golden metadata {js}: {exc}") from None
        tol_src = js.name
    elif default_tolerance is not None:
        tol, tol_src = normalize_tolerance(default_tolerance), "default_tolerance"
    else:
        tol, tol_src = {"max_diff": 0, "max_pixels": 0}, "exact (no tolerance stored)"

    r = compare_with(img, expected, tol)

    stored_renderer = meta.get("renderer")
    mismatch = None
    if stored_renderer is not None and cur["renderer"] != stored_renderer:
        mismatch = (f"renderer differs: golden made on {stored_renderer!r} "
                    f"(backend {meta.get('backend')}, GL {meta.get('gl_version')}), "
                    f"now {cur['renderer']!r} (backend {cur['backend']}, GL {cur['gl_version']})")

    head = f"golden {name!r} ({png}), tolerance {tolerance_text(tol)} from {tol_src}"
    lines = [f"{head}: {r.message}"]
    if mismatch:
        lines.append(mismatch)

    res = GoldenResult(passed=r.passed, max_diff=r.max_diff, diff_pixels=r.diff_pixels,
                       psnr=r.psnr, first_bad=r.first_bad, message="", channel=r.channel,
                       mask=r.mask, name=name, golden_path=png, metadata=meta,
                       tolerance=tol, renderer_mismatch=mismatch)
    if not r.passed:
        paths = _cmp.write_failure(out, name, img, expected, r)
        res.files = dict(paths)
        lines += [f"  actual:       {paths['actual']}",
                  f"  expected:     {paths['expected']}",
                  f"  diff:         {paths['diff']}",
                  f"  side-by-side: {paths['side_by_side']}",
                  "If the new image is right, update the golden with:",
                  _update_hint(name, nodeid)]
    else:
        for p in _cmp.failure_paths(out, name).values():
            try:
                p.unlink()
            except (FileNotFoundError, IsADirectoryError, PermissionError):
                pass
    res.message = "\n".join(lines)
    if not r.passed:
        _cmp.atomic_write_bytes(res.files["message"], (res.message + "\n").encode("utf-8"))
    return res


def record_pass(name: str, renderer_info, *, root=None) -> bool:
    """Add the renderer to NAME.json's known_renderers (after a passing
    check: `surfpart golden check --record`). True when it was added."""
    js = _root(root) / f"{_check_name(name)}.json"
    meta = _read_meta(js)
    label = renderer_label(renderer_info)
    known = list(meta.get("known_renderers") or [])
    if label in known:
        return False
    meta["known_renderers"] = known + [label]
    _cmp.atomic_write_bytes(js, _dump_meta(meta).encode("utf-8"))
    return True


def update(name: str, image, renderer_info: dict | None, tolerance, command: str,
           note: str = "", *, root=None, kind: str = "image") -> GoldenChange:
    """Write golden NAME (png + json), explicitly.  Returns a GoldenChange
    that compares the new image with the old golden (if any).  When pixels
    and metadata (apart from `created`) are unchanged nothing is written."""
    img = _as_image(image, f"golden {name!r}")
    png, js = golden_paths(name, root)
    tol = normalize_tolerance(tolerance)
    info = normalize_renderer_info(renderer_info)
    h, w = img.shape[:2]
    channels = 1 if img.ndim == 2 else img.shape[2]
    meta = {
        "name": name,
        "kind": kind,
        "renderer": info["renderer"],
        "backend": info["backend"],
        "gl_version": info["gl_version"],
        "tolerance": tol,
        "size": [int(w), int(h)],
        "channels": int(channels),
        "created": _today(),
        "command": str(command),
        "note": str(note or ""),
        "known_renderers": [renderer_label(info)],
    }
    if "platform" in info:
        meta["platform"] = info["platform"]

    change = GoldenChange(name=name, status="new", renderer=info["renderer"],
                          tolerance=tol, png=png, json=js)
    old_img = old_meta = None
    if png.is_file():
        try:
            old_img = _cmp.read_png(png)
        except (OSError, ValueError):
            old_img = None
    if js.is_file():
        try:
            old_meta = _read_meta(js)
        except GoldenError:
            old_meta = None
    if old_meta is not None:
        change.old_renderer = old_meta.get("renderer")

    write_png = True
    if old_img is not None:
        if old_img.shape != img.shape:
            change.status = "changed"
            change.size_change = (f"{old_img.shape[1]}x{old_img.shape[0]} -> {w}x{h}"
                                  if old_img.shape[:2] != img.shape[:2] else
                                  f"channels {_chan(old_img)} -> {channels}")
        else:
            r = _cmp.compare_exact(img, old_img)
            change.max_diff, change.diff_pixels, change.psnr = r.max_diff, r.diff_pixels, r.psnr
            if r.passed:
                write_png = False
                if old_meta is not None:   # the same pixels pass where they passed
                    meta["known_renderers"] = list(dict.fromkeys(
                        list(old_meta.get("known_renderers") or []) + meta["known_renderers"]))
                same_meta = old_meta is not None and \
                    {k: v for k, v in old_meta.items() if k != "created"} == \
                    {k: v for k, v in meta.items() if k != "created"}
                change.status = "unchanged" if same_meta else "metadata"
            else:
                change.status = "changed"
    if change.status == "unchanged":
        return change
    if write_png:
        _cmp.write_png(png, img)
    data = _dump_meta(meta)
    _cmp.atomic_write_bytes(js, data.encode("utf-8"))
    return change


def _dump_meta(meta: dict) -> str:
    """JSON with one top-level key a line (small values kept on their line)."""
    body = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v, ensure_ascii=False)}"
                       for k, v in meta.items())
    return "{\n" + body + "\n}\n"


def _chan(img: np.ndarray) -> int:
    return 1 if img.ndim == 2 else img.shape[2]


# ------------------------------------------------------------- registry

_REGISTRY: dict[str, Producer] = {}
# kind -> (check(name, output, info, root=) -> result with .passed/.message,
#          update(name, output, info, command, note, root=) -> GoldenChange):
# goldens that are not images (pipeline_cases registers "pipeline").
KIND_HANDLERS: dict[str, tuple[Callable, Callable]] = {}


def register_kind(kind: str, check_fn: Callable, update_fn: Callable) -> None:
    KIND_HANDLERS[kind] = (check_fn, update_fn)


def register(name: str, tolerance=None, description: str = "", kind: str = "image"):
    """Decorator: register fn(ctx) -> uint8 image as the producer of golden
    NAME, with the tolerance update_all() stores (None: keep the stored one,
    else exact).  Registering a different function under a taken name is a
    ValueError; re-registering the same function (module reload) replaces it."""
    _check_name(name)
    tol = normalize_tolerance(tolerance) if tolerance is not None else None

    def deco(fn):
        if not callable(fn):
            raise TypeError(f"register({name!r}): {fn!r} is not callable")
        old = _REGISTRY.get(name)
        qual = (getattr(fn, "__module__", None), getattr(fn, "__qualname__", None))
        if old is not None and (old.module, getattr(old.fn, "__qualname__", None)) != qual:
            raise ValueError(f"golden producer {name!r} is already registered by "
                             f"{old.module}.{getattr(old.fn, '__qualname__', old.fn)}")
        doc = description or (fn.__doc__ or "").strip().split("\n")[0]
        _REGISTRY[name] = Producer(name, fn, tol, doc, qual[0] or "?", kind)
        return fn

    return deco


def producers() -> dict[str, Producer]:
    """The registry {name: Producer}: what has been registered so far (the
    shipped producers register when surfpart_study.golden.cases is
    imported)."""
    return dict(_REGISTRY)


def update_all(ctx, names=None, renderer_info: dict | None = None, *, root=None,
               note: str = "", command: str | None = None) -> list[GoldenChange]:
    """Regenerate goldens NAMES (default: every registered one) with their
    producers on GL context `ctx` and return a GoldenChange per golden (the
    measured difference against the old golden, for the commit message;
    format_changes() makes the text).  The tolerance stored is the
    producer's, else the one already stored, else exact.  Unknown names
    raise KeyError before anything is rendered; failing producers do not
    stop the others and raise GoldenUpdateError at the end."""
    regs = producers()
    if names:
        unknown = [n for n in names if n not in regs]
        if unknown:
            raise KeyError(f"no golden producer for {', '.join(unknown)}; "
                           f"registered: {', '.join(sorted(regs)) or '(none)'}")
        todo = list(dict.fromkeys(names))
    else:
        todo = sorted(regs)
    info = normalize_renderer_info(renderer_info if renderer_info is not None
                                   else renderer_info_from(ctx))
    changes: list[GoldenChange] = []
    errors: dict[str, BaseException] = {}
    for n in todo:
        p = regs[n]
        try:
            img = p.fn(ctx)
            if p.kind in KIND_HANDLERS:
                changes.append(KIND_HANDLERS[p.kind][1](
                    n, img, info, command or CLI_UPDATE.format(name=n), note or p.description,
                    root=root))
                continue
            tol = p.tolerance or _stored_tolerance(n, root) or {"max_diff": 0, "max_pixels": 0}
            changes.append(update(n, img, info, tol,
                                  command or CLI_UPDATE.format(name=n),
                                  note or p.description, root=root, kind=p.kind))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors[n] = exc
    if errors:
        text = "; ".join(f"{n}: {type(e).__name__}: {e}" for n, e in errors.items())
        raise GoldenUpdateError(f"{len(errors)} golden producer(s) failed: {text}",
                                changes, errors)
    return changes


def _stored_tolerance(name: str, root=None) -> dict | None:
    _, js = golden_paths(name, root)
    if not js.is_file():
        return None
    try:
        t = _read_meta(js).get("tolerance")
        return normalize_tolerance(t) if t is not None else None
    except (GoldenError, ValueError):
        return None


def format_changes(changes) -> str:
    """One line per GoldenChange, e.g. for a commit message."""
    return "\n".join(c.describe() for c in changes) if changes else "no goldens updated"


# ------------------------------------------------------------------ pytest

def _update_requested(request) -> bool:
    if request is None:
        return False
    try:
        return bool(request.config.getoption("--update-goldens", default=False))
    except (ValueError, AttributeError):
        return False


# (name, kind, result or None, error text) of every assert_golden check in
# this process: the pytest golden tests write report.html from it.
SESSION_RESULTS: list = []


def assert_golden(name: str, image, renderer_info: dict | None, request=None, *,
                  default_tolerance=None, root=None, out_dir=None, note: str = ""):
    """For tests: check() and raise GoldenMismatch (an AssertionError) with
    check()'s message when the image does not match; GoldenMissing when
    there is no golden.  `request` is pytest's fixture: when pytest runs
    with --update-goldens the golden is written instead (tolerance: the
    registered producer's, else the stored one, else default_tolerance,
    else exact) and the GoldenChange is returned; otherwise the passing
    GoldenResult is returned."""
    __tracebackhide__ = True
    nodeid = getattr(getattr(request, "node", None), "nodeid", None)
    if _update_requested(request):
        prod = producers().get(name)
        tol = ((prod.tolerance if prod else None) or _stored_tolerance(name, root)
               or (normalize_tolerance(default_tolerance) if default_tolerance is not None
                   else {"max_diff": 0, "max_pixels": 0}))
        cmd = (PYTEST_UPDATE.format(nodeid=shlex.quote(nodeid)) if nodeid
               else PYTHON + " -m pytest --update-goldens")
        change = update(name, image, renderer_info, tol, cmd, note, root=root)
        print(f"[golden] {change.describe()}")
        return change
    kind = producers()[name].kind if name in _REGISTRY else "image"
    try:
        res = check(name, image, renderer_info, default_tolerance, out_dir, root=root,
                    nodeid=nodeid)
    except GoldenError as exc:
        SESSION_RESULTS.append((name, kind, None, str(exc)))
        raise
    SESSION_RESULTS.append((name, kind, res, None))
    if not res.passed:
        raise GoldenMismatch(res.message, res)
    return res
