"""The failure report of one `golden check` run: OUT_DIR/report.html, one page
a person reads (pytest-mpl's summary page is the model): every failing
golden with expected, actual and diff side by side, its metric values and
its tolerance; the passing ones in a table below. OUT_DIR/results.json
holds {name: {kind, passed}} of the same run (for the mutants study).

Images are linked by relative path (the failure images check() writes
beside the page), so the folder can be copied or attached as a CI artefact.
"""
from __future__ import annotations

import datetime as _dt
import html
import json
import math
import os
from pathlib import Path

from surfpart_study import compare as _cmp

from .store import tolerance_text

PAGE = "report.html"

_CSS = """body{font-family:sans-serif;margin:1.5em;max-width:1400px}
h2{margin-top:2em;border-bottom:1px solid #ccc} .fail{color:#b00} .pass{color:#070}
table{border-collapse:collapse} td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}
figure{display:inline-block;margin:0 1em 0 0} figure img{image-rendering:pixelated;width:320px;border:1px solid #999}
pre{background:#f6f6f6;padding:.5em;white-space:pre-wrap}"""


def _fmt(v):
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.4g}"
    return html.escape(str(v))


def _image_metrics(res) -> dict:
    m = {"pixels over tolerance": res.diff_pixels, "max channel difference": res.max_diff,
         "PSNR dB": res.psnr}
    files = getattr(res, "files", {}) or {}
    if "actual" in files and "expected" in files:
        try:
            m["SSIM"] = _cmp.ssim(_cmp.read_png(files["actual"]), _cmp.read_png(files["expected"]))
        except (OSError, ValueError):
            pass
    return m


def write(out_dir, results, renderer: str, command: str = "") -> Path:
    """results: [(name, kind, result or None, error text or None)]."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    page = out / PAGE
    fails = [r for r in results if r[2] is None or not r[2].passed]
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    h = [f"<!doctype html><meta charset=utf-8><title>golden check: {len(fails)} failed</title>",
         f"<style>{_CSS}</style>",
         f"<h1>golden check: <span class={'fail' if fails else 'pass'}>{len(results) - len(fails)} "
         f"passed, {len(fails)} failed</span></h1>",
         f"<p>renderer <b>{html.escape(renderer)}</b>, {now}"
         + (f"<br>command <code>{html.escape(command)}</code>" if command else "") + "</p>",
         "<p>What each kind guards and how the tolerances were set: docs/GOLDENS.md. "
         "Update a golden only with <code>.venv/bin/surfpart golden update NAME</code> and say "
         "why (and the change it prints) in the commit message.</p>"]
    for name, kind, res, err in fails:
        h.append(f"<h2 class=fail id={html.escape(name)}>{html.escape(name)} ({html.escape(kind)})</h2>")
        if res is None:
            h.append(f"<pre>{html.escape(err or 'failed')}</pre>")
            continue
        if kind == "pipeline":
            h.append("<table><tr><th>metric</th><th>value</th><th>bound</th><th></th></tr>")
            for what, v, b, ok in res.checks:
                h.append(f"<tr><td>{html.escape(what)}</td><td>{_fmt(v)}</td><td>{html.escape(b)}</td>"
                         f"<td class={'pass' if ok else 'fail'}>{'ok' if ok else 'OUT'}</td></tr>")
            h.append("</table>")
        else:
            h.append(f"<p>tolerance: <b>{html.escape(tolerance_text(res.tolerance))}</b> "
                     f"(from {html.escape(str(res.golden_path))})</p><table>")
            for k, v in _image_metrics(res).items():
                h.append(f"<tr><td>{html.escape(k)}</td><td>{_fmt(v)}</td></tr>")
            h.append("</table><p>")
            files = getattr(res, "files", {}) or {}
            for key in ("expected", "actual", "diff"):
                if key in files:
                    rel = os.path.relpath(files[key], out)
                    h.append(f"<figure><a href='{html.escape(rel)}'><img src='{html.escape(rel)}'></a>"
                             f"<figcaption>{key}</figcaption></figure>")
            h.append("</p>")
        h.append(f"<pre>{html.escape(res.message)}</pre>")
    passed = [r for r in results if r[2] is not None and r[2].passed]
    if passed:
        h.append("<h2 class=pass>passed</h2><table><tr><th>golden</th><th>kind</th><th>result</th></tr>")
        for name, kind, res, _ in passed:
            first = res.message.splitlines()[0] if res.message else ""
            h.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(kind)}</td>"
                     f"<td>{html.escape(first)}</td></tr>")
        h.append("</table>")
    _cmp.atomic_write_bytes(page, "\n".join(h).encode("utf-8"))
    summary = {name: {"kind": kind, "passed": bool(res is not None and res.passed)}
               for name, kind, res, _ in results}
    _cmp.atomic_write_bytes(out / "results.json", json.dumps(summary, indent=1).encode("utf-8"))
    return page
