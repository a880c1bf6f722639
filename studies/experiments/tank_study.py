"""`vsloco study tank`: the tank's guarantee (Eq. 16-18e, 23-24) shown on runs, not assumed.

The variable mode walks on flat ground under a set of disturbances, once with the tank rows of
Eq. 18e (the paper's QP) and once without them (`stiffness_qp.tank_rows = false`: the rows
never bind, and the would-be tank keeps being tracked with its deficit), for each of several
push phases: the first push starts at each time of `PUSH_PHASES_S` (2 to 3.75 s in steps of
0.25 s, one push period), the later ones every `PUSH_EVERY_S` after it. Several phases because
the crawl is chaotic: how much energy the stiffness variation injects depends strongly on
where in the gait the pushes land (over these eight phases, the no-tank runs' worst-window
injection ranged from 2.8 J, below E_max, where the rows never bind and both variants are the
same run, to 27.5 J), so one disturbance set shows the tank at work or not by chance. All runs are one sweep, each in its own folder out_dir/<variant>-p<phase>/ (e.g.
`no_tank-p2.25`). From each log, per leg, the passivity audit (`vsloco.sim.passivity`) gives:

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
plus, per run, whether it stayed upright, solver failures and distance walked. tank.md: per
variant over the phases (runs, errors, upright runs, phases where Eq. 16 with the tank fails
on at least one leg-tick, the worst-window injection's median and max, the failing leg-ticks'
total, the lowest tank), then per run and per leg; tank.json: every run's rows and that
summary; tank.png: per leg against time, for the phase whose no-tank run injected the most,
the worst-window injection, Eq. 16's margin with the tank and the tank (both variants, pushes
shaded); tank_phases.png: every run's worst-window injection against its phase, with E_max.
`--quick` runs the phases of `QUICK_PHASES_S` only.

The disturbances (applied unless the configuration sets its own, below):

- pushes on the pelvis, `PUSH_FORCE_N` sideways (alternating left and right) for `PUSH_S`,
  every `PUSH_EVERY_S` from the phase's first push; the crawl always has three or four feet
  down, so every push acts during stance. Sideways: CENTAURO has no hip roll, so that is where
  a push bends the legs most (joint errors are what a stiffness change pumps energy through);
- a fast-switching target (`controller.cartesian_stiffness.switch_period_s`): every leg but
  the swing leg wants `SWITCH_KZ_N_M` instead of 3e4 N/m for half of every `SWITCH_PERIOD_S`,
  so the QP keeps changing kp.

How the sizes were chosen (12 s flat walks without the tank rows, first push at 2 s, on an
earlier version of the code): pushes of 120 N sideways with a switch to 1e4 N/m kept the tank
from emptying, 200 N sideways tipped both variants over; 120 N sideways with switching to 5e3
N/m injected clearly more than E_max while the robot with the tank stayed upright, so it is the
default. The switch back up to 3e4 N/m at the joint errors a push and the soft half-period
leave is what injects; how much varies strongly with the push phase, hence the phases.
A configuration that sets `sim.pushes` keeps its pushes and runs one phase (labels `tank`,
`no_tank`); one that sets a non-zero `switch_period_s` keeps its switching target (and
`switch_kz`); a `--duration` other than RunConfig's default replaces `DURATION_S` (phases
whose first push would not end a second before the run are left out).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vsloco.controller.robot_description import LEG_NAMES
from vsloco.sim.config import Push, RunConfig
from vsloco.studies.sweep import SweepOptions, SweepRun, StudyInputError, markdown_cell, markdown_table, run_sweep

VARIANTS = {"tank": True, "no_tank": False}
"""Variant -> stiffness_qp.tank_rows."""
FIXED_KEYS = ("scenario", "mode", "terrain", "stiffness_qp.tank_rows")
"""Configuration keys the study sets per run."""
PAGE = "tank.md"
"""The study's results page in its folder (beside tank.json); `vsloco report` publishes it."""
SUMMARY = ("the variable mode under pushes with and without the "
           "tank rows (Eq. 18e): the passivity guarantee on runs")
