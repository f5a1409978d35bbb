"""One self-contained HTML page: the summary tables, the failures and the plots
embedded as base64 PNG (no external file, script or style sheet)."""
from __future__ import annotations

import base64
from pathlib import Path

import jinja2
import pandas as pd

from reports.plots import Plot
from reports.regression import TIME_RATIO, anchor, coverage_line, headline
from reports.tables import NOTE, failures_table, formatted
from reports.verdicts import notable

PAGE = jinja2.Template("""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>
body { font-family: sans-serif; margin: 2em; max-width: 80em; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; }
.note { color: #555; }
.verdict li { margin: 0.2em 0; } .verdict a { color: inherit; }
.regressed { color: #b00; font-weight: bold; } .improved { color: #070; }
.missing, .not-comparable { color: #b00; } .changed, .not-judged { color: #a60; }
.new, .left-out { color: #04a; }
</style></head><body>
<h1>{{ title }}</h1>
{% if verdict %}<section class="verdict" id="verdict">{% if verdict.coverage %}<h2 class="regressed">{{ verdict.coverage }}</h2>
<p class="regressed">Regression check: {{ verdict.title }}</p>{% else %}<h2 class="{{ verdict.css }}">Regression check: {{ verdict.title }}</h2>{% endif %}
<ul>{% for item in verdict.rows %}<li class="{{ item.css }}"><a href="#{{ item.anchor }}">{{ item.text }}</a></li>
{% else %}<li>every cell unchanged, no method slower</li>{% endfor %}</ul>
<p>{{ verdict.counts }}; details in regression.md and regression.csv{% if history %}; <a href="{{ history }}">history of the runs</a>{% endif %}</p></section>
{% endif %}{{ forensics|safe }}<p class="note">{{ about }}</p>
{% if board %}<section id="leaderboard"><h2>Leaderboard: the common support</h2>
<p class="note">{{ board.legend }}</p>
{{ board.glance|safe }}
<figure><img alt="performance profiles" src="data:image/png;base64,{{ board.plot }}"><figcaption>Performance profiles: the share of the datasets on which a method's common-support score is within tau times the best (profiles.csv)</figcaption></figure>
<p>Mean rank over the datasets, with a bootstrap 95% interval (ranks.csv):</p>
{{ board.ranks|safe }}
<details><summary>Every score (leaderboard.csv)</summary>{{ board.full|safe }}</details></section>
{% endif %}<p class="note">{{ note }}</p>
{% for section in sections %}
<h2 id="{{ section.anchor }}">{{ section.dataset }}</h2>
<p>metric: {{ section.metric }}</p>
{{ section.table|safe }}
{% for image in section.images %}<figure><img alt="{{ image.title }}" src="data:image/png;base64,{{ image.data }}"><figcaption>{{ image.title }}</figcaption></figure>
{% endfor %}{% endfor %}
{% if sweeps %}<h2>Swept parameters</h2>
{% for image in sweeps %}<figure><img alt="{{ image.title }}" src="data:image/png;base64,{{ image.data }}"><figcaption>{{ image.title }}</figcaption></figure>
{% endfor %}{% endif %}
{% if failures %}<h2>Failed, skipped and partial trials</h2>
{{ failures|safe }}{% endif %}
</body></html>
""", autoescape=True)


def _image(plot: Plot) -> dict:
    return {"title": plot.title,
            "data": base64.b64encode(Path(plot.path).read_bytes()).decode("ascii")}


def _about(df: pd.DataFrame) -> str:
    """Row count and provenance (versions, commits, schema) of the table."""
    def values(col: str) -> str:
        if col not in df.columns:
            return "-"
        text = {f"{v:g}" if isinstance(v, float) else str(v) for v in df[col].dropna()}
        return ", ".join(sorted(text - {""})) or "-"
    return (f"{len(df)} trials of {df['method'].nunique()} methods on "
            f"{df['dataset'].nunique()} datasets; version {values('version')}; "
            f"commit {values('commit')}; schema {values('schema')}")


