"""`vsloco study step-height`: how high a single step the blind crawl walks up, and down, per mode.

The terrain is one step of height h (`step_toml`): up, a tread whose top is at h after a riser
(the robot starts on the ground at z = 0); down, the robot starts on a platform whose top is at
h and walks off its edge onto the ground at z = 0. h runs over HEIGHTS_M (2 to 16 cm in 2 cm
steps). The riser stands at RISER_X_M plus a shift: N_SHIFTS shifts spread over one step length
(`planner.step_length`, 0.20 m by default: 0, 4, 8, 12 and 16 cm), so the wheels meet the edge at
different phases of the gait. Each shift is walked with N_SEEDS seeds (`seed` + 0, 1, ...) of the
torque measurement noise (`sim.torque_noise_std` = TORQUE_NOISE_STD_NM, the middle of the
population study's 0 to 2 Nm: without noise the seeds would give identical runs). The goal is the
base GOAL_PAST_RISER_M past the riser, so that the hind wheels, 0.45 m behind the base and up to
half a step length behind their nominal place, end well past the edge.

Success (`run_outcome`): the run's own success (summary.json: base at the goal, within
`sim.metrics.GOAL_TOLERANCE_M`, and no fall), and at the end of the run all four wheels on the
far level: each wheel centre at least a wheel radius past the riser (a wheel that close cannot
rest on the edge) and each contact point (the wheel's lowest point, `feet_pos` of the log's last
row) within FOOT_LEVEL_TOLERANCE_M of the far tread's height. The run's own criterion looks at
the base only; the feet rule makes "down" mean all four feet below, and "up" all four on top.

Leg length (`leg_length_m`): the distance from the hip-pitch joint to the wheel centre in the
nominal stance (`controller.stance.nominal_stance` at `controller.stand_height`), 0.579 m with the
default configuration; the figure's top axis and the tables give h over it.

Counts by default: 8 heights x 2 directions x 5 shifts x 2 seeds = 160 runs per mode, 10 per
(mode, direction, height) cell; modes high, low and variable: 480 runs. A run walks 1.4 to 1.56 m.
Measured on this machine (a 4 cm step up, mode high, riser at 0.60 m): 50.6 s of simulated time
to the goal, 29 s of CPU (1.75x real time on a free core; 68 s of wall time with the 2 cores
shared by five sessions). A run that stalls goes on to the 150 s limit (`duration`), about 85 s
of CPU; a fall ends a run early. The full study therefore needs 480 x 30 to 85 s, about 4 to 11
CPU-hours: 2 to 6 hours with `--jobs 2` on two free cores, less on a Ray cluster (`--engine
ray`). `--n N` sets the runs per cell (`cell_size`): `--n 2` walks two shifts (0 and 10 cm) with
one seed each, a fifth of the runs. `--quick` (a smoke test, under a minute): heights 4 and 12
cm, up and down, one shift, one seed, mode high, each run stopped at 3 s (so none reaches its
goal).

Output: the run folders (`<mode>-<up|down>-h<cm>-s<shift>-r<seed>`), results.csv,
step_height.md / step_height.json (per mode, direction and height: successes, runs, the rate with
its Wilson 95% interval, the failures by kind; where each mode's success first falls below 50%)
and step_height.png (success rate against h, one panel per direction). The sweep resumes: a rerun
over the same folder runs only what is not complete.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from vsloco.sim.config import RunConfig
from vsloco.studies.experiments.population_study import MODES
from vsloco.studies.statistics import wilson_interval
from vsloco.studies.sweep import StudyInputError, SweepOptions, SweepRun, markdown_table, run_sweep

SCALES_TERRAINS = True
"""The terrains follow the robot's legs (`robot_scale`): every robot may run this study."""

