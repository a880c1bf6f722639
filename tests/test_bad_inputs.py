"""Bad input, by class: every case exits 2 with one line naming what is wrong, before any run.

The runner is replaced by one that fails the test if it is reached: each case must be refused
while the configuration is read and resolved (`vsloco.sim.resolve`), never mid-run.
"""
from __future__ import annotations

import sys
import types

import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.resolve import resolve
from vsloco.studies import cli
from vsloco.studies.config_io import ConfigError, load_run_config, save_config

STAND = ["sim", "--scenario", "stand", "--duration", "0.1", "--no-figures", "--no-progress"]
WALK = ["sim", "--scenario", "walk", "--duration", "0.1", "--no-figures", "--no-progress"]


@pytest.fixture
def no_runner(monkeypatch):
    def run(*args, **kwargs):
        raise AssertionError("a bad input reached the runner")
    monkeypatch.setitem(sys.modules, "vsloco.sim.runner", types.SimpleNamespace(run=run))


def refused(capsys, argv, *names):
    rc = cli.main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("vsloco: error: "), err
    assert "Traceback" not in err
    for name in names:
        assert name in lines[0], lines[0]
    return lines[0]


# (--set item, words the one line must contain)
NON_FINITE = [
    ("sim.friction=inf", "sim.friction"),
    ("sim.physics_dt=nan", "sim.physics_dt"),
    ("controller.gains.kp_high=[inf, 2000.0, 1000.0]", "controller.gains.kp_high"),
    ("controller.gains.kd_yaw=[nan, 1.0]", "controller.gains.kd_yaw"),
    ("controller.cartesian_stiffness.kz_stance=inf", "kz_stance"),
    ("planner.t_swing=inf", "planner.t_swing"),
    ("planner.polygon_margin=inf", "planner.polygon_margin"),
    ("mpc.alpha=nan", "mpc.alpha"),
    ("stiffness_qp.beta=inf", "stiffness_qp.beta"),
    ("force_qp.fz_max=inf", "force_qp.fz_max"),
    ("sim.contact.stiffness=inf", "sim.contact.stiffness"),
    ("sim.pushes=[{t_s = 0.1, duration_s = 0.1, force_N = [0.0, nan, 0.0]}]", "sim.pushes[0].force_N"),
    ("sim.pushes=[{t_s = inf}]", "sim.pushes[0].t_s"),
]
OUT_OF_RANGE = [
    ("sim.torque_noise_std=1e308", "sim.torque_noise_std"),
    ("sim.contact.stiffness=10.0", "sim.contact.stiffness"),
    ("sim.contact.effective_mass=1000.0", "sim.contact.effective_mass"),
    ("sim.contact.stiffness=1e8", "sim.contact.stiffness", "unstable"),
    ("sim.contact.model=soft", "sim.contact.model"),
    ("sim.friction=100.0", "sim.friction"),
    ("controller.stand_height=5.0", "controller.stand_height"),
    ("controller.stance_foot_x=3.0", "controller.stance_foot_x"),
    ("controller.gains.kp_high=[1e12, 2000.0, 1000.0]", "controller.gains.kp_high"),
    ("sim.physics_dt=1e-9", "sim.physics_dt"),
    ("seed=-1", "seed"),
    ("mpc.horizon=100000", "mpc.horizon"),
    ("mpc.n_halfplanes=50", "mpc.n_halfplanes"),
    ("sim.pushes=[{t_s = -0.1}]", "sim.pushes[0].t_s"),
    ("sim.pushes=[{t_s = 0.1}, {duration_s = 0.0}]", "sim.pushes[1].duration_s"),
    ("sim.pushes=[{force_N = [0.0, 1e6, 0.0]}]", "sim.pushes[0].force_N"),
    ("sim.pushes=[{force_N = [0.0, 1.0]}]", "sim.pushes[0].force_N"),
    ("sim.pushes=[{start = 1.0}]", "sim.pushes[0].start"),
    ("sim.pushes=5", "sim.pushes"),
    ("sim.pushes=[" + ", ".join(["{t_s = 0.1}"] * 101) + "]", "sim.pushes", "at most 100"),
    ("controller.cartesian_stiffness.switch_period_s=-0.1", "controller.cartesian_stiffness.switch_period_s"),
    ("controller.cartesian_stiffness.switch_period_s=0.004", "controller.cartesian_stiffness.switch_period_s",
     "controller.control_dt"),
    ("controller.cartesian_stiffness.switch_kz=0.0", "controller.cartesian_stiffness.switch_kz"),
    ("stiffness_qp.tank_rows=1", "stiffness_qp.tank_rows"),
]
CONTRADICTIONS = [
    ("controller.gains.kp_low=[3000.0, 600.0, 300.0]", "controller.gains.kp_low", "controller.gains.kp_high"),
    ("sim.control_rate_hz=100", "sim.control_rate_hz", "controller.control_dt"),
    ("controller.estimator.cutoff_hz=300", "controller.estimator.cutoff_hz", "sim.estimator_rate_hz"),
    ("sim.fall_height=0.8", "sim.fall_height", "controller.stand_height"),
    ("sim.planner_rate_hz=400", "sim.planner_rate_hz", "sim.control_rate_hz"),
]
DERIVED = [  # keys set-up derives: refused when given another value
    ("stiffness_qp.mu=0.3", "stiffness_qp.mu", "force_qp.mu"),
    ("stiffness_qp.kd_leg=[1.0, 1.0, 1.0]", "stiffness_qp.kd_leg", "controller.gains.kd_pitch"),
    ("stiffness_qp.dt=0.01", "stiffness_qp.dt", "controller.control_dt"),
    ("stiffness_qp.pitch_joints=[0, 1, 2]", "stiffness_qp.pitch_joints", "robot model"),
    ("ik.nv=30", "ik.nv", "robot model"),
    ("ik.n_task1=10", "ik.n_task1", "task layout"),
    ("ik.dt=0.01", "ik.dt", "controller.control_dt"),
    ("mpc.t_all_stance=0.5", "mpc.t_all_stance", "planner.t_all_stance"),
    ("mpc.dt=0.2", "mpc.dt", "sim.planner_rate_hz"),
    ("mpc.horizon=60", "mpc.horizon", "planner.t_all_stance"),
    ("mpc.n_legs=3", "mpc.n_legs", "robot model"),
    ("force_qp.gravity=9.5", "force_qp.gravity", "gravity"),
    ("force_qp.n_feet=3", "force_qp.n_feet", "robot model"),
]


