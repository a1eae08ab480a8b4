"""The tracking report as a picture (``report.png``): the flown track coloured by cross-track
error with a colour bar in cm, close-ups in cm around the worst deviation, and the error over
time with the threshold line and the inspection points marked. Drawn with matplotlib from a
``flight.report.TrackingAnalysis``; the numbers are the report's own."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flight.errors import FlightError
from flight.report import TrackingAnalysis
from mapping.interface import CorridorMap
from mapping.render import draw_map, draw_path, save_png

if TYPE_CHECKING:  # matplotlib itself is imported lazily (see report_figure)
    from matplotlib.axes import Axes
    from matplotlib.collections import PathCollection
    from matplotlib.figure import Figure

#: colour map of the flown track by cross-track error (perceptually uniform, readable in grey)
ERROR_CMAP = "viridis"
#: the figure's width (in); its height follows the map's extent (``report_figure``)
FIG_WIDTH_IN = 14.0
#: fixed margins (in) around the axes, sized for the figure's text: the suptitle and the top
#: view's title above the first row; tick labels and the next row's title between rows; tick
#: labels and axis labels at the left and the bottom; the colour bar and its label at the right
_TOP_IN, _BOTTOM_IN, _LEFT_IN, _RIGHT_IN = 0.55, 0.5, 0.75, 0.95
_SUPTITLE_IN = 0.06                    # the suptitle's top below the figure's
_GAPS_IN = (0.55, 0.75, 0.55)         # above the side view, the close-ups, the error plot
_ZOOM_GAP_IN = 0.9                    # between the two close-ups (the right one's y labels)
_CBAR_PAD_IN, _CBAR_W_IN = 0.13, 0.25


def error_axis_top_cm(max_err_cm: float, threshold_cm: float | None) -> float:
    """The error axis' upper end in cm: scaled to the errors (centimetre errors fill the plot),
    stretched to show the threshold line only when it is within twice the largest error (a
    1 m threshold over 4 cm of error would flatten the curve to the floor)."""
    top = max(float(max_err_cm), 0.5)
    if threshold_cm is not None and threshold_cm <= 2.0 * top:
        top = max(top, float(threshold_cm))
    return 1.12 * top


def zoom_window(max_err_m: float) -> float:
    """Half-width (m) of the close-up around the worst deviation: a few times the largest error,
    at least 5 cm, so the plan and the flown line are visibly apart at centimetre errors."""
    return max(3.0 * float(max_err_m), 0.05)


def _scatter_by_error(ax: Axes, xy: np.ndarray, err_cm: np.ndarray, vmax: float, size: float = 4.0) -> PathCollection:
    return ax.scatter(xy[:, 0], xy[:, 1], c=err_cm, cmap=ERROR_CMAP, vmin=0.0, vmax=vmax, s=size, lw=0, zorder=4)


def report_figure(analysis: TrackingAnalysis, corridor_map: CorridorMap | None = None, title: str | None = None,
                  threshold_m: float | None = None) -> tuple[Figure, dict[str, Axes]]:
    """The report picture as a matplotlib figure and its named axes (``top``, ``side``: the whole
    corridor, flown track coloured by cross-track error with a colour bar; ``zoom_top``,
    ``zoom_side``: a close-up in cm around the worst deviation; ``err``: cross-track error over
    time in cm with the threshold line and the inspection points)."""
    import matplotlib  # lazy: matplotlib (~0.5 s) only when a picture is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy, with matplotlib above

    fl, pl = analysis.flown_map, analysis.planned_map
    if analysis.window_map is None:
        raise FlightError("the analysis has no positions of its error samples: compute it with analyse()")
    win = analysis.window_map
    err_cm = 100.0 * np.asarray(analysis.xte)
    vmax = max(float(err_cm.max()), 0.5)
    lo, hi = (corridor_map.bounds[0], corridor_map.bounds[1]) if corridor_map is not None else (np.minimum(fl.min(0), pl.min(0)) - 1,
                                                                    np.maximum(fl.max(0), pl.max(0)) + 1)
    ext = np.maximum(hi - lo, 1e-3)
    width = FIG_WIDTH_IN - _LEFT_IN - _RIGHT_IN  # the overviews fill it at the map's aspect, up to 7 and 4 in high
    heights = [min(max(ext[1] / ext[0] * width, 0.4), 7.0), min(max(ext[2] / ext[0] * width, 0.4), 4.0), 3.9, 3.2]
    fig = plt.figure(figsize=(FIG_WIDTH_IN, sum(heights) + _TOP_IN + sum(_GAPS_IN) + _BOTTOM_IN))
    ax = _add_axes(fig, heights)
    if corridor_map is not None:

        draw_map(ax["top"], ax["side"], corridor_map)
    else:
        ax["top"].set_aspect("equal")
        ax["top"].set_ylabel("y north (m)")
        ax["side"].set_xlabel("x east (m)")
        ax["side"].set_ylabel("z up (m)")
    _draw_overview(ax["top"], ax["side"], analysis, win, err_cm, vmax)
    sc = _draw_zoom(ax["zoom_top"], ax["zoom_side"], analysis, win, err_cm, vmax)
    cb = fig.colorbar(sc, cax=ax["colorbar"])
    cb.set_label("cross-track error (cm)")
    _draw_error_over_time(ax["err"], analysis, threshold_m)
    fig.suptitle(title or f"{analysis.report['plan']}: planned vs flown (colour: cross-track error)",
                 y=1.0 - _SUPTITLE_IN / fig.get_size_inches()[1])
    return fig, ax


def _add_axes(fig: Figure, row_h: list[float]) -> dict[str, Axes]:
    """The five axes and the colour bar's at fixed places: four rows of heights ``row_h`` (in)
    between fixed margins. A fixed layout draws the picture matplotlib's constrained layout drew,
    without measuring every label first (constrained layout took about a second of each
    flight's report, as long as drawing the picture)."""
    w_in, h_in = fig.get_size_inches()
    tops = [h_in - _TOP_IN]
    for h, gap in zip(row_h[:-1], _GAPS_IN, strict=True):
        tops.append(tops[-1] - h - gap)
    x0, x1 = _LEFT_IN, w_in - _RIGHT_IN
    half = (x1 - x0 - _ZOOM_GAP_IN) / 2

    def rect(left: float, top: float, width: float, height: float) -> tuple[float, float, float, float]:
        return left / w_in, (top - height) / h_in, width / w_in, height / h_in

    ax = {"top": fig.add_axes(rect(x0, tops[0], x1 - x0, row_h[0])),
          "side": fig.add_axes(rect(x0, tops[1], x1 - x0, row_h[1])),
          "zoom_top": fig.add_axes(rect(x0, tops[2], half, row_h[2])),
          "zoom_side": fig.add_axes(rect(x1 - half, tops[2], half, row_h[2])),
          "err": fig.add_axes(rect(x0, tops[3], x1 - x0, row_h[3]))}
    bar_bottom = tops[2] - row_h[2]
    bar_h = 0.7 * (tops[0] - bar_bottom)  # centred beside the rows it colours, as a colour bar is
    ax["colorbar"] = fig.add_axes(rect(x1 + _CBAR_PAD_IN, tops[0] - 0.15 * (tops[0] - bar_bottom), _CBAR_W_IN, bar_h))
    return ax


def _draw_overview(top: Axes, side: Axes, analysis: TrackingAnalysis, win: np.ndarray, err_cm: np.ndarray, vmax: float) -> None:

    fl, pl, wp = analysis.flown_map, analysis.planned_map, analysis.waypoints_map
    draw_path(top, side, pl, "planned", color="tab:blue")
    top.plot(fl[:, 0], fl[:, 1], "-", color="0.6", lw=0.8)
    side.plot(fl[:, 0], fl[:, 2], "-", color="0.6", lw=0.8)
    fx = wp[analysis.fixed_index] if analysis.fixed_index else wp[:0]
    w = analysis.report["worst"]["position_map"]
    for a, (i, j) in ((top, (0, 1)), (side, (0, 2))):
        _scatter_by_error(a, win[:, [i, j]], err_cm, vmax, size=3.0)
        a.plot(wp[:, i], wp[:, j], ".", color="tab:blue", ms=4)
        a.plot(fx[:, i], fx[:, j], "D", color="gold", mec="black", ms=6)
        a.plot(w[i], w[j], "x", color="black", ms=10, mew=2)


def _draw_zoom(zt: Axes, zs: Axes, analysis: TrackingAnalysis, win: np.ndarray, err_cm: np.ndarray,
               vmax: float) -> PathCollection:
    """Top and side close-ups centred on the worst sample, in cm from it: at corridor scale a 3 cm
    deviation is a fraction of a pixel."""
    rep = analysis.report
    c = np.asarray(rep["worst"]["position_map"], dtype=float)
    half = zoom_window(rep["worst"]["xte_m"])
    sc = None
    for a, (i, j), name in ((zt, (0, 1), ("x east", "y north")), (zs, (0, 2), ("x east", "z up"))):
        def d(p: np.ndarray, i: int = i, j: int = j) -> np.ndarray:
            cm: np.ndarray = 100.0 * (np.asarray(p)[:, [i, j]] - c[[i, j]])
            return cm
        a.plot(*d(analysis.planned_map).T, "-", color="tab:blue", lw=2.0, label="planned")
        a.plot(*d(analysis.flown_map).T, "-", color="0.6", lw=0.8, label="flown (grey: outside the mission window)")
        sc = _scatter_by_error(a, d(win), err_cm, vmax, size=10.0)
        a.plot(0, 0, "x", color="black", ms=10, mew=2, label="worst cross-track")
        a.plot([], [], "D", color="gold", mec="black", ms=6, label="fixed points (overview)")
        a.set_xlim(-100 * half, 100 * half)
        a.set_ylim(-100 * half, 100 * half)
        a.set_aspect("equal")
        a.grid(True, alpha=0.3)
        a.set_xlabel(f"{name[0]} from the worst point (cm)")
        a.set_ylabel(f"{name[1]} (cm)")
    zt.set_title(f"close-up at the worst cross-track error: {100 * rep['worst']['xte_m']:.1f} cm at "
                 f"t={rep['worst']['t_s']:.1f} s ({rep['worst']['leg_name']})", fontsize=9)
    zt.legend(loc="upper left", fontsize=7)
    assert sc is not None, "both close-ups are drawn"
    return sc


def _draw_error_over_time(err: Axes, analysis: TrackingAnalysis, threshold_m: float | None) -> None:
    e3, eh = 100.0 * analysis.xte, 100.0 * analysis.xte_h
    err.plot(analysis.t, e3, "-", color="tab:red", lw=1, label="cross-track 3-D")
    err.plot(analysis.t, eh, "-", color="tab:orange", lw=0.8, alpha=0.8, label="cross-track horizontal")
    if analysis.px4_t is not None and analysis.px4_metric is not None and analysis.px4_metric.size:
        err.plot(analysis.px4_t, 100.0 * analysis.px4_metric, ":", color="tab:gray", lw=0.8, label="PX4 test metric")
    thr_cm = None if threshold_m is None else 100.0 * float(threshold_m)
    top = error_axis_top_cm(float(e3.max()), thr_cm)
    err.set_ylim(0.0, top)
    if thr_cm is not None:
        if thr_cm <= top:
            err.axhline(thr_cm, color="tab:red", ls="--", lw=1.2, label=f"threshold {thr_cm:.0f} cm")
        else:
            err.annotate(f"threshold {thr_cm:.0f} cm (above this axis)", (0.995, 0.97), xycoords="axes fraction",
                         ha="right", va="top", fontsize=8, color="tab:red")
    k = 0
    for r in analysis.report["waypoints"]:
        if r["kind"] not in ("start", "inspection", "end") or r.get("t_closest_s") is None:
            continue
        k += r["kind"] == "inspection"
        label = f"P{k}" if r["kind"] == "inspection" else r["kind"]
        err.axvline(r["t_closest_s"], color="goldenrod", lw=0.8, alpha=0.8)
        err.annotate(label, (r["t_closest_s"], 0.99), xycoords=("data", "axes fraction"), ha="center", va="top",
                     fontsize=7, color="goldenrod")
    err.set_xlabel("time since arming (s)")
    err.set_ylabel("cross-track error (cm)")
    err.grid(True, alpha=0.3)
    err.legend(loc="upper left", fontsize=7)


def save_report_png(analysis: TrackingAnalysis, path: str | Path, corridor_map: CorridorMap | None = None, title: str | None = None,
                    threshold_m: float | None = None) -> Path:
    """``report_figure`` written as a PNG."""
    fig, _ = report_figure(analysis, corridor_map=corridor_map, title=title, threshold_m=threshold_m)
    return save_png(fig, path, dpi=100)
