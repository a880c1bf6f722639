"""Plotting toolkit shared by the run and comparison figures: matplotlib's object API with the
Agg canvas (no pyplot state, works headless), swing shading, per-leg panels, touchdown marks.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vsloco.sim.runlog import LEGS
from vsloco.studies.log_analysis import swing_intervals

KIND_COLOURS = {"early": "C2", "nominal": "C0", "late": "C3", "blind": "C4", "step-up": "C1",
                "unknown": "0.4"}
"""Colour of a touchdown's mark by its kind."""


def save(fig: Figure, path: Path, dpi: int) -> Path:
    """Write `fig` as a PNG at `path` and return the path."""
    FigureCanvasAgg(fig)  # no pyplot: the figure is freed with `fig`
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
