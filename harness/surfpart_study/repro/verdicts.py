"""Scorecard rows of the measured figures (consumed by `repro all`,
docs/REPRODUCTION.md): plain dicts with the keys of ROW_KEYS. The verdict
comes from the numbers by `judge`, never written by hand: each claim is a
list of checks "value exceeds other" in the claim's direction, judged per
variant; the row takes the best variant's verdict and says which."""
import math

VERDICTS = ("reproduced", "reproduced in direction only", "not reproduced")
ROW_KEYS = ("result", "section", "claim", "quoted", "measure", "ours", "verdict", "cause")


def judge(checks):
    """The verdict of a list of (name, value, other, margin) checks, each
    reading "value exceeds other" (the claim's direction): all hold by the
    factor `margin` (value > margin x other) -> "reproduced"; all hold in
    sign (value > other) -> "reproduced in direction only"; else "not
    reproduced". A NaN fails its check. Returns (verdict, the failed or
    weak checks as text)."""
    weak, failed = [], []
    for name, a, b, margin in checks:
        a, b = float(a), float(b)
        if not (math.isfinite(a) and math.isfinite(b)) or not a > b:
            failed.append(f"{name}: {a:.3g} vs {b:.3g} (needs >)")
        elif not a > margin * b:
            weak.append(f"{name}: {a:.3g} vs {b:.3g} (> but not {margin:g}x)")
    if failed:
        return VERDICTS[2], "; ".join(failed + weak)
    if weak:
        return VERDICTS[1], "; ".join(weak)
    return VERDICTS[0], ""


def row(result, section, claim, quoted, measure, ours, checks, cause=""):
    """One scorecard row. ours: {variant: text}; checks: {variant: judge's
    list}. The verdict is the best variant's; `cause` (the measured cause
    of a verdict short of reproduced) goes before the failed checks of every
    variant."""
    per = {v: judge(c) for v, c in checks.items()}
    order = sorted(per, key=lambda v: VERDICTS.index(per[v][0]))
    verdict = per[order[0]][0]
    if len(per) > 1:
        verdict_by = ", ".join(f"{v}: {per[v][0]}" for v in order)
        ours = {**ours, "verdicts": verdict_by}
    why = "; ".join(f"{v}: {per[v][1]}" for v in order if per[v][1])
    text = "" if verdict == VERDICTS[0] else "; ".join(x for x in (cause, why) if x)
    return {"result": result, "section": section, "claim": claim, "quoted": bool(quoted), "measure": measure,
            "ours": dict(ours), "verdict": verdict, "cause": text}