HEIGHTS_M = (0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16)
"""m. Step heights."""
DIRECTIONS = ("up", "down")
N_SHIFTS = 5
"""Riser shifts per height and direction: k / N_SHIFTS of a step length, k = 0 .. N_SHIFTS - 1."""
N_SEEDS = 2
"""Seeds per shift (the run's `seed`: base seed + 0, 1, ...)."""
DEFAULT_MODES = ("high", "low", "variable")
"""Labels of population_study.MODES run by default (variable_no_adaptation on request)."""
RISER_X_M = 0.60
"""m. The riser's x before its shift: 15 cm ahead of the front contact points of the nominal
stance (controller.stance_foot_x 0.45 m), 7 cm beyond a wheel radius, as the built-in steps."""
GOAL_PAST_RISER_M = 0.8
"""m. The walk's goal: base x this far past the riser (the hind contact points 0.35 m past it)."""
TORQUE_NOISE_STD_NM = 1.0
"""Nm. Standard deviation of the torque measurement noise of every run (the seeds draw it)."""
FOOT_LEVEL_TOLERANCE_M = 0.01
"""m. A contact point this close to the far tread's height stands on it (contact penetration
is about a millimetre; the smallest step is 2 cm)."""
TERRAIN_WIDTH_M, TERRAIN_DEPTH_M, START_X_M, FAR_TREAD_M = 2.0, 0.3, -3.0, 2.0
"""m. Width (y) of the boxes, depth below the lower tread, where the start tread begins, and the
length of the far tread past the riser."""
QUICK_HEIGHTS_M, QUICK_SHIFTS, QUICK_SEEDS, QUICK_MODES, QUICK_DURATION_S = (0.04, 0.12), 1, 1, ("high",), 3.0
"""--quick: heights (m), shifts, seeds, modes (unless --modes), and each run's time limit (s)."""
MAX_N = 50
"""Most runs per cell `--n` takes: N_SHIFTS shifts of 10 seeds each."""
HALF = 0.5
"""-. The success rate whose crossing the study reports."""

FIXED_KEYS = ("scenario", "mode", "terrain", "distance", "planner.touchdown_adaptation",
              "sim.torque_noise_std")
"""Configuration keys the study sets per run (a --set of them is refused); --seed moves the seeds."""
PAGE = "step_height.md"
"""The study's results page in its folder (beside step_height.json); `vsloco report` publishes it."""
SUMMARY = "success against the height of one step up or down (2 to 16 cm), per mode"
"""One line for `vsloco study --help`."""
RUN_COUNT = len(DEFAULT_MODES) * len(DIRECTIONS) * len(HEIGHTS_M) * N_SHIFTS * N_SEEDS
"""Runs of the study with its defaults."""
TYPICAL_TIME = "2 to 6 h with --jobs 2 (4 to 11 CPU-hours); --n 2: a fifth of it; --quick: 4 runs of 3 s"
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""
CLI_FLAGS = ("n", "quick", "modes")
"""The study-specific flags of `vsloco study` this study takes."""


class StepHeightError(StudyInputError):
    """A --modes or --n the study cannot use (one line)."""


@dataclasses.dataclass(frozen=True)
class StepSpec:
    """One terrain: a single step."""

    direction: str
    """'up' (start at z = 0, far tread at h) or 'down' (start at h, far tread at z = 0)."""
    height_m: float
    """m. Height of the step (positive either way)."""
    shift_m: float
    """m. The riser's shift from `riser0_m`."""
    riser0_m: float = RISER_X_M
    """m. The riser's x before its shift (RISER_X_M on the default robot, `Plan.riser0_m`)."""

    @property
    def riser_x_m(self) -> float:
        return round(self.riser0_m + self.shift_m, 6)

    @property
    def start_level_m(self) -> float:
        return 0.0 if self.direction == "up" else self.height_m

    @property
    def far_level_m(self) -> float:
        return self.height_m if self.direction == "up" else 0.0


def shifts_m(step_length: float, n: int = N_SHIFTS) -> tuple[float, ...]:
    """m. The riser shifts: n phases spread evenly over one step length."""
    return tuple(round(k * step_length / n, 4) for k in range(n))


