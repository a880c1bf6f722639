"""`vsloco study tank`: the tank's guarantee (Eq. 16-18e, 23-24) shown on runs, not assumed.

The variable mode walks on flat ground twice under the same disturbances, once with the tank
rows of Eq. 18e (the paper's QP) and once without them (`stiffness_qp.tank_rows = false`: the
rows never bind, and the would-be tank keeps being tracked with its deficit). Each run is a
sweep run in its own folder. From each log, per leg, the passivity audit
(`vsloco.sim.passivity`) gives:

- Eq. 16's margin: the smallest M_i(0, k) over the ticks (the audit's `eq16_margin_J`, from
  the start of the run), and the smallest M_i(s, k) over all windows [t_s, t_k], in J. Fixed
  gains keep both >= 0; with the tank they are bounded below by the tank's content, >= -E_max
  = -5 J;
- Eq. 16 with the tank as the reserve: min over ticks of E_i(s^-) + M_i(s, k), >= 0 at every
  tick when the tank did its job, and the ticks where it fails;
- the energy injected by stiffness variation: the total of the stiffness term 1/2 q~' Kp_dot q~
  where it is positive, and the most net energy (stiffness term minus damping) injected over
  one window;
- the lowest tank (without the rows: the would-be tank, negative once it is overdrawn),
plus, per run, whether it stayed upright, solver failures and distance walked. tank.md,
tank.json and tank.png (per leg against time: the worst-window injection, Eq. 16's margin with
the tank, the tank; both variants; pushes shaded).

The disturbances (applied unless the configuration sets its own, below):

- pushes on the pelvis, `PUSH_FORCE_N` sideways (alternating left and right) for `PUSH_S`,
  every `PUSH_EVERY_S` from `PUSH_FIRST_S`; the crawl always has three or four feet down, so
  every push acts during stance. Sideways: CENTAURO has no hip roll, so that is where a push
  bends the legs most (joint errors are what a stiffness change pumps energy through);
- a fast-switching target (`controller.cartesian_stiffness.switch_period_s`): every leg but
  the swing leg wants `SWITCH_KZ_N_M` instead of 3e4 N/m for half of every `SWITCH_PERIOD_S`,
  so the QP keeps changing kp.

How the sizes were chosen (12 s flat walks without the tank rows, worst-window net injection
over the legs, as measured with the nullspace target of Eq. 22, the default when they were chosen): the switching target alone (0.2 s, 1e4 N/m) injects 0.24 J;
pushes of 400 N down 3.85 J, 250 N fore-aft 3.41 J, 120 N sideways 3.40 J (with 1e4 N/m
switching: the tank never empties); 160 N sideways 21.2 J, both variants upright; 200 N
sideways: both variants fall (the pushes alone tip the robot); 120 N sideways with switching
to 5e3 N/m: 36.8 J. The last one is the default: the smallest pushes tried that, with a deeper
switch, inject clearly more than E_max, while the robot with the tank stays upright. Its
pushes alone inject 1.76 J, its switching alone 0.38 J: the switch back up to 3e4 N/m at the
joint errors a push and the soft half-period leave is what injects.
A configuration that sets `sim.pushes` keeps its pushes, one that sets a non-zero
`switch_period_s` keeps its switching target (and `switch_kz`); a `--duration` other than
RunConfig's default replaces `DURATION_S`.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vsloco.controller.robot_description import LEG_NAMES
from vsloco.sim.config import Push, RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, markdown_cell, run_sweep

VARIANTS = {"tank": True, "no_tank": False}
"""Run label -> stiffness_qp.tank_rows."""
FIXED_KEYS = ("scenario", "mode", "terrain", "stiffness_qp.tank_rows")
"""Configuration keys the study sets per run."""
TERRAIN = "flat"
DURATION_S = 12.0
"""s. Simulated time of each walk (about 60 ticks of switching per push)."""
PUSH_FORCE_N = 120.0
"""N. Sideways force of each push (about 11 % of the robot's weight)."""
PUSH_S = 0.3
"""s. Duration of each push."""
PUSH_FIRST_S = 2.0
"""s. Start of the first push (the walk is under way by then)."""
PUSH_EVERY_S = 2.0
"""s. Time from one push's start to the next one's."""
SWITCH_PERIOD_S = 0.2
"""s. Period of the switching target."""
SWITCH_KZ_N_M = 5.0e3
"""N/m. The value the switching target alternates to (the pattern's stance value is 3e4)."""


def study_pushes(duration: float) -> tuple[Push, ...]:
    """The study's pushes within a walk of `duration` s: alternating left (+y) and right, each
    ending at least one second before the run does."""
    pushes, t = [], PUSH_FIRST_S
    while t + PUSH_S <= duration - 1.0:
        sign = 1.0 if len(pushes) % 2 == 0 else -1.0
        pushes.append(Push(t_s=t, duration_s=PUSH_S, force_N=(0.0, sign * PUSH_FORCE_N, 0.0)))
        t += PUSH_EVERY_S
    return tuple(pushes)


def disturbed(base: RunConfig) -> RunConfig:
    """`base` with the study's duration, pushes and switching target where it sets none (module
    docstring), as a variable-mode walk on flat ground."""
    duration = DURATION_S if base.duration == RunConfig().duration else base.duration
    sim = base.sim if base.sim.pushes else dataclasses.replace(base.sim, pushes=study_pushes(duration))
    cs = base.controller.cartesian_stiffness
    if cs.switch_period_s == 0:
        cs = dataclasses.replace(cs, switch_period_s=SWITCH_PERIOD_S, switch_kz=SWITCH_KZ_N_M)
    controller = dataclasses.replace(base.controller, cartesian_stiffness=cs)
    return dataclasses.replace(base, scenario="walk", mode="variable", terrain=TERRAIN, duration=duration,
                               sim=sim, controller=controller)


def study_configs(base: RunConfig) -> dict[str, RunConfig]:
    """Label -> configuration: the disturbed walk with and without the tank rows."""
    cfg = disturbed(base)
    return {label: dataclasses.replace(cfg, stiffness_qp=dataclasses.replace(cfg.stiffness_qp, tank_rows=rows))
            for label, rows in VARIANTS.items()}


def leg_metrics(log, e_max: float, dt: float, tol: float | None = None) -> dict[str, dict[str, Any]]:
    """Per leg name: Eq. 16's margin from the start and over the worst window, Eq. 16 with the tank (lowest margin,
    ticks it fails), the energy the stiffness variation injected (total, worst window) and the
    lowest tank, in J (module docstring), from the passivity audit of `log`."""
    from vsloco.sim.passivity import TOL_J, audit, stiffness_power
    tol = TOL_J if tol is None else tol
    a = audit(log, e_max, dt, tol=tol)
    worst = np.maximum(a["worst_window_J"].max(axis=0), 0.0)  # the empty window injects 0
    gross = dt * np.maximum(stiffness_power(log), 0.0).sum(axis=0)
    e_tank = np.asarray(log["e_tank"], dtype=float)
    out = {}
    for i, leg in enumerate(LEG_NAMES):
        out[leg] = {"eq16_margin_J": float(a["eq16_margin_J"][:, i].min()),
                    "eq16_margin_worst_window_J": float(-worst[i]),
                    "eq16_with_tank_margin_J": float(a["tank_margin_J"][:, i].min()),
                    "eq16_with_tank_failed_ticks": int((a["tank_margin_J"][:, i] < -tol).sum()),
                    "stiffness_injected_J": float(gross[i]),
                    "worst_window_injected_J": float(worst[i]),
                    "min_tank_J": float(e_tank[:, i].min())}
    return out


def time_series(log, e_max: float, dt: float) -> dict[str, np.ndarray]:
    """t and the per-leg series tank.png draws: worst-window injection ending at t, Eq. 16's
    margin with the tank, the tank."""
    from vsloco.sim.passivity import audit
    a = audit(log, e_max, dt)
    return {"t": np.asarray(log["t"], dtype=float), "worst_window_J": np.maximum(a["worst_window_J"], 0.0),
            "tank_margin_J": a["tank_margin_J"], "e_tank_J": np.asarray(log["e_tank"], dtype=float)}


RUN_COLUMNS = ("tank_rows", "status", "upright", "fell_at_s", "solver_failures", "distance_m",
               "min_tank_J", "worst_window_injected_J", "eq16_with_tank_failed_ticks")
LEG_COLUMNS = ("eq16_margin_J", "eq16_margin_worst_window_J", "eq16_with_tank_margin_J",
               "eq16_with_tank_failed_ticks", "stiffness_injected_J", "worst_window_injected_J", "min_tank_J")
LEG_HEADS = ("Eq. 16 margin from t = 0 [J]", "Eq. 16 margin, worst window [J]",
             "Eq. 16 with the tank, lowest margin [J]", "ticks Eq. 16 with the tank fails",
             "injected by stiffness variation, total [J]", "net injected, worst window [J]", "min tank [J]")


def _f(value: Any, fmt: str = ".2f") -> str:
    return format(value, fmt) if isinstance(value, float) else markdown_cell(value)


def tank_markdown(rows: dict[str, dict], cfg: RunConfig) -> str:
    push = cfg.sim.pushes
    cs = cfg.controller.cartesian_stiffness
    heads = ["run", "tank rows", "status", "upright", "fell at [s]", "solver failures", "distance [m]",
             "min tank [J]", "net injected, worst window [J]", "leg-ticks Eq. 16 with the tank fails"]
    lines = ["# The tank's guarantee (vsloco study tank)", "",
             f"Variable mode, {cfg.terrain} walk of {cfg.duration:g} s; {len(push)} pushes on the pelvis"
             + (f" (first at {push[0].t_s:g} s, {push[0].duration_s:g} s, {list(push[0].force_N)} N)" if push else "")
             + f"; switching target: {cs.switch_kz:g} N/m for half of every {cs.switch_period_s:g} s "
             f"(legs not in swing). E_max = {cfg.stiffness_qp.e_max:g} J.", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, row in rows.items():
        cells = [label, *(_f(row.get(key)) for key in RUN_COLUMNS)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Per leg:", "", "| run | leg | " + " | ".join(LEG_HEADS) + " |",
              "|" + "---|" * (len(LEG_HEADS) + 2)]
    for label, row in rows.items():
        for leg, m in (row.get("legs") or {}).items():
            lines.append(f"| {label} | {leg} | " + " | ".join(_f(m[k]) for k in LEG_COLUMNS) + " |")
    lines += ["", "Eq. 16's margin: the smallest M_i(s, k) = -(net energy the stiffness variation injected "
              "into the leg over [t_s, t_k]), over the windows from t = 0 and over all windows; the tank "
              "bounds it below by what it held (>= -E_max). Eq. 16 with the tank: min over ticks of "
              "E_i(s^-) + M_i(s, k), >= 0 when the tank covers every injection. Injected total: dt sum "
              "of max(0, 1/2 q~' Kp_dot q~). Without the tank rows the tank is the would-be tank, kept "
              "with its deficit (below 0). From the passivity audit (vsloco.sim.passivity) of each "
              "run's log.", ""]
    return "\n".join(lines)


def tank_figure(series: dict[str, dict[str, np.ndarray]], cfg: RunConfig, out_dir: Path) -> Path:
    """tank.png: per leg (columns) against time, the worst-window injection (with E_max), Eq. 16's
    margin with the tank and the tank, one line per run; pushes shaded."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 8), layout="constrained")
    axes = fig.subplots(3, len(LEG_NAMES), sharex=True, sharey="row")
    rows = (("worst_window_J", "net injected,\nworst window [J]"),
            ("tank_margin_J", "Eq. 16 with the\ntank, margin [J]"), ("e_tank_J", "tank [J]"))
    e_max = cfg.stiffness_qp.e_max
    for r, (key, ylabel) in enumerate(rows):
        for i, leg in enumerate(LEG_NAMES):
            ax = axes[r, i]
            for push in cfg.sim.pushes:
                ax.axvspan(push.t_s, push.t_s + push.duration_s, color="0.85", lw=0)
            for k, (label, s) in enumerate(series.items()):
                ax.plot(s["t"], s[key][:, i], color=f"C{k}", lw=1.0, label=label)
            ax.axhline(e_max if r != 1 else 0.0, color="k", lw=0.6, ls="--")
            if r == 0:
                ax.set_title(leg)
            if i == 0:
                ax.set_ylabel(ylabel)
            if r == 2:
                ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Tank study: dashed lines E_max = {e_max:g} J and 0; grey: pushes on the pelvis")
    FigureCanvasAgg(fig)
    path = out_dir / "tank.png"
    fig.savefig(path, dpi=90)
    return path


def _over_legs(legs: dict | None) -> dict[str, Any]:
    """A run's row entries from its legs: the lowest tank, the worst window, the leg-ticks where
    Eq. 16 with the tank fails (None without a log)."""
    ms = list((legs or {}).values())
    if not ms:
        return {"min_tank_J": None, "worst_window_injected_J": None, "eq16_with_tank_failed_ticks": None}
    return {"min_tank_J": min(m["min_tank_J"] for m in ms),
            "worst_window_injected_J": max(m["worst_window_injected_J"] for m in ms),
            "eq16_with_tank_failed_ticks": sum(m["eq16_with_tank_failed_ticks"] for m in ms)}


def run_tank_study(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                   log: Callable[[str], None] = print, sweep: SweepOptions | None = None) -> dict:
    """The runs of `study_configs` as one sweep into out_dir/<label>/, then tank.md, tank.json
    and, if `figures`, tank.png. Returns {"rows": ..., "files": [...]}."""
    from vsloco.sim.runlog import LOG_NAME, jsonable, load_log

    out_dir = Path(out_dir)
    configs = study_configs(base)
    for k, (label, cfg) in enumerate(configs.items(), start=1):
        log(f"[{k}/{len(configs)}] {label}: variable mode, tank rows {cfg.stiffness_qp.tank_rows}, "
            f"{cfg.terrain} walk of {cfg.duration:g} s, {len(cfg.sim.pushes)} pushes, switching every "
            f"{cfg.controller.cartesian_stiffness.switch_period_s:g} s")

    def describe(label: str, summary: dict, row: dict) -> str:
        return (f"fell {summary.get('fell')} | min tank {markdown_cell(summary.get('min_tank_energy_J'))} J | "
                f"passivity ok {summary.get('passivity_ok')} | {row.get('wall_s') or 0:.0f} s wall")

    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, cfg in configs.items()], out_dir, options,
                       describe=describe, log=log)
    rows: dict[str, dict[str, Any]] = {}
    series: dict[str, dict[str, np.ndarray]] = {}
    for label, cfg in configs.items():
        summary = result.summaries[label] or {}
        e_max, dt = cfg.stiffness_qp.e_max, cfg.controller.control_dt
        path = out_dir / label / LOG_NAME
        legs: dict | None = None
        if summary and path.exists():
            run_log = load_log(path)
            if len(np.asarray(run_log["t"])):
                legs = leg_metrics(run_log, e_max, dt)
                series[label] = time_series(run_log, e_max, dt)
        fell = summary.get("fell")
        rows[label] = {
            "tank_rows": cfg.stiffness_qp.tank_rows, "status": result.rows[label]["status"],
            "error": result.rows[label]["error"], "upright": None if fell is None else not fell,
            "fell_at_s": summary.get("duration_s") if fell else None,
            "solver_failures": summary.get("solver_failures"), "distance_m": summary.get("distance_m"),
            **_over_legs(legs), "legs": legs, "run_dir": label}
    cfg0 = next(iter(configs.values()))
    md, js = out_dir / "tank.md", out_dir / "tank.json"
    md.write_text(tank_markdown(rows, cfg0), encoding="utf-8")
    pushes = [dataclasses.asdict(p) for p in cfg0.sim.pushes]
    cs = cfg0.controller.cartesian_stiffness
    js.write_text(json.dumps(jsonable({"terrain": cfg0.terrain, "duration_s": cfg0.duration,
                                        "e_max_J": cfg0.stiffness_qp.e_max, "pushes": pushes,
                                        "switch_period_s": cs.switch_period_s, "switch_kz_N_m": cs.switch_kz,
                                        "runs": rows}), indent=2) + "\n", encoding="utf-8")
    files = [md, js, result.table]
    if figures and series:
        files.append(tank_figure(series, cfg0, out_dir))
    log(f"tank study: {md}")
    return {"rows": rows, "files": files}
