"""Small multiples drawn fast: a grid of panels of unit cells in one matplotlib Axes.

Every panel's cells, frame and labels go into a few collections of that one Axes, and
the labels (cell texts, tick labels, titles) are glyph outlines in one PathCollection:
an Axes per panel, a Text per label and a layout engine would cost a second or more per
figure of a thousand cells (about 1 ms per Text drawn, 13 ms per Axes made).
Coordinates are in cells: cell (xi, yi) of panel (i, j) is centred on its `origin` plus
(xi, yi); panel rows count from the top.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.path import Path
from matplotlib.textpath import TextPath
from matplotlib.transforms import Affine2D

#: Points between a panel's edge and its tick labels, and between those and the axis name.
PAD = 2.0
#: Font sizes (points) of the panels' titles and tick labels.
TITLE = 7
TICK = 6


class Multiples:
    """rows x cols panels of nx x ny cells of `cell` inches (w, h), `gap` inches apart
    (w, h), inside fixed margins (left, right, top, bottom; inches), the side margins
    widened alike to make the figure `min_width` inches wide at least."""

    def __init__(self, rows: int, cols: int, nx: int, ny: int, cell: tuple[float, float],
                 gap: tuple[float, float], margins: tuple[float, float, float, float],
                 min_width: float = 0.0):
        self.rows, self.cols, self.nx, self.ny = rows, cols, nx, ny
        self.gx, self.gy = gap[0] / cell[0], gap[1] / cell[1]  # in cells
        left, right, top, bottom = margins
        inner = cell[0] * (cols * nx + (cols - 1) * self.gx)
        widen = max(0.0, min_width - inner - left - right) / 2
        left, right = left + widen, right + widen
        width = left + right + inner
        height = top + bottom + cell[1] * (rows * ny + (rows - 1) * self.gy)
        self.fig = Figure(figsize=(width, height))
        self.ax = self.fig.add_axes((left / width, bottom / height,
                                     1 - (left + right) / width, 1 - (top + bottom) / height))
        self.ax.set_axis_off()
        self.ax.set_xlim(-0.5, cols * (nx + self.gx) - self.gx - 0.5)
        self.ax.set_ylim(-0.5, rows * (ny + self.gy) - self.gy - 0.5)

    def origin(self, i: int, j: int) -> tuple[float, float]:
        """The centre of cell (0, 0) of panel (i, j)."""
        return j * (self.nx + self.gx), (self.rows - 1 - i) * (self.ny + self.gy)

    def cells(self, centres: list[tuple[float, float]], **style) -> PolyCollection:
        """One collection of unit cells around `centres` (PolyCollection style)."""
        squares = [[(x - 0.5, y - 0.5), (x + 0.5, y - 0.5), (x + 0.5, y + 0.5),
                    (x - 0.5, y + 0.5)] for x, y in centres]
        return self.ax.add_collection(PolyCollection(squares, **style), autolim=False)

    def labels(self, at: list[tuple[float, float]], texts: list[str], size: float,
               ha: str = "center", va: str = "center", rotation: float = 0,
               shift: tuple[float, float] = (0, 0), colors="black") -> None:
        """Texts (font size in points) anchored at `at` (cells), aligned ha (left, center,
        right) and va (baseline, center: of the capitals, top) before turning by
        `rotation` degrees, then moved by `shift` points; colors: one, or one per text.
        Blank texts are left out (matplotlib has no outline of them)."""
        drawn = [k for k, t in enumerate(texts) if t.strip()]
        if not drawn:
            return
        if not isinstance(colors, str):
            colors = [colors[k] for k in drawn]
        paths = [_outline(texts[k], size, ha, va, rotation, shift) for k in drawn]
        points = Affine2D().scale(1 / 72) + self.fig.dpi_scale_trans
        self.ax.add_collection(PathCollection(
            paths, offsets=np.asarray([at[k] for k in drawn], dtype=float),
            offset_transform=self.ax.transData,
            transform=points, facecolors=colors, edgecolors="none", clip_on=False,
            snap=False),  # (snapped to pixels, a stem like I's can vanish)
            autolim=False)

    def frames(self, titles: list[str], xs: list[str], ys: list[str], x: str, y: str) -> None:
        """Each panel's frame, title (titles: row by row) and tick labels (the levels xs,
        ys), and the axis names x, y along the bottom row and the first column."""
        corners = [self.origin(i, j) for i in range(self.rows) for j in range(self.cols)]
        self.ax.add_collection(PolyCollection(
            [[(x0 - 0.5, y0 - 0.5), (x0 + self.nx - 0.5, y0 - 0.5),
              (x0 + self.nx - 0.5, y0 + self.ny - 0.5), (x0 - 0.5, y0 + self.ny - 0.5)]
             for x0, y0 in corners], facecolors="none", edgecolors="black", linewidths=0.8,
            clip_on=False), autolim=False)
        self.labels([(x0 + (self.nx - 1) / 2, y0 + self.ny - 0.5) for x0, y0 in corners],
                    titles, TITLE, va="baseline", shift=(0, 3))
        self.labels([(x0 + k, y0 - 0.5) for x0, y0 in corners for k in range(self.nx)],
                    xs * len(corners), TICK, ha="right", rotation=90, shift=(0, -PAD))
        self.labels([(x0 - 0.5, y0 + k) for x0, y0 in corners for k in range(self.ny)],
                    ys * len(corners), TICK, ha="right", shift=(-PAD, 0))
        below = PAD * 2 + max(_width(t, TICK) for t in xs)
        aside = PAD * 3 + max(_width(t, TICK) for t in ys)  # (and a descender)
        bottom = [self.origin(self.rows - 1, j) for j in range(self.cols)]
        self.labels([(x0 + (self.nx - 1) / 2, y0 - 0.5) for x0, y0 in bottom], [x] * len(bottom),
                    TITLE, va="top", shift=(0, -below))
        first = [self.origin(i, 0) for i in range(self.rows)]
        self.labels([(x0 - 0.5, y0 + (self.ny - 1) / 2) for x0, y0 in first], [y] * len(first),
                    TITLE, va="baseline", rotation=90, shift=(-aside, 0))


def cell_width(width: float, nx: int, titles: list[str]) -> float:
    """`width` inches, or wider so that a panel of nx cells is as wide as its longest
    title."""
    return max(width, (max(_width(t, TITLE) for t in titles) / 72 + 0.1) / nx)


@lru_cache(maxsize=4096)
def _glyphs(text: str, size: float) -> tuple[Path, float, float]:
    """The outline of `text` at `size` points and its left and right ends, those of its
    control points (Path.get_extents solves every curve for its extrema: 1 ms a text)."""
    path = TextPath((0, 0), text, size=size, prop=FontProperties())
    x = path.vertices[path.codes != Path.CLOSEPOLY, 0]
    return path, float(x.min()), float(x.max())


def _cap(size: float) -> float:
    """The height of the capitals at `size` points."""
    path = _glyphs("H", size)[0]
    return float(path.vertices[:, 1].max())


def _width(text: str, size: float) -> float:
    if not text.strip():
        return 0.0
    _, x0, x1 = _glyphs(text, size)
    return x1 - x0


@lru_cache(maxsize=4096)
def _outline(text: str, size: float, ha: str, va: str, rotation: float,
             shift: tuple[float, float]) -> Path:
    """The glyph outline of `text` in points, aligned, turned and moved (see labels)."""
    path, x0, x1 = _glyphs(text, size)
    dx = {"left": -x0, "center": -(x0 + x1) / 2, "right": -x1}[ha]
    dy = {"baseline": 0.0, "center": -_cap(size) / 2, "top": -_cap(size)}[va]
    move = Affine2D().translate(dx, dy).rotate_deg(rotation).translate(*shift)
    return move.transform_path(path)
