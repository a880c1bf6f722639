"""`vsloco study contact-stiffness`: how the landing forces depend on the contact's stiffness.

With compliant contacts (`sim.contact.model = "compliant"`) a touchdown's force depends on the
normal stiffness of the wheel-ground contact, which no CENTAURO datasheet gives (a rubber tread
on a rigid hub is 2e5 to 1e6 N/m, `sim.contact.ContactParams.stiffness`). The study walks the
fixed high and the variable mode up the steps at each of STIFFNESSES_N_M, each run in its own
folder, then writes contact_stiffness.md / .json (per run: success, peak landing force, median
landing force) and contact_stiffness.png (peak landing force against stiffness per mode, log x).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

from vsloco.sim.config import RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, run_sweep

STIFFNESSES_N_M = (2.0e5, 5.0e5, 1.0e6)
"""N/m. Normal contact stiffnesses swept: the range of a rubber tread on a rigid hub."""
MODES = ("high", "variable")
"""Stiffness modes compared (fixed high, Sec. 4.2.2.1, and variable, Eq. 18)."""
CONTACT_MODEL = "compliant"

FIXED_KEYS = ("scenario", "mode", "terrain", "sim.contact.model", "sim.contact.stiffness")
"""Configuration keys the study sets per run."""
PAGE = "contact_stiffness.md"
"""The study's results page in its folder (beside contact_stiffness.json); `vsloco report` publishes it."""
SUMMARY = "high and variable up the steps at three compliant-contact stiffnesses: landing forces"
"""One line for `vsloco study --help`."""
RUN_COUNT = len(STIFFNESSES_N_M) * len(MODES)
"""Runs of the study with its defaults."""
TYPICAL_TIME = "about 1.5 min with --jobs 2 (1.4 min measured)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""

COLUMNS = ("success", "fell", "peak_landing_force_N", "landing_force_median_N", "peak_touchdown_force_N",
           "peak_touchdown_force_step_N", "stance_force_chatter", "joint_tracking_rms_rad", "solver_failures")
"""Columns of contact_stiffness.md: summary.json keys (None where a summary lacks one)."""


def _label(mode: str, stiffness: float) -> str:
    return f"{mode}_k{stiffness:.0e}".replace("+0", "").replace("+", "")


def study_configs(base: RunConfig) -> dict[str, RunConfig]:
    """Label -> configuration: each mode at each stiffness, compliant contact, steps terrain."""
    out = {}
    for mode in MODES:
        for k in STIFFNESSES_N_M:
            contact = dataclasses.replace(base.sim.contact, model=CONTACT_MODEL, stiffness=k)
            sim = dataclasses.replace(base.sim, contact=contact)
            out[_label(mode, k)] = dataclasses.replace(base, scenario="walk", terrain="steps", mode=mode, sim=sim)
    return out


def contact_stiffness_markdown(rows: dict[str, dict]) -> str:
    heads = ["run", "mode", "contact stiffness [N/m]", "status", *COLUMNS]
    lines = ["# Landing forces against the contact stiffness (vsloco study contact-stiffness, steps)", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, row in rows.items():
        cells = [label, row["mode"], f"{row['contact_stiffness_N_m']:.0e}", row["status"] or "-",
                 *(markdown_cell(row.get(key)) for key in COLUMNS)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Contact model {CONTACT_MODEL} (Hunt-Crossley normal force, sim.contact). Landings: "
              "touchdowns except the first contacts of step-up reflexes; forces: ground truth averaged "
              "over each 5 ms control period, largest (peak) or median over the landings.", ""]
    return "\n".join(lines)


def stiffness_figure(rows: dict[str, dict], out_dir: Path) -> Path:
    """contact_stiffness.png: peak landing force against contact stiffness, one line per mode
    (log x); hollow markers for runs that did not succeed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.subplots()
    for k, mode in enumerate(MODES):
        pts = sorted((r["contact_stiffness_N_m"], r.get("peak_landing_force_N"), bool(r.get("success")))
                     for r in rows.values() if r["mode"] == mode and r.get("peak_landing_force_N") is not None)
        if not pts:
            continue
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=f"C{k}", label=mode)
        for x, y, ok in pts:
            ax.plot(x, y, "o", color=f"C{k}", markerfacecolor=f"C{k}" if ok else "none")
    ax.set_xscale("log")
    ax.set_xlabel("contact stiffness [N/m]")
    ax.set_ylabel("peak landing force [N]")
    ax.set_title("Peak landing force on the steps (hollow: run did not succeed)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    FigureCanvasAgg(fig)
    path = out_dir / "contact_stiffness.png"
    fig.savefig(path, dpi=100)
    return path


def run_contact_stiffness(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                          log: Callable[[str], None] = print, sweep: SweepOptions | None = None) -> dict:
    """The runs of `study_configs` as one sweep into out_dir/<label>/, then the table files and,
    if `figures`, contact_stiffness.png. Returns {"rows": ..., "files": [...]}."""
    from vsloco.sim.runlog import jsonable

    out_dir = Path(out_dir)
    configs = study_configs(base)
    for k, (label, cfg) in enumerate(configs.items(), start=1):
        log(f"[{k}/{len(configs)}] {label}: mode {cfg.mode}, {CONTACT_MODEL} contact at "
            f"{cfg.sim.contact.stiffness:.0e} N/m, steps terrain, up to {cfg.duration:g} s")

    def describe(label: str, summary: dict, row: dict) -> str:
        median = summary.get("landing_force_median_N")
        return (f"success {summary.get('success')} | peak landing {markdown_cell(summary.get('peak_landing_force_N'))} N"
                f" | median landing {markdown_cell(median)} N | {row.get('wall_s') or 0:.0f} s wall")

    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, cfg in configs.items()], out_dir, options,
                       describe=describe, log=log)
    rows: dict[str, dict[str, Any]] = {}
    for label, cfg in configs.items():
        summary = result.summaries[label] or {}
        rows[label] = {"mode": cfg.mode, "contact_stiffness_N_m": cfg.sim.contact.stiffness,
                       "status": result.rows[label]["status"], "error": result.rows[label]["error"],
                       **{key: summary.get(key) for key in COLUMNS}, "run_dir": label}
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(contact_stiffness_markdown(rows), encoding="utf-8")
    js.write_text(json.dumps(jsonable({"terrain": "steps", "contact_model": CONTACT_MODEL,
                                        "stiffnesses_N_m": STIFFNESSES_N_M, "runs": rows}), indent=2) + "\n",
                  encoding="utf-8")
    files = [md, js, result.table]
    if figures:
        files.append(stiffness_figure(rows, out_dir))
    log(f"contact stiffness: {md}")
    return {"rows": rows, "files": files}
