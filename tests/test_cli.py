"""The `vsloco` command: bad input exits 2 with one line, runs leave a folder, Ctrl-C exits 130.

Most tests swap in a fake runner (no DART); the ones marked `real` run the actual runner for a
fraction of a second and are skipped when it cannot be imported.
"""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import types

import numpy as np
import pytest

from test_runlog import write_synthetic_log
from vsloco.sim.runlog import CONFIG_NAME, LOG_NAME, SUMMARY_NAME, load_log, write_summary
from vsloco.studies import cli, publish
from vsloco.studies.config_io import find_key, load_config


def _bad(capsys, argv, *names):
    """Run main(argv): exit 2, one stderr line starting 'vsloco: error:' naming `names`."""
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vsloco: error: ")
    assert "Traceback" not in err
    for name in names:
        assert str(name) in lines[0]
    return lines[0]


class FakeRunner:
    """Stands in for vsloco.sim.runner: records its calls, writes a log and summary.json."""

    def __init__(self, raise_exc=None):
        self.calls = []
        self.raise_exc = raise_exc

    def run(self, cfg, out_dir, progress=True):
        self.calls.append((cfg, out_dir, progress))
        write_synthetic_log(out_dir / LOG_NAME, rows=60)
        if self.raise_exc is not None:
            raise self.raise_exc
        summary = {"scenario": cfg.scenario, "mode": cfg.mode, "terrain": cfg.terrain,
                   "duration_s": cfg.duration, "sim_dt": cfg.sim.physics_dt, "fell": False,
                   "base_final_xyz": [0.0, 0.0, 0.82], "base_max_drift_m": 0.001,
                   "realtime_factor": 3.0, "control_tick_median_ms": 1.0}
        write_summary(out_dir / SUMMARY_NAME, summary)
        return summary


@pytest.fixture
def fake_runner(monkeypatch):
    def install(raise_exc=None):
        runner = FakeRunner(raise_exc)
        module = types.ModuleType("vsloco.sim.runner")
        module.run = runner.run
        monkeypatch.setitem(sys.modules, "vsloco.sim.runner", module)
        return runner
    return install


# --------------------------------------------------------------------------- bad input


