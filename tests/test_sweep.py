"""studies.sweep: one folder per run, the results table, resuming, atomic summaries, retries.

The stand-in runners run in the sweep's worker processes (forked), so they count their calls in
files, never in the test's memory."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import SUMMARY_NAME, write_summary
from vsloco.studies import sweep
from vsloco.studies.sweep import SweepOptions, SweepRun, complete_summary, config_hash, run_sweep

QUIET = SweepOptions(jobs=2, progress=False)


def counting_runner(calls: Path, fail: dict | None = None):
    """A runner that appends its run folder's name to `calls` and, per label in `fail`, raises
    ('raise'), kills its own process ('kill'), or kills it on the first attempt only ('kill-once')."""
    fail = fail or {}

    def run(cfg, out_dir, progress=True):
        label = Path(out_dir).name
        with open(calls, "a") as f:
            f.write(label + "\n")
        how = fail.get(label)
        attempt = sum(1 for line in calls.read_text().split() if line == label)
        if how == "raise":
            raise RuntimeError(f"solver exploded\nsecond line of {label}")
        if how == "kill" or (how == "kill-once" and attempt == 1):
            os.kill(os.getpid(), signal.SIGKILL)
        summary = {"scenario": cfg.scenario, "mode": cfg.mode, "fell": False, "seed": cfg.seed,
                   "peak_touchdown_force_N": 100.0 * cfg.seed, "solver_failures_by_name": {"ik": 0}}
        write_summary(Path(out_dir) / SUMMARY_NAME, summary)  # as the real runner: no hash
        return summary
    return run


def calls_of(path: Path) -> list[str]:
    return sorted(path.read_text().split()) if path.exists() else []


def runs(n: int = 3, mode: str = "high") -> list[SweepRun]:
    return [SweepRun(f"r{k}", RunConfig(scenario="stand", mode=mode, seed=k, duration=1.0)) for k in range(n)]


def test_results_table_has_one_row_per_run_with_the_varying_keys_and_every_summary_field(tmp_path):
    calls = tmp_path / "calls.txt"
    result = run_sweep(runs(), tmp_path / "s", QUIET, runner=counting_runner(calls), log=lambda s: None)
    rows = sweep.read_table(result.table)
    assert [r["label"] for r in rows] == ["r0", "r1", "r2"]
    assert [r["config.seed"] for r in rows] == ["0", "1", "2"]
    assert "config.mode" not in rows[0]  # the same in every run
    assert [r["peak_touchdown_force_N"] for r in rows] == ["0.0", "100.0", "200.0"]
    assert rows[0]["solver_failures_by_name.ik"] == "0" and rows[0]["status"] == "ok"
    assert all(float(r["wall_s"]) >= 0 for r in rows) and rows[0]["reused"] == "False"
    assert all((tmp_path / "s" / f"r{k}" / "config.toml").exists() for k in range(3))
    assert calls_of(calls) == ["r0", "r1", "r2"]


def test_rerun_skips_complete_runs_and_reruns_a_changed_config(tmp_path):
    calls = tmp_path / "calls.txt"
    out = tmp_path / "s"
    run_sweep(runs(), out, QUIET, runner=counting_runner(calls), log=lambda s: None)
    calls.unlink()
    lines = []
    again = run_sweep(runs(), out, QUIET, runner=counting_runner(calls), log=lines.append)
    assert calls_of(calls) == [] and "3 of 3 runs already complete" in lines[0]
    assert all(row["reused"] and row["status"] == "ok" for row in again.rows.values())
    assert again.summaries["r2"]["peak_touchdown_force_N"] == 200.0
    changed = runs()
    changed[1] = SweepRun("r1", RunConfig(scenario="stand", mode="low", seed=1, duration=1.0))
    run_sweep(changed, out, QUIET, runner=counting_runner(calls), log=lambda s: None)
    assert calls_of(calls) == ["r1"]


def test_a_summary_without_the_hash_or_half_written_is_not_complete(tmp_path):
    cfg = RunConfig(scenario="stand")
    digest = config_hash(cfg)
    write_summary(tmp_path / SUMMARY_NAME, {"fell": False})  # the runner's, before the sweep's
    assert complete_summary(tmp_path, digest) is None
    text = json.dumps({"fell": False, "config_hash": digest})
    (tmp_path / SUMMARY_NAME).write_text(text[: len(text) // 2])  # cut short by a kill
    assert complete_summary(tmp_path, digest) is None
    (tmp_path / SUMMARY_NAME).write_text(text)
    assert complete_summary(tmp_path, digest) == {"fell": False, "config_hash": digest}
    assert complete_summary(tmp_path, config_hash(RunConfig(scenario="stand", seed=1))) is None


def test_atomic_write_keeps_the_old_file_when_the_write_fails(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    sweep.write_atomic(target, '{"old": true}')

    def broken_replace(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(sweep.os, "replace", broken_replace)
    with pytest.raises(OSError):
        sweep.write_atomic(target, '{"new": true}')
    assert target.read_text() == '{"old": true}'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary file left


def test_the_hash_follows_a_terrain_files_contents(tmp_path):
    terrain = tmp_path / "t.toml"
    terrain.write_text("[[box]]\nposition = [1.0, 0.0, 0.02]\nsize = [0.5, 2.0, 0.04]\n")
    cfg = RunConfig(terrain=str(terrain))
    before = config_hash(cfg)
    terrain.write_text("[[box]]\nposition = [1.0, 0.0, 0.03]\nsize = [0.5, 2.0, 0.06]\n")
    assert config_hash(cfg) != before


def test_a_run_that_raises_is_retried_once_then_recorded_as_error(tmp_path):
    calls = tmp_path / "calls.txt"
    lines = []
    result = run_sweep(runs(), tmp_path / "s", QUIET, runner=counting_runner(calls, {"r1": "raise"}),
                       log=lines.append)
    assert calls_of(calls) == ["r0", "r1", "r1", "r2"]
    row = result.rows["r1"]
    assert row["status"] == "error" and row["attempts"] == 2 and result.summaries["r1"] is None
    assert row["error"] == "RuntimeError: solver exploded second line of r1"
    assert result.rows["r0"]["status"] == "ok" and result.rows["r2"]["status"] == "ok"
    error = json.loads((tmp_path / "s" / "r1" / "error.json").read_text())
    assert error["reason"] == row["error"] and not (tmp_path / "s" / "r1" / SUMMARY_NAME).exists()
    table = {r["label"]: r for r in sweep.read_table(result.table)}
    assert table["r1"]["status"] == "error" and table["r1"]["error"] == row["error"]
    assert any("r1: attempt 1 failed" in line for line in lines)


def test_a_killed_worker_is_retried_once_then_recorded_as_error(tmp_path):
    calls = tmp_path / "calls.txt"
    result = run_sweep(runs(), tmp_path / "s", QUIET,
                       runner=counting_runner(calls, {"r0": "kill", "r2": "kill-once"}), log=lambda s: None)
    assert calls_of(calls) == ["r0", "r0", "r1", "r2", "r2"]
    assert result.rows["r0"]["status"] == "error" and result.rows["r0"]["attempts"] == 2
    assert result.rows["r0"]["error"] == "worker died: killed by SIGKILL"
    assert result.rows["r2"]["status"] == "ok" and result.rows["r2"]["attempts"] == 2
    assert result.summaries["r2"]["sweep_attempts"] == 2
    assert result.rows["r1"]["status"] == "ok" and result.rows["r1"]["attempts"] == 1


DRIVER = """
import sys, time
from pathlib import Path
from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import SUMMARY_NAME, write_summary
from vsloco.studies.sweep import SweepOptions, SweepRun, run_sweep

