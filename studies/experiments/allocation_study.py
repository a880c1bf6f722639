"""`vsloco study allocation`: how the variable mode splits its stiffness over a leg's pitch joints.

Eq. 18 fixes one number per leg, the Cartesian z-stiffness (Eq. 19-20); the other two directions
of a leg's three pitch stiffnesses are left to the nullspace term (Eq. 21-22). The study walks the
variable mode up the steps once per nullspace target (`stiffness_qp.null_space_target`: the
paper's Eq. 22 and "high_gain_shape", see `formulations/stiffness_qp.py`), with everything else
from the base configuration (so `--set controller.cartesian_stiffness.target=relative` compares
them under the relative stance target), and reports per leg and joint the mean stiffness over an
early and a late window of the walk (`allocation_drift`): a stationary allocation keeps it; a
drifting one does not. Writes allocation.md / .json and allocation.png (the joint stiffness of
every leg in each variant, the lower half of the paper's Figure 7, on one time axis).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from vsloco.controller.robot_description import LEG_NAMES
from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import JOINTS
from vsloco.studies.log_analysis import PITCH
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, markdown_table, run_sweep

VARIANTS = ("paper", "high_gain_shape")
"""Nullspace targets compared (`stiffness_qp.Params.null_space_target`)."""
EARLY_WINDOW_S = (5.0, 25.0)
"""s. The early window, after the start-up (the first swing starts at about 1 s)."""
LATE_WINDOW_S = 20.0
"""s. The late window: the last this many seconds of the run."""

FIXED_KEYS = ("scenario", "mode", "terrain", "stiffness_qp.null_space_target")
"""Configuration keys the study sets per run."""
PAGE = "allocation.md"
"""The study's results page in its folder (beside allocation.json); `vsloco report` publishes it."""
SUMMARY = ("the variable mode up the steps per nullspace target: "
           "how Eq. 18 splits a leg's stiffness over its joints")
"""One line for `vsloco study --help`."""
RUN_COUNT = len(VARIANTS)
"""Runs of the study with its defaults."""
TYPICAL_TIME = "about 30 s with --jobs 2 (30 s measured)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""
COLUMNS = ("success", "fell", "peak_landing_force_N", "landing_force_median_N", "joint_tracking_rms_rad",
           "min_tank_energy_J", "passivity_ok", "solver_failures")
"""Per-run columns of allocation.md: summary.json keys."""


def study_configs(base: RunConfig) -> dict[str, RunConfig]:
    """Label -> configuration: the variable mode on the steps, one run per nullspace target."""
    return {v: dataclasses.replace(base, scenario="walk", terrain="steps", mode="variable",
                                   stiffness_qp=dataclasses.replace(base.stiffness_qp, null_space_target=v))
            for v in VARIANTS}


def allocation_drift(t: np.ndarray, kp_pitch: np.ndarray, early=EARLY_WINDOW_S,
                     late_s: float = LATE_WINDOW_S) -> dict[str, Any]:
    """Mean pitch stiffness (Nm/rad, legs x (hip, knee, ankle)) over the early window and the last
    `late_s` seconds, the relative change of each, and the late ankle-over-hip ratio per leg.
    None where the run is too short for two separate windows."""
    t = np.asarray(t, float)
    kp = np.asarray(kp_pitch, float).reshape(len(t), 4, 3)
    early_mask = (t >= early[0]) & (t < early[1])
    late_mask = t >= t[-1] - late_s if len(t) else np.zeros(0, bool)
    if not early_mask.any() or not late_mask.any() or t[-1] - late_s < early[1]:
        return {"early_Nm_rad": None, "late_Nm_rad": None, "change": None, "ankle_over_hip_late": None,
                "max_abs_change": None}
    e, l_ = kp[early_mask].mean(axis=0), kp[late_mask].mean(axis=0)
    change = (l_ - e) / e
    return {"early_Nm_rad": e.tolist(), "late_Nm_rad": l_.tolist(), "change": change.tolist(),
            "ankle_over_hip_late": (l_[:, 2] / l_[:, 0]).tolist(), "max_abs_change": float(np.max(np.abs(change)))}