@pytest.mark.parametrize("case", NON_FINITE + OUT_OF_RANGE + CONTRADICTIONS + DERIVED, ids=lambda c: c[0][:60])
def test_bad_value_is_refused_before_the_run(capsys, no_runner, tmp_path, case):
    item, *names = case
    refused(capsys, STAND + ["--out", str(tmp_path / "run"), "--set", item], *names)
    assert not (tmp_path / "run").exists()


def test_bad_flags_are_refused(capsys, no_runner, tmp_path):
    refused(capsys, STAND + ["--seed", "-1", "--out", str(tmp_path / "a")], "seed")
    refused(capsys, STAND[:3] + ["--duration", "inf", "--out", str(tmp_path / "b")], "duration")
    refused(capsys, STAND[:3] + ["--duration", "1e9", "--out", str(tmp_path / "c")], "duration")
    refused(capsys, STAND[:3] + ["--set", "duration=inf", "--out", str(tmp_path / "d")], "duration")
    refused(capsys, WALK[:3] + ["--duration", "1e-6", "--out", str(tmp_path / "e")], "duration", "control period")
    refused(capsys, ["bench", "--json", str(tmp_path / "no" / "such" / "b.json")], "--json")


def test_walk_only_rules(capsys, no_runner, tmp_path):
    # the variable mode starts at kp_high, which Eq. 18b bounds below by kp_min
    refused(capsys, WALK + ["--out", str(tmp_path / "a"), "--set", "controller.gains.kp_high=[50.0, 50.0, 50.0]",
                            "--set", "controller.gains.kp_low=[10.0, 10.0, 10.0]"],
            "controller.gains.kp_high", "stiffness_qp.kp_min")


