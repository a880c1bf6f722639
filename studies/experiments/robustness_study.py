"""`vsloco study steps-offsets`: how much the crawl's success on the steps depends on where its
blind footholds happen to fall relative to the risers.

The planner does not know the terrain, so a wheel (radius 7.8 cm) lands wherever the gait puts
it: on a tread, on the ground in front of a riser, or on a riser's edge. Shifting the whole steps
terrain along x by a few centimetres changes which of these happens at each of the eight riser
crossings, while the steps stay the paper's (6 cm then 4 cm). One run per shift, each into its
own folder; `robustness.md` / `robustness.json` list success, fall time, distance, height gain
and the step-up reflexes, and the success count.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

from vsloco.sim.config import RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, run_sweep
from vsloco.sim.terrain import STEP1_HEIGHT, STEP1_X, STEP2_HEIGHT, STEP2_X, STEPS_END_X

OFFSETS_M = (-0.05, 0.0, 0.05, 0.10, 0.15)
"""m. Shifts of the steps terrain along x (0 is the built-in `steps`): one step length (0.20 m)
of phases between the gait and the risers. Shorter than -0.05 m the first riser would stand
closer to the front wheels than a wheel radius plus 2 cm at the start (see `check_offset`)."""
START_CLEARANCE_M = 0.02
"""m. Least gap between a front wheel and the first riser at the start, beyond the wheel radius."""

FIXED_KEYS = ("scenario", "terrain", "distance")
"""Configuration keys the study sets per run."""
PAGE = "robustness.md"
"""The study's results page in its folder (beside robustness.json); `vsloco report` publishes it."""
SUMMARY = "the steps shifted along x by -5 to +15 cm: how success depends on where the blind footholds fall"
"""One line for `vsloco study --help`."""
RUN_COUNT = len(OFFSETS_M)
"""Runs of the study with its defaults."""
TYPICAL_TIME = "about 1 min with --jobs 2 (52 s measured)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""

COLUMNS = ("success", "fell", "duration_s", "distance_m", "base_height_gain_m", "step_up_reflexes",
           "peak_touchdown_force_N", "joint_tracking_rms_rad", "solver_failures")


def check_offset(offset: float, stance_foot_x: float) -> None:
    """ValueError when the shifted first riser would start within a wheel radius plus
    START_CLEARANCE_M of the front wheels (a wheel inside the riser at t = 0)."""
    from vsloco.controller.robot_description import WHEEL_RADIUS
    gap = STEP1_X + offset - stance_foot_x
    if gap < WHEEL_RADIUS + START_CLEARANCE_M:
        raise ValueError(f"offset {offset:+.3f} m: the first riser starts {gap:.3f} m ahead of the front "
                         f"contact points, less than a wheel radius plus {START_CLEARANCE_M} m")


def shifted_steps_toml(offset: float, width: float = 2.0) -> str:
    """The built-in steps terrain moved by `offset` m along x, as a terrain file."""
    r1, r2, end = STEP1_X + offset, STEP2_X + offset, STEPS_END_X + offset
    h1, h2 = STEP1_HEIGHT, STEP2_HEIGHT
    return (f"# the steps terrain shifted by {offset:+.3f} m along x (vsloco study steps-offsets)\n"
            f"[[box]]\nposition = [{(r1 + end) / 2:.4f}, 0.0, {h1 / 2:.4f}]\n"
            f"size = [{end - r1:.4f}, {width:.4f}, {h1:.4f}]\n"
            f"[[box]]\nposition = [{(r2 + end) / 2:.4f}, 0.0, {h1 + h2 / 2:.4f}]\n"
            f"size = [{end - r2:.4f}, {width:.4f}, {h2:.4f}]\n")


def _label(offset: float) -> str:
    return f"shift{offset:+.2f}"


def robustness_markdown(rows: dict[str, dict], mode: str) -> str:
    heads = ["shift [m]", *COLUMNS]
    lines = [f"# Steps terrain shifted along x (vsloco study steps-offsets, mode {mode})", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, row in rows.items():
        cells = [f"{row['offset_m']:+.2f}"]
        for key in COLUMNS:
            cells.append(markdown_cell(row.get(key)))
        lines.append("| " + " | ".join(cells) + " |")
    wins = sum(bool(r.get("success")) for r in rows.values())
    lines += ["", f"Succeeded: {wins} of {len(rows)}.", ""]
    return "\n".join(lines)


def run_steps_offsets(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                      log: Callable[[str], None] = print, offsets=OFFSETS_M,
                      sweep: SweepOptions | None = None) -> dict:
    """One walk per shift of the steps terrain as one sweep, each in out_dir/shift<+d.dd>/ with
    its terrain.toml, then robustness.md and robustness.json. Returns {"rows": ..., "files": [...]}."""
    from vsloco.sim.runlog import jsonable

    for offset in offsets:
        check_offset(offset, base.controller.stance_foot_x)
    out_dir = Path(out_dir)
    runs = []
    for k, offset in enumerate(offsets, start=1):
        label = _label(offset)
        terrain_file = (out_dir / label / "terrain.toml").resolve()
        # The goal moves with the steps: the base's goal x on the built-in terrain, shifted.
        cfg = dataclasses.replace(base, scenario="walk", terrain=str(terrain_file),
                                  distance=base.steps_goal_x + offset)
        runs.append(SweepRun(label, cfg, {"terrain.toml": shifted_steps_toml(offset)}))
        log(f"[{k}/{len(offsets)}] steps shifted by {offset:+.2f} m, mode {cfg.mode}, up to {cfg.duration:g} s")

    def describe(label: str, summary: dict, row: dict) -> str:
        fell = f"FELL at {summary['duration_s']:.1f} s" if summary.get("fell") else "no fall"
        return (f"success {summary.get('success')} | {fell} | distance {summary.get('distance_m') or 0:.2f} m | "
                f"{row.get('wall_s') or 0:.0f} s wall")

    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep(runs, out_dir, options, describe=describe, log=log)
    rows: dict[str, dict[str, Any]] = {}
    for offset, run in zip(offsets, runs):
        summary = result.summaries[run.label] or {}
        rows[run.label] = {"offset_m": offset, **{key: summary.get(key) for key in COLUMNS},
                           "run_dir": run.label, "status": result.rows[run.label]["status"]}
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(robustness_markdown(rows, base.mode), encoding="utf-8")
    wins = sum(bool(r.get("success")) for r in rows.values())
    js.write_text(json.dumps(jsonable({"mode": base.mode, "runs": rows, "succeeded": wins,
                                        "of": len(rows)}), indent=2) + "\n", encoding="utf-8")
    log(f"succeeded {wins} of {len(rows)}: {md}")
    return {"rows": rows, "files": [md, js, result.table]}
