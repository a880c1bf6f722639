"""`vsloco study paper`: the comparative tests of Sec. 4.2 on the steps terrain.

Four walks, one after the other, each into its own sub-folder (log, summary, figures):

    variable                  variable stiffness (Eq. 18), touchdown adaptation on (Sec. 4.2.1)
    high                      fixed pitch stiffness [2000, 2000, 1000] Nm/rad (Sec. 4.2.2.1)
    low                       fixed pitch stiffness [600, 600, 300] Nm/rad (Sec. 4.2.2.2)
    variable_no_adaptation    variable stiffness, touchdown adaptation off (Sec. 4.2.2.3)

then `comparison.md` and `comparison.json` with, per run, the measured success, fall, distance,
height gain, peak touchdown and landing forces, pitch tracking RMS, minimum tank energy, the
passivity audit's verdict, maximum epsilon and solver failures beside what the paper reports,
the paper's findings checked on these runs, and the comparison figures (Figures 10 and 11 on
common axes for variable, high and low, and the swing-landing figure:
`comparison_figures.comparison_figures`). stance_kc_z_median_N_m is the median Cartesian z-stiffness
of the stance legs (Eq. 19-20): what the variable mode's 3e4 N/m target is compared with.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

from vsloco.sim.config import RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, run_sweep

RUNS: dict[str, dict[str, Any]] = {
    "variable": {"mode": "variable", "touchdown_adaptation": True},
    "high": {"mode": "high", "touchdown_adaptation": True},
    "low": {"mode": "low", "touchdown_adaptation": True},
    "variable_no_adaptation": {"mode": "variable", "touchdown_adaptation": False},
}
"""Label -> what the run changes in the base configuration (always the walk on the steps)."""

PAPER = {
    "variable": {"climbs": True, "peak_touchdown_force_N": 556.0,
                 "text": "climbs both steps; peak touchdown force 556 N (Sec. 4.2.2.1, Fig. 11)"},
    "high": {"climbs": True, "peak_touchdown_force_N": 711.0,
             "text": "climbs; peak touchdown force 711 N, tracking like variable (Sec. 4.2.2.1, Figs. 10-11)"},
    "low": {"climbs": False, "peak_touchdown_force_N": None,
            "text": "smaller impacts, much larger tracking errors; fails to climb the step (Sec. 4.2.2.2)"},
    "variable_no_adaptation": {"climbs": False, "peak_touchdown_force_N": None,
                               "text": "fails the task (Sec. 4.2.2.3)"},
}
"""What the paper reports for each run (CENTAURO hardware, two wooden steps of 6 and 4 cm)."""

COLUMNS = ("success", "fell", "distance_m", "base_height_gain_m", "peak_touchdown_force_N",
           "peak_touchdown_force_step_N", "peak_landing_force_N", "landing_force_median_N",
           "peak_touchdown_force_est_N", "stance_force_chatter", "joint_tracking_rms_rad",
           "stance_kc_z_median_N_m", "min_tank_energy_J", "passivity_ok", "max_epsilon", "solver_failures")
"""Measured columns of the comparison, summary.json keys."""

COMPARED = ("variable", "high", "low")
"""Runs overlaid in the comparison figures (Figures 10 and 11)."""

FIXED_KEYS = ("scenario", "mode", "terrain", "planner.touchdown_adaptation")
"""Configuration keys the study sets per run (a --set of them is refused)."""
PAGE = "comparison.md"
"""The study's results page in its folder (beside comparison.json); `vsloco report` publishes it."""
SUMMARY = ("the comparative tests of Sec. 4.2 on the steps: variable, "
           "high, low and variable without touchdown adaptation")
"""One line for `vsloco study --help`."""
RUN_COUNT = len(RUNS)
"""Runs of the study with its defaults."""
TYPICAL_TIME = "about 1.5 min with --jobs 2 (75 s measured on the robust-crawl code)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""


def study_configs(base: RunConfig) -> dict[str, RunConfig]:
    """The four runs' configurations: `base` on the steps terrain with each run's changes."""
    out = {}
    for label, change in RUNS.items():
        planner = dataclasses.replace(base.planner, touchdown_adaptation=change["touchdown_adaptation"])
        out[label] = dataclasses.replace(base, scenario="walk", terrain="steps", mode=change["mode"],
                                         planner=planner)
    return out


