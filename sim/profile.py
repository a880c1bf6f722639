"""Where a closed-loop run's wall time goes: `vsloco profile`.

A run is built as `vsloco sim` builds it (`runner.build`), then the parts of the loop are
wrapped in timers on the run's own objects (instance attributes, so an ordinary run carries no
timing code) and the loop runs as usual (`runner.loop`). Each section's time is exclusive: a
timed call inside another (the model's computations inside the IK, DART's step inside the
world's step) counts for the inner section only. What no timer covers (the loop's own Python,
the controller's glue between its parts) is reported as the loop's and the tick's remainder, so
the sections add up to the loop's wall time. The timers themselves cost about a microsecond a
call, a few per cent of the loop.
"""
from __future__ import annotations

import json
import time
from collections import defaultdict
from pathlib import Path
from typing import Callable

import numpy as np

SECTIONS = (
    ("physics", "DART's physics step and its state read-out"),
    ("joint_impedance", "Eq. 9 at every physics step, joint state read-out included"),
    ("contact_model", "the compliant contact's forces, the feet's state, applying the forces (the world's step without DART's)"),
    ("estimator", "the contact estimator (400 Hz)"),
    ("planner_mpc", "the gait planner, its references and the jerk MPC (10 Hz, and the 200 Hz references)"),
    ("ik", "the whole-body IK (task stack and its QP cascade)"),
    ("force_stiffness_qp", "the contact-force QP (Eq. 6) or the stiffness-and-force QP (Eq. 18)"),
    ("model_update", "pinocchio: kinematics, dynamics, Jacobians, CoM at the measured state"),
    ("logging", "the log row of each control tick"),
    ("tick_other", "the controller tick's own Python between its parts"),
    ("loop_other", "the loop's own Python: rates, the fall check, the torque gate"),
)
"""Section name, what it holds."""


class Timers:
    """Exclusive wall time and call count per section (`wrap`)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._children: list[float] = []

    def wrap(self, section: str, fn: Callable) -> Callable:
        seconds, calls, children, clock = self.seconds, self.calls, self._children, time.perf_counter

        def timed(*args, **kwargs):
            children.append(0.0)
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                seconds[section] += dt - children.pop()
                calls[section] += 1
                if children:
                    children[-1] += dt
        return timed

    def patch(self, obj, attr: str, section: str) -> None:
        """Time `obj.attr` (a method, set as an instance attribute) as `section`."""
        setattr(obj, attr, self.wrap(section, getattr(obj, attr)))


class _TimedDartWorld:
    """DART's world with its step timed; everything else passed through."""

    def __init__(self, world, step: Callable) -> None:
        self._world, self.step = world, step

    def __getattr__(self, name):
        return getattr(self._world, name)


def instrument(setup, timers: Timers) -> None:
    """Wrap the parts of a built run (`runner.Setup`) in `timers`."""
    world, ctrl = setup.world, setup.controller
    world.world = _TimedDartWorld(world.world, timers.wrap("physics", world.world.step))
    timers.patch(world, "state", "physics")
    timers.patch(world, "update_terrain", "physics")
    timers.patch(world, "step", "contact_model")  # exclusive of DART's step: the contact's work
    if hasattr(setup, "impedance"):  # earlier runners computed Eq. 9 inline (then: loop_other)
        timers.patch(setup, "impedance", "joint_impedance")
    timers.patch(world, "joint_state", "joint_impedance")
    for name in ("update", "in_contact"):
        timers.patch(setup.estimator, name, "estimator")
    timers.patch(setup.log, "append", "logging")
    timers.patch(ctrl, "tick", "tick_other")
    timers.patch(ctrl, "planner_tick", "planner_mpc")
    if hasattr(ctrl, "planner"):  # a walk (the stand has only the model)
        for name in ("feet_reference", "swing_progress"):
            timers.patch(ctrl.planner, name, "planner_mpc")
        timers.patch(ctrl.com, "reference", "planner_mpc")
        timers.patch(ctrl.ik, "step", "ik")
        timers.patch(ctrl.ik, "resync", "ik")
        ff = ctrl.feedforward
        for name in ("forces", "kc_z", "step"):
            if hasattr(ff, name):
                timers.patch(ff, name, "force_stiffness_qp")
    model = getattr(ctrl, "model", setup.model)
    for name in ("update", "update_kinematics", "mass_matrix", "nonlinear_effects", "feet_positions",
                 "contact_jacobian", "com", "com_jacobian", "foot_jacobian", "base_jacobian", "base_angular_jacobian",
                 "foot_rotation", "foot_angular_jacobian", "pitch_axis", "integrate", "com_at",
                 "base_pose", "foot_origins"):
        if hasattr(model, name):
            timers.patch(model, name, "model_update")