def step_toml(spec: StepSpec) -> str:
    """The step as a terrain file: the start tread and the far tread, no infinite ground."""
    x = spec.riser_x_m
    bottom = -TERRAIN_DEPTH_M
    lines = [f"# vsloco study step-height: a {100 * spec.height_m:g} cm step {spec.direction}, riser at "
             f"x = {x:.4f} m (shift {spec.shift_m:+.4f} m)", "ground = false"]
    for (x0, x1), top in (((START_X_M, x), spec.start_level_m), ((x, x + FAR_TREAD_M), spec.far_level_m)):
        lines += ["[[box]]", f"position = [{(x0 + x1) / 2:.4f}, 0.0, {(top + bottom) / 2:.4f}]",
                  f"size = [{x1 - x0:.4f}, {TERRAIN_WIDTH_M:.4f}, {top - bottom:.4f}]"]
    return "\n".join(lines) + "\n"


def run_label(mode: str, spec: StepSpec, shift_index: int, seed_index: int, scale: float = 1.0) -> str:
    """The run's folder name: the height in cm, or in mm on a robot scaled from the default one."""
    h = f"h{round(100 * spec.height_m):02d}" if scale == 1.0 else f"h{round(1000 * spec.height_m):03d}mm"
    return f"{mode}-{spec.direction}-{h}-s{shift_index}-r{seed_index}"


def check_modes(modes: Sequence[str] | None, quick: bool = False) -> tuple[str, ...]:
    """The mode labels to run (DEFAULT_MODES, or QUICK_MODES with `quick`); StepHeightError
    naming an unknown one."""
    if not modes:
        return QUICK_MODES if quick else DEFAULT_MODES
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise StepHeightError(f"--modes {','.join(unknown)}: unknown (known: {', '.join(MODES)})")
    return tuple(dict.fromkeys(modes))


def cell_size(n: int | None) -> tuple[int, int]:
    """(riser shifts, seeds) of a cell of `n` runs (`--n`, runs per mode, direction and height):
    N_SHIFTS x N_SEEDS by default; else min(n, N_SHIFTS) shifts spread over a step length, each
    with n / shifts seeds. StepHeightError unless n is in [1, MAX_N] and a whole number of seeds
    per shift."""
    if n is None:
        return N_SHIFTS, N_SEEDS
    if not 1 <= n <= MAX_N:
        raise StepHeightError(f"--n {n}: must be within [1, {MAX_N}] runs per mode, direction and height")
    shifts = min(n, N_SHIFTS)
    if n % shifts:
        raise StepHeightError(f"--n {n}: above {N_SHIFTS} it must be a multiple of {N_SHIFTS} (the riser shifts)")
    return shifts, n // shifts


def check_cli(modes: Sequence[str] | None = None, quick: bool = False, n: int | None = None, **_: Any) -> None:
    """The CLI's check before anything runs (StepHeightError)."""
    check_modes(modes, quick)
    cell_size(n)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the study runs: heights, shifts and seeds, modes."""

    heights_m: tuple[float, ...]
    shifts_m: tuple[float, ...]
    seeds: tuple[int, ...]
    modes: tuple[str, ...]
    scale: float = 1.0
    """-. The robot's leg length over the default robot's (`robot_scale`): heights, the riser's
    place past the front feet, the goal and the feet's tolerance are the default robot's times
    it, so the heights are the same fractions of leg length on every robot."""
    riser0_m: float = RISER_X_M
    """m. The riser's x before its shift: the front contact points plus 15 cm times `scale`."""
    torque_noise_std: float = TORQUE_NOISE_STD_NM
    """Nm. The torque measurement noise: TORQUE_NOISE_STD_NM times the robot's peak torque over
    the default robot's."""

    @property
    def goal_past_riser_m(self) -> float:
        return GOAL_PAST_RISER_M * self.scale

    @property
    def foot_level_tolerance_m(self) -> float:
        return FOOT_LEVEL_TOLERANCE_M * self.scale

    @property
    def runs_per_cell(self) -> int:
        return len(self.shifts_m) * len(self.seeds)

    @property
    def n_runs(self) -> int:
        return len(self.modes) * len(DIRECTIONS) * len(self.heights_m) * self.runs_per_cell