def comparison_rows(summaries: dict[str, dict]) -> dict[str, dict]:
    """Per run: the measured COLUMNS (None when a summary lacks one) and the paper's values."""
    rows = {}
    for label, summary in summaries.items():
        row = {key: summary.get(key) for key in COLUMNS}
        row["paper"] = PAPER.get(label, {})
        rows[label] = row
    return rows


def _ratio(a, b):
    return a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b else None


def paper_checks(rows: dict[str, dict]) -> list[dict]:
    """The paper's qualitative findings (Sec. 4.2) as checks on the measured rows:
    each {"check", "measured", "holds"}; `holds` is None when a run is missing."""
    def get(label, key):
        return rows.get(label, {}).get(key)
    var_f, high_f = get("variable", "peak_touchdown_force_N"), get("high", "peak_touchdown_force_N")
    var_fe, high_fe = get("variable", "peak_touchdown_force_est_N"), get("high", "peak_touchdown_force_est_N")
    var_e, high_e = get("variable", "joint_tracking_rms_rad"), get("high", "joint_tracking_rms_rad")
    low_e = get("low", "joint_tracking_rms_rad")
    # Forces and tracking errors of a run that fell include the fall: compared only when both
    # runs succeeded.
    both = bool(get("variable", "success")) and bool(get("high", "success"))
    force_ratio = _ratio(var_f, high_f) if both else None
    est_ratio = _ratio(var_fe, high_fe) if both else None
    est_text = "" if est_ratio is None else (
        f"; Eq. 10 estimate (no foot sensors on CENTAURO): {var_fe:.0f} vs {high_fe:.0f} N "
        f"({100 * (est_ratio - 1):+.0f}%)")
    track_ratio = _ratio(var_e, high_e) if both else None
    low_ratio = _ratio(low_e, var_e)
    not_both = "not compared: " + ", ".join(
        f"{label} did not succeed" for label in ("variable", "high") if not get(label, "success"))
    variable_runs = [label for label in rows if label.startswith("variable")]
    audits = [(get(label, "min_tank_energy_J"), get(label, "passivity_ok")) for label in variable_runs]
    out = [
        {"check": "variable succeeds", "measured": get("variable", "success"),
         "holds": get("variable", "success")},
        {"check": "variable peak touchdown force at least 15% below high's (paper: 556 vs 711 N, -22%)",
         "measured": not_both if not both else None if force_ratio is None else
         f"{var_f:.0f} vs {high_f:.0f} N ({100 * (force_ratio - 1):+.0f}%){est_text}",
         "holds": None if force_ratio is None else force_ratio <= 0.85},
        {"check": "variable tracking RMS within 1.5x high's",
         "measured": not_both if not both else None if track_ratio is None else f"{track_ratio:.2f}x",
         "holds": None if track_ratio is None else track_ratio <= 1.5},
        {"check": "low fails, or tracks at least 2x worse than variable",
         "measured": None if low_ratio is None else
         f"success {get('low', 'success')}, RMS {low_ratio:.2f}x variable's"
         + ("" if get("variable", "success") else " (variable did not succeed)"),
         "holds": None if get("low", "success") is None else
         (not get("low", "success")) or (low_ratio is not None and low_ratio >= 2.0
                                         and bool(get("variable", "success")))},
        {"check": "variable without touchdown adaptation fails",
         "measured": get("variable_no_adaptation", "success"),
         "holds": None if get("variable_no_adaptation", "success") is None
         else not get("variable_no_adaptation", "success")},
        # The tank update floors E at 0, so the minimum alone cannot fail: the passivity audit
        # (sim/passivity.py) also checks that no tick drew more than its tank held.
        {"check": "tanks stay in [0, E_max] and the passivity audit passes in every variable run",
         "measured": ", ".join("-" if e is None else f"min {e:.3g} J, audit {'ok' if ok else 'FAILED'}"
                               for e, ok in audits) or None,
         "holds": None if not audits or any(e is None or ok is None for e, ok in audits)
         else all(e >= 0.0 and ok for e, ok in audits)},
    ]
    return out


