"""One self-contained HTML page: the summary tables, the failures and the plots
embedded as base64 PNG (no external file, script or style sheet)."""
from __future__ import annotations

import base64
from pathlib import Path

import pandas as pd

from reports.compare import MIN_EFFECT
from reports.pages.plots import Plot
from reports.nightly.regression import TIME_RATIO, anchor, coverage_line, headline
from reports.tables import NOTE, failures_table, formatted
from reports.verdicts import notable

STYLE = """<style>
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
</style>"""
#: The unit of each error metric, as the pages state it.
UNITS = {"shape_rms": "the object's RMS radii", "shape_rms_mirror": "the object's RMS radii",
         "rot_err_deg": "degrees", "fit_px": "pixels", "reproj_px": "pixels",
         "truth_px": "pixels"}
#: What HTML gives special meaning, as jinja2's autoescape writes it (this page was a
#: jinja2 template; writing it here spares the report process importing jinja2, 0.03 s).
ESCAPES = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;", "'": "&#39;", '"': "&#34;"})


def escape(value) -> str:
    """`value` as HTML text."""
    return str(value).translate(ESCAPES)


def _figure(image: dict) -> str:
    title = escape(image["title"])
    return (f'<figure><img alt="{title}" src="data:image/png;base64,{image["data"]}">'
            f"<figcaption>{title}</figcaption></figure>\n")


def _verdict_html(verdict: dict, history: str | None) -> str:
    """The banner of a verdict (_verdict's parts), with the link to the history page."""
    title = escape(verdict["title"])
    head = (f'<h2 class="regressed">{escape(verdict["coverage"])}</h2>\n'
            f'<p class="regressed">Regression check: {title}</p>' if verdict["coverage"] else
            f'<h2 class="{escape(verdict["css"])}">Regression check: {title}</h2>')
    items = "".join(f'<li class="{escape(r["css"])}"><a href="#{escape(r["anchor"])}">'
                    f'{escape(r["text"])}</a></li>\n' for r in verdict["rows"])
    link = f'; <a href="{escape(history)}">history of the runs</a>' if history else ""
    return (f'<section class="verdict" id="verdict">{head}\n'
            f'<ul>{items or "<li>every cell unchanged, no method slower</li>"}</ul>\n'
            f'<p>{escape(verdict["counts"])}; details in regression.md and regression.csv'
            f"{link}</p></section>\n")


def _board_html(board: dict) -> str:
    """The leaderboard section (_board's parts)."""
    return ('<section id="leaderboard"><h2>Leaderboard: the common support</h2>\n'
            f'<p class="note">{escape(board["legend"])}</p>\n'
            f'<p class="note"><b>Support: {escape(board["support"])}</b></p>\n{board["glance"]}\n'
            '<figure><img alt="performance profiles" src="data:image/png;base64,'
            f'{board["plot"]}"><figcaption>Performance profiles: the share of the datasets on '
            "which a method's ranked score is within tau times the best "
            f"(profiles.csv; {escape(board['support'])})</figcaption></figure>\n<p>Mean rank "
            f"over the datasets, with a bootstrap 95% interval (ranks.csv; "
            f"{escape(board['support'])}):</p>\n{board['ranks']}\n<details><summary>"
            f"Every score (leaderboard.csv)</summary>{board['full']}</details></section>\n")


def _comparison_html(comparison: dict) -> str:
    """The paired comparison of a two-method table (reports.compare.of_two_methods)."""
    a, b, metric = (escape(comparison[k]) for k in ("a", "b", "metric"))
    table = formatted(comparison["table"]).to_html(index=False, border=0)
    return (f'<section id="comparison"><h2>Paired comparison: {a} vs {b}</h2>\n'
            f'<p class="note">{metric} ({escape(UNITS.get(comparison["metric"], ""))}), lower is '
            "better; diff = mean of (a - b) over the trials paired by dataset, trial and "
            "seed, failures counting as inf; 95% bootstrap interval; verdict against the "
            f"minimum effect {MIN_EFFECT:g}: as <code>python -m reports compare FOLDER --a "
            f"'{a}' --b '{b}' --metric {metric}</code> gives it.</p>\n{table}"
            "</section>\n")


