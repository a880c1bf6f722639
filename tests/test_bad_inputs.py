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
    # the physical ranges stated in the fields' docstrings (sim.resolve.field_ranges)
    ("sim.robot.pelvis_mass_scale=1e-9", "sim.robot.pelvis_mass_scale", "within"),
    ("sim.robot.leg_mass_scale=1e300", "sim.robot.leg_mass_scale", "within"),
    ("sim.robot.pelvis_com_offset=[10.0, 0.0, 0.0]", "sim.robot.pelvis_com_offset", "within"),
    ("sim.joint_position_noise_std=10.0", "sim.joint_position_noise_std", "within"),
    ("force_qp.mu=100", "force_qp.mu", "within"),
    ("mpc.kkt_tol=1e300", "mpc.kkt_tol", "within"),
    ("sim.fall_tilt_deg=0.0001", "sim.fall_tilt_deg", "within"),
    ("sim.control_rate_hz=1e-306", "sim.control_rate_hz", "within"),  # once an OverflowError
    ("sim.physics_dt=1", "sim.physics_dt", "within"),  # once named sim.control_rate_hz
    ("planner.step_up_max=1000000", "planner.step_up_max", "within"),
    ("ik.lam=1e9", "ik.lam", "within"),
    ("stiffness_qp.tau_c_leg=[123.0, 1e9, 46.0]", "stiffness_qp.tau_c_leg", "within"),
    ("seed=" + "9" * 30, "--set seed", "64 bits"),
    ("duration=" + "9" * 5000, "--set duration", "64 bits"),  # past Python's 4300 digits
    ("sim.pushes=[{t_s = 5.0}]", "sim.pushes[0].t_s", "end of the run"),
    ("planner.t_swing=9", "planner.t_swing", "mpc.horizon"),  # a cycle past the horizon's range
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
                  "no support under the LB foot"),
    "nan.toml": ("[[box]]\nposition = [nan, 0.0, 0.0]\nsize = [1.0, 1.0, 0.1]\n", "box[0].position"),
    "inf.toml": ("[[box]]\nposition = [2.0, 0.0, 0.0]\nsize = [1.0, inf, 0.1]\n", "box[0].size"),
    "huge.toml": ("[[box]]\nposition = [2.0, 0.0, 1e300]\nsize = [1.0, 1.0, 0.1]\n", "box[0].position"),
    "friction.toml": ("friction = inf\n", "friction"),
    "many.toml": ("[[box]]\nposition = [5.0, 0.0, 0.0]\nsize = [0.1, 0.1, 0.1]\n" * 20_001, "20001 boxes"),
    "leg.toml": ("[[box]]\nposition = [0.45, 0.2224, 0.3]\nsize = [0.1, 0.1, 0.6]\n", "LF foot"),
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
    assert (cfg.mpc.t_all_stance, cfg.mpc.horizon, cfg.ik.n_task1, cfg.stiffness_qp.mu) == (0.8, 72, 22, cfg.force_qp.mu)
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


# -- the ranges themselves -----------------------------------------------------------------------

def test_every_number_a_user_can_set_has_a_range_with_its_grounds():
    """A new field without "Range [lo, hi]: <grounds>." in its docstring fails here."""
    import dataclasses
    from vsloco.sim.resolve import RANGE_PATTERN, field_docs, field_ranges, tree_fields, unranged_fields
    assert unranged_fields() == []

    def walk(node, prefix):
        for name, _tp, sub in tree_fields(type(node)):
            value = getattr(node, name)
            if sub is not None:
                for i, item in enumerate(value if isinstance(value, tuple) else (value,)):
                    walk(item, f"{prefix}{name}.")
            elif name in field_ranges(type(node)):
                lo, hi = field_ranges(type(node))[name]
                doc = field_docs(type(node))[name]
                grounds = doc[RANGE_PATTERN.search(doc).end():].lstrip(":").strip()
                assert lo < hi and len(grounds) > 4, (prefix + name, doc)  # "as alpha." refers to another field's
                values = value if isinstance(value, tuple) else (value,)
                assert all(lo <= v <= hi for v in values), (prefix + name, value, (lo, hi))  # defaults inside
    from vsloco.sim.config import Push
    walk(dataclasses.replace(RunConfig(), sim=dataclasses.replace(RunConfig().sim, pushes=(Push(),))), "")
    walk(resolve(RunConfig()), "")  # the resolved defaults too


