"""Closed-loop standing in DART: invariants of short headless runs."""
import dataclasses

import numpy as np
import pytest

from vsloco.sim.config import RunConfig, SimParams
from vsloco.sim.runlog import load_log
from vsloco.sim import runner, world as world_mod


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stand")
    summary = runner.run(RunConfig(scenario="stand", duration=1.0), out, progress=False)
    return summary, load_log(out / "log.npz")


def test_stand_does_not_fall_or_drift(stand_run):
    summary, _ = stand_run
    assert summary["fell"] is False
    assert summary["base_max_drift_m"] < 0.01
    assert summary["solver_failures"] == 0


def test_ground_truth_forces_carry_the_weight(stand_run):
    _, log = stand_run
    from vsloco.controller.model import RobotModel
    weight = RobotModel().mass * 9.81
    fz = log["f_true"][100:, 2::3].sum(axis=1)  # once the start transient (0.5 s) has settled
    assert np.all(np.abs(fz - weight) < 0.01 * weight)


def test_estimated_forces_track_ground_truth_in_stance(stand_run):
    _, log = stand_run
    est, true = log["f_est"][50:, 2::3], log["f_true"][50:, 2::3]
    assert np.abs(est - true).max() < 0.05 * true.max()
    assert np.all(log["contact"][50:] == 1.0)


def test_same_config_and_seed_same_log(tmp_path):
    cfg = RunConfig(scenario="stand", duration=0.2, seed=3, sim=SimParams(torque_noise_std=2.0))
    runner.run(cfg, tmp_path / "a", progress=False)
    runner.run(cfg, tmp_path / "b", progress=False)
    a, b = load_log(tmp_path / "a" / "log.npz"), load_log(tmp_path / "b" / "log.npz")
    for name in runner.LOG_CHANNELS:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_noisy_torque_measurements_still_stand(tmp_path):
    cfg = RunConfig(scenario="stand", duration=0.5, sim=SimParams(torque_noise_std=5.0))
    summary = runner.run(cfg, tmp_path, progress=False)
    assert summary["fell"] is False and summary["base_max_drift_m"] < 0.01


def test_interrupted_run_leaves_a_readable_partial_log(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = world_mod.World.step

    def step(self, tau):
        calls["n"] += 1
        if calls["n"] == 300:
            raise KeyboardInterrupt
        original(self, tau)

    monkeypatch.setattr(world_mod.World, "step", step)
    with pytest.raises(KeyboardInterrupt):
        runner.run(RunConfig(scenario="stand", duration=1.0), tmp_path, progress=False)
    log = load_log(tmp_path / "log.npz")
    assert log["meta"]["complete"] is False
    assert 10 <= len(log["t"]) <= 40 and np.all(np.isfinite(log["q"]))


def test_a_fall_stops_the_run_early_and_says_so(tmp_path, monkeypatch):
    # No stiffness at all: the robot collapses, and the run must stop and report it.
    from vsloco.controller.params import ControllerParams, GainParams
    limp = GainParams(kp_high=(0.0, 0.0, 0.0), kp_low=(0.0, 0.0, 0.0), kd_pitch=(0.0, 0.0, 0.0), kp_yaw=(0.0, 0.0), kd_yaw=(0.0, 0.0))
    cfg = RunConfig(scenario="stand", duration=5.0, controller=dataclasses.replace(ControllerParams(), gains=limp))

    class Limp(runner.StandController):
        def tick(self, t, q, v, contact):
            cmd = super().tick(t, q, v, contact)
            cmd.tau_ff = np.zeros(20)
            return cmd

    monkeypatch.setattr(runner, "StandController", Limp)
    summary = runner.run(cfg, tmp_path, progress=False)
    assert summary["fell"] is True and summary["stopped_early"] is True
    assert summary["duration_s"] < 5.0 and summary["fall_reason"]
    # the summary carries the fall report, the same as recomputed from the saved log
    from vsloco.sim.falls import CAUSES, fall_report
    from vsloco.sim.runlog import jsonable, load_log
    report = summary["fall_report"]
    assert report["cause"] in CAUSES and report["t_fall_s"] <= summary["duration_s"]
    assert jsonable(fall_report(load_log(tmp_path / "log.npz"))) == jsonable(report)


def test_standing_a_minute_on_compliant_contact_carries_the_weight_without_creep(tmp_path):
    """60 s on the default compliant contact: the wheels' normal forces sum to the weight to 1%
    at every tick after the first second, and the base creeps less than 1 mm after it has sunk
    into its tyres (about 1 mm in the first second)."""
    from vsloco.controller.model import RobotModel
    from vsloco.sim.contact import ContactParams
    cfg = RunConfig(scenario="stand", duration=60.0, terrain="flat",
                    sim=SimParams(contact=ContactParams(model="compliant")))
    summary = runner.run(cfg, tmp_path, progress=False)
    log = load_log(tmp_path / "log.npz")
    assert summary["fell"] is False
    settled = log["t"] >= 1.0
    weight = RobotModel().mass * 9.81
    fz = log["f_true"][settled, 2::3].sum(axis=1)
    assert np.abs(fz - weight).max() < 0.01 * weight
    base = log["base_pos"][settled]
    assert np.linalg.norm(base - base[0], axis=1).max() < 1e-3
