"""`vsloco study population`: the paper's comparison (Sec. 4.2) over a population of terrains.

One run per mode on one terrain says little here: shifting the steps by 5 cm changes which mode
climbs (`vsloco study steps-offsets`). So every mode walks the same `n` terrains (a paired
comparison), drawn from a family generated from the study's seed (`sample_terrains`):

- the paper's two steps, each riser shifted along x independently over one gait cycle (one step
  length, 0.20 m: shifts from -0.05 to +0.15 m, the range `steps-offsets` checks);
- each step 3 to 8 cm high, up or down with equal odds (the paper's terrains are uneven, not
  only rising);
- ground friction 0.5 to 0.9 and torque measurement noise 0 to 2 Nm (standard deviation),
  uniform; each terrain's run seed is drawn too.

Modes: variable, high and low on all `n` terrains; variable without touchdown adaptation on the
first `min(n, max(2, n // 4))` of them. The goal is 0.6 m of base travel past the second riser, as on
the built-in steps.

Output, besides the run folders and results.csv: per mode the success rate with its Wilson 95%
interval; over the successful runs the median and 95th percentile of the per-landing peak forces
(landings: touchdowns except the first contacts of step-up reflexes, peak as in summary.json)
and the median pitch tracking RMS, each with a bootstrap 95% interval (runs resampled, so a
run's landings stay together); paired differences against high on the terrains both ran;
population.md / population.json and three figures (success rates, landing-force ECDFs, tracking
RMS per mode).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import SUMMARY_NAME
from vsloco.studies.statistics import BOOTSTRAP_SAMPLES, bootstrap_interval, wilson_interval
from vsloco.studies.sweep import StudyInputError, SweepOptions, SweepRun, run_sweep

SCALES_TERRAINS = True
"""The terrains follow the robot's legs (`robot_scale`): every robot may run this study."""

MODES: dict[str, dict[str, Any]] = {
    "variable": {"mode": "variable", "touchdown_adaptation": True},
    "high": {"mode": "high", "touchdown_adaptation": True},
    "low": {"mode": "low", "touchdown_adaptation": True},
    "variable_no_adaptation": {"mode": "variable", "touchdown_adaptation": False},
}
"""Label -> what the mode's runs change in the base configuration (as `vsloco study paper`)."""
REFERENCE = "high"
"""The mode the paired differences are taken against."""

DEFAULT_N = 20
"""Runs per mode (terrains) by default."""
MAX_N = 1000
"""Most runs per mode: 1000 terrains are 4000 walks of up to 150 s each (weeks of CPU on one
machine), and every run's terrain and configuration are built before the first one starts."""
QUICK_N, QUICK_DURATION_S = 2, 3.0
"""--quick: terrains per mode, and the simulated time limit of each run (a smoke test: the
runs stop long before the goal)."""

SHIFT_RANGE_M = (-0.05, 0.15)
"""m. Range of each riser's shift along x: one step length (0.20 m), the gait's period in
space; -0.05 m is the least that keeps the first riser a wheel radius plus 2 cm ahead of the
front wheels at the start (`robustness_study.check_offset`)."""
HEIGHT_RANGE_M = (0.03, 0.08)
"""m. Range of each step's height (the paper's are 6 and 4 cm)."""
FRICTION_RANGE = (0.5, 0.9)
"""-. Range of the ground friction coefficient."""
TORQUE_NOISE_RANGE_NM = (0.0, 2.0)
"""Nm. Range of the torque measurement noise's standard deviation."""
TERRAIN_WIDTH_M, TERRAIN_DEPTH_M, START_X_M, TOP_LENGTH_M = 2.0, 0.3, -3.0, 1.6
"""m. Width (y) of the boxes, depth below the lowest tread, where the start platform begins,
and the length of the top tread (the built-in steps': 3.0 - 1.4)."""
GOAL_PAST_RISER2_M = 0.6
"""m. The walk's goal: base x this far past the second riser (2.0 - 1.4 on the built-in steps)."""

FIXED_KEYS = ("scenario", "mode", "terrain", "distance", "planner.touchdown_adaptation",
              "sim.friction", "sim.torque_noise_std")
"""Configuration keys the study sets per run (a --set of them is refused); --seed picks the
terrain family."""
PAGE = "population.md"
"""The study's results page in its folder (beside population.json); `vsloco report` publishes it."""
SUMMARY = ("the paper's comparison over a population of terrains "
           "(shifted, 3 to 8 cm steps up or down, friction, noise)")
