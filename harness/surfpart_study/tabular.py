"""Rows of numbers out: one CSV writer and one Markdown table for every
report (repro, bench, longrun)."""
import csv
from pathlib import Path


def cell(v, digits=4):
    """A value as the tables show it: floats to `digits` significant digits,
    None as an empty cell."""
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def write_csv(path, rows, columns=None, digits=None):
    """rows: dicts (the columns: their keys in first-seen order, or
    `columns`); a missing key or None is an empty cell; with `digits`,
    floats are written to that many significant digits, else in full."""
    rows = list(rows)
    path = Path(path)
    if not rows and not columns:
        path.write_text("")
        return path
    keys = list(columns or dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(keys)
        for r in rows:
            w.writerow([(cell(r.get(k), digits) if digits else ("" if r.get(k) is None else r.get(k)))
                        for k in keys])
    return path


def markdown_table(rows, keys=None):
    rows = list(rows)
    if not rows:
        return "(no rows)\n"
    keys = keys or list(dict.fromkeys(k for r in rows for k in r))
    out = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    for r in rows:
        out.append("| " + " | ".join(cell(r.get(k, "")) for k in keys) + " |")
    return "\n".join(out) + "\n"