def _verdict(table: pd.DataFrame) -> dict:
    """The banner of a verdict table (regression.csv): the rows that are not unchanged,
    worst first, each linking to its dataset's section (speed rows to the banner)."""
    items = []
    for r in notable(table).itertuples():
        numbers = "" if pd.isna(r.difference) else (
            f": x{r.difference + 1:.3g}" if r.metric == TIME_RATIO else
            f": {r.difference:+.3g} ({r.difference / r.baseline:+.1%})" if r.baseline else
            f": {r.difference:+.3g}")
        if r.new_failures > 0 or r.fixed_failures > 0:
            numbers += f", {r.new_failures:g} new / {r.fixed_failures:g} fixed failures"
        if isinstance(getattr(r, "culprit", None), str) and r.culprit:  # reports.bisect
            numbers += f"; culprit {r.culprit[:10]}{r.culprit[40:]}"
        if r.verdict in ("missing", "left out", "not comparable", "not judged"):
            numbers = f": {r.note}"
        where = "speed" if r.metric == TIME_RATIO else f"on {r.dataset}"
        items.append({"css": r.verdict.replace(" ", "-"), "text":
                      f"{r.verdict}: {r.method} {where} ({r.metric}{numbers})",
                      "anchor": "verdict" if r.metric == TIME_RATIO or r.verdict in (
                          "missing", "left out") else anchor("ds", r.dataset)})
    title = headline(table)
    counts = table["verdict"].value_counts()
    return {"title": title, "coverage": coverage_line(table),
            "css": "improved" if title == "passed" else "regressed", "rows": items,
            "counts": ", ".join(f"{n} {v}" for v, n in counts.items()) + " rows"}


def _board(outputs: dict) -> dict:
    """The leaderboard section's parts from reports.leaderboard.load_outputs."""
    from reports.leaderboard import LEGEND, at_a_glance, full_table

    board, ranks = outputs["board"], outputs["ranks"]
    return {"legend": LEGEND.replace("`", ""), "plot": _image(Plot("", outputs["plot"]))["data"],
            "glance": at_a_glance(board).to_html(index=False, border=0),
            "ranks": formatted(ranks).to_html(index=False, border=0),
            "full": full_table(board).to_html(index=False, border=0)}


def report_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
                title: str, verdict: pd.DataFrame | None = None,
                history: str | None = None, forensics: str = "",
                leaderboard: dict | None = None) -> str:
    """The page for results `df`, its summary table (tables.summary_table) and the plots
    of plots.write_plots (distribution plots with their dataset, the others under
    "Swept parameters"); first the regression verdict (a regression.csv table) and the
    link to the history page, when given, then `forensics` (HTML, reports.forensics),
    then the leaderboard (its tables and profile plot: reports.leaderboard.load_outputs),
    when given."""
    sections = []
    for dataset, rows in summary.groupby("dataset", sort=False):
        images = [_image(p) for p in plots if p.dataset == dataset]
        table = formatted(rows.drop(columns=["dataset", "metric"]))
        sections.append({"dataset": dataset, "metric": rows["metric"].iloc[0],
                         "table": table.to_html(index=False, border=0), "images": images,
                         "anchor": anchor("ds", dataset)})
    sweeps = [_image(p) for p in plots if p.dataset is None]
    failures = failures_table(df)
    return PAGE.render(
        title=title, about=_about(df), note=NOTE, sections=sections, sweeps=sweeps,
        failures=failures.to_html(index=False, border=0) if len(failures) else "",
        verdict=None if verdict is None else _verdict(verdict), history=history,
        forensics=forensics, board=None if leaderboard is None else _board(leaderboard))


def write_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
               path: str | Path, title: str, verdict: pd.DataFrame | None = None,
               history: str | None = None, forensics: str = "",
               leaderboard: dict | None = None) -> Path:
    """Write report_html(...) to `path`."""
    path = Path(path)
    path.write_text(report_html(df, summary, plots, title, verdict, history, forensics,
                                leaderboard),
                    encoding="utf-8")
    return path
