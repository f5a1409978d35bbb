"""Forensics of a bisected run: per moved cell, the trial that moved most, before and after.

A run folder's `forensics/` holds, per cell, the reconstruction of that trial at the good
commit and at tonight's (`<dataset>-<method>-<trial>-good.npz`, `...-tonight.npz`: the
trial's sequence and truth in sequence-file keys plus rec_points3d, as `save=true` writes
them) and `forensics.json` (per cell: method, dataset, metric, trial and per side its
commit, status, value and the method's `info`). report.html shows, per cell, the truth and
both reconstructions similarity-aligned to it (the better of the shape and its mirror, as
shape_rms_mirror scores them) as 3-D scatters coloured by each point's error, and the
entries of `info` that differ.
"""
from __future__ import annotations

import base64
import html
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from bench.kernel import file_name, reconstruction_file
from reports.results import load_results

FOLDER = "forensics"
INDEX = "forensics.json"
SIDES = ("good", "tonight")


def keep(dest: Path, run: Path, cells: list, side: str, commit: str) -> None:
    """Copy the worst trial of each of `cells` (reports.nightly.bisect.Cell) from the rerun folder
    `run` into `dest` as the `side` ("good" or "tonight") of its entry in forensics.json."""
    dest.mkdir(parents=True, exist_ok=True)
    index_path = dest / INDEX
    index = json.loads(index_path.read_text()) if index_path.is_file() else {}
    results = load_results(run / "results.csv")
    for c in cells:
        k = c.worst
        row = results[(results["method"] == c.method) & (results["dataset"] == c.dataset)
                      & (results["trial"] == k)].iloc[0]
        src = run / "reconstructions" / reconstruction_file(c.dataset, c.method, k,
                                                            row["config_digest"])
        npz = file_name(f"{c.dataset}-{c.method}-{k}-{side}", ".npz")
        if src.is_file():
            shutil.copy2(src, dest / npz)
        entry = index.setdefault(f"{c.method} on {c.dataset}", dict(
            method=c.method, dataset=c.dataset, metric=c.metric, trial=k))
        value = row[c.metric]
        entry[side] = dict(commit=commit, status=row["status"],
                           value=None if pd.isna(value) else float(value),
                           info=json.loads(row["info"]) if isinstance(row["info"], str)
                           and row["info"] else {},
                           npz=npz if src.is_file() else None)
    index_path.write_text(json.dumps(index, indent=1, sort_keys=True))


def aligned(truth: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(truth, est) both centred and scaled to RMS radius 1, est rotated (or reflected, when
    that fits better) onto truth by least squares (Kabsch); rows not finite in both left
    out. The RMS of the rows' distances is the trial's shape_rms_mirror."""
    keep_rows = np.isfinite(truth).all(axis=1) & np.isfinite(est).all(axis=1)
    g, e = truth[keep_rows], est[keep_rows]
    g, e = g - g.mean(axis=0), e - e.mean(axis=0)
    g, e = g / np.sqrt((g * g).sum(axis=1).mean()), e / np.sqrt((e * e).sum(axis=1).mean())
    u, _, vt = np.linalg.svd(e.T @ g)
    return g, e @ (u @ vt)


def figure(folder: Path, entry: dict, out: Path) -> Path | None:
    """The 3-D scatter of one entry (truth, before, after; colour: each point's distance
    to the truth in RMS radii) as a PNG at `out`; None without both reconstructions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {}
    for side in SIDES:
        name = (entry.get(side) or {}).get("npz")
        if not name or not (folder / name).is_file():
            return None
        data[side] = np.load(folder / name)
    truth = data["good"]["points3d"] if "points3d" in data["good"] else None
    ref_label = "truth"
    if truth is None:  # no 3-D truth: tonight's shape against the good commit's
        truth, ref_label = data["good"]["rec_points3d"], "good commit's shape"
    shapes = {side: aligned(truth, data[side]["rec_points3d"]) for side in SIDES}
    errors = {side: np.linalg.norm(e - g, axis=1) for side, (g, e) in shapes.items()}
    top = max(float(v.max()) for v in errors.values()) or 1.0
    fig = plt.figure(figsize=(14, 4.8))
    panels = [(ref_label, shapes["good"][0], None)] + [
        (f"{'before' if side == 'good' else 'after'}: {entry[side]['commit'][:7]}, "
         f"RMS {np.sqrt((errors[side] ** 2).mean()):.4g}", shapes[side][1], errors[side])
        for side in SIDES]
    for i, (title, pts, err) in enumerate(panels, 1):
        ax = fig.add_subplot(1, 3, i, projection="3d")
        if err is None:
            ax.scatter(*pts.T, s=12, color="0.4")
        else:
            ax.scatter(*shapes["good"][0].T, s=5, color="0.75")
            sc = ax.scatter(*pts.T, s=16, c=err, cmap="viridis", vmin=0, vmax=top)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
    fig.colorbar(sc, ax=fig.axes, shrink=0.7, label=f"point error (distance to the "
                 f"{ref_label}, RMS radii)")
    fig.suptitle(f"{entry['method']} on {entry['dataset']}, trial {entry['trial']}: aligned "
                 f"to the {ref_label} (grey: the {ref_label})", fontsize=11)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out


def info_difference(entry: dict) -> pd.DataFrame:
    """The entries of the two trials' info (and their status and value) that differ."""
    before, after = ((entry.get(s) or {}) for s in SIDES)
    a = dict(before.get("info") or {}, status=before.get("status"), value=before.get("value"))
    b = dict(after.get("info") or {}, status=after.get("status"), value=after.get("value"))
    rows = [dict(key=k, before=a.get(k, ""), after=b.get(k, "")) for k in sorted({*a, *b})
            if a.get(k) != b.get(k)]
    return pd.DataFrame(rows, columns=["key", "before", "after"])


def section(run_folder: Path) -> str:
    """The forensics section of report.html for `run_folder` ('' without forensics)."""
    folder = Path(run_folder) / FOLDER
    if not (folder / INDEX).is_file():
        return ""
    parts = ['<h2 id="forensics">Forensics: the trial that moved most</h2>',
             '<p class="note">Per bisected cell, its trial whose error moved most, rerun at '
             "the good commit (before) and at tonight's (after), saved as NPZ in "
             f"{FOLDER}/; the differing entries of the method's info.</p>"]
    for name, entry in json.loads((folder / INDEX).read_text()).items():
        png = figure(folder, entry, folder / file_name(f"{name}-{entry['trial']}", ".png"))
        parts.append(f"<h3>{html.escape(name)}, trial {entry['trial']} "
                     f"({html.escape(entry['metric'])})</h3>")
        if png is None:
            parts.append("<p>No reconstruction on one side (the trial failed or was "
                         "skipped there).</p>")
        else:
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            parts.append(f'<figure><img alt="{html.escape(name)}: truth, before and after" '
                         f'src="data:image/png;base64,{data}"></figure>')
        diff = info_difference(entry)
        parts.append(diff.to_html(index=False, border=0) if len(diff) else
                     "<p>The two trials' info is the same.</p>")
    return "\n".join(parts)