def study_plan(base: RunConfig, modes: Sequence[str] | None = None, quick: bool = False,
               n: int | None = None) -> Plan:
    """The runs: QUICK_* with `quick`, else HEIGHTS_M with `cell_size(n)` runs per cell; on a
    robot other than the default one, every length scaled to its legs (`Plan.scale`)."""
    step = base.planner.step_length
    scaled = robot_scaling(base)
    if quick:
        plan = Plan(QUICK_HEIGHTS_M, shifts_m(step, QUICK_SHIFTS), tuple(base.seed + k for k in range(QUICK_SEEDS)),
                    check_modes(modes, quick=True))
    else:
        n_shifts, n_seeds = cell_size(n)
        plan = Plan(HEIGHTS_M, shifts_m(step, n_shifts), tuple(base.seed + k for k in range(n_seeds)),
                    check_modes(modes))
    if scaled is None:
        return plan
    scale, riser0, noise = scaled
    return dataclasses.replace(plan, heights_m=tuple(round(h * scale, 4) for h in plan.heights_m), scale=scale,
                               riser0_m=riser0, torque_noise_std=noise)


def robot_scaling(base: RunConfig) -> tuple[float, float, float] | None:
    """(leg length over the default robot's, the riser's x before its shift, the torque noise)
    of `base`'s robot (`robot_scale`); None on the default robot (the study's own figures)."""
    from vsloco.studies.experiments.robot_scale import for_config
    scaling = for_config(base)
    if scaling is None:
        return None
    return scaling.scale, scaling.x(RISER_X_M), scaling.torque(TORQUE_NOISE_STD_NM)


def study_runs(base: RunConfig, out_dir: Path, plan: Plan) -> list[SweepRun]:
    """Every mode on every step, each run with its own copy of the terrain file."""
    runs = []
    sim = dataclasses.replace(base.sim, torque_noise_std=plan.torque_noise_std)
    for label in plan.modes:
        change = MODES[label]
        planner = dataclasses.replace(base.planner, touchdown_adaptation=change["touchdown_adaptation"])
        for direction in DIRECTIONS:
            for h in plan.heights_m:
                for i, shift in enumerate(plan.shifts_m):
                    spec = StepSpec(direction, h, shift, plan.riser0_m)
                    for j, seed in enumerate(plan.seeds):
                        name = run_label(label, spec, i, j, plan.scale)
                        terrain_file = (Path(out_dir) / name / "terrain.toml").resolve()
                        cfg = dataclasses.replace(base, scenario="walk", mode=change["mode"], planner=planner,
                                                  sim=sim, terrain=str(terrain_file), seed=seed,
                                                  distance=spec.riser_x_m + plan.goal_past_riser_m)
                        tags = {"mode_label": label, "direction": direction, "height_m": h, "shift_m": shift,
                                "riser_x_m": spec.riser_x_m, "seed": seed}
                        runs.append(SweepRun(name, cfg, {"terrain.toml": step_toml(spec)}, tags))
    return runs


def leg_length_m(base: RunConfig) -> float:
    """m. Mean over the legs of the hip-pitch joint (the robot file's reach_from) to foot-link
    origin (the wheel centre) distance in the nominal stance."""
    from vsloco.controller.model import RobotModel
    from vsloco.controller.stance import nominal_stance
    c = base.controller
    model = RobotModel(base.sim.robot, spec=base.robot)
    nominal_stance(model, c.stand_height, feet_xy=np.array(c.stance_feet_xy()))  # leaves the model there
    return float(np.mean(np.linalg.norm(model.foot_origins() - model.hip_positions(), axis=1)))


