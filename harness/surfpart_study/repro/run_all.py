"""`surfpart repro all --out DIR`: runs the fps measure of Tables 1-4
(surfpart_study.bench.table_frames), `repro tables` with it and `repro
figures`, and writes DIR/REPRODUCTION.md and DIR/scorecard.json (docs=True:
docs/REPRODUCTION.md too) from the rows of surfpart_study.repro.scorecard_rows.
"""
import datetime
import json
from pathlib import Path

from surfpart import paths

from ..bench import table_frames
from . import figures as figures_mod
from . import tables as tables_mod
from . import tables_fps
from .scorecard import RULES, VERDICTS, Row, counts
from .scorecard_rows import claim_rows, collision_rows, figure_rows, fps_rows, table_rows


def _md_cell(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def markdown(rows, meta):
    c = counts(rows)
    L = ["# Reproduction scorecard: van Kooten 2006, 3.7 and the stated numbers", "",
         f"Written by `surfpart repro all --out DIR{' --quick' if meta['quick'] else ''}` "
         f"({meta['date']}; {meta['renderer']}; {'quick, reduced sizes' if meta['quick'] else 'full sizes'}). "
         "Frame rates are compared by shape (each row over its table's best row, rank correlation), "
         "never in absolute terms: the thesis ran on a GeForce 6800GT beside a Pentium 4, ours on Mesa's "
         "llvmpipe on the CPU cores that also build the hash.", "",
         f"**{c['reproduced']} reproduced, {c['reproduced in direction only']} reproduced in direction "
         f"only, {c['not reproduced']} not reproduced, {c['not measured']} not measured** "
         f"({len(rows)} rows).", "",
         "Verdicts come from the numbers by these rules (harness/surfpart_study/repro/scorecard.py):", ""]
    L += [f"- {r}" for r in RULES] + ["",
          "Variants: *corrected* is the default; *thesis* runs the method as printed (scene.variant, "
          "docs/DEVIATIONS.md); one number where they agree. A claim in quotation marks is the thesis' "
          "exact words (data/thesis/claims.csv); one without them is a paraphrase.", ""]
    sections = []
    for r in rows:
        if r["section"] not in sections:
            sections.append(r["section"])
    for sec in sections:
        L += [f"## {sec}", "", "| result | thesis' claim | our measure | ours | verdict |",
              "| --- | --- | --- | --- | --- |"]
        for r in rows:
            if r["section"] != sec:
                continue
            claim = f"\"{r['claim']}\"" if r["quoted"] else r["claim"]
            ours = "; ".join(f"{k}: {v}" for k, v in r["ours"].items())
            verdict = r["verdict"] + (f", because {r['cause']}" if r["cause"] else "")
            L.append("| " + " | ".join(_md_cell(x) for x in (r["result"], claim, r["measure"], ours,
                                                              f"*{verdict}*")) + " |")
        L.append("")
    L += [line.replace("### ", "## ") for line in tables_fps.balance_lines(meta["fps"])]
    L += ["## Where the numbers come from", "",
          f"- tables, fps, collision causes: `{meta['tables_dir']}/report.md` (and the normalised Figures "
          "23-25 there)",
          f"- figures: `{meta['figures_dir']}/report.md`" if meta["figures_dir"] else
          "- figures: not run in this invocation", ""]
    return "\n".join(L)


def repro_all(out, backend=None, quick=False, figures=None, docs=False, repeats=None, seed=0):
    """Runs everything and writes DIR/REPRODUCTION.md and DIR/scorecard.json
    (docs=True: docs/REPRODUCTION.md too). figures: None = every figure,
    () = none (the test suite), or names of figures.FIGURES' functions.
    Returns the rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fps = table_frames.measure(backend=backend, quick=quick, repeats=repeats)
    tres = tables_mod.repro_tables(out / "tables", seed=seed, fps=fps)
    figs, fig_dir = [], None
    if figures != ():
        fig_dir = out / "figures"
        figs = figures_mod.repro_figures(fig_dir, backend=backend, quick=quick,
                                         only=list(figures) if figures else None)
    rows = (table_rows(tres) + fps_rows(tres, fps) + claim_rows(tres, fps) + collision_rows(tres)
            + figure_rows(figs, ran=figures))
    rows = [r.as_dict() if isinstance(r, Row) else dict(r) for r in rows]
    for r in rows:
        assert r["verdict"] in VERDICTS, r
    meta = {"quick": bool(quick), "date": datetime.date.today().isoformat(),
            "renderer": fps["header"][2].removeprefix("- Renderer: "),
            "tables_dir": f"{out.name}/tables", "fps": tres["fps"], "figures_dir": f"{out.name}/figures" if fig_dir else None}
    text = markdown(rows, meta)
    (out / "REPRODUCTION.md").write_text(text)
    (out / "scorecard.json").write_text(json.dumps({"counts": counts(rows), "rows": rows}, indent=1))
    if docs:
        (paths.ROOT / "docs" / "REPRODUCTION.md").write_text(text)
    return rows
