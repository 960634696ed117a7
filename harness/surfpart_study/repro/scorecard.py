"""The reproduction scorecard's rows and rules (`surfpart repro all`,
surfpart_study.repro.run_all): one row per result of the thesis'
3.7 and of the figures it states elsewhere: the claim, our measure, our
number per variant ("corrected", the default; "thesis", the method as
printed) where they differ, and a verdict that a rule of this module
computes from the numbers (RULES lists them), never a fixed text.

A row is a dict with keys result, section, claim, quoted, measure, ours
(variant -> text), verdict (one of VERDICTS), cause; `Row` builds one.
A quoted claim is always a text of data/thesis/claims.csv, looked up by its
key (`quote`), so the scorecard cannot invent a quotation. The figure rows
come from repro figures: each Figure's `rows` (a figure without them gets
one row "not measured").
"""
from dataclasses import asdict, dataclass, field

from .. import thesis
from .tables_fps import _rho

VERDICTS = ("reproduced", "reproduced in direction only", "not reproduced", "not measured")
RATIO_TOL = 0.15        # a ratio (or a number) is reproduced within 15 % of the thesis'
VALUE_TOL_PCT = 10.0    # a table column is reproduced when every row is within 10 % ...
VALUE_TOL_ABS = 1.0     # ... or, for percentages, within 1 point
RHO_SHAPE = 0.8         # an fps column is reproduced with Spearman rho >= 0.8 ...
DEV_SHAPE = 0.15        # ... and every normalised row within 0.15 of the thesis'
SAME_RATIO = 0.9        # "more or less the same": slowest / fastest >= 0.9
RULES = [
    f"a ratio or stated number: *reproduced* within {100 * RATIO_TOL:.0f} % of the thesis' value; "
    "*in direction only* on the same side of 1 for a ratio (faster or slower alike; a plain number has "
    "no direction); "
    "else *not reproduced*",
    f"a table column: *reproduced* when every row is within {VALUE_TOL_PCT:g} % of the printed value "
    f"(percent columns: or {VALUE_TOL_ABS:g} point); *in direction only* when our rows have the printed "
    "order (Spearman rho > 0 over three rows or more); else *not reproduced*",
    f"an fps column, each row divided by its table's best row: *reproduced* with Spearman rho >= "
    f"{RHO_SHAPE} against the thesis' order and every row within {DEV_SHAPE} of the thesis' normalised "
    "value; *in direction only* with rho > 0; else *not reproduced*",
    f"'more or less the same': slowest / fastest >= {SAME_RATIO}",
    "an optimum (the cell size of the best row): *reproduced* at the stated cell or the next row; "
    "*in direction only* when the fps still falls towards the small cells (the CPU end); else *not*",
    "the collision percentages Eq 53 cannot reproduce: always *not reproduced*; the cause is the "
    "candidate that fits (repro/collisions.py's rule) or, where none fits, 'not reproducible' with the "
    "evidence",
]


@dataclass
class Row:
    result: str
    section: str
    claim: str
    quoted: bool
    measure: str
    ours: dict = field(default_factory=dict)
    verdict: str = "not measured"
    cause: str = ""

    def as_dict(self):
        d = asdict(self)
        assert d["verdict"] in VERDICTS, d["verdict"]
        return d


def claims():
    """data/thesis/claims.csv: key -> {section, where, text}, the thesis'
    exact words."""
    _, rows = thesis._read(thesis.DATA / "claims.csv")
    return {r["key"]: r for r in rows}


def quote(key):
    """(text, section) of a carried claim."""
    c = claims()[key]
    return c["text"], c["section"]


def quoted_row(key, result, **kw):
    text, section = quote(key)
    return Row(result=result, section=section, claim=text, quoted=True, **kw)


# ------------------------------------------------------------------ the rules

def verdict_ratio(ours, theirs, pivot=1.0, tol=RATIO_TOL):
    if ours is None:
        return "not measured"
    if abs(ours / theirs - 1.0) <= tol:
        return "reproduced"
    if pivot is not None and (ours - pivot) * (theirs - pivot) > 0:
        return "reproduced in direction only"
    return "not reproduced"


def verdict_values(ours, theirs, percent=False):
    """Rule 2 over a column (lists of numbers)."""
    from_rows = []
    for o, t in zip(ours, theirs):
        if t is None or o is None:
            continue
        from_rows.append((percent and abs(o - t) <= VALUE_TOL_ABS) or
                         (t != 0 and abs(o - t) / abs(t) * 100.0 <= VALUE_TOL_PCT))
    if from_rows and all(from_rows):
        return "reproduced"
    pairs = [(o, t) for o, t in zip(ours, theirs) if o is not None and t is not None]
    rho = _rho([p[0] for p in pairs], [p[1] for p in pairs])
    if rho is not None and rho > 0:
        return "reproduced in direction only"
    return "not reproduced"


def verdict_shape(rho, max_dev):
    if rho is None:
        return "not measured"
    if rho >= RHO_SHAPE and max_dev is not None and max_dev <= DEV_SHAPE:
        return "reproduced"
    return "reproduced in direction only" if rho > 0 else "not reproduced"


def verdict_optimum(ours_cell, stated_cell, cells, fps_small_end, fps_best):
    i, j = cells.index(ours_cell), cells.index(stated_cell)
    if abs(i - j) <= 1:
        return "reproduced"
    return "reproduced in direction only" if fps_small_end < fps_best else "not reproduced"


def counts(rows):
    return {v: sum(1 for r in rows if r["verdict"] == v) for v in VERDICTS}


def _f(v, nd=2):
    return "-" if v is None else f"{v:.{nd}f}"
