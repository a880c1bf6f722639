"""`vsloco study late-swing`: does lowering the stiffness for the second half of a swing soften
the touchdowns here (Sec. 4.2.1's design), and what does it cost in tracking?

The paper lowers the desired Cartesian z-stiffness of the swing leg from 3e4 to 1e4 N/m for the
second half of each swing "to touch down compliantly". In this simulation (rigid contacts, and
the feedforward of Eq. 8 has no inertia term) a softer swing foot follows its descending
reference less closely and arrives faster. The study runs the variable mode with `kz_late_swing`
at each of KZ_LATE_SWING (the paper's 1e4, half-way, and 3e4: no softening) and the fixed high
stiffness for reference, on the configured terrain (default the steps; `--set terrain=flat` for
flat ground), each into its own folder, then `late_swing.md` / `late_swing.json` with, per run,
success, the peak touchdown forces (ground truth and Eq. 10 estimate), the median force and
median descent speed of the landings (touchdowns that are not step-up first contacts), tracking
RMS and the lowest tank, and `swing_landing_comparison.png` (the swing foot against its
reference through the swing, and touchdown force against descent speed, for every run).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vsloco.sim.config import RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, run_sweep

KZ_LATE_SWING = (1.0e4, 2.0e4, 3.0e4)
"""N/m. Desired z-stiffness of the second half of a swing: the paper's 1e4 (Sec. 4.2.1), half-way
to the stance value, and the stance value 3e4 itself (no softening)."""

FIXED_KEYS = ("scenario", "mode", "controller.cartesian_stiffness.kz_late_swing",
              "controller.cartesian_stiffness.target")
"""Configuration keys the study sets per run (the target is "absolute": the study sweeps N/m)."""
PAGE = "late_swing.md"
"""The study's results page in its folder (beside late_swing.json); `vsloco report` publishes it."""
SUMMARY = ("the variable mode at three late-swing z-stiffnesses, and "
           "fixed high, on the steps: touchdown forces and tracking")
"""One line for `vsloco study --help`."""
RUN_COUNT = len(KZ_LATE_SWING) + 1
"""Runs of the study with its defaults."""
TYPICAL_TIME = "about 1 min with --jobs 2 (four walks up the steps, as paper: not timed)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""

COLUMNS = ("success", "fell", "peak_touchdown_force_N", "peak_touchdown_force_est_N",
           "median_landing_force_N", "median_landing_descent_m_s", "joint_tracking_rms_rad",
           "stance_kc_z_median_N_m", "min_tank_energy_J", "solver_failures")
"""Columns of late_swing.md: summary.json keys and the two landing medians (`landing_medians`)."""


def study_configs(base: RunConfig) -> dict[str, RunConfig]:
    """Label -> configuration: the variable mode at each KZ_LATE_SWING, then fixed high."""
    out = {}
    for kz in KZ_LATE_SWING:
        stiffness = dataclasses.replace(base.controller.cartesian_stiffness, kz_late_swing=kz, target="absolute")
        controller = dataclasses.replace(base.controller, cartesian_stiffness=stiffness)
        out[f"variable_kz{kz:.0e}".replace("+0", "")] = dataclasses.replace(
            base, scenario="walk", mode="variable", controller=controller)
    out["high"] = dataclasses.replace(base, scenario="walk", mode="high")
    return out


def landing_medians(log) -> dict[str, float | None]:
    """Median touchdown force (N) and median descent speed before touchdown (m/s, positive
    down) over the landings of a walk log: touchdowns except the first contacts of step-up
    reflexes (`log_analysis.landing_speeds`)."""
    from vsloco.studies.log_analysis import landing_speeds
    landings = [e for e in landing_speeds(log) if e["kind"] != "step-up"]
    if not landings:
        return {"median_landing_force_N": None, "median_landing_descent_m_s": None}
    return {"median_landing_force_N": float(np.median([e["force"] for e in landings])),
            "median_landing_descent_m_s": float(np.median([-e["vz"] for e in landings]))}