def test_unknown_config_key(capsys, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[controller.gains]\nkp_hgh = [1, 2, 3]\n")
    _bad(capsys, ["sim", "--config", str(path)], "controller.gains.kp_hgh", path)


def test_wrong_config_type(capsys, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('duration = "five"\n')
    _bad(capsys, ["sim", "--config", str(path)], "duration", "float")


def test_negative_stiffness(capsys, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[controller.gains]\nkp_high = [-1, 2000, 1000]\n")
    _bad(capsys, ["sim", "--config", str(path)], "controller.gains.kp_high")


def test_e_max_not_positive(capsys, tmp_path):
    key = find_key("e_max") or find_key("E_max")
    if key is None:
        pytest.skip("RunConfig has no E_max field yet (the lead adds the stiffness_qp params)")
    table, _, leaf = key.rpartition(".")
    path = tmp_path / "c.toml"
    path.write_text((f"[{table}]\n" if table else "") + f"{leaf} = 0.0\n")
    _bad(capsys, ["sim", "--config", str(path)], leaf)


def test_missing_config_file(capsys, tmp_path):
    path = tmp_path / "absent.toml"
    _bad(capsys, ["sim", "--config", str(path)], path)


def test_config_does_not_parse(capsys, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("duration = \n")
    _bad(capsys, ["sim", "--config", str(path)], path)


def test_terrain_file_does_not_parse(capsys, tmp_path):
    pytest.importorskip("vsloco.sim.terrain")
    path = tmp_path / "bad.toml"
    path.write_text("[[box]\nposition = [0, 0\n")
    _bad(capsys, ["sim", "--terrain", str(path)], path)


def test_terrain_file_missing(capsys, tmp_path):
    pytest.importorskip("vsloco.sim.terrain")
    path = tmp_path / "absent.toml"
    _bad(capsys, ["sim", "--terrain", str(path)], path)


@pytest.mark.parametrize("argv, name", [
    (["sim", "--mode", "stiff"], "--mode"),
    (["sim", "--duration", "-1"], "--duration"),
    (["sim", "--seed", "x"], "--seed"),
    (["sim", "--bogus"], "--bogus"),
    (["verify", "--instances", "0"], "--instances"),
    (["frobnicate"], "frobnicate"),
    ([], "command"),
    (["study", "nope"], "nope"),
    (["study", "paper", "--set", "mode=low"], "mode"),
    (["sim", "--set", "controller.cartesian_stiffness.kz_stance"], "KEY=VALUE"),
    (["sim", "--set", "controller.cartesian_stiffnes.kz_stance=1"], "cartesian_stiffnes"),
    (["sim", "--set", "controller.cartesian_stiffness.kz_stance=-1"], "kz_stance"),
])
def test_bad_flags(capsys, argv, name):
    _bad(capsys, argv, name)


def test_flag_without_config_field_is_input_error(capsys, fake_runner, tmp_path):
    runner = fake_runner()
    for flag, name in (("--distance", "distance"), ("--no-touchdown-adaptation",
                                                    "touchdown_adaptation")):
        key = find_key(name)
        argv = ["sim", flag] + (["3.0"] if flag == "--distance" else [])
        argv += ["--out", str(tmp_path / name), "--no-figures"]
        if key is None:
            _bad(capsys, argv, flag)
        else:
            assert cli.main(argv) == 0
            cfg = runner.calls[-1][0]
            value = cfg
            for part in key.split("."):
                value = getattr(value, part)
            assert value == (3.0 if flag == "--distance" else False)


def test_help_is_fast_and_needs_no_dart():
    code = ("import sys; from vsloco.studies.cli import main; rc = main(['--help']); "
            "heavy = [m for m in ('dartpy', 'pinocchio', 'casadi') if m in sys.modules]; "
            "print(rc, heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip().endswith("0 []"), out.stdout + out.stderr


def test_config_error_as_subprocess(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[sim]\nphysics_dtt = 0.001\n")
    out = subprocess.run([sys.executable, "-m", "vsloco.studies.cli", "sim", "--config",
                          str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"vsloco: error: config: unknown key 'sim.physics_dtt' in {path}"]


# --------------------------------------------------------------------------- sim plumbing


def test_sim_leaves_run_folder(capsys, fake_runner, tmp_path):
    runner = fake_runner()
    config = tmp_path / "in.toml"
    config.write_text('duration = 2\nmode = "low"\nseed = 4\n')
    out = tmp_path / "run"
    rc = cli.main(["sim", "--config", str(config), "--mode", "variable", "--out", str(out),
                   "--no-progress"])
    assert rc == 0
    cfg, out_dir, progress = runner.calls[0]
    assert (cfg.mode, cfg.duration, cfg.seed) == ("variable", 2.0, 4)  # flag beats file
    assert out_dir == out and progress is False
    assert {p.name for p in out.iterdir()} >= {LOG_NAME, SUMMARY_NAME, CONFIG_NAME,
                                              "base.png", "contact_forces.png"}
    # the saved config repeats the run
    assert load_config(out / CONFIG_NAME, {}) == cfg
    stdout = capsys.readouterr().out
    assert str(out) in stdout and "no fall" in stdout and "3.00x" in stdout


def test_sim_set_and_flags_override_the_file(fake_runner, tmp_path):
    runner = fake_runner()
    config = tmp_path / "in.toml"
    config.write_text('mode = "low"\nseed = 3\n[controller.cartesian_stiffness]\nkz_stance = 40000.0\n')
    argv = ["sim", "--config", str(config), "--set", "controller.cartesian_stiffness.kz_late_swing=30000",
            "--set", "mode=high", "--seed", "5", "--no-figures", "--no-progress"]
    assert cli.main(argv + ["--out", str(tmp_path / "a")]) == 0
    cfg = runner.calls[-1][0]
    stiffness = cfg.controller.cartesian_stiffness
    assert (stiffness.kz_stance, stiffness.kz_late_swing) == (40000.0, 30000.0)  # file, then --set
    assert (cfg.mode, cfg.seed) == ("high", 5)                                      # --set and the flag beat the file


@pytest.mark.parametrize("argv, flag, key", [
    (["sim", "--scenario", "walk", "--set", "scenario=stand"], "--scenario", "scenario"),
    (["sim", "--mode", "high", "--set", "mode=low"], "--mode", "mode"),
    (["sim", "--duration", "2", "--set", "duration=3"], "--duration", "duration"),
    (["sim", "--seed", "1", "--set", "seed=1"], "--seed", "seed"),  # the same value too: one key, one place
    (["sim", "--terrain", "flat", "--set", "terrain=steps"], "--terrain", "terrain"),
    (["sim", "--distance", "1", "--set", "distance=2"], "--distance", "distance"),
    (["sim", "--no-touchdown-adaptation", "--set", "planner.touchdown_adaptation=true"],
     "--no-touchdown-adaptation", "planner.touchdown_adaptation"),
    (["profile", "--mode", "high", "--set", "mode=low"], "--mode", "mode"),
    (["study", "paper", "--duration", "2", "--set", "duration=3"], "--duration", "duration"),
    (["study", "paper", "--seed", "2", "--set", "seed=3"], "--seed", "seed"),
])
def test_a_flag_and_a_set_of_the_same_key_are_refused(capsys, fake_runner, argv, flag, key):
    runner = fake_runner()
    line = _bad(capsys, argv, flag, f"--set {key}")
    assert "twice" in line
    assert runner.calls == []


def test_profile_defaults_give_way_to_set(monkeypatch):
    """profile's own defaults (8 s on the steps) apply unless a flag or a --set gives the key."""
    seen = []
    monkeypatch.setattr(cli, "check_terrain", lambda spec: spec)
    args = cli.build_parser().parse_args(["profile", "--set", "duration=2", "--set", "terrain=flat"])
    seen.append(cli.resolve_config(args))
    args = cli.build_parser().parse_args(["profile"])
    seen.append(cli.resolve_config(args))
    assert [(c.duration, c.terrain) for c in seen] == [(2.0, "flat"), (cli.PROFILE_DURATION_S, "steps")]


def test_default_out_dir_and_no_figures(fake_runner, tmp_path, monkeypatch):
    fake_runner()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sim", "--no-figures", "--no-progress"]) == 0
    assert cli.main(["sim", "--no-figures", "--no-progress"]) == 0
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 2  # same second: the second folder gets a suffix, nothing overwritten
    from vsloco.sim.config import RunConfig
    assert all(r.name.startswith(RunConfig().scenario + "-") for r in runs)
    assert not list(runs[0].glob("*.png"))


def test_interrupt_exits_130_with_partial_log(capsys, fake_runner, tmp_path):
    fake_runner(raise_exc=KeyboardInterrupt())
    out = tmp_path / "run"
    assert cli.main(["sim", "--out", str(out)]) == 130
    assert f"interrupted: partial log in {out}" in capsys.readouterr().err
    assert len(load_log(out / LOG_NAME)["t"]) == 60


def test_not_implemented_exits_2(capsys, fake_runner, tmp_path):
    fake_runner(raise_exc=NotImplementedError("scenario 'walk' is not implemented yet"))
    _bad(capsys, ["sim", "--scenario", "walk", "--out", str(tmp_path)], "walk")


def test_missing_runner_exits_2(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "vsloco.sim.runner", None)  # import fails: "missing"
    _bad(capsys, ["sim", "--out", str(tmp_path / "r")], "vsloco.sim.runner")


# --------------------------------------------------------------------------- other commands


def test_generate_verify_bench_delegate(monkeypatch, tmp_path):
    calls = []
    verify = types.ModuleType("vsloco.studies.verify")
    verify.generate_all = lambda: calls.append(("generate",)) or 0
    verify.verify_all = lambda **kw: calls.append(("verify", kw)) or 1
    bench = types.ModuleType("vsloco.studies.bench")
    bench.bench_all = lambda **kw: calls.append(("bench", kw)) or 0
    monkeypatch.setitem(sys.modules, "vsloco.studies.verify", verify)
    monkeypatch.setitem(sys.modules, "vsloco.studies.bench", bench)
    assert cli.main(["generate"]) == 0
    assert cli.main(["verify", "--instances", "7"]) == 1  # their exit code is passed on
    assert cli.main(["verify"]) == 1
    assert cli.main(["bench", "--json", str(tmp_path / "b.json"), "--instances", "3"]) == 0
    assert calls == [("generate",), ("verify", {"n_instances": 7}), ("verify", {}),
                     ("bench", {"json_path": tmp_path / "b.json", "n_instances": 3})]


@pytest.mark.parametrize("argv, module", [(["generate"], "vsloco.studies.verify"),
                                          (["verify"], "vsloco.studies.verify"),
                                          (["bench"], "vsloco.studies.bench")])
def test_missing_study_module_exits_2(capsys, monkeypatch, argv, module):
    monkeypatch.setitem(sys.modules, module, None)
    _bad(capsys, argv, module)


# --------------------------------------------------------------------------- real runner


@pytest.fixture
def real_runner():
    pytest.importorskip("dartpy")
    return pytest.importorskip("vsloco.sim.runner")


def test_real_stand_run_reproduces_from_saved_config(capsys, real_runner, tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    argv = ["sim", "--scenario", "stand", "--duration", "0.2", "--no-progress", "--no-figures"]
    assert cli.main(argv + ["--out", str(first)]) == 0
    assert cli.main(["sim", "--config", str(first / CONFIG_NAME), "--out", str(second),
                     "--no-progress", "--no-figures"]) == 0
    summary = json.loads((first / SUMMARY_NAME).read_text())
    for key in ("scenario", "mode", "terrain", "duration_s", "sim_dt", "fell", "base_final_xyz",
                "base_max_drift_m", "realtime_factor", "control_tick_median_ms"):
        assert key in summary
    a, b = load_log(first / LOG_NAME), load_log(second / LOG_NAME)
    channels = set(a) - {"schema", "meta"}
    assert channels == set(b) - {"schema", "meta"} and "t" in channels
    for name in channels:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("override", ["sim.contact.stiffness=1e8", "sim.contact.dissipation=20",
                                      "sim.contact.tangential_damping=1e4"])
def test_unstable_contact_is_refused_naming_the_bound(capsys, override):
    _bad(capsys, ["sim", "--set", override], override.split("=")[0], "must stay below",
         "sim.physics_dt")


# --------------------------------------------------------------------------- the CLI explains itself


def test_no_command_lists_every_command(capsys):
    parser = cli.build_parser()
    commands = [a for a in parser._subparsers._group_actions[0].choices]  # argparse's own registry
    line = _bad(capsys, [], *commands)
    assert {"falls", "config", "study", "sim"} <= set(commands)
    assert line.count(",") == len(commands) - 2  # "a, b, ..., y or z"


def test_version(capsys):
    from importlib.metadata import version
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"vsloco {version('vsloco')}")
    assert cli.main(["--version"]) == 0


def test_version_names_the_commit_of_a_checkout_only(tmp_path):
    import shutil
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    package = tmp_path / "repo" / "studies"
    package.mkdir(parents=True)
    assert publish.git_commit(package) is None  # not a repository
    git = ["git", "-C", str(package.parent), "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run(git + ["init", "-q"], check=True)
    (package / "cli.py").write_text("x = 1\n")
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "one"], check=True)
    head = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert publish.git_commit(package) == head[:12]
    (package / "cli.py").write_text("x = 2\n")
    assert publish.git_commit(package) == head[:12] + "-dirty"
    inner = package / "site-packages" / "studies"  # an install inside a repository is not its checkout
    inner.mkdir(parents=True)
    assert publish.git_commit(inner) is None


def test_study_help_lists_each_study_from_its_module(capsys):
    import importlib
    assert cli.main(["study", "--help"]) == 0
    out = capsys.readouterr().out
    for name, (module_name, _) in cli.STUDIES.items():
        module = importlib.import_module(f"vsloco.studies.experiments.{module_name}")
        assert isinstance(module.RUN_COUNT, int) and module.RUN_COUNT > 0
        line = next(line for line in out.splitlines() if line.split()[:1] == [name])
        assert module.SUMMARY in line
        assert f"{module.RUN_COUNT} runs, {module.TYPICAL_TIME}" in out


def test_study_run_counts_are_the_studies_plans():
    """RUN_COUNT, as listed, against each study's own plan with the defaults."""
    from vsloco.sim.config import RunConfig
    from vsloco.studies.experiments import (allocation_study, contact_stiffness_study, late_swing_study,
                                            paper_study, population_study, robustness_study,
                                            step_height_study, tank_study)
    base = RunConfig()
    for module in (allocation_study, contact_stiffness_study, late_swing_study, paper_study, tank_study):
        assert module.RUN_COUNT == len(module.study_configs(base)), module.__name__
    assert robustness_study.RUN_COUNT == len(robustness_study.OFFSETS_M)
    assert population_study.RUN_COUNT == len(population_study.study_runs(base, Path("p"), population_study.DEFAULT_N))
    assert step_height_study.RUN_COUNT == step_height_study.study_plan(base).n_runs == 480


def test_config_lists_every_key_with_unit_default_range_and_doc(capsys):
    from vsloco.sim.resolve import field_ranges
    from vsloco.sim.config import SimParams
    assert cli.main(["config"]) == 0
    out = capsys.readouterr().out
    lo, hi = field_ranges(SimParams)["physics_dt"]
    block = out.split("\nsim.physics_dt = ")[1].split("\nsim.")[0].splitlines()
    assert block[0] == "0.0005"
    assert block[1].split(" | ") == ["    unit s", "default 0.0005", f"range [{lo:g}, {hi:g}]"]
    assert "Physics step" in block[2]
    assert "\nsim.pushes[].force_N\n    unit N | default [0.0, 0.0, 0.0]" in out  # per push: no value
    for key in ("scenario = ", "controller.gains.kp_high = ", "mpc.horizon = ", "sim.pushes = "):
        assert "\n" + key in out


def test_config_key_and_section(capsys, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[sim]\nfriction = 0.6\n")
    assert cli.main(["config", "sim.friction", "--config", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == "sim.friction = 0.6" and out[2].startswith("    unit - | default 0.8 | range [0, 5]")
    assert cli.main(["config", "controller.gains", "--set", "controller.gains.kp_low=[500, 500, 250]"]) == 0
    out = capsys.readouterr().out
    keys = [line.split(" = ")[0] for line in out.splitlines() if line and not line.startswith((" ", "#"))]
    assert keys and all(k.startswith("controller.gains.") for k in keys) and "controller.gains.kp_low" in keys
    assert "controller.gains.kp_low = [500.0, 500.0, 250.0]" in out
    # a derived key shows the value it resolves to
    assert cli.main(["config", "mpc.dt", "--set", "sim.planner_rate_hz=20"]) == 0
    assert "mpc.dt = 0.05\n" in capsys.readouterr().out


@pytest.mark.parametrize("argv, names", [
    (["config", "sim.fricton"], ["sim.fricton", "sim.friction"]),
    (["config", "nothing"], ["nothing"]),
    (["config", "--set", "sim.friction=9"], ["sim.friction"]),
])
def test_config_bad_key(capsys, argv, names):
    _bad(capsys, argv, *names)