def page(title: str, about: str, note: str, sections: list[dict], sweeps: list[dict],
         failures: str, verdict: dict | None = None, history: str | None = None,
         forensics: str = "", board: dict | None = None,
         comparison: dict | None = None) -> str:
    """The whole page; `failures`, `forensics` and the tables of `sections` and `board`
    are HTML already, every other text is escaped here."""
    parts = ['<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>',
             escape(title), "</title>\n", STYLE, "</head><body>\n<h1>", escape(title),
             "</h1>\n", _verdict_html(verdict, history) if verdict else "", forensics,
             f'<p class="note">{escape(about)}</p>\n', _board_html(board) if board else "",
             _comparison_html(comparison) if comparison else "",
             f'<p class="note">{escape(note)}</p>\n']
    for s in sections:
        parts += [f'\n<h2 id="{escape(s["anchor"])}">{escape(s["dataset"])}</h2>\n'
                  f'<p>metric: {escape(s["metric"])} '
                  f'({escape(UNITS.get(s["metric"], ""))})</p>\n{s["table"]}\n',
                  *map(_figure, s["images"])]
    parts += ["\n", "<h2>Swept parameters</h2>\n" if sweeps else "", *map(_figure, sweeps),
              "\n", f"<h2>Failed, skipped and partial trials</h2>\n{failures}" if failures
              else "", "\n</body></html>"]
    return "".join(parts)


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
    def count(n: int, what: str) -> str:
        return f"{n} {what}{'' if n == 1 else 's'}"

    return (f"{count(len(df), 'trial')} of {count(df['method'].nunique(), 'method')} on "
            f"{count(df['dataset'].nunique(), 'dataset')}; version {values('version')}; "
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
        if isinstance(getattr(r, "culprit", None), str) and r.culprit:  # reports.nightly.bisect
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
    """The leaderboard section's parts from reports.leaderboard.board.load_outputs."""
    from reports.leaderboard.board import LEGEND, at_a_glance, full_table, support_note

    board, ranks = outputs["board"], outputs["ranks"]
    return {"legend": LEGEND.replace("`", ""), "plot": _image(Plot("", outputs["plot"]))["data"],
            "support": support_note(board),
            "glance": at_a_glance(board).to_html(index=False, border=0),
            "ranks": formatted(ranks).to_html(index=False, border=0),
            "full": full_table(board).to_html(index=False, border=0)}


def report_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
                title: str, verdict: pd.DataFrame | None = None,
                history: str | None = None, forensics: str = "",
                leaderboard: dict | None = None, comparison: dict | None = None) -> str:
    """The page for results `df`, its summary table (tables.summary_table) and the plots
    of plots.write_plots (distribution plots with their dataset, the others under
    "Swept parameters"); first the regression verdict (a regression.csv table) and the
    link to the history page, when given, then `forensics` (HTML, reports.nightly.forensics),
    then the leaderboard (its tables and profile plot: reports.leaderboard.board.load_outputs),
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
    return page(
        title=title, about=_about(df), note=NOTE, sections=sections, sweeps=sweeps,
        failures=failures.to_html(index=False, border=0) if len(failures) else "",
        verdict=None if verdict is None else _verdict(verdict), history=history,
        forensics=forensics, board=None if leaderboard is None else _board(leaderboard),
        comparison=comparison)


def write_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
               path: str | Path, title: str, verdict: pd.DataFrame | None = None,
               history: str | None = None, forensics: str = "",
               leaderboard: dict | None = None, comparison: dict | None = None) -> Path:
    """Write report_html(...) to `path`."""
    path = Path(path)
    path.write_text(report_html(df, summary, plots, title, verdict, history, forensics,
                                leaderboard, comparison),
                    encoding="utf-8")
    return path