"""One line for `vsloco study --help`."""
TYPICAL_TIME = "about 1 min with --jobs 2 (63 s measured); --quick: 4 runs (two phases)"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""
CLI_FLAGS = ("quick",)
"""The study-specific flags of `vsloco study` this study takes."""
TERRAIN = "flat"
DURATION_S = 12.0
"""s. Simulated time of each walk (about 60 ticks of switching per push)."""
PUSH_FORCE_N = 120.0
"""N. Sideways force of each push (about 11 % of the robot's weight)."""
PUSH_S = 0.3
"""s. Duration of each push."""
PUSH_PHASES_S = (2.0, 2.25, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75)
"""s. Start of the first push, one phase of the study each (the walk is under way by 2 s); the
phases span one push period (`PUSH_EVERY_S`) in steps of 0.25 s."""
RUN_COUNT = len(VARIANTS) * len(PUSH_PHASES_S)
"""Runs of the study with its defaults (for `vsloco study --help`)."""
QUICK_PHASES_S = (2.0, 3.0)
"""s. The phases of `--quick` (a smoke test: four runs)."""
PUSH_EVERY_S = 2.0
"""s. Time from one push's start to the next one's."""
SWITCH_PERIOD_S = 0.2
"""s. Period of the switching target."""
SWITCH_KZ_N_M = 5.0e3
"""N/m. The value the switching target alternates to (the pattern's stance value is 3e4)."""


def study_pushes(duration: float, first_s: float = PUSH_PHASES_S[0]) -> tuple[Push, ...]:
    """The study's pushes within a walk of `duration` s, from `first_s` every PUSH_EVERY_S:
    alternating left (+y) and right, each ending at least one second before the run does."""
    pushes, t = [], first_s
    while t + PUSH_S <= duration - 1.0:
        sign = 1.0 if len(pushes) % 2 == 0 else -1.0
        pushes.append(Push(t_s=t, duration_s=PUSH_S, force_N=(0.0, sign * PUSH_FORCE_N, 0.0)))
        t += PUSH_EVERY_S
    return tuple(pushes)


def study_duration(base: RunConfig) -> float:
    """s. DURATION_S unless `base` sets a duration other than RunConfig's default."""
    return DURATION_S if base.duration == RunConfig().duration else base.duration


def disturbed(base: RunConfig, first_s: float = PUSH_PHASES_S[0]) -> RunConfig:
    """`base` with the study's duration, pushes (the first at `first_s`) and switching target
    where it sets none (module docstring), as a variable-mode walk on flat ground."""
    duration = study_duration(base)
    pushes = study_pushes(duration, first_s)
    sim = base.sim if base.sim.pushes else dataclasses.replace(base.sim, pushes=pushes)
    cs = base.controller.cartesian_stiffness
    if cs.switch_period_s == 0:
        cs = dataclasses.replace(cs, switch_period_s=SWITCH_PERIOD_S, switch_kz=SWITCH_KZ_N_M)
    controller = dataclasses.replace(base.controller, cartesian_stiffness=cs)
    return dataclasses.replace(base, scenario="walk", mode="variable", terrain=TERRAIN, duration=duration,
                               sim=sim, controller=controller)


def study_phases(base: RunConfig, phases: tuple[float, ...] = PUSH_PHASES_S) -> tuple[float | None, ...]:
    """The push phases the study runs: (None,) when `base` sets its own pushes; otherwise those
    of `phases` whose first push fits in the walk (the first phase, pushless, if none does)."""
    if base.sim.pushes:
        return (None,)
    duration = study_duration(base)
    fit = tuple(p for p in phases if study_pushes(duration, p))
    return fit or phases[:1]


def check_duration(base: RunConfig) -> None:
    """StudyInputError (one line) when the study's pushes do not fit in its walks: a push
    study without a push measures nothing."""
    if base.sim.pushes:
        return
    duration = study_duration(base)
    if not study_pushes(duration, PUSH_PHASES_S[0]):
        need = PUSH_PHASES_S[0] + PUSH_S + 1.0
        raise StudyInputError(f"--duration {duration:g}: the study's first push starts at {PUSH_PHASES_S[0]:g} s "
                              f"and must end a second before the walk does; give at least {need:g} s")