def comparison_markdown(rows: dict[str, dict], note: str = "") -> str:
    heads = ["run", *COLUMNS, "paper: climbs", "paper: peak touchdown force [N]", "paper"]
    lines = ["# Sec. 4.2 comparison on the steps terrain (vsloco study paper)", ""]
    if note:
        lines += [note, ""]
    lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, row in rows.items():
        paper = row.get("paper", {})
        cells = [label, *(markdown_cell(row[key]) for key in COLUMNS), markdown_cell(paper.get("climbs")),
                 markdown_cell(paper.get("peak_touchdown_force_N")), paper.get("text", "")]
        lines.append("| " + " | ".join(cells) + " |")
    checks = paper_checks(rows)
    lines += ["", "## The paper's findings, checked on these runs", "",
              "| finding | measured | holds |", "|---|---|---|"]
    for c in checks:
        lines.append(f"| {c['check']} | {markdown_cell(c['measured'])} | {markdown_cell(c['holds'])} |")
    lines += ["", "Measured: the simulated crawl (ground-truth forces averaged over each 5 ms control "
              "period, largest within 0.3 s of a touchdown; peak_touchdown_force_est_N: the same from "
              "the controller's Eq. 10 estimate, presumably what the paper plots: CENTAURO has no foot "
              "force sensors, Sec. 2.4; pitch tracking RMS of q_des - q; stance_kc_z_median_N_m: "
              "median Cartesian z-stiffness of the stance legs, Eq. 19-20). Paper: CENTAURO on two "
              "wooden steps (6 cm and 4 cm)."]
    return "\n".join(lines) + "\n"


def write_comparison(rows: dict[str, dict], out_dir: Path, meta: dict | None = None) -> tuple[Path, Path]:
    from vsloco.sim.runlog import jsonable
    out_dir = Path(out_dir)
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    note = ""
    if meta and meta.get("duration_limit_s") is not None:
        note = f"Time limit per run: {meta['duration_limit_s']:g} s of simulated time."
    md.write_text(comparison_markdown(rows, note), encoding="utf-8")
    js.write_text(json.dumps(jsonable({"runs": rows, "checks": paper_checks(rows), **(meta or {})}),
                             indent=2) + "\n", encoding="utf-8")
    return md, js


def _line(label: str, s: dict, wall: float) -> str:
    def num(key, fmt):
        v = s.get(key)
        return format(v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"
    fell = f"FELL at {num('duration_s', '.1f')} s" if s.get("fell") else f"no fall in {num('duration_s', '.1f')} s"
    tank = f" | min tank {num('min_tank_energy_J', '.3g')} J | max eps {num('max_epsilon', '.3g')}" \
        if "min_tank_energy_J" in s else ""
    return (f"  {label}: success {s.get('success')} | {fell} | distance {num('distance_m', '.2f')} m | "
            f"height gain {num('base_height_gain_m', '.3f')} m | peak touchdown "
            f"{num('peak_touchdown_force_N', '.0f')} N | tracking RMS {num('joint_tracking_rms_rad', '.4f')} rad"
            f"{tank} | solver failures {s.get('solver_failures')} | {wall:.0f} s wall")


def run_paper_study(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                    log: Callable[[str], None] = print, sweep: SweepOptions | None = None) -> dict:
    """Run the four walks into out_dir/<label>/ as one sweep (`studies.sweep`), then the
    comparison files and, if `figures`, the comparison figures. Returns {"rows": ..., "files": [...]}."""
    from vsloco.sim.runlog import LOG_NAME

    out_dir = Path(out_dir)
    configs = study_configs(base)
    for k, (label, cfg) in enumerate(configs.items(), start=1):
        log(f"[{k}/{len(configs)}] {label}: mode {cfg.mode}, touchdown adaptation "
            f"{'on' if cfg.planner.touchdown_adaptation else 'off'}, steps terrain, up to {cfg.duration:g} s")
    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, cfg in configs.items()], out_dir, options,
                       describe=_describe, log=log)
    summaries = {label: result.summaries[label] or {} for label in configs}
    rows = comparison_rows(summaries)
    for label in rows:
        rows[label]["run_dir"] = label
        rows[label]["status"] = result.rows[label]["status"]
    meta = {"terrain": "steps", "duration_limit_s": base.duration, "paper": PAPER}
    files = list(write_comparison(rows, out_dir, meta)) + [result.table]
    logs = {label: out_dir / label / LOG_NAME for label in COMPARED}
    if figures and all(p.exists() for p in logs.values()):
        from vsloco.studies.comparison_figures import comparison_figures
        files += comparison_figures(logs, out_dir)
    log(f"comparison: {out_dir / 'comparison.md'}")
    return {"rows": rows, "files": files}


def _describe(label: str, summary: dict, row: dict) -> str:
    return _line(label, summary, row.get("wall_s") or 0.0).split(": ", 1)[1]
