"""The Ray engine against a real local Ray instance (two worker CPUs, two short stand runs).

The tests run in a Python process of their own (`test_the_ray_engine_in_its_own_process`
starts pytest on this file again): a process that has initialized Ray leaves threads behind that
make the local engine's forked workers die of SIGSEGV later in the same process (seen in the full
suite, not alone), so the suite's own process never initializes Ray."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")
IN_CHILD = os.environ.get("VSLOCO_RAY_TESTS_IN_CHILD") == "1"

if not IN_CHILD:
    def test_the_ray_engine_in_its_own_process():
        env = {**os.environ, "VSLOCO_RAY_TESTS_IN_CHILD": "1"}
        done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", __file__],
                              env=env, cwd=Path(__file__).parent, capture_output=True, text=True)
        assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
        assert "2 passed" in done.stdout.splitlines()[-1]

from vsloco.sim.config import RunConfig, SimParams  # noqa: E402
from vsloco.sim.runlog import LOG_NAME, SUMMARY_NAME, load_log  # noqa: E402
from vsloco.studies.sweep import SweepOptions, SweepRun, config_hash, run_sweep  # noqa: E402


def _test_two_stand_runs_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("dartpy")
    runs = [SweepRun(f"seed{k}", RunConfig(scenario="stand", duration=0.5, seed=k,
                                           sim=SimParams(torque_noise_std=1.0)))
            for k in range(2)]
    box = "[[box]]\nposition = [2.0, 0.0, 0.02]\nsize = [0.5, 2.0, 0.04]\n"
    own_terrain = SweepRun("own_terrain", RunConfig(scenario="stand", duration=0.2,
                                                    terrain=str(tmp_path / "own_terrain" / "terrain.toml")),
                           {"terrain.toml": box})
    broken = SweepRun("broken", RunConfig(scenario="stand", duration=0.5, terrain=str(tmp_path / "none.toml")))
    options = SweepOptions(engine="ray", jobs=2, progress=False)
    result = run_sweep(runs + [own_terrain, broken], tmp_path, options, log=lambda s: None)
    # a task that raises on its worker: retried once, then recorded with its one-line reason
    assert result.rows["broken"]["status"] == "error" and result.rows["broken"]["attempts"] == 2
    assert "terrain file" in result.rows["broken"]["error"] and "not found" in result.rows["broken"]["error"]
    assert not ray.is_initialized()  # the sweep shut down the instance it started
    for run in runs:
        assert result.rows[run.label]["status"] == "ok", result.rows[run.label]
        folder = tmp_path / run.label
        summary = json.loads((folder / SUMMARY_NAME).read_text())
        assert summary["config_hash"] == config_hash(run.config) and summary["fell"] is False
        assert summary["duration_s"] == pytest.approx(0.5)
        assert len(load_log(folder / LOG_NAME)["t"]) == 100  # 0.5 s at 200 Hz
    # a terrain file of the run's own goes with it to the worker, and config.toml still names
    # the run folder's copy (the worker ran in a scratch folder)
    from vsloco.studies.config_io import load_config
    assert result.rows["own_terrain"]["status"] == "ok", result.rows["own_terrain"]
    assert load_config(tmp_path / "own_terrain" / "config.toml").terrain == own_terrain.config.terrain
    assert result.summaries["own_terrain"]["terrain"] == "terrain"
    # the worker's own process: the two seeds' noise differs, as in two local runs
    a, b = (load_log(tmp_path / f"seed{k}" / LOG_NAME) for k in range(2))
    assert not np.array_equal(a["f_est"], b["f_est"])
    again = run_sweep(runs, tmp_path, options, log=lambda s: None)
    assert all(row["reused"] for row in again.rows.values()) and not ray.is_initialized()


def self_killing_runner(cfg, out_dir, progress=True):
    """Kills its own worker process: always for seed 0, on the first attempt for seed 1 (the
    attempts are counted in a file beside the sweep's folder)."""
    import os
    import signal
    from pathlib import Path
    marks = Path(cfg.terrain).parent / f"attempts{cfg.seed}.txt"
    with open(marks, "a") as f:
        f.write("x")
    if cfg.seed == 0 or len(marks.read_text()) == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return {"fell": False, "seed": cfg.seed}


def _test_a_killed_ray_worker_is_retried_once_then_recorded_as_error(tmp_path):
    import sys
    from ray import cloudpickle
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import tests/
    terrain = tmp_path / "flat.toml"
    terrain.write_text("ground = true\n")
    runs = [SweepRun(f"seed{k}", RunConfig(scenario="stand", seed=k, terrain=str(terrain))) for k in range(2)]
    result = run_sweep(runs, tmp_path / "s", SweepOptions(engine="ray", jobs=2, progress=False),
                       runner=self_killing_runner, log=lambda s: None)
    assert result.rows["seed0"]["status"] == "error" and result.rows["seed0"]["attempts"] == 2
    assert result.rows["seed0"]["error"].startswith("worker died") and "\n" not in result.rows["seed0"]["error"]
    assert result.rows["seed1"]["status"] == "ok" and result.rows["seed1"]["attempts"] == 2
    assert (tmp_path / "attempts0.txt").read_text() == "xx" and (tmp_path / "attempts1.txt").read_text() == "xx"


if IN_CHILD:
    test_two_stand_runs_on_a_local_ray_instance = _test_two_stand_runs_on_a_local_ray_instance
    test_a_killed_ray_worker_is_retried_once_then_recorded_as_error = (
        _test_a_killed_ray_worker_is_retried_once_then_recorded_as_error)