TERRAINS = {
    "far.toml": ("ground = false\n[[box]]\nposition = [10.0, 0.0, 0.0]\nsize = [1.0, 1.0, 0.1]\n",
                 "no support"),
    "hole.toml": ("ground = false\n[[box]]\nposition = [0.3, 0.0, -0.05]\nsize = [1.0, 1.0, 0.1]\n",
                  "no support under the LB wheel"),
    "nan.toml": ("[[box]]\nposition = [nan, 0.0, 0.0]\nsize = [1.0, 1.0, 0.1]\n", "box[0].position"),
    "inf.toml": ("[[box]]\nposition = [2.0, 0.0, 0.0]\nsize = [1.0, inf, 0.1]\n", "box[0].size"),
    "huge.toml": ("[[box]]\nposition = [2.0, 0.0, 1e300]\nsize = [1.0, 1.0, 0.1]\n", "box[0].position"),
    "friction.toml": ("friction = inf\n", "friction"),
    "many.toml": ("[[box]]\nposition = [5.0, 0.0, 0.0]\nsize = [0.1, 0.1, 0.1]\n" * 20_001, "20001 boxes"),
    "leg.toml": ("[[box]]\nposition = [0.45, 0.2224, 0.3]\nsize = [0.1, 0.1, 0.6]\n", "LF wheel"),
    "body.toml": ("[[box]]\nposition = [0.15, 0.0, 0.5]\nsize = [0.1, 0.1, 0.2]\n", "box 1"),
    "riser.toml": ("[[box]]\nposition = [0.8, 0.0, 0.03]\nsize = [0.6, 2.0, 0.06]\n", "box 1"),
}


@pytest.mark.parametrize("name", sorted(TERRAINS))
def test_terrain_the_robot_cannot_use_is_refused(capsys, no_runner, tmp_path, name):
    text, words = TERRAINS[name]
    path = tmp_path / name
    path.write_text(text)
    refused(capsys, STAND + ["--out", str(tmp_path / "run"), "--terrain", str(path)], words)


def test_a_folder_holding_another_run_is_refused(capsys, no_runner, tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "walk.gif").write_bytes(b"GIF89a")
    refused(capsys, STAND + ["--out", str(tmp_path / "old")], "--out", "not an empty folder")
    refused(capsys, ["study", "paper", "--out", str(tmp_path / "old")], "--out")


def test_the_saved_resolved_config_is_accepted_as_it_is(tmp_path):
    cfg = resolve(RunConfig())
    save_config(cfg, tmp_path / "config.toml")
    assert load_run_config(tmp_path / "config.toml") == cfg
    assert resolve(cfg) == cfg  # resolving is idempotent
    # the values set-up used to apply silently, now in the saved file
    assert (cfg.mpc.t_all_stance, cfg.mpc.horizon, cfg.ik.n_task1, cfg.stiffness_qp.mu) == (0.8, 72, 22, 0.5)
    with pytest.raises(ConfigError, match="mpc.t_all_stance"):
        load_run_config(tmp_path / "config.toml", {"planner.t_all_stance": 0.6})


@pytest.mark.parametrize("item", ["controller.stance_foot_y=0.5", "controller.stand_height=0.9"])
def test_a_stance_the_legs_cannot_take_is_refused(capsys, tmp_path, monkeypatch, item):
    runner = pytest.importorskip("vsloco.sim.runner")  # the check builds the robot model

    def run(*args, **kwargs):
        raise AssertionError("a bad input reached the runner")
    monkeypatch.setattr(runner, "run", run)
    refused(capsys, STAND + ["--out", str(tmp_path / "run"), "--set", item], item.split("=")[0],
            "cannot reach this stance")
    assert not (tmp_path / "run").exists()


def test_a_terrain_files_friction_is_the_resolved_one(capsys, no_runner, tmp_path):
    path = tmp_path / "slippery.toml"
    path.write_text("friction = 0.5\n")
    assert resolve(RunConfig(terrain=str(path))).sim.friction == 0.5
    refused(capsys, STAND + ["--out", str(tmp_path / "run"), "--terrain", str(path), "--set", "sim.friction=0.9"],
            "sim.friction", "friction in")