out, calls, slow = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]

def run(cfg, out_dir, progress=True):
    with open(calls, "a") as f:
        f.write(Path(out_dir).name + "\\n")
    if Path(out_dir).name == slow:
        time.sleep(60)
    summary = {"fell": False, "seed": cfg.seed}
    write_summary(Path(out_dir) / SUMMARY_NAME, summary)
    return summary

runs = [SweepRun(f"r{k}", RunConfig(scenario="stand", seed=k)) for k in range(3)]
run_sweep(runs, out, SweepOptions(jobs=1, progress=False), runner=run)
"""


def test_a_killed_sweep_resumes_where_it_stopped(tmp_path):
    script = tmp_path / "driver.py"
    script.write_text(textwrap.dedent(DRIVER))
    out, calls = tmp_path / "s", tmp_path / "calls.txt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, str(script), str(out), str(calls), "r1"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    while calls_of(calls) != ["r0", "r1"] and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker, mid-run of r1
    proc.wait()
    assert calls_of(calls) == ["r0", "r1"]
    assert complete_summary(out / "r0", config_hash(RunConfig(scenario="stand", seed=0))) is not None
    calls.unlink()
    subprocess.run([sys.executable, str(script), str(out), str(calls), "none"], env=env, check=True,
                   stdout=subprocess.DEVNULL, timeout=120)
    assert calls_of(calls) == ["r1", "r2"]  # r0 finished before the kill: not run again
    rows = {r["label"]: r for r in sweep.read_table(out / "results.csv")}
    assert rows["r0"]["reused"] == "True" and rows["r1"]["status"] == "ok" and rows["r2"]["reused"] == "False"


def test_bad_engine_options_are_input_errors(capsys):
    from vsloco.studies import cli
    for argv, name in ((["study", "late-swing", "--engine", "spark"], "--engine"),
                       (["study", "late-swing", "--jobs", "0"], "--jobs"),
                       (["study", "late-swing", "--address", "x:1"], "--address"),
                       (["study", "paper", "--n", "3"], "--n")):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "Traceback" not in err[0]


def test_real_stand_runs_in_a_sweep(tmp_path):
    pytest.importorskip("dartpy")
    runs = [SweepRun(f"seed{k}", RunConfig(scenario="stand", duration=0.3, seed=k,
                                           sim=RunConfig().sim.__class__(torque_noise_std=1.0)))
            for k in range(2)]
    result = run_sweep(runs, tmp_path, QUIET, log=lambda s: None)
    assert all(result.rows[r.label]["status"] == "ok" for r in runs), result.rows
    assert all((tmp_path / r.label / "log.npz").exists() for r in runs)
    assert not any((tmp_path / r.label / "base.png").exists() for r in runs)  # no per-run figures
    assert result.summaries["seed0"]["fell"] is False
    assert result.summaries["seed0"]["duration_s"] == pytest.approx(0.3)
    # the same log as the run made directly from the folder's config.toml
    import numpy as np
    from vsloco.sim import runner
    from vsloco.sim.runlog import load_log
    from vsloco.studies.config_io import load_config
    (tmp_path / "direct").mkdir()
    runner.run(load_config(tmp_path / "seed1" / "config.toml"), tmp_path / "direct", progress=False)
    a, b = load_log(tmp_path / "seed1" / "log.npz"), load_log(tmp_path / "direct" / "log.npz")
    for name in ("q", "tau", "f_est"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_ray_engine_without_ray_is_one_line_input_error(capsys, monkeypatch, tmp_path):
    from vsloco.sim import runner
    from vsloco.studies import cli
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    monkeypatch.setattr(runner, "run", counting_runner(tmp_path / "calls.txt"))
    assert cli.main(["study", "late-swing", "--engine", "ray", "--out", str(tmp_path / "s"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Ray is not installed" in err[0] and 'vsloco[cluster]' in err[0]
    assert not (tmp_path / "calls.txt").exists()
