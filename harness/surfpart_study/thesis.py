"""The thesis' tables and stated figures, carried in the repository as data
(data/thesis/, each file citing its source):

K. van Kooten, "Particle-Based Fluid Visualisation on the GPU", master's
thesis, Technische Universiteit Eindhoven, August 2006.

    comments, rows = table("table1")      # Table 1 of 3.7.2, rows as dicts of floats
    fact("best_fps_table3")               # 46.38 (3.7.2, Table 3)
"""
import csv
import functools

from surfpart import paths

DATA = paths.ROOT / "data" / "thesis"

# table key -> (file, the hash method the table measures)
TABLES = {
    "table1": ("table1_hash_size.csv", "A"),
    "table2": ("table2_cell_size.csv", "A"),
    "table3": ("table3_cell_size_culled.csv", "A_culled"),
    "table4": ("table4_method_b.csv", "B"),
}


def _read(path):
    comments, lines = [], []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            lines.append(line)
    return comments, list(csv.DictReader(lines))


@functools.lru_cache(maxsize=None)
def _table(key):
    comments, rows = _read(DATA / TABLES[key][0])
    return tuple(comments), tuple({k: float(v) for k, v in r.items()} for r in rows)


def table(key):
    """(comment lines, rows as dicts of floats) of Table 1-4 ("table1" ..
    "table4"), as printed (decimal commas written as points)."""
    if key not in TABLES:
        raise KeyError(f"thesis table {key!r}: one of {', '.join(TABLES)}")
    comments, rows = _table(key)
    return list(comments), [dict(r) for r in rows]


@functools.lru_cache(maxsize=None)
def _facts():
    _, rows = _read(DATA / "facts.csv")
    return {r["key"]: r for r in rows}


def fact(key):
    """A figure the thesis states (data/thesis/facts.csv): a float where the
    value is a number, else the text."""
    row = _facts()[key]
    try:
        return float(row["value"])
    except ValueError:
        return row["value"]


def fact_row(key):
    """The whole row: value, unit, section, statement."""
    return dict(_facts()[key])