def profile_run(cfg, progress: bool = False) -> dict:
    """Build and run `cfg` (resolved here) with its sections timed. Returns the breakdown:
    sections {name: {seconds, share, calls}}, loop_s, sim_s, realtime_factor, tick median/p99."""
    from vsloco.sim import runner
    from vsloco.sim.resolve import resolve
    from vsloco.sim.terrain import get_terrain

    terrain = get_terrain(cfg.terrain)
    cfg = resolve(cfg, terrain=terrain)
    setup = runner.build(cfg, terrain, {"robot": cfg.robot, "scenario": cfg.scenario, "seed": cfg.seed,
                                            "terrain": terrain.name})
    timers = Timers()
    instrument(setup, timers)
    from vsloco.sim.processes import Signals
    with Signals(defer=True) as signals:
        state = runner.loop(setup, signals, progress)
    if state.error is not None:
        raise state.error
    covered = sum(timers.seconds.values())
    timers.seconds["loop_other"] += max(state.wall - covered, 0.0)
    sim_s = runner._sim_time(setup, state)
    ticks = np.asarray(state.tick_ms)
    return {
        "scenario": cfg.scenario, "mode": cfg.mode, "terrain": terrain.name, "sim_s": sim_s,
        "loop_s": state.wall, "realtime_factor": sim_s / state.wall if state.wall > 0 else None,
        "control_tick_median_ms": float(np.median(ticks)) if ticks.size else None,
        "control_tick_p99_ms": float(np.percentile(ticks, 99)) if ticks.size else None,
        "fell": state.fell, "stop_reason": state.stop_reason or state.fall_reason,
        "sections": {name: {"seconds": timers.seconds.get(name, 0.0),
                            "share": timers.seconds.get(name, 0.0) / state.wall if state.wall > 0 else 0.0,
                            "calls": timers.calls.get(name, 0), "what": what}
                     for name, what in SECTIONS},
        "note": "timed with per-call wrappers (about 1 us a call): tick times and the real-time "
                "factor here are slightly slower than a plain run's",
    }


def format_profile(p: dict) -> str:
    """The breakdown as a table."""
    head = f"{'section':<20}{'wall s':>9}{'share':>8}{'calls':>9}{'us/call':>10}"
    lines = [f"{p['scenario']} {p['mode']} on {p['terrain']}: {p['sim_s']:.2f} s simulated in "
             f"{p['loop_s']:.2f} s of loop (real-time factor {p['realtime_factor']:.2f}); control tick "
             f"median {p['control_tick_median_ms']:.3f} ms, p99 {p['control_tick_p99_ms']:.3f} ms",
             head, "-" * len(head)]
    for name, row in p["sections"].items():
        per = f"{1e6 * row['seconds'] / row['calls']:.1f}" if row["calls"] else "-"
        lines.append(f"{name:<20}{row['seconds']:>9.3f}{100 * row['share']:>7.1f}%{row['calls']:>9}{per:>10}")
    lines.append(f"{'total':<20}{sum(r['seconds'] for r in p['sections'].values()):>9.3f}")
    return "\n".join(lines)


def write_profile(p: dict, path: Path | str) -> Path:
    path = Path(path)
    path.write_text(json.dumps(p, indent=2) + "\n")
    return path
