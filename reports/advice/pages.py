"""advice.md and advice.html: the recommendation and its reasons, where the sequence sits on
the map, the methods against COLMAP, and (with a truth) the check against it."""
from __future__ import annotations

import pandas as pd

from reports.advice.position import NUMERIC
from reports.pages.html import STYLE, escape
from reports.tables import formatted, markdown_table

SHOWN = ("method", "status", "colmap_distance", "measured", "fit_px", "map_mean",
         "map_verdict", "neighbours_best", "recommended")
TRUTH = ("method", "truth_shape_rms_mirror", "truth_verdict", "recommended")
#: A recommended model farther than this from COLMAP's shape (RMS radii) is said to be poor.
POOR = 0.1


def _where(extra: dict) -> pd.DataFrame:
    """A row per axis: the estimate, the nearest grid point's value, the grid's values."""
    pos, point, axes = extra["position"], extra["point"], extra["grid"]["axes"]
    rows = [{"axis": a, "estimate": pos[a] if a == "motion" else f"{pos[a]:.3g}",
             "nearest grid point": f"{point[a]:g}" if a != "motion" else point[a],
             "grid values": ", ".join(f"{v:g}" if a != "motion" else v for v in axes[a])}
            for a in ("motion", *NUMERIC)]
    return pd.DataFrame(rows)


def _sentences(table: pd.DataFrame, extra: dict) -> dict:
    """The page's texts, shared by the Markdown and the HTML."""
    about, pos, fixed = extra["about"], extra["position"], extra["grid"]["fixed"]
    won = extra["recommended"]
    head = (f"Recommended camera model: {won}" if won else "No camera model can be recommended")
    source = (f"COLMAP's incremental mapper on the images themselves (mode images)"
              if about["colmap_mode"] == "images" else
              "COLMAP's incremental mapper on the tracks (mode mapper)")
    k = (" K is COLMAP's own estimate (the data gave none)." if about["K_estimated"] else "")
    made = (f"{about['sequence']}: {about['frames']} frames, {about['points']} tracks. "
            f"The reference is {source}: {pos['registered']} frames registered, "
            f"{pos['placed']} tracks placed, {pos['sigma_px']:.3g} px of noise estimated.{k} "
            f"The methods are scored on the {extra['common']} tracks that COLMAP and every "
            "method that gave a shape reconstructed. Against the closest, a method is "
            f"equivalent within +-{extra['min_effect'] or 0:.3g} RMS radii (the map's minimum "
            "effect, or twice COLMAP's typical error at the nearest grid point when larger: "
            f"{extra['bound']:.3g} on the map).")
    if extra["outside"]:
        where = ("The footage lies OUTSIDE the map's grid: " + "; ".join(extra["outside"])
                 + ". The verdicts shown are those of the nearest grid point, at the edge; "
                 "the map does not decide the recommendation.")
    else:
        where = (f"The nearest grid point of the map is {_point(extra['point'])}; "
                 f"{extra['neighbours']} grid points surround the footage "
                 "(neighbours_best: at how many of them each method is best).")
    grid = (f"The map's sequences have {fixed['frames']} frames of {fixed['points']} points; "
            f"noise is in pixels of its {fixed['image_size'][0]} px wide image, scaled by the "
            f"object's image size ({pos['image_radius_px']:.3g} px of radius here, "
            f"{fixed['image_radius'] * fixed['image_size'][0] / 2:g} px on the map). The "
            f"centroid's depth changes by a factor {pos['depth_change']:.3g} and its image "
            f"moves {pos['drift']:.3g} half-widths across.")
    check = None
    if extra["truth_common"] is not None and won:
        row = table[table["recommended"]]
        verdict = row["truth_verdict"].iloc[0] if len(row) else ""
        good = verdict in ("best", "equivalent")
        check = (f"Checked against the truth (on {extra['truth_common']} common tracks): "
                 f"{won} is {verdict or 'not judged'} by the truth"
                 + (" (the advice holds)." if good else " (the advice does NOT hold).") )
        ct = extra["colmap_truth"]
        if ct is not None:
            check += (f" COLMAP itself: {ct['shape_rms_mirror']:.4g} RMS radii from the true "
                      f"shape, {ct['rot_err_deg']:.3g} degrees from the true rotations.")
    reasons = list(extra["reasons"])
    far = table.loc[table["recommended"], "colmap_distance"]
    if len(far) and far.iloc[0] > POOR:
        reasons.append(f"that is over {POOR:g}: no affine model recovers this footage well, "
                       "and COLMAP's perspective reconstruction (reference.npz) is the better "
                       "shape")
    return dict(head=head, reasons=reasons, made=made, where=where, grid=grid, check=check)


def _point(point: dict) -> str:
    return ", ".join(f"{a}={v:g}" if a != "motion" else f"{a}={v}" for a, v in point.items())


def markdown(table: pd.DataFrame, extra: dict) -> str:
    s = _sentences(table, extra)
    parts = [f"# Advice: {extra['about']['sequence']}", "", f"**{s['head']}.**", "",
             *(f"- {r}." for r in s["reasons"]), "", s["made"], "",
             "## Where the footage sits on the map", "", s["where"], "",
             markdown_table(_where(extra)), "", s["grid"], "",
             "## Every method against COLMAP", "",
             "colmap_distance: the shape's distance to COLMAP's (RMS radii, after the "
             "similarity alignment); measured: its verdict against the closest; fit_px: the "
             "method's own fit; map_mean, map_verdict: the map's mean shape error and "
             "verdict at the nearest grid point.", "",
             markdown_table(_marked(table, SHOWN)), ""]
    if s["check"]:
        parts += ["## Checked against the truth", "", s["check"], "",
                  markdown_table(_marked(table, TRUTH)), ""]
    return "\n".join(parts)


def _marked(table: pd.DataFrame, columns: tuple) -> pd.DataFrame:
    """The columns, `recommended` as yes or blank."""
    out = table[list(columns)].copy()
    out["recommended"] = out["recommended"].map({True: "yes", False: ""})
    return out


def _html_table(table: pd.DataFrame) -> str:
    text = formatted(table)
    head = "".join(f"<th>{escape(c)}</th>" for c in text.columns)
    body = "".join("<tr>" + "".join(f"<td>{escape('' if v is None else v)}</td>" for v in row)
                   + "</tr>\n" for row in text.itertuples(index=False))
    return f"<table><tr>{head}</tr>\n{body}</table>\n"


def html(table: pd.DataFrame, extra: dict) -> str:
    s = _sentences(table, extra)
    title = f"Advice: {extra['about']['sequence']}"
    won = extra["recommended"]
    parts = ['<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>',
             escape(title), "</title>\n", STYLE, "</head><body>\n<h1>", escape(title),
             f'</h1>\n<h2 class="{"improved" if won else "regressed"}">{escape(s["head"])}</h2>\n',
             "<ul>", *(f"<li>{escape(r)}</li>" for r in s["reasons"]), "</ul>\n",
             f'<p class="note">{escape(s["made"])}</p>\n',
             "<h2>Where the footage sits on the map</h2>\n",
             f'<p class="{"regressed" if extra["outside"] else ""}">{escape(s["where"])}</p>\n',
             _html_table(_where(extra)), f'<p class="note">{escape(s["grid"])}</p>\n',
             "<h2>Every method against COLMAP</h2>\n", _html_table(_marked(table, SHOWN))]
    if s["check"]:
        parts += ["<h2>Checked against the truth</h2>\n", f"<p>{escape(s['check'])}</p>\n",
                  _html_table(_marked(table, TRUTH))]
    parts.append("</body></html>\n")
    return "".join(parts)