def late_swing_markdown(rows: dict[str, dict], terrain: str) -> str:
    heads = ["run", "kz_late_swing [N/m]", *COLUMNS]
    lines = [f"# Late-swing stiffness (vsloco study late-swing, terrain {terrain})", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, row in rows.items():
        cells = [label, "-" if row["kz_late_swing"] is None else f"{row['kz_late_swing']:.0f}"]
        for key in COLUMNS:
            cells.append(markdown_cell(row.get(key)))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Landings: touchdowns except the first contacts of step-up reflexes. Descent speed: "
              "the foot's downward speed over the control period before the touchdown tick. Forces: "
              "ground truth averaged over each 5 ms control period, largest within 0.3 s of a "
              "touchdown (a window in which the leg also takes its share of the weight: about 280 N "
              "of 1115 N on four legs, 370 N on three); est: the controller's Eq. 10 estimate.", ""]
    return "\n".join(lines)


def landing_post(run_dir: Path) -> dict[str, float | None]:
    """`landing_medians` of the run folder's log (a sweep's post hook: runs on the worker)."""
    from vsloco.sim.runlog import LOG_NAME, load_log
    path = Path(run_dir) / LOG_NAME
    return landing_medians(load_log(path)) if path.exists() else {}


def run_late_swing(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                   log: Callable[[str], None] = print, sweep: SweepOptions | None = None) -> dict:
    """The runs of `study_configs` as one sweep, each in out_dir/<label>/, then late_swing.md /
    .json and, if `figures`, swing_landing_comparison.png. Returns {"rows": ..., "files": [...]}."""
    from vsloco.sim.runlog import LOG_NAME, jsonable

    out_dir = Path(out_dir)
    configs = study_configs(base)
    kzs = {label: cfg.controller.cartesian_stiffness.kz_late_swing if cfg.mode == "variable" else None
           for label, cfg in configs.items()}
    for k, (label, cfg) in enumerate(configs.items(), start=1):
        kz = kzs[label]
        log(f"[{k}/{len(configs)}] {label}: mode {cfg.mode}"
            + ("" if kz is None else f", kz_late_swing {kz:.0f} N/m") + f", terrain {cfg.terrain}")

    def describe(label: str, summary: dict, row: dict) -> str:
        force = summary.get("median_landing_force_N") or 0.0
        speed = summary.get("median_landing_descent_m_s") or 0.0
        return (f"success {summary.get('success')} | peak {summary.get('peak_touchdown_force_N') or 0:.0f} N | "
                f"median landing {force:.0f} N at {speed:.3f} m/s | tracking RMS "
                f"{summary.get('joint_tracking_rms_rad') or 0:.4f} rad | {row.get('wall_s') or 0:.0f} s wall")

    import vsloco.studies.log_analysis  # noqa: F401  (the post hook's; forked workers start with it)
    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, cfg in configs.items()], out_dir, options,
                       post=landing_post, describe=describe, log=log)
    rows: dict[str, dict[str, Any]] = {}
    for label in configs:
        summary = result.summaries[label] or {}
        rows[label] = {"kz_late_swing": kzs[label], **{key: summary.get(key) for key in COLUMNS},
                       "median_landing_force_N": summary.get("median_landing_force_N"),
                       "median_landing_descent_m_s": summary.get("median_landing_descent_m_s"),
                       "run_dir": label, "status": result.rows[label]["status"]}
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(late_swing_markdown(rows, base.terrain), encoding="utf-8")
    js.write_text(json.dumps(jsonable({"terrain": base.terrain, "runs": rows}), indent=2) + "\n",
                  encoding="utf-8")
    files = [md, js]
    logs = {label: out_dir / label / LOG_NAME for label in rows if (out_dir / label / LOG_NAME).exists()}
    if figures and logs:
        from vsloco.studies.comparison_figures import landing_comparison_figure
        files.append(landing_comparison_figure(logs, out_dir))
    files.append(result.table)
    log(f"late-swing comparison: {md}")
    return {"rows": rows, "files": files}