def test_a_field_without_a_range_is_listed():
    import dataclasses
    from vsloco.sim.resolve import field_ranges, unranged_fields

    @dataclasses.dataclass(frozen=True)
    class Params:
        gain: float = 1.0
        """Nm/rad. A ranged field. Range [0, 2.5e3]: the grounds."""
        limit: float | None = None
        """N. A field someone added without a range."""
        counts: tuple[int, ...] = (1, 2)
        """-. Neither."""
        name: str = "x"
        """Not a number."""
    assert unranged_fields(Params) == ["limit", "counts"]
    assert field_ranges(Params) == {"gain": (0, 2500.0)}


def test_a_list_of_the_wrong_items_says_what_they_were(capsys, no_runner, tmp_path):
    line = refused(capsys, STAND + ["--out", str(tmp_path / "a"), "--set", 'controller.gains.kp_high=["a","b","c"]'],
                   "controller.gains.kp_high")
    assert "got a list of 3 strings" in line


# -- files that are not read -------------------------------------------------------------------

def test_files_that_would_block_or_never_end_are_refused(capsys, no_runner, tmp_path):
    import os
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "big.toml").write_text("# " + "x" * 4_100_000 + "\n")
    (tmp_path / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (tmp_path / "deep2.toml").write_text("[sim]\nfriction = [[[[[[[[[[0.8]]]]]]]]]]\n")
    (tmp_path / "int.toml").write_text("seed = " + "9" * 5000 + "\n")
    cases = [(["--config", str(fifo)], "not a regular file"), (["--config", "/dev/zero"], "not a regular file"),
             (["--config", str(tmp_path)], "a folder"), (["--config", str(tmp_path / "big.toml")], "more than"),
             (["--config", str(tmp_path / "deep.toml")], "nested deeper"),
             (["--config", str(tmp_path / "deep2.toml")], "nested deeper"),
             (["--config", str(tmp_path / "int.toml")], "64 bits"),
             (["--terrain", str(fifo)], "not a regular file"), (["--terrain", "/dev/zero"], "not a regular file")]
    for k, (flags, words) in enumerate(cases):
        refused(capsys, STAND + ["--out", str(tmp_path / f"run{k}")] + flags, words)
        assert not (tmp_path / f"run{k}").exists()


# -- flags ---------------------------------------------------------------------------------------

def test_flags_a_scenario_or_command_does_not_take_and_unbounded_counts_are_refused(capsys, no_runner, tmp_path):
    out = tmp_path / "new" / "study"
    refused(capsys, STAND + ["--distance", "2", "--out", str(tmp_path / "a")], "--distance", "walk")
    refused(capsys, STAND + ["--no-touchdown-adaptation", "--out", str(tmp_path / "a")], "--no-touchdown-adaptation")
    refused(capsys, ["study", "population", "--n", "100000", "--out", str(out)], "--n 100000", "1000")
    refused(capsys, ["study", "population", "--modes", ",", "--out", str(out)], "--modes")
    refused(capsys, ["study", "tank", "--duration", "0.5", "--out", str(out)], "--duration", "3.3")
    assert not (tmp_path / "new").exists()  # refused studies leave no folder behind
    refused(capsys, ["bench", "--instances", "1"], "--instances")
    refused(capsys, ["verify", "--instances", "100000"], "--instances", "10000")
    refused(capsys, STAND + ["--seed", "9" * 30, "--out", str(tmp_path / "a")], "--seed")
    refused(capsys, ["profile", "--json", str(tmp_path)], "--json", "folder")  # before the profile runs
    assert not (tmp_path / "a").exists()


def test_jobs_are_capped_at_the_cpus_with_a_line(capsys):
    import os
    cpus = len(os.sched_getaffinity(0))
    assert cli._capped_jobs(1000, None) == cpus
    assert f"capped at the {cpus} CPUs" in capsys.readouterr().err
    assert cli._capped_jobs(1, None) == 1 and cli._capped_jobs(1000, "ray://far:10001") == 1000


def test_a_cache_that_is_not_a_folder_is_one_line(capsys, monkeypatch):
    monkeypatch.setenv("VSLOCO_CACHE", "/dev/null")
    refused(capsys, ["generate"], "/dev/null", "not a folder")


def test_an_unwritable_run_folder_is_one_line(capsys, no_runner, tmp_path, monkeypatch):
    from vsloco.studies import config_io

    def save(*args, **kwargs):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(config_io, "save_run_config", save)
    monkeypatch.setitem(sys.modules, "vsloco.sim.runner", types.SimpleNamespace(run=None, check_start_state=lambda c: None,
                                                                               SetupError=RuntimeError))
    refused(capsys, STAND + ["--out", str(tmp_path / "ro")], "--out", "Permission denied")


# -- damaged run folders -------------------------------------------------------------------------

def _damaged_folders(tmp_path):
    """Run folders (fallen, so falls reads their logs) with one damaged file each: name ->
    (folder, the file the one line must name)."""
    import io
    import json
    import os

    import numpy as np
    n = 50
    good = {"t": np.arange(n) * 0.005, "base_pos": np.zeros((n, 3)), "base_quat": np.tile([0, 0, 0, 1.0], (n, 1)),
            "q": np.zeros((n, 20))}
    buf = io.BytesIO()
    np.savez(buf, **good)
    raw = buf.getvalue()
    buf = io.BytesIO()
    np.savez(buf, t=np.array([object(), 1], dtype=object), allow_pickle=True)
    damages = {"truncated": ("log.npz", raw[: len(raw) // 2]), "random": ("log.npz", os.urandom(4000)),
               "empty": ("log.npz", b""), "objects": ("log.npz", buf.getvalue()),
               "list-summary": ("summary.json", b"[1, 2]"), "bad-summary": ("summary.json", b"{")}
    out = {}
    for name, (file, data) in damages.items():
        run = tmp_path / name
        run.mkdir()
        (run / "log.npz").write_bytes(raw)
        (run / "summary.json").write_text(json.dumps({"mode": "high", "fell": True}))
        (run / file).write_bytes(data)
        out[name] = (run, run / file)
    return out


def test_falls_on_a_damaged_folder_names_the_file_and_writes_nothing(capsys, tmp_path):
    for name, (run, file) in _damaged_folders(tmp_path).items():
        refused(capsys, ["falls", str(run)], str(file))
        assert not (run / "falls.md").exists(), name


def test_an_unwritable_out_of_falls_is_one_line(capsys, tmp_path):
    import json

    import numpy as np
    run = tmp_path / "run"
    run.mkdir()
    np.savez(run / "log.npz", t=np.zeros(3))
    (run / "summary.json").write_text(json.dumps({"mode": "high", "fell": False}))
    refused(capsys, ["falls", str(run), "--out", "/proc/vsloco-no-such/falls"], "--out", "cannot write")


def test_verify_run_on_a_damaged_recording_names_the_file(capsys, tmp_path):
    import os

    import numpy as np
    run = tmp_path / "run"
    run.mkdir()
    np.savez(run / "log.npz", t=np.zeros(3))
    good = (run / "log.npz").read_bytes()
    for name, data in (("truncated", good[:40]), ("random", os.urandom(3000)), ("foreign", good), ("empty", b"")):
        (run / "solver_instances.npz").write_bytes(data)
        line = refused(capsys, ["verify", "--run", str(run)], "solver_instances.npz", str(run))
        assert "not a recording" in line, (name, line)


def test_replay_on_a_damaged_folder_or_a_run_stopped_in_set_up_names_the_file(capsys, tmp_path):
    pytest.importorskip("rerun")
    import numpy as np
    for name, (run, file) in _damaged_folders(tmp_path).items():
        if file.name == "log.npz":
            refused(capsys, ["replay", str(run)], str(file))
    stopped = tmp_path / "stopped"
    stopped.mkdir()
    np.savez(stopped / "log.npz", t=np.zeros(1), base_pos=np.zeros((1, 3)), base_quat=np.zeros((1, 4)), q=np.zeros((1, 20)))
    refused(capsys, ["replay", str(stopped)], "log.npz", "set-up")  # once an IndexError


def test_a_viewer_that_fails_at_once_is_an_error(tmp_path, monkeypatch):
    from vsloco.studies import replay
    monkeypatch.setattr(sys, "executable", "/bin/false")  # the viewer's command exits 1 at once
    with pytest.raises(replay.ReplayError, match="exited with status 1"):
        replay.open_viewer(tmp_path / "replay.rrd")


def test_every_class_default_lies_inside_its_range():
    """`range_problem` skips a value equal to its field's class default, so each class's own
    defaults (not only the values the RunConfig tree gives them) must lie inside their ranges."""
    from vsloco.sim.resolve import _field_defaults, field_ranges, tree_fields

    seen, queue, bad = set(), [RunConfig], []
    while queue:
        cls = queue.pop()
        if cls in seen:
            continue
        seen.add(cls)
        for _name, _tp, sub in tree_fields(cls):
            if sub is not None:
                queue.append(sub)
        for name, default in _field_defaults(cls).items():
            if name not in field_ranges(cls):
                continue
            lo, hi = field_ranges(cls)[name]
            values = default if isinstance(default, tuple) else (default,)
            if not all(lo <= v <= hi for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)):
                bad.append((cls.__name__, name, default, (lo, hi)))
    assert len(seen) >= 10 and bad == []