def allocation_markdown(rows: Mapping[str, Mapping[str, Any]], settings: str) -> str:
    heads = ["run", "status", *COLUMNS, "largest change of a joint's mean stiffness"]
    lines = ["# Stiffness allocation over the pitch joints (vsloco study allocation, steps, variable)", "",
             f"Stance target: {settings}."]
    body = []
    for label, row in rows.items():
        d = row["drift"]
        change = "-" if d["max_abs_change"] is None else f"{100 * d['max_abs_change']:.0f}%"
        body.append([label, row["status"] or "-", *(markdown_cell(row.get(k)) for k in COLUMNS), change])
    lines += ["", *markdown_table(heads, body)]
    lines += ["", f"Mean stiffness per joint [Nm/rad], early window {EARLY_WINDOW_S[0]:g}-{EARLY_WINDOW_S[1]:g} s "
              f"-> last {LATE_WINDOW_S:g} s of the run (change), and the late ankle/hip ratio:", "",
              "| run | leg | hip | knee | ankle | ankle/hip late |", "|---|---|---|---|---|---|"]
    for label, row in rows.items():
        d = row["drift"]
        if d["early_Nm_rad"] is None:
            continue
        for i, leg in enumerate(LEG_NAMES):
            cells = [f"{d['early_Nm_rad'][i][j]:.0f} -> {d['late_Nm_rad'][i][j]:.0f} ({100 * d['change'][i][j]:+.0f}%)"
                     for j in range(3)]
            lines.append(f"| {label} | {leg} | " + " | ".join(cells) + f" | {d['ankle_over_hip_late'][i]:.2f} |")
    lines.append("")
    return "\n".join(lines)


def allocation_figure(logs: Mapping[str, Mapping[str, Any]], out_dir: Path, dpi: int = 100) -> Path:
    """allocation.png: one row per variant, one column per leg, its three pitch stiffnesses."""
    from matplotlib.figure import Figure

    from vsloco.studies.log_analysis import swing_spans
    from vsloco.studies.plotting import finish, save, shade

    fig = Figure(figsize=(16, 3.2 * len(logs) + 0.6), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(logs), 4, sharex=True, sharey=True))
    for r, (label, log) in enumerate(logs.items()):
        kp = np.asarray(log["kp_pitch"])
        for leg in range(4):
            ax = axes[r, leg]
            shade(ax, swing_spans(log, leg))
            for j, joint in enumerate(PITCH):
                ax.plot(log["t"], kp[:, 3 * leg + j], lw=1.0, color=f"C{j}", label=JOINTS[joint])
            ax.set_title(f"{label}: {LEG_NAMES[leg]}")
        axes[r, 0].set_ylabel("k_p [Nm/rad]")
    axes[0, 0].legend(loc="best", fontsize="small")
    finish(axes, "Joint stiffness per nullspace target (Figure 7 E-H; dashed boxes: swing)", fig)
    return save(fig, out_dir / "allocation.png", dpi)


def _settings(base: RunConfig) -> str:
    from vsloco.studies.experiments.population_study import variable_settings
    return variable_settings(base)["cartesian_stiffness.target"]


def run_allocation(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                   log: Callable[[str], None] = print, sweep: SweepOptions | None = None) -> dict:
    """The runs of `study_configs` as one sweep into out_dir/<variant>/, the drift of each from its
    log, allocation.md / .json and, if `figures`, allocation.png. Returns {"rows", "files"}."""
    from vsloco.sim.runlog import LOG_NAME, jsonable, load_log

    out_dir = Path(out_dir)
    configs = study_configs(base)
    log(f"allocation: variable on the steps, nullspace targets {', '.join(configs)}; stance target "
        f"{_settings(base)}; up to {base.duration:g} s each")
    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, cfg in configs.items()], out_dir, options, log=log)
    rows: dict[str, dict[str, Any]] = {}
    logs: dict[str, Any] = {}
    for label in configs:
        summary = result.summaries[label] or {}
        path = out_dir / label / LOG_NAME
        drift = allocation_drift([], np.zeros((0, 12)))
        if path.exists():
            logs[label] = load_log(path)
            drift = allocation_drift(logs[label]["t"], logs[label]["kp_pitch"])
        rows[label] = {"status": result.rows[label]["status"], **{k: summary.get(k) for k in COLUMNS},
                       "drift": drift, "run_dir": label}
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(allocation_markdown(rows, _settings(base)), encoding="utf-8")
    js.write_text(json.dumps(jsonable({"stance_target": _settings(base), "early_window_s": EARLY_WINDOW_S,
                                        "late_window_s": LATE_WINDOW_S, "runs": rows}), indent=2) + "\n",
                  encoding="utf-8")
    files = [md, js, result.table]
    if figures and logs:
        files.append(allocation_figure(logs, out_dir))
    for label, row in rows.items():
        change = row["drift"]["max_abs_change"]
        log(f"  {label}: success {row.get('success')}, largest change of a joint's mean stiffness "
            f"{'-' if change is None else f'{100 * change:.0f}%'}")
    log(f"allocation: {md}")
    return {"rows": rows, "files": files}