def run_label(variant: str, phase: float | None) -> str:
    """`tank-p2.25`, or the bare variant for a configuration's own pushes."""
    return variant if phase is None else f"{variant}-p{phase:.2f}"


def study_plan(base: RunConfig, phases: tuple[float, ...] = PUSH_PHASES_S) -> dict[str, tuple[str, float | None, RunConfig]]:
    """Label -> (variant, phase [s] or None, configuration): per phase, the disturbed walk with
    and without the tank rows."""
    plan = {}
    for phase in study_phases(base, phases):
        cfg = disturbed(base, PUSH_PHASES_S[0] if phase is None else phase)
        for variant, rows in VARIANTS.items():
            qp = dataclasses.replace(cfg.stiffness_qp, tank_rows=rows)
            plan[run_label(variant, phase)] = (variant, phase, dataclasses.replace(cfg, stiffness_qp=qp))
    return plan


def study_configs(base: RunConfig, phases: tuple[float, ...] = PUSH_PHASES_S) -> dict[str, RunConfig]:
    """Label -> configuration of every run of the study (`study_plan`)."""
    return {label: cfg for label, (_, _, cfg) in study_plan(base, phases).items()}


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


RUN_COLUMNS = ("phase_s", "tank_rows", "status", "upright", "fell_at_s", "solver_failures", "distance_m",
               "min_tank_J", "worst_window_injected_J", "eq16_with_tank_failed_ticks")
RUN_HEADS = ("run", "first push [s]", "tank rows", "status", "upright", "fell at [s]", "solver failures",
             "distance [m]", "min tank [J]", "net injected, worst window [J]", "leg-ticks Eq. 16 with the tank fails")
LEG_COLUMNS = ("eq16_margin_J", "eq16_margin_worst_window_J", "eq16_with_tank_margin_J",
               "eq16_with_tank_failed_ticks", "stiffness_injected_J", "worst_window_injected_J", "min_tank_J")
LEG_HEADS = ("Eq. 16 margin from t = 0 [J]", "Eq. 16 margin, worst window [J]",
             "Eq. 16 with the tank, lowest margin [J]", "ticks Eq. 16 with the tank fails",
             "injected by stiffness variation, total [J]", "net injected, worst window [J]", "min tank [J]")
SUMMARY_HEADS = ("variant", "runs", "errors", "upright", "phases where Eq. 16 with the tank fails",
                 "net injected, worst window: median [J]", "max [J]", "leg-ticks Eq. 16 with the tank fails, total",
                 "min tank [J]")


def _f(value: Any, fmt: str = ".2f") -> str:
    return format(value, fmt) if isinstance(value, float) else markdown_cell(value)


def variant_summary(rows: dict[str, dict]) -> dict[str, dict[str, Any]]:
    """Per variant, over its runs (one per phase): runs, errors, upright runs, phases where Eq. 16
    with the tank fails on at least one leg-tick, the worst-window injection (median, max), the
    failing leg-ticks (total) and the lowest tank; the last four over the runs with a log."""
    out = {}
    for variant in VARIANTS:
        runs = [r for r in rows.values() if r["variant"] == variant]
        logged = [r for r in runs if r["legs"]]
        worst = [r["worst_window_injected_J"] for r in logged]
        out[variant] = {
            "runs": len(runs), "errors": sum(r["status"] != "ok" for r in runs),
            "upright": sum(r["upright"] is True for r in runs),
            "phases_eq16_with_tank_fails": sum(r["eq16_with_tank_failed_ticks"] > 0 for r in logged),
            "phases_with_log": len(logged),
            "worst_window_injected_median_J": float(np.median(worst)) if worst else None,
            "worst_window_injected_max_J": max(worst) if worst else None,
            "eq16_with_tank_failed_ticks_total": sum(r["eq16_with_tank_failed_ticks"] for r in logged) if logged else None,
            "min_tank_J": min(r["min_tank_J"] for r in logged) if logged else None}
    return out