def final_feet_post(run_dir: Path) -> dict[str, Any]:
    """The contact points of the log's last row with all four (4x3, m, world; None without a
    log), computed on the worker: the sweep keeps them in summary.json as final_feet_xyz."""
    from vsloco.sim.runlog import LOG_NAME, load_log
    path = Path(run_dir) / LOG_NAME
    if not path.exists():
        return {"final_feet_xyz": None}
    feet = np.asarray(load_log(path).get("feet_pos", np.empty((0, 12))), dtype=float)
    rows = np.flatnonzero(np.isfinite(feet).all(axis=1)) if feet.ndim == 2 else []
    return {"final_feet_xyz": feet[rows[-1]].reshape(4, 3).tolist() if len(rows) else None}


def feet_on_level(feet_xyz: Any, riser_x: float, level: float, robot: str | None = None,
                  tolerance: float = FOOT_LEVEL_TOLERANCE_M) -> bool | None:
    """All four feet on the far tread: centre x at least a contact radius (of `robot`, default
    the default robot) past the riser and the contact point within `tolerance` of `level`. None
    without feet."""
    from vsloco.controller.robots import DEFAULT_ROBOT, robot_spec
    if feet_xyz is None:
        return None
    radius = robot_spec(robot or DEFAULT_ROBOT).contact_radius
    feet = np.asarray(feet_xyz, dtype=float).reshape(4, 3)
    past = feet[:, 0] >= riser_x + radius
    on = np.abs(feet[:, 2] - level) <= tolerance
    return bool(np.all(past & on))


def run_outcome(summary: Mapping[str, Any], riser_x: float, far_level: float,
                tolerance: float = FOOT_LEVEL_TOLERANCE_M) -> dict[str, Any]:
    """success (the module's rule), and the failure's kind: 'fell', 'short of goal' (no fall, the
    base did not reach the goal), 'feet off the level' (goal reached, a foot not on the far tread).
    The feet are those of the summary's robot."""
    on = feet_on_level(summary.get("final_feet_xyz"), riser_x, far_level, summary.get("robot"), tolerance)
    run_ok = bool(summary.get("success"))
    if summary.get("fell"):
        failure = "fell"
    elif not run_ok:
        failure = "short of goal"
    elif not on:
        failure = "feet off the level"
    else:
        failure = None
    return {"success": failure is None, "run_success": run_ok, "feet_on_level": on, "failure": failure}


FAILURES = ("fell", "short of goal", "feet off the level")


