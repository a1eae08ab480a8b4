"""Pictures of a map for people: a top view and a side view, with points and paths drawn on.

Walls, floors and ceilings are occupied everywhere, so a plain max-projection would be solid
black. Each view instead shades the *number* of occupied voxels along the line of sight: a
floor or ceiling adds one or two, a wall, pipe or support run along the view adds many.
Used by ``corridor map show``, the planner's and the flight report's PNGs.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mapping.interface import CorridorMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _shade(counts: np.ndarray) -> np.ndarray:
    return np.log1p(counts.astype(np.float32))


def new_figure(m: CorridorMap, rows: int = 2, extra_rows: int = 0, width: float = 14.0) -> tuple[Figure, list[Axes]]:
    import matplotlib  # lazy: matplotlib (~0.5 s) only when a picture is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy, with matplotlib above

    ext = m.bounds[1] - m.bounds[0]
    top_h = max(ext[1] / ext[0] * width, 2.0)
    side_h = max(ext[2] / ext[0] * width, 1.6)
    heights = [top_h, side_h] + [3.0] * extra_rows
    fig, axes = plt.subplots(rows + extra_rows, 1, figsize=(width, sum(heights) + 1.2),
                             gridspec_kw={"height_ratios": heights}, squeeze=False)
    return fig, [a[0] for a in axes]


def draw_map(ax_top: Axes, ax_side: Axes, m: CorridorMap) -> None:
    (x0, y0, z0), (x1, y1, z1) = m.bounds
    top, side = m.projection(2), m.projection(1)
    ax_top.imshow(_shade(top).T, origin="lower", extent=(x0, x1, y0, y1),
                  cmap="Greys", aspect="equal", interpolation="nearest")
    ax_top.set_ylabel("y north (m)")
    ax_top.set_title(f"{m.name}: top view (shade = occupied voxels per column)")
    ax_side.imshow(_shade(side).T, origin="lower", extent=(x0, x1, z0, z1),
                   cmap="Greys", aspect="equal", interpolation="nearest")
    ax_side.set_xlabel("x east (m)")
    ax_side.set_ylabel("z up (m)")
    ax_side.set_title("side view (looking north)")


def draw_points(ax_top: Axes, ax_side: Axes, start: np.ndarray | None = None, points: np.ndarray | None = None,
                end: np.ndarray | None = None) -> None:
    for ax, (i, j) in ((ax_top, (0, 1)), (ax_side, (0, 2))):
        if start is not None:
            ax.plot(start[i], start[j], "o", color="red", ms=9, label="start", zorder=5)
        if points is not None and len(points):
            p = np.asarray(points)
            ax.plot(p[:, i], p[:, j], "D", color="gold", mec="black", ms=8, label="inspection", zorder=5)
            for k, q in enumerate(p):
                ax.annotate(str(k + 1), (q[i], q[j]), textcoords="offset points", xytext=(4, 4), fontsize=8)
        if end is not None:
            ax.plot(end[i], end[j], "o", color="limegreen", mec="black", ms=9, label="end", zorder=5)
    ax_top.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)


def draw_path(ax_top: Axes, ax_side: Axes, path: np.ndarray, label: str, color: str = "tab:blue", **kw: Any) -> None:
    p = np.asarray(path)
    ax_top.plot(p[:, 0], p[:, 1], "-", color=color, label=label, lw=1.5, **kw)
    ax_side.plot(p[:, 0], p[:, 2], "-", color=color, lw=1.5, **kw)


#: zlib level of the PNGs written here: level 1 writes the same pixels in a fraction of the
#: default (6) level's time (0.3 s of a flight report's 1400 x 1200 picture), for a file about a
#: sixth larger
PNG_COMPRESS_LEVEL = 1


def save_png(fig: Figure, path: str | Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG at ``dpi`` (fast zlib level: ``PNG_COMPRESS_LEVEL``) and close it."""
    import matplotlib.pyplot as plt  # lazy: matplotlib only when a picture is drawn

    fig.savefig(path, dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    plt.close(fig)
    return Path(path)


def save_map_png(m: CorridorMap, path: str | Path, start: np.ndarray | None = None, points: np.ndarray | None = None,
                 end: np.ndarray | None = None) -> Path:
    fig, (top, side) = new_figure(m)
    draw_map(top, side, m)
    draw_points(top, side, start, points, end)
    fig.tight_layout()
    return save_png(fig, path, dpi=110)