def _setting(cfg: RunConfig, phases: list[float | None]) -> str:
    """The paragraph under the title: the walk, the pushes of the phases, the switching target."""
    push, cs = cfg.sim.pushes, cfg.controller.cartesian_stiffness
    if phases and phases[0] is not None:
        pushes = (f"{len(phases)} phases of pushes on the pelvis, {push[0].duration_s:g} s of {PUSH_FORCE_N:g} N "
                  f"sideways (alternating) every {PUSH_EVERY_S:g} s, the first at "
                  + ", ".join(f"{p:g}" for p in phases) + " s") if push else "no pushes (the walk is too short)"
    else:
        pushes = f"{len(push)} pushes on the pelvis" + (
            f" (first at {push[0].t_s:g} s, {push[0].duration_s:g} s, {list(push[0].force_N)} N)" if push else "")
    return (f"Variable mode, {cfg.terrain} walk of {cfg.duration:g} s; {pushes}; switching target: "
            f"{cs.switch_kz:g} N/m for half of every {cs.switch_period_s:g} s (legs not in swing). "
            f"E_max = {cfg.stiffness_qp.e_max:g} J.")


def _summary_lines(summary: dict[str, dict]) -> list[str]:
    body = [[variant, str(s["runs"]), str(s["errors"]), f"{s['upright']} of {s['runs']}",
             f"{s['phases_eq16_with_tank_fails']} of {s['phases_with_log']}",
             _f(s["worst_window_injected_median_J"]), _f(s["worst_window_injected_max_J"]),
             _f(s["eq16_with_tank_failed_ticks_total"]), _f(s["min_tank_J"])] for variant, s in summary.items()]
    return ["Over the phases (one run per variant and phase):", "", *markdown_table(SUMMARY_HEADS, body)]


def tank_markdown(rows: dict[str, dict], cfg: RunConfig, summary: dict[str, dict] | None = None) -> str:
    """tank.md: the setting, the summary per variant over the phases, the runs, their legs."""
    summary = variant_summary(rows) if summary is None else summary
    phases = list(dict.fromkeys(r["phase_s"] for r in rows.values()))
    lines = ["# The tank's guarantee (vsloco study tank)", "", _setting(cfg, phases), "",
             *_summary_lines(summary), "", "Per run:", "",
             *markdown_table(RUN_HEADS, [[label, *(_f(row.get(k)) for k in RUN_COLUMNS)] for label, row in rows.items()]),
             "", "Per leg:", ""]
    legs = [[label, leg, *(_f(m[k]) for k in LEG_COLUMNS)]
            for label, row in rows.items() for leg, m in (row.get("legs") or {}).items()]
    lines += markdown_table(("run", "leg", *LEG_HEADS), legs)
    lines += ["", "Eq. 16's margin: the smallest M_i(s, k) = -(net energy the stiffness variation injected "
              "into the leg over [t_s, t_k]), over the windows from t = 0 and over all windows; the tank "
              "bounds it below by what it held (>= -E_max). Eq. 16 with the tank: min over ticks of "
              "E_i(s^-) + M_i(s, k), >= 0 when the tank covers every injection. Injected total: dt sum "
              "of max(0, 1/2 q~' Kp_dot q~). Without the tank rows the tank is the would-be tank, kept "
              "with its deficit (below 0). From the passivity audit (vsloco.sim.passivity) of each "
              "run's log.", ""]
    return "\n".join(lines)


def tank_figure(series: dict[str, dict[str, np.ndarray]], cfg: RunConfig, out_dir: Path, note: str = "") -> Path:
    """tank.png: per leg (columns) against time, the worst-window injection (with E_max), Eq. 16's
    margin with the tank and the tank, one line per run; pushes shaded; `note` ends the title."""
    from matplotlib.figure import Figure

    from vsloco.studies.plotting import save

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
    fig.suptitle(f"Tank study{note}: dashed lines E_max = {e_max:g} J and 0; grey: pushes on the pelvis")
    return save(fig, out_dir / "tank.png", 90)


