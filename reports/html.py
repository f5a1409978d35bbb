"""One self-contained HTML page: the summary tables, the failures and the plots
embedded as base64 PNG (no external file, script or style sheet)."""
from __future__ import annotations

import base64
from pathlib import Path

import jinja2
import pandas as pd

from reports.plots import Plot
from reports.tables import NOTE, failures_table, formatted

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
</style></head><body>
<h1>{{ title }}</h1>
<p class="note">{{ about }}</p>
<p class="note">{{ note }}</p>
{% for section in sections %}
<h2>{{ section.dataset }}</h2>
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


def report_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
                title: str) -> str:
    """The page for results `df`, its summary table (tables.summary_table) and the plots
    of plots.write_plots (distribution plots with their dataset, the others under
    "Swept parameters")."""
    sections = []
    for dataset, rows in summary.groupby("dataset", sort=False):
        images = [_image(p) for p in plots if p.dataset == dataset]
        table = formatted(rows.drop(columns=["dataset", "metric"]))
        sections.append({"dataset": dataset, "metric": rows["metric"].iloc[0],
                         "table": table.to_html(index=False, border=0), "images": images})
    sweeps = [_image(p) for p in plots if p.dataset is None]
    failures = failures_table(df)
    return PAGE.render(
        title=title, about=_about(df), note=NOTE, sections=sections, sweeps=sweeps,
        failures=failures.to_html(index=False, border=0) if len(failures) else "")


def write_html(df: pd.DataFrame, summary: pd.DataFrame, plots: list[Plot],
               path: str | Path, title: str) -> Path:
    """Write report_html(...) to `path`."""
    path = Path(path)
    path.write_text(report_html(df, summary, plots, title), encoding="utf-8")
    return path
