"""Plotting toolkit shared by the run and comparison figures: matplotlib's object API with the
Agg canvas (no pyplot state, works headless), swing shading, per-leg panels, touchdown marks.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsloco.studies.log_analysis import layout, swing_intervals

KIND_COLOURS = {"early": "C2", "nominal": "C0", "late": "C3", "blind": "C4", "step-up": "C1",
                "unknown": "0.4"}
"""Colour of a touchdown's mark by its kind."""


def envelope_rows(x: np.ndarray, y: np.ndarray, lo: float, hi: float, columns: int) -> np.ndarray | None:
    """Rows of a line (x non-decreasing) that draw it as it looks at `columns` pixels across
    [lo, hi]: in each pixel column its first and last point and its smallest and largest y, in
    their order, so every extreme and every step the line makes is still drawn. None when
    nothing can be dropped (fewer points than columns, x not sorted, non-finite data)."""
    n = len(x)
    if n <= 4 * columns or not hi > lo or not (np.isfinite(x).all() and np.isfinite(y).all()):
        return None
    if (np.diff(x) < 0).any():
        return None
    col = np.floor((x - lo) * (columns / (hi - lo))).astype(np.int64)
    starts = np.flatnonzero(np.diff(col)) + 1
    starts = np.concatenate(([0], starts))
    group = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))
    keep = (y == np.minimum.reduceat(y, starts)[group]) | (y == np.maximum.reduceat(y, starts)[group])
    keep[starts] = True
    keep[np.append(starts[1:] - 1, n - 1)] = True
    rows = np.flatnonzero(keep)
    return rows if len(rows) < n else None


def thin_lines(fig: Figure, dpi: float) -> None:
    """Drop the points of the figure's plain lines that no pixel can show (`envelope_rows`):
    a long run's lines have many more points than the figure has pixels across, and drawing
    them (and placing a legend clear of them) is most of a figure's time."""
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines()
                 if ln.get_marker() in (None, "None", "", " ") and ln.get_linestyle() not in ("None", "", " ")]
        if not lines:
            continue
        lo, hi = ax.get_xlim()  # autoscaled from every artist, before any line changes
        columns = int(np.ceil(fig.get_figwidth() * dpi))  # wider than any axes, whatever the layout
        ax.set_xlim(lo, hi)
        ax.set_autoscalex_on(False)
        y_lim = ax.get_ylim()
        ax.set_ylim(*y_lim)  # the same limits as from all the points
        for ln in lines:
            x, y = np.asarray(ln.get_xdata(), dtype=float), np.asarray(ln.get_ydata(), dtype=float)
            if x.shape != y.shape or x.ndim != 1:
                continue
            rows = envelope_rows(x, y, lo, hi, columns)
            if rows is not None:
                ln.set_data(x[rows], y[rows])


def save(fig: Figure, path: Path, dpi: int) -> Path:
    """Write `fig` as a PNG at `path` and return the path (its lines thinned to what the
    pixels show, `thin_lines`)."""
    FigureCanvasAgg(fig)  # no pyplot: the figure is freed with `fig`
    thin_lines(fig, dpi)
    fig.savefig(path, dpi=dpi)
    return path


def shade(ax, spans) -> None:
    """Swing periods [start, end) as dashed boxes behind the data."""
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, facecolor="0.92", edgecolor="0.45", linestyle="--", linewidth=0.8,
                   zorder=0, label="swing" if k == 0 else None)


def shade_contact_swings(ax, log: dict[str, Any], leg: int) -> None:
    """The leg's swings from the `contact` channel, shaded grey (nothing without it)."""
    if "contact" not in log:
        return
    for k, (a, b) in enumerate(swing_intervals(log["t"], log["contact"][:, leg])):
        ax.axvspan(a, b, color="0.85", zorder=0, label="swing" if k == 0 else None)


def per_leg(title: str, ylabel: str, draw: Callable[[Any, int], None], shade_swings: bool,
            log: dict[str, Any]) -> Figure:
    """A 2 x 2 figure, one panel per leg, each drawn by `draw(ax, leg)`."""
    LEGS, JOINTS, PITCH = layout(log)  # the log's robot
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for leg, ax in enumerate(axes):
        if shade_swings:
            shade_contact_swings(ax, log, leg)
        draw(ax, leg)
        ax.set_title(LEGS[leg])
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("t [s]")
    axes[0].legend(loc="best", fontsize="small")
    fig.suptitle(title)
    return fig


def finish(axes, title: str, fig: Figure) -> None:
    """Grids, the time label on the bottom row, and the title."""
    for ax in np.ravel(axes):
        ax.grid(True, alpha=0.3)
    for ax in np.atleast_2d(axes)[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title)


def touchdown_marks(ax, events, peaks, leg: int, colour=None, label_kinds=True) -> None:
    """A dotted line at each of the leg's touchdowns and its peak force annotated."""
    for event, peak in zip(events, peaks):
        if int(event["leg"]) != leg:
            continue
        kind = str(event.get("kind", "unknown"))
        ax.axvline(float(event["t"]), color=colour or KIND_COLOURS.get(kind, "0.4"), lw=0.9,
                   ls=":", label=f"touchdown ({kind})" if label_kinds else None)
        if peak is not None:
            ax.plot(*peak, "v", color=colour or "k", ms=5)
            ax.annotate(f"{peak[1]:.0f} N", peak, textcoords="offset points", xytext=(11, -3),
                        fontsize="x-small", color=colour or "k")


def dedup_legend(ax) -> None:
    """A legend with each label once."""
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    if unique:
        ax.legend(unique.values(), unique.keys(), loc="best", fontsize="x-small")


def circle_largest(ax, peaks_leg: list[tuple[float, float]]) -> None:
    """Circle the largest of the (t, force) peaks."""
    if peaks_leg:
        tp, fp = max(peaks_leg, key=lambda p: p[1])
        ax.plot(tp, fp, "o", ms=16, mfc="none", mec="red", mew=1.5)