def phases_figure(rows: dict[str, dict], e_max: float, out_dir: Path) -> Path:
    """tank_phases.png: the worst-window injection of every run against its first push's time,
    one marker series per variant (hollow: the run fell), with E_max."""
    from matplotlib.figure import Figure

    from vsloco.studies.plotting import save

    fig = Figure(figsize=(7, 3.5), layout="constrained")
    ax = fig.subplots()
    for k, variant in enumerate(VARIANTS):
        runs = [r for r in rows.values() if r["variant"] == variant and r["legs"] and r["phase_s"] is not None]
        for fell in (False, True):
            pts = [(r["phase_s"] + 0.02 * (2 * k - 1), r["worst_window_injected_J"]) for r in runs
                   if (r["upright"] is False) is fell]
            if pts:
                ax.plot(*zip(*pts), ls="none", marker="o", color=f"C{k}", mfc="none" if fell else f"C{k}",
                        label=f"{variant}" + (" (fell)" if fell else ""))
    ax.axhline(e_max, color="k", lw=0.6, ls="--", label=f"E_max = {e_max:g} J")
    ax.set_xlabel("first push [s]")
    ax.set_ylabel("net injected, worst window [J]\n(max over legs)")
    ax.legend(fontsize=8)
    return save(fig, out_dir / "tank_phases.png", 90)


def _over_legs(legs: dict | None) -> dict[str, Any]:
    """A run's row entries from its legs: the lowest tank, the worst window, the leg-ticks where
    Eq. 16 with the tank fails (None without a log)."""
    ms = list((legs or {}).values())
    if not ms:
        return {"min_tank_J": None, "worst_window_injected_J": None, "eq16_with_tank_failed_ticks": None}
    return {"min_tank_J": min(m["min_tank_J"] for m in ms),
            "worst_window_injected_J": max(m["worst_window_injected_J"] for m in ms),
            "eq16_with_tank_failed_ticks": sum(m["eq16_with_tank_failed_ticks"] for m in ms)}


def _run_log(out_dir: Path, label: str, summary: dict | None):
    """The run's log, or None when it left no summary or an empty log."""
    from vsloco.sim.runlog import LOG_NAME, load_log
    path = out_dir / label / LOG_NAME
    if not summary or not path.exists():
        return None
    run_log = load_log(path)
    return run_log if len(np.asarray(run_log["t"])) else None


def _run_row(variant: str, phase: float | None, cfg: RunConfig, sweep_row: dict, summary: dict | None,
             run_log) -> dict[str, Any]:
    """A run's row of tank.json: the variant, its phase, the sweep's status and the audit."""
    summary = summary or {}
    legs = None if run_log is None else leg_metrics(run_log, cfg.stiffness_qp.e_max, cfg.controller.control_dt)
    fell = summary.get("fell")
    return {"variant": variant, "phase_s": phase, "push_times_s": [p.t_s for p in cfg.sim.pushes],
            "tank_rows": cfg.stiffness_qp.tank_rows, "status": sweep_row["status"], "error": sweep_row["error"],
            "upright": None if fell is None else not fell, "fell_at_s": summary.get("duration_s") if fell else None,
            "solver_failures": summary.get("solver_failures"), "distance_m": summary.get("distance_m"),
            **_over_legs(legs), "legs": legs}


def figure_phase(rows: dict[str, dict]) -> float | None:
    """The phase whose no-tank run injected the most over its worst window, among the phases
    where both variants stayed upright (a fall's own injection is not the tank's case), else
    among all; the first phase when no no-tank run left a log."""
    logged = [r for r in rows.values() if r["variant"] == "no_tank" and r["legs"]]
    if not logged:
        return next(iter(rows.values()))["phase_s"]
    fell = {r["phase_s"] for r in rows.values() if r.get("upright") is False}
    upright = [r for r in logged if r["phase_s"] not in fell]
    return max(upright or logged, key=lambda r: r["worst_window_injected_J"])["phase_s"]


