"""Model mismatch (the simulated robot differs from the controller's model) and joint
measurement noise, reachable from the configuration."""
from __future__ import annotations

import numpy as np
import pytest

from vsloco.sim.config import RunConfig, SimParams
from vsloco.studies.config_io import ConfigError, load_config


def test_the_keys_are_reachable_from_the_config_and_checked():
    cfg = load_config(None, {"sim.robot.pelvis_mass_scale": 1.1, "sim.robot.pelvis_com_offset": [0.01, 0.0, 0.0],
                             "sim.joint_position_noise_std": 0.001, "sim.joint_velocity_noise_std": 0.01})
    assert cfg.sim.robot.pelvis_mass_scale == 1.1 and cfg.sim.robot.pelvis_com_offset == (0.01, 0.0, 0.0)
    assert cfg.sim.joint_position_noise_std == 0.001 and cfg.sim.joint_velocity_noise_std == 0.01
    for key, value in (("sim.robot.leg_mass_scale", 0.0), ("sim.joint_velocity_noise_std", -1.0)):
        with pytest.raises(ConfigError, match=key.rsplit(".", 1)[-1]):
            load_config(None, {key: value})


def test_measured_state_adds_noise_to_the_joints_only():
    from vsloco.sim.runner import measured_state
    q, v = np.arange(27.0), np.arange(26.0)
    rng = np.random.default_rng(0)
    same_q, same_v = measured_state(q, v, SimParams(), rng)
    assert same_q is q and same_v is v
    assert rng.bit_generator.state == np.random.default_rng(0).bit_generator.state  # no draw made
    noisy_q, noisy_v = measured_state(q, v, SimParams(joint_position_noise_std=0.01,
                                                      joint_velocity_noise_std=0.1), rng)
    assert np.array_equal(noisy_q[:7], q[:7]) and np.array_equal(noisy_v[:6], v[:6])
    assert 0.003 < np.std(noisy_q[7:] - q[7:]) < 0.03 and 0.03 < np.std(noisy_v[6:] - v[6:]) < 0.3
    assert np.array_equal(q, np.arange(27.0))  # the true state is left alone


@pytest.fixture(scope="module")
def heavy_noisy_stand(tmp_path_factory):
    pytest.importorskip("dartpy")
    from vsloco.sim import runner
    from vsloco.sim.runlog import load_log
    sim = SimParams(robot=SimParams().robot.__class__(pelvis_mass_scale=1.1),
                    joint_position_noise_std=2e-4, joint_velocity_noise_std=2e-3)
    out = {}
    for name in ("a", "b"):
        path = tmp_path_factory.mktemp(name)
        summary = runner.run(RunConfig(scenario="stand", duration=0.8, seed=3, sim=sim), path, progress=False)
        out[name] = (summary, load_log(path / "log.npz"))
    return out


def test_the_world_carries_the_simulated_mass_not_the_models(heavy_noisy_stand):
    from vsloco.controller.model import RobotModel
    from vsloco.controller.robot_description import _PELVIS_MASS
    summary, log = heavy_noisy_stand["a"]
    assert summary["fell"] is False
    simulated = (RobotModel().mass + 0.1 * _PELVIS_MASS) * 9.81
    fz = log["f_true"][120:, 2::3].sum(axis=1)  # after the start transient
    assert np.all(np.abs(fz - simulated) < 0.01 * simulated)


def test_noisy_runs_repeat_with_the_same_seed(heavy_noisy_stand):
    (_, a), (_, b) = heavy_noisy_stand["a"], heavy_noisy_stand["b"]
    for name in ("q", "tau", "f_est"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    # the controller reads noisy encoders: its torques jitter (a noise-free stand's change by
    # less than 1e-3 Nm a tick after the start transient)
    assert np.abs(np.diff(a["tau"][120:], axis=0)).max() > 0.05