"""One line for `vsloco study --help`."""
TYPICAL_TIME = ("about 17 min with --jobs 2 (on c61ba15, 2026-12-22: high and variable 11 min, low and "
                "no-adapt 6 min, at each seed); "
                "--quick: 8 runs of 3 s")
"""Wall time of the study with its defaults on a 2-core machine, as measured (or said otherwise)."""
CLI_FLAGS = ("n", "quick", "modes", "reference")
"""The study-specific flags of `vsloco study` this study takes."""


@dataclasses.dataclass(frozen=True)
class TerrainSample:
    """One member of the terrain family."""

    index: int
    """Position in the family (terrain k is the same for any n)."""
    shift1_m: float
    """m. First riser's shift from x = 0.60 m."""
    shift2_m: float
    """m. Second riser's shift from x = 1.40 m."""
    rise1_m: float
    """m. Height change at the first riser (negative: a step down)."""
    rise2_m: float
    """m. Height change at the second riser."""
    friction: float
    """-. Ground friction coefficient of the run (sim.friction)."""
    torque_noise_std: float
    """Nm. Torque measurement noise of the run (sim.torque_noise_std)."""
    seed: int
    """Seed of the run's random numbers (noise)."""
    risers_x_m: tuple[float, float] | None = None
    """m. The risers' x before their shifts on a robot other than the default one (the built-in
    steps' 0.60 and 1.40 m moved to its front feet and scaled, `robot_scale`); None: those."""

    @property
    def riser_x(self) -> tuple[float, float]:
        from vsloco.sim.terrain import STEP1_X, STEP2_X
        x1, x2 = (STEP1_X, STEP2_X) if self.risers_x_m is None else self.risers_x_m
        return x1 + self.shift1_m, x2 + self.shift2_m

    def tags(self) -> dict[str, Any]:
        return {f"terrain.{f.name}": getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}


def scaled_terrain(t: TerrainSample, scaling) -> TerrainSample:
    """Terrain `t` of the default robot's family on the robot of `scaling` (`robot_scale`):
    shifts, rises and the risers' places scaled to its legs, the torque noise to its actuators."""
    from vsloco.sim.terrain import STEP1_X, STEP2_X
    return dataclasses.replace(
        t, shift1_m=scaling.length(t.shift1_m), shift2_m=scaling.length(t.shift2_m),
        rise1_m=scaling.length(t.rise1_m), rise2_m=scaling.length(t.rise2_m),
        torque_noise_std=round(scaling.torque(t.torque_noise_std), 4),
        risers_x_m=(scaling.x(STEP1_X), scaling.x(STEP2_X)))


def sample_terrains(n: int, family_seed: int) -> list[TerrainSample]:
    """The first `n` terrains of the family of `family_seed` (terrain k does not depend on n)."""
    out = []
    for k in range(n):
        rng = np.random.default_rng([family_seed, k])
        shifts = rng.uniform(*SHIFT_RANGE_M, 2)
        heights = rng.uniform(*HEIGHT_RANGE_M, 2) * rng.choice((-1.0, 1.0), 2)
        out.append(TerrainSample(
            index=k, shift1_m=round(float(shifts[0]), 4), shift2_m=round(float(shifts[1]), 4),
            rise1_m=round(float(heights[0]), 4), rise2_m=round(float(heights[1]), 4),
            friction=round(float(rng.uniform(*FRICTION_RANGE)), 3),
            torque_noise_std=round(float(rng.uniform(*TORQUE_NOISE_RANGE_NM)), 3),
            seed=int(rng.integers(0, 2**31 - 1))))
    return out


def terrain_toml(sample: TerrainSample) -> str:
    """The sample as a terrain file: three boxes (start platform at z = 0, first tread, top
    tread) and no infinite ground, so a tread may lie below the start."""
    r1, r2 = sample.riser_x
    levels = (0.0, sample.rise1_m, sample.rise1_m + sample.rise2_m)
    bottom = min(levels) - TERRAIN_DEPTH_M
    spans = ((START_X_M, r1), (r1, r2), (r2, r2 + TOP_LENGTH_M))
    lines = [f"# vsloco study population, terrain {sample.index}: risers at x = {r1:.4f} and {r2:.4f} m, "
             f"rises {sample.rise1_m:+.4f} and {sample.rise2_m:+.4f} m",
             "ground = false"]
    for (x0, x1), top in zip(spans, levels):
        lines += ["[[box]]", f"position = [{(x0 + x1) / 2:.4f}, 0.0, {(top + bottom) / 2:.4f}]",
                  f"size = [{x1 - x0:.4f}, {TERRAIN_WIDTH_M:.4f}, {top - bottom:.4f}]"]
    return "\n".join(lines) + "\n"