def _figures(rows: dict[str, dict], plan: dict, out_dir: Path) -> list[Path]:
    """tank.png for `figure_phase`'s two runs (those with a log) and tank_phases.png."""
    from vsloco.sim.runlog import LOG_NAME, load_log
    phase = figure_phase(rows)
    labels = [label for label, (_, p, _) in plan.items() if p == phase]
    cfg = plan[labels[0]][2]
    e_max, dt = cfg.stiffness_qp.e_max, cfg.controller.control_dt
    series = {}
    for label in labels:
        if rows[label]["legs"]:  # the run left a log with ticks
            series[label] = time_series(load_log(out_dir / label / LOG_NAME), e_max, dt)
    files = []
    if series:
        note = "" if phase is None else f", first push at {phase:g} s (the largest no-tank injection)"
        files.append(tank_figure(series, cfg, out_dir, note))
    if len({r["phase_s"] for r in rows.values()}) > 1:
        files.append(phases_figure(rows, e_max, out_dir))
    return files


def _write_json(path: Path, rows: dict, summary: dict, cfg0: RunConfig, phases: list) -> None:
    from vsloco.sim.runlog import jsonable
    cs = cfg0.controller.cartesian_stiffness
    pushes = [dataclasses.asdict(p) for p in cfg0.sim.pushes]
    data = {"terrain": cfg0.terrain, "duration_s": cfg0.duration, "e_max_J": cfg0.stiffness_qp.e_max,
            "phases_s": phases, "push_every_s": PUSH_EVERY_S, "pushes_first_phase": pushes,
            "switch_period_s": cs.switch_period_s, "switch_kz_N_m": cs.switch_kz,
            "figure_phase_s": figure_phase(rows), "summary": summary, "runs": rows}
    path.write_text(json.dumps(jsonable(data), indent=2) + "\n", encoding="utf-8")


def run_tank_study(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                   log: Callable[[str], None] = print, sweep: SweepOptions | None = None,
                   quick: bool = False) -> dict:
    """The runs of `study_plan` (PUSH_PHASES_S, or QUICK_PHASES_S if `quick`) as one sweep into
    out_dir/<label>/, then tank.md, tank.json and, if `figures`, tank.png and tank_phases.png.
    Returns {"rows": ..., "summary": ..., "files": [...]}."""
    out_dir = Path(out_dir)
    check_duration(base)
    plan = study_plan(base, QUICK_PHASES_S if quick else PUSH_PHASES_S)
    for k, (label, (_, _, cfg)) in enumerate(plan.items(), start=1):
        log(f"[{k}/{len(plan)}] {label}: variable mode, tank rows {cfg.stiffness_qp.tank_rows}, "
            f"{cfg.terrain} walk of {cfg.duration:g} s, {len(cfg.sim.pushes)} pushes"
            + (f" from {cfg.sim.pushes[0].t_s:g} s" if cfg.sim.pushes else "")
            + f", switching every {cfg.controller.cartesian_stiffness.switch_period_s:g} s")

    def describe(label: str, summary: dict, row: dict) -> str:
        return (f"fell {summary.get('fell')} | min tank {markdown_cell(summary.get('min_tank_energy_J'))} J | "
                f"passivity ok {summary.get('passivity_ok')} | {row.get('wall_s') or 0:.0f} s wall")

    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep([SweepRun(label, cfg) for label, (_, _, cfg) in plan.items()], out_dir, options,
                       describe=describe, log=log)
    rows = {label: {**_run_row(variant, phase, cfg, result.rows[label], result.summaries[label],
                               _run_log(out_dir, label, result.summaries[label])), "run_dir": label}
            for label, (variant, phase, cfg) in plan.items()}
    summary = variant_summary(rows)
    cfg0 = next(iter(plan.values()))[2]
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(tank_markdown(rows, cfg0, summary), encoding="utf-8")
    _write_json(js, rows, summary, cfg0, list(dict.fromkeys(r["phase_s"] for r in rows.values())))
    files = [md, js, result.table]
    if figures:
        files += _figures(rows, plan, out_dir)
    log(f"tank study: {md}")
    return {"rows": rows, "summary": summary, "files": files}