def cell_statistics(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One (mode, direction, height) cell from its runs' rows (status, success, failure)."""
    ran = [r for r in rows if r.get("status") == "ok"]
    ok = sum(bool(r.get("success")) for r in ran)
    low, high = wilson_interval(ok, len(ran))
    return {"runs": len(rows), "errors": len(rows) - len(ran), "successes": ok,
            "success_rate": ok / len(ran) if ran else None, "success_rate_ci": [low, high],
            "failures": {kind: sum(r.get("failure") == kind for r in ran) for kind in FAILURES}}


def below_half(cells: Mapping[float, Mapping[str, Any]]) -> dict[str, Any]:
    """Where a (mode, direction) curve falls below HALF: the lowest height whose success rate is
    below it (first_below_m), and the height at which the straight line between it and the height
    before it crosses HALF (crossing_m; None when the lowest height is already below, or none is)."""
    pts = sorted((h, c["success_rate"]) for h, c in cells.items() if c.get("success_rate") is not None)
    for k, (h, rate) in enumerate(pts):
        if rate < HALF:
            if k == 0:
                return {"first_below_m": h, "crossing_m": None}
            h0, r0 = pts[k - 1]
            return {"first_below_m": h, "crossing_m": h0 + (r0 - HALF) / (r0 - rate) * (h - h0)}
    return {"first_below_m": None, "crossing_m": None}


def describe_below(b: Mapping[str, Any], heights: Sequence[float]) -> str:
    """One phrase for `below_half`'s result."""
    if b["first_below_m"] is None:
        return f"not below 50% up to {100 * max(heights):g} cm" if heights else "no runs"
    if b["crossing_m"] is None:
        return f"below 50% from the lowest height ({100 * b['first_below_m']:g} cm)"
    return f"below 50% from {100 * b['first_below_m']:g} cm (crossing 50% at {100 * b['crossing_m']:.1f} cm)"


def study_statistics(rows: Sequence[Mapping[str, Any]], plan: Plan) -> dict[str, Any]:
    """cells[mode][direction][height] and below[mode][direction] from every run's row."""
    cells: dict[str, dict[str, dict[float, dict]]] = {}
    below: dict[str, dict[str, dict]] = {}
    for mode in plan.modes:
        cells[mode], below[mode] = {}, {}
        for d in DIRECTIONS:
            cells[mode][d] = {h: cell_statistics([r for r in rows if r["mode_label"] == mode and
                                                  r["direction"] == d and r["height_m"] == h])
                              for h in plan.heights_m}
            below[mode][d] = below_half(cells[mode][d])
    return {"cells": cells, "below_half": below}


# --------------------------------------------------------------------------- report


def _rate(c: Mapping[str, Any]) -> str:
    errors = f" ({c['errors']} error{'s' if c['errors'] != 1 else ''})" if c["errors"] else ""
    if c["success_rate"] is None:
        return f"{c['successes']}/0{errors}"
    lo, hi = c["success_rate_ci"]
    return f"{c['successes']}/{c['runs'] - c['errors']}, {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]{errors}"


def command_line(plan: Plan, base: RunConfig, quick: bool) -> str:
    parts = ["vsloco study step-height"]
    from vsloco.controller.robots import DEFAULT_ROBOT
    if base.robot != DEFAULT_ROBOT:
        parts.append(f"--robot {base.robot}")
    if quick:
        parts.append("--quick")
    elif plan.runs_per_cell != N_SHIFTS * N_SEEDS:
        parts.append(f"--n {plan.runs_per_cell}")
    if plan.modes != (QUICK_MODES if quick else DEFAULT_MODES):
        parts.append(f"--modes {','.join(plan.modes)}")
    if plan.seeds and plan.seeds[0] != 0:
        parts.append(f"--seed {plan.seeds[0]}")
    return " ".join(parts)


def step_height_markdown(stats: Mapping[str, Any], plan: Plan, meta: Mapping[str, Any]) -> str:
    leg = meta["leg_length_m"]
    lines = ["# Success against step height (vsloco study step-height)", "",
             f"Command: `{meta['command']}` (with --config and --set as each run's config.toml records).", "",
             f"One step of height h, up and down, h {', '.join(f'{100 * h:g}' for h in plan.heights_m)} cm; "
             f"riser at x = {plan.riser0_m:.2f} m plus {len(plan.shifts_m)} shift(s) "
             f"({', '.join(f'{100 * s:g}' for s in plan.shifts_m)} cm, over one step length of "
             f"{100 * meta['step_length_m']:g} cm); {len(plan.seeds)} seed(s) ({', '.join(map(str, plan.seeds))}) "
             f"of {plan.torque_noise_std:g} Nm torque measurement noise; modes {', '.join(plan.modes)}. "
             f"{plan.runs_per_cell} runs per cell, {plan.n_runs} runs. Goal: base {plan.goal_past_riser_m:g} m past "
             f"the riser; time limit {meta['duration_limit_s']:g} s per run.", "",
             f"Leg length (hip-pitch joint to wheel centre, nominal stance at "
             f"{meta['stand_height_m']:g} m): {leg:.3f} m.", "",
             "Success: the run's own (base at the goal, no fall) and, at its end, all four wheels on the far "
             f"tread (wheel centre at least a wheel radius past the riser, contact point within "
             f"{100 * plan.foot_level_tolerance_m:g} cm of the tread). Rates: successes over the runs that ended "
             "without error, Wilson 95% intervals.", ""]
    heads = ["h [cm]", "h / leg"] + [f"{m} {d}" for m in plan.modes for d in DIRECTIONS]
    body = [[f"{100 * h:g}", f"{h / leg:.3f}"] + [_rate(stats["cells"][m][d][h]) for m in plan.modes
                                                  for d in DIRECTIONS] for h in plan.heights_m]
    lines += ["## Successes / runs, rate [95% CI]", "", *markdown_table(heads, body), ""]
    body = [[m, d, describe_below(stats["below_half"][m][d], plan.heights_m)]
            for m in plan.modes for d in DIRECTIONS]
    lines += ["## Where each mode falls below 50%", "", *markdown_table(["mode", "direction", "success"], body),
              "", "First height below: the lowest height whose rate is below 50%; the crossing interpolates the "
              "rate linearly between that height and the one before it.", ""]
    body = [[m, d, *(str(sum(c["failures"][k] for c in stats["cells"][m][d].values())) for k in FAILURES),
             str(sum(c["errors"] for c in stats["cells"][m][d].values()))]
            for m in plan.modes for d in DIRECTIONS]
    lines += ["## Failures by kind (all heights)", "", *markdown_table(["mode", "direction", *FAILURES, "errors"], body),
              ""]
    return "\n".join(lines)


def step_height_figure(stats: Mapping[str, Any], plan: Plan, leg: float, out_dir: Path) -> Path:
    """step_height.png: success rate (Wilson 95% bars) against h, up and down panels, one line per
    mode, h / leg length on the top axis, each mode's 50% crossing marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.5), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    hs = np.array(plan.heights_m) * 100
    width = (hs[1] - hs[0]) if len(hs) > 1 else 2.0
    for ax, d in zip(axes, DIRECTIONS):
        for k, mode in enumerate(plan.modes):
            cells = stats["cells"][mode][d]
            pts = [(100 * h, c) for h, c in cells.items() if c["success_rate"] is not None]
            if not pts:
                continue
            dx = (k - (len(plan.modes) - 1) / 2) * 0.08 * width  # modes side by side
            x = np.array([p[0] for p in pts]) + dx
            y = np.array([p[1]["success_rate"] for p in pts])
            err = np.array([[yy - p[1]["success_rate_ci"][0], p[1]["success_rate_ci"][1] - yy]
                            for yy, p in zip(y, pts)]).T.clip(min=0.0)  # rounding at 0 and 1
            ax.errorbar(x, y, yerr=err, color=f"C{k}", marker="o", capsize=3, label=mode)
            b = stats["below_half"][mode][d]
            mark = b["crossing_m"] if b["crossing_m"] is not None else b["first_below_m"]
            if mark is not None:
                ax.axvline(100 * mark, color=f"C{k}", ls=":", lw=1.5)
                ax.annotate(f"{mode} < 50%\nfrom {100 * b['first_below_m']:g} cm", (100 * mark, 0.02 + 0.1 * k),
                            color=f"C{k}", fontsize="small", xytext=(3, 0), textcoords="offset points")
        ax.axhline(HALF, color="0.5", ls="--", lw=1)
        ax.set_xlim(hs.min() - width / 2, hs.max() + width / 2)
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlabel("step height h [cm]")
        ax.set_title(f"step {d}")
        top = ax.secondary_xaxis("top", functions=(lambda c: c / 100 / leg, lambda r: r * leg * 100))
        top.set_xlabel(f"h / leg length ({leg:.3f} m)")
    axes[0].set_ylabel("success rate (Wilson 95%)")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc="best", fontsize="small")
    FigureCanvasAgg(fig)
    path = out_dir / "step_height.png"
    fig.savefig(path, dpi=100)
    return path


def run_step_height(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                    log: Callable[[str], None] = print, sweep: SweepOptions | None = None,
                    quick: bool = False, modes: Sequence[str] | None = None, n: int | None = None) -> dict:
    """The step-height sweep into out_dir/<label>/, then step_height.md / .json and, if `figures`,
    step_height.png. `quick`: QUICK_* heights, shifts, seeds and modes, each run stopped at
    QUICK_DURATION_S. `modes`: labels of population_study.MODES (default DEFAULT_MODES). `n`:
    runs per mode, direction and height (`cell_size`; default N_SHIFTS x N_SEEDS).
    Returns {"stats", "plan", "files"}."""
    from vsloco.sim.runlog import jsonable

    out_dir = Path(out_dir)
    if quick:
        base = dataclasses.replace(base, duration=min(base.duration, QUICK_DURATION_S))
    plan = study_plan(base, modes, quick, n)
    runs = study_runs(base, out_dir, plan)
    leg = leg_length_m(base)
    log(f"step-height: {plan.n_runs} runs (modes {', '.join(plan.modes)}; up and down; heights "
        f"{', '.join(f'{100 * h:g}' for h in plan.heights_m)} cm; {len(plan.shifts_m)} riser shift(s); "
        f"{len(plan.seeds)} seed(s)), up to {base.duration:g} s each; leg length {leg:.3f} m")

    by_label = {r.label: r for r in runs}

    def describe(label: str, summary: dict, row: dict) -> str:
        run = by_label[label]
        out = run_outcome(summary, run.tags["riser_x_m"], _far_level(run.tags), plan.foot_level_tolerance_m)
        what = "success" if out["success"] else out["failure"]
        return (f"{what} | base x {(summary.get('base_final_xyz') or [0])[0]:.2f} m of goal "
                f"{summary.get('goal_x') or 0:.2f} m | {row.get('wall_s') or 0:.0f} s wall")

    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep(runs, out_dir, options, post=final_feet_post, describe=describe, log=log)
    rows = []
    for run in runs:
        summary = result.summaries[run.label] or {}
        status = result.rows[run.label]["status"]
        out = (run_outcome(summary, run.tags["riser_x_m"], _far_level(run.tags), plan.foot_level_tolerance_m)
               if status == "ok" else {})
        rows.append({"label": run.label, **run.tags, "status": status, **out, "fell": summary.get("fell"),
                     "duration_s": summary.get("duration_s"), "distance_m": summary.get("distance_m"),
                     "final_feet_xyz": summary.get("final_feet_xyz")})
    stats = study_statistics(rows, plan)
    meta = {"command": command_line(plan, base, quick), "quick": quick, "modes": list(plan.modes),
            "heights_m": list(plan.heights_m), "shifts_m": list(plan.shifts_m), "seeds": list(plan.seeds),
            "runs_per_cell": plan.runs_per_cell, "n_runs": plan.n_runs, "leg_length_m": leg,
            "stand_height_m": base.controller.stand_height, "step_length_m": base.planner.step_length,
            "robot": base.robot, "scale": plan.scale,
            "riser_x_m": plan.riser0_m, "goal_past_riser_m": plan.goal_past_riser_m,
            "torque_noise_std_Nm": plan.torque_noise_std, "foot_level_tolerance_m": plan.foot_level_tolerance_m,
            "duration_limit_s": base.duration}
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(step_height_markdown(stats, plan, meta), encoding="utf-8")
    cells = [{"mode": m, "direction": d, "height_m": h, "height_over_leg": h / leg, **c}
             for m, by_d in stats["cells"].items() for d, by_h in by_d.items() for h, c in by_h.items()]
    js.write_text(json.dumps(jsonable({**meta, "cells": cells, "below_half": stats["below_half"], "runs": rows}),
                             indent=2) + "\n", encoding="utf-8")
    files = [result.table, md, js]
    if figures:
        files.append(step_height_figure(stats, plan, leg, out_dir))
    for m in plan.modes:
        for d in DIRECTIONS:
            ok = sum(c["successes"] for c in stats["cells"][m][d].values())
            n = sum(c["runs"] - c["errors"] for c in stats["cells"][m][d].values())
            log(f"  {m} {d}: {ok}/{n} succeeded; {describe_below(stats['below_half'][m][d], plan.heights_m)}")
    log(f"step-height: {md}")
    return {"stats": stats, "plan": plan, "files": files}


def _far_level(tags: Mapping[str, Any]) -> float:
    return StepSpec(tags["direction"], tags["height_m"], tags["shift_m"]).far_level_m