def mode_counts(n: int) -> dict[str, int]:
    """Terrains per mode: n for variable, high and low; fewer without touchdown adaptation."""
    return {label: (min(n, max(2, n // 4)) if label == "variable_no_adaptation" else n) for label in MODES}


RUN_COUNT = sum(mode_counts(DEFAULT_N).values())
"""Runs of the study with its defaults (for `vsloco study --help`)."""


def run_label(mode: str, index: int) -> str:
    return f"{mode}-t{index:03d}"


def study_runs(base: RunConfig, out_dir: Path, n: int) -> list[SweepRun]:
    """The sweep: every mode on its terrains, each run with its own copy of the terrain file."""
    from vsloco.studies.experiments.robot_scale import for_config
    from vsloco.studies.experiments.robustness_study import check_offset
    terrains = sample_terrains(n, base.seed)
    scaling = for_config(base)
    if scaling is None:
        for t in terrains:
            check_offset(t.shift1_m, base.controller.stance_foot_x)
    else:  # the default robot's terrains, checked there, scaled to this robot
        terrains = [scaled_terrain(t, scaling) for t in terrains]
    runs = []
    for label, counts in mode_counts(n).items():
        change = MODES[label]
        planner = dataclasses.replace(base.planner, touchdown_adaptation=change["touchdown_adaptation"])
        for t in terrains[:counts]:
            name = run_label(label, t.index)
            terrain_file = (Path(out_dir) / name / "terrain.toml").resolve()
            sim = dataclasses.replace(base.sim, friction=t.friction, torque_noise_std=t.torque_noise_std)
            cfg = dataclasses.replace(base, scenario="walk", mode=change["mode"], planner=planner, sim=sim,
                                      terrain=str(terrain_file), seed=t.seed,
                                      distance=(base.steps_goal_x + t.shift2_m if scaling is None else
                                                t.riser_x[1] + scaling.length(GOAL_PAST_RISER2_M)))
            runs.append(SweepRun(name, cfg, {"terrain.toml": terrain_toml(t)},
                                 {"mode_label": label, **t.tags()}))
    return runs


def landing_post(run_dir: Path) -> dict[str, Any]:
    """Per-landing peak forces of the run's log (N; touchdowns except step-up first contacts),
    computed on the worker: the sweep keeps them in summary.json as landing_forces_N."""
    from vsloco.sim.runlog import LOG_NAME, load_log
    from vsloco.studies.log_analysis import landing_speeds
    path = Path(run_dir) / LOG_NAME
    if not path.exists():
        return {"landing_forces_N": []}
    log = load_log(path)
    return {"landing_forces_N": [e["force"] for e in landing_speeds(log) if e["kind"] != "step-up"]}


# --------------------------------------------------------------------------- statistics


def _p95(x: np.ndarray) -> float:
    return float(np.percentile(x, 95))


def mode_statistics(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One mode's population figures from its runs' rows (status, success, landing_forces_N,
    joint_tracking_rms_rad)."""
    ran = [r for r in rows if r.get("status") == "ok"]
    ok = [r for r in ran if r.get("success")]
    low, high = wilson_interval(len(ok), len(ran))
    forces = [r.get("landing_forces_N") or [] for r in ok]
    rms = [[r["joint_tracking_rms_rad"]] for r in ok if r.get("joint_tracking_rms_rad") is not None]
    return {
        "runs": len(rows), "errors": len(rows) - len(ran), "successes": len(ok),
        "success_rate": len(ok) / len(ran) if ran else None, "success_rate_ci": [low, high],
        "landings": int(sum(len(f) for f in forces)),
        "landing_force_median_N": _triple(bootstrap_interval(forces, np.median, seed=1)),
        "landing_force_p95_N": _triple(bootstrap_interval(forces, _p95, seed=2)),
        "tracking_rms_median_rad": _triple(bootstrap_interval(rms, np.median, seed=3)),
        "solver_failures": int(sum(_number(r.get("solver_failures")) or 0 for r in ran)),
        "mpc_zmp_violation_max_m": _largest(r.get("mpc_zmp_violation_max_m") for r in ran),
        "mpc_zmp_violation_horizon_max_m": _largest(r.get("mpc_zmp_violation_horizon_max_m") for r in ran),
        "runs_with_mpc_slack": sum(1 for r in ran if (_number(r.get("mpc_slack_active_fraction")) or 0) > 0),
        "stance_force_chatter_median": _median(r.get("stance_force_chatter") for r in ok),
    }


def _number(value: Any) -> float | None:
    """A finite number of a results row (rows read back from CSV hold text), else None."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None


def _largest(values) -> float | None:
    numbers = [x for x in map(_number, values) if x is not None]
    return max(numbers) if numbers else None


def _median(values) -> float | None:
    numbers = [x for x in map(_number, values) if x is not None]
    return float(np.median(numbers)) if numbers else None


def _triple(t: tuple) -> dict[str, float | None]:
    return {"value": t[0], "ci": [t[1], t[2]]}


def paired_differences(by_mode: Mapping[str, Sequence[Mapping[str, Any]]],
                       reference: str = REFERENCE) -> dict[str, dict[str, Any]]:
    """Per mode against `reference`, over the terrains both ran without error: the mean success
    difference, and over the terrains both succeeded on, the median paired difference of each
    run's median landing force and of its tracking RMS, each with a bootstrap 95% interval
    (pairs resampled)."""
    ref = {r["terrain.index"]: r for r in by_mode.get(reference, ()) if r.get("status") == "ok"}
    out = {}
    for label, rows in by_mode.items():
        if label == reference:
            continue
        pairs = [(r, ref[r["terrain.index"]]) for r in rows
                 if r.get("status") == "ok" and r["terrain.index"] in ref]
        success = [[float(bool(a.get("success"))) - float(bool(b.get("success")))] for a, b in pairs]
        both = [(a, b) for a, b in pairs if a.get("success") and b.get("success")]

        def diff(key_of):
            values = [[key_of(a) - key_of(b)] for a, b in both
                      if key_of(a) is not None and key_of(b) is not None]
            return _triple(bootstrap_interval(values, np.median, seed=4))

        def median_landing(r):
            f = r.get("landing_forces_N") or []
            return float(np.median(f)) if len(f) else None

        out[label] = {
            "pairs": len(pairs), "pairs_both_succeeded": len(both),
            "success_rate_difference": _triple(bootstrap_interval(success, np.mean, seed=5)),
            "landing_force_median_difference_N": diff(median_landing),
            "tracking_rms_difference_rad": diff(lambda r: r.get("joint_tracking_rms_rad")),
        }
    return out


# --------------------------------------------------------------------------- report


def _fmt(triple: Mapping[str, Any] | None, fmt: str, scale: float = 1.0) -> str:
    if not triple or triple.get("value") is None:
        return "-"
    lo, hi = triple["ci"]
    return (f"{format(scale * triple['value'], fmt)} [{format(scale * lo, fmt)}, "
            f"{format(scale * hi, fmt)}]")


def population_markdown(stats: Mapping[str, Mapping], paired: Mapping[str, Mapping], meta: Mapping) -> str:
    lines = [f"# The paper's comparison over {meta['n']} terrains per mode (vsloco study population)", "",
             f"Terrain family seed {meta['family_seed']}: both risers shifted by {SHIFT_RANGE_M[0]:+.2f} to "
             f"{SHIFT_RANGE_M[1]:+.2f} m, steps {100 * HEIGHT_RANGE_M[0]:.0f} to {100 * HEIGHT_RANGE_M[1]:.0f} "
             f"cm up or down, friction {FRICTION_RANGE[0]} to {FRICTION_RANGE[1]}, torque noise "
             f"{TORQUE_NOISE_RANGE_NM[0]:g} to {TORQUE_NOISE_RANGE_NM[1]:g} Nm; the same terrains for every "
             f"mode. Time limit per run: {meta['duration_limit_s']:g} s.", "",
             *([f"Robot {meta['robot']}: every length of these terrains times {meta['scale']:g} (its leg length "
                f"over CENTAURO's), the risers as far ahead of its front feet (scaled), the torque noise times "
                f"{meta['torque_ratio']:.4g} (its peak torque over CENTAURO's).", ""] if meta.get("robot") else []),
             "Variable mode: " + "; ".join(f"{k} {v}" for k, v in meta.get("variable_settings", {}).items())
             + "." + (f" Runs of {', '.join(m for m in stats if m not in meta['modes_run'])} are taken from "
                      f"{meta['reference']} (its own settings)." if meta.get("reference") else ""), "",
             "| mode | runs | errors | success | success rate [95% CI] | landings | median landing force [N] "
             "| p95 landing force [N] | median tracking RMS [rad] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, s in stats.items():
        rate = "-" if s["success_rate"] is None else (
            f"{s['success_rate']:.2f} [{s['success_rate_ci'][0]:.2f}, {s['success_rate_ci'][1]:.2f}]")
        lines.append(f"| {label} | {s['runs']} | {s['errors']} | {s['successes']} | {rate} | {s['landings']} | "
                     f"{_fmt(s['landing_force_median_N'], '.0f')} | {_fmt(s['landing_force_p95_N'], '.0f')} | "
                     f"{_fmt(s['tracking_rms_median_rad'], '.4f')} |")
    lines += ["", "## Solvers, the jerk MPC's accepted ZMP violations and stance forces", "",
              "| mode | solver failures | largest accepted ZMP violation, first step [m] | the same over "
              "the horizon [m] | runs with a softened plan | median stance force chatter (successful runs) |",
              "|---|---|---|---|---|---|"]
    for label, s in stats.items():
        def num(key, fmt):
            return "-" if s.get(key) is None else format(s[key], fmt)
        lines.append(f"| {label} | {s.get('solver_failures', '-')} | {num('mpc_zmp_violation_max_m', '.3f')} | "
                     f"{num('mpc_zmp_violation_horizon_max_m', '.3f')} | {s.get('runs_with_mpc_slack', '-')} | "
                     f"{num('stance_force_chatter_median', '.4f')} |")
    lines += ["", f"## Paired differences against {REFERENCE} (mode minus {REFERENCE}, same terrain)", "",
              "| mode | pairs | both succeeded | success rate difference | median landing force difference [N] "
              "| tracking RMS difference [rad] |", "|---|---|---|---|---|---|"]
    for label, d in paired.items():
        lines.append(f"| {label} | {d['pairs']} | {d['pairs_both_succeeded']} | "
                     f"{_fmt(d['success_rate_difference'], '+.2f')} | "
                     f"{_fmt(d['landing_force_median_difference_N'], '+.0f')} | "
                     f"{_fmt(d['tracking_rms_difference_rad'], '+.4f')} |")
    lines += ["", "Success rate: Wilson 95% interval over the runs that ended without error. Forces and "
              "tracking: successful runs only; landings are touchdowns except the first contacts of "
              "step-up reflexes, each landing's peak of the 5 ms-mean ground-truth force within 0.3 s "
              "(as peak_landing_force_N in summary.json); intervals are percentile bootstraps "
              f"({BOOTSTRAP_SAMPLES} resamples of whole runs, or of terrain pairs). Paired differences: "
              "mean for success, median of the per-terrain differences for the rest (each run's median "
              "landing force; its tracking RMS).", ""]
    return "\n".join(lines)


def population_figures(by_mode: Mapping[str, Sequence[Mapping]], stats: Mapping[str, Mapping],
                       out_dir: Path) -> list[Path]:
    """population_success.png, population_landing_forces.png, population_tracking.png."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    labels = list(stats)
    files = []

    def save(fig, name):
        FigureCanvasAgg(fig)
        path = out_dir / name
        fig.savefig(path, dpi=100)
        files.append(path)

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    for k, label in enumerate(labels):
        s = stats[label]
        if s["success_rate"] is None:
            continue
        lo, hi = s["success_rate_ci"]
        ax.bar(k, s["success_rate"], color=f"C{k}", alpha=0.7)
        ax.errorbar(k, s["success_rate"], yerr=[[s["success_rate"] - lo], [hi - s["success_rate"]]],
                    color="k", capsize=6)
        ax.text(k, 1.04, f"{s['successes']}/{s['runs'] - s['errors']}", ha="center", fontsize="small")
    ax.set_xticks(range(len(labels)), labels, fontsize="small")
    ax.set_ylim(0, 1.12)
    ax.set_ylabel("success rate")
    ax.set_title("Success rate per mode, Wilson 95% intervals")
    save(fig, "population_success.png")

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    for k, label in enumerate(labels):
        forces = np.sort(np.concatenate([np.asarray(r.get("landing_forces_N") or [], dtype=float)
                                         for r in by_mode[label] if r.get("status") == "ok" and r.get("success")]
                                        + [np.empty(0)]))
        if forces.size:
            ax.step(forces, np.arange(1, forces.size + 1) / forces.size, where="post", color=f"C{k}",
                    label=f"{label} ({forces.size} landings)")
    ax.set_xlabel("per-landing peak force [N]")
    ax.set_ylabel("fraction of landings")
    ax.set_title("Landing forces of the successful runs (ECDF)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    save(fig, "population_landing_forces.png")

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    rng = np.random.default_rng(0)
    for k, label in enumerate(labels):
        rms = np.array([r["joint_tracking_rms_rad"] for r in by_mode[label]
                        if r.get("status") == "ok" and r.get("success") and r.get("joint_tracking_rms_rad") is not None])
        if rms.size:
            ax.scatter(k + rng.uniform(-0.15, 0.15, rms.size), rms, s=14, color=f"C{k}")
            med = stats[label]["tracking_rms_median_rad"]
            ax.hlines(med["value"], k - 0.3, k + 0.3, color="k")
            ax.vlines(k, *med["ci"], color="k", lw=2)
    ax.set_xticks(range(len(labels)), labels, fontsize="small")
    ax.set_ylabel("pitch tracking RMS [rad]")
    ax.set_title("Tracking RMS of the successful runs (median, bootstrap 95% interval)")
    save(fig, "population_tracking.png")
    return files


class PopulationError(StudyInputError):
    """A --modes or --reference the study cannot use (one line)."""


def check_n(n: int | None) -> None:
    """PopulationError (one line) unless `n` (runs per mode) is None or in [1, MAX_N]."""
    if n is not None and not 1 <= n <= MAX_N:
        raise PopulationError(f"--n {n}: must be within [1, {MAX_N}] runs per mode")


def check_modes(modes: Sequence[str] | None) -> tuple[str, ...]:
    """The mode labels to run (all of MODES by default); PopulationError naming an unknown one,
    or for an empty list (a --modes that names none)."""
    if modes is None:
        return tuple(MODES)
    if not modes:
        raise PopulationError("--modes: no mode label given (known: " + ", ".join(MODES) + ")")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise PopulationError(f"--modes {','.join(unknown)}: unknown (known: {', '.join(MODES)})")
    return tuple(dict.fromkeys(modes))


def check_cli(modes: Sequence[str] | None = None, n: int | None = None, **_: Any) -> None:
    """The CLI's check before anything runs (PopulationError)."""
    check_modes(modes)
    check_n(n)


def reference_rows(reference: Path | str, runs: Sequence[SweepRun], n: int, family_seed: int) -> list[dict]:
    """Rows of the runs taken from an earlier population folder `reference` (same n and terrain
    family, checked against its population.json): each run's summary.json with its tags, status
    "ok", or "missing" when the folder has no summary for it."""
    reference = Path(reference)
    meta_path = reference / "population.json"
    if not meta_path.is_file():
        raise PopulationError(f"--reference {reference}: no population.json (not a population study folder)")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    if meta.get("n") != n or meta.get("family_seed") != family_seed:
        raise PopulationError(f"--reference {reference}: n {meta.get('n')} and seed {meta.get('family_seed')}, "
                              f"this study has n {n} and seed {family_seed}")
    rows = []
    for run in runs:
        path = reference / run.label / SUMMARY_NAME
        summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
        rows.append({**(summary or {}), **run.tags, "status": "ok" if summary else "missing",
                     "from_reference": str(reference)})
    return rows


def variable_settings(base: RunConfig) -> dict[str, Any]:
    """The variable mode's options that population studies compare (recorded in the report)."""
    cs = base.controller.cartesian_stiffness
    target = (f"relative ({cs.kz_stance_ratio:g} / {cs.kz_late_swing_ratio:.3g} of the high gains' nominal "
              "z-stiffness)" if cs.target == "relative" else
              f"absolute ({cs.kz_stance:g} / {cs.kz_late_swing:g} N/m)")
    return {"cartesian_stiffness.target": target,
            "stiffness_qp.null_space_target": base.stiffness_qp.null_space_target}


def run_population(base: RunConfig, out_dir: Path | str, progress: bool = True, figures: bool = True,
                   log: Callable[[str], None] = print, sweep: SweepOptions | None = None,
                   n: int | None = None, quick: bool = False, modes: Sequence[str] | None = None,
                   reference: Path | str | None = None) -> dict:
    """The population sweep into out_dir/<mode>-t<k>/, then population.md / .json and, if
    `figures`, the three figures. `n` terrains per mode (default DEFAULT_N, or QUICK_N with
    `quick`, which also limits each run to QUICK_DURATION_S). `modes`: the labels of MODES to
    run (default all); the others are taken from the earlier population folder `reference` when
    given (`reference_rows`: a variant of one mode compared with runs already made), else left
    out. Returns {"stats", "paired", "files"}."""
    from vsloco.sim.runlog import jsonable

    out_dir = Path(out_dir)
    check_n(n)
    if n is None:
        n = QUICK_N if quick else DEFAULT_N
    if quick:
        base = dataclasses.replace(base, duration=min(base.duration, QUICK_DURATION_S))
    labels = check_modes(modes)
    every_run = study_runs(base, out_dir, n)
    runs = [r for r in every_run if r.tags["mode_label"] in labels]
    borrowed = (reference_rows(reference, [r for r in every_run if r.tags["mode_label"] not in labels], n, base.seed)
                if reference is not None else [])
    counts = {k: v for k, v in mode_counts(n).items() if k in labels}
    log(f"population: {len(runs)} runs ({', '.join(f'{k} {v}' for k, v in counts.items())}), "
        f"terrain family seed {base.seed}, up to {base.duration:g} s each"
        + (f"; {len(borrowed)} runs of the other modes from {reference}" if borrowed else ""))

    def describe(label: str, summary: dict, row: dict) -> str:
        fell = f"fell at {summary.get('duration_s') or 0:.1f} s" if summary.get("fell") else "no fall"
        return (f"success {summary.get('success')} | {fell} | peak landing "
                f"{summary.get('peak_landing_force_N') or 0:.0f} N | {row.get('wall_s') or 0:.0f} s wall")

    import vsloco.studies.log_analysis  # noqa: F401  (the post hook's; forked workers start with it)
    options = dataclasses.replace(sweep or SweepOptions(), progress=progress)
    result = run_sweep(runs, out_dir, options, post=landing_post, describe=describe, log=log)
    by_mode: dict[str, list[dict]] = {label: [] for label in MODES}
    for run in runs:
        summary = result.summaries[run.label] or {}
        by_mode[run.tags["mode_label"]].append({**summary, **run.tags,
                                                "status": result.rows[run.label]["status"]})
    for row in borrowed:
        by_mode[row["mode_label"]].append(row)
    by_mode = {label: rows for label, rows in by_mode.items() if rows}
    stats = {label: mode_statistics(rows) for label, rows in by_mode.items()}
    paired = paired_differences(by_mode)
    meta = {"n": n, "family_seed": base.seed, "duration_limit_s": base.duration, "quick": quick,
            "modes": mode_counts(n), "modes_run": list(labels),
            "reference": None if reference is None else str(reference),
            "variable_settings": variable_settings(base)}
    from vsloco.studies.experiments.robot_scale import for_config
    scaling = for_config(base)
    if scaling is not None:
        meta.update(robot=base.robot, scale=scaling.scale, torque_ratio=scaling.torque_ratio)
    md, js = out_dir / PAGE, (out_dir / PAGE).with_suffix(".json")
    md.write_text(population_markdown(stats, paired, meta), encoding="utf-8")
    js.write_text(json.dumps(jsonable({**meta, "stats": stats, "paired_vs_high": paired,
                                        "terrains": [(t if scaling is None else scaled_terrain(t, scaling)).tags()
                                                     for t in sample_terrains(n, base.seed)]}),
                             indent=2) + "\n", encoding="utf-8")
    files = [result.table, md, js]
    if figures:
        files += population_figures(by_mode, stats, out_dir)
    for label, s in stats.items():
        rate = "-" if s["success_rate"] is None else f"{s['success_rate']:.2f}"
        log(f"  {label}: success {s['successes']}/{s['runs'] - s['errors']} ({rate}), median landing "
            f"{_fmt(s['landing_force_median_N'], '.0f')} N, tracking RMS {_fmt(s['tracking_rms_median_rad'], '.4f')} rad")
    log(f"population: {md}")
    return {"stats": stats, "paired": paired, "files": files}
