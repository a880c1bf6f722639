"""`vsloco study paper` machinery with a stand-in runner (no DART): the four configurations, the
comparison files and the paper's values beside the measured ones."""
from __future__ import annotations

import json

import pytest

from test_runlog import write_synthetic_log
from vsloco.sim.config import RunConfig
from vsloco.studies import cli
from vsloco.studies.experiments import paper_study


def test_the_four_runs_are_the_papers():
    configs = paper_study.study_configs(RunConfig(duration=12.0, seed=4))
    assert list(configs) == ["variable", "high", "low", "variable_no_adaptation"]
    assert [c.mode for c in configs.values()] == ["variable", "high", "low", "variable"]
    assert [c.planner.touchdown_adaptation for c in configs.values()] == [True, True, True, False]
    assert all(c.terrain == "steps" and c.scenario == "walk" and c.duration == 12.0 and c.seed == 4
               for c in configs.values())


def test_study_writes_the_comparison(monkeypatch, tmp_path, capsys):
    from vsloco.sim import runner
    from vsloco.studies.config_io import load_config
    peaks = {"variable": 601.0, "high": 602.0, "low": 603.0}

    def fake_run(cfg, out_dir, progress=True):  # runs in a sweep worker process
        write_synthetic_log(out_dir / "log.npz", rows=60)
        summary = {"success": cfg.mode == "high", "fell": cfg.mode != "high", "distance_m": 0.5,
                   "peak_touchdown_force_N": peaks[cfg.mode], "solver_failures": 0, "duration_s": 3.0}
        if cfg.mode == "variable":
            summary.update(min_tank_energy_J=4.5, max_epsilon=0.01)
        return summary

    monkeypatch.setattr(runner, "run", fake_run)
    rc = cli.main(["study", "paper", "--out", str(tmp_path), "--duration", "3", "--no-figures",
                   "--set", "planner.t_swing=1.2", "--no-progress"])
    assert rc == 0
    calls = [load_config(tmp_path / label / "config.toml") for label in paper_study.RUNS]
    assert all(c.duration == 3.0 and c.planner.t_swing == 1.2 for c in calls)
    assert [c.mode for c in calls] == ["variable", "high", "low", "variable"]
    printed = capsys.readouterr().out
    assert "[4/4] variable_no_adaptation" in printed
    data = json.loads((tmp_path / "comparison.json").read_text())
    rows = data["runs"]
    assert rows["high"]["success"] is True and rows["high"]["peak_touchdown_force_N"] == 602.0
    assert rows["high"]["paper"]["peak_touchdown_force_N"] == 711.0
    assert rows["variable"]["paper"]["peak_touchdown_force_N"] == 556.0
    assert rows["low"]["paper"]["climbs"] is False and rows["high"]["min_tank_energy_J"] is None
    md = (tmp_path / "comparison.md").read_text()
    assert "| variable_no_adaptation | no | yes |" in md and "711" in md and "556" in md
    assert all((tmp_path / label).is_dir() for label in paper_study.RUNS)
    table = (tmp_path / "results.csv").read_text().splitlines()
    assert len(table) == 5 and table[0].startswith("label,status,reused,attempts,wall_s,error,run_dir,")


def test_paper_checks_follow_the_measured_rows():
    from vsloco.studies.experiments.paper_study import paper_checks
    rows = {"variable": {"success": True, "peak_touchdown_force_N": 560.0, "joint_tracking_rms_rad": 0.006,
                         "min_tank_energy_J": 1.2, "passivity_ok": True},
            "high": {"success": True, "peak_touchdown_force_N": 710.0, "joint_tracking_rms_rad": 0.005},
            "low": {"success": False, "peak_touchdown_force_N": 500.0, "joint_tracking_rms_rad": 0.02},
            "variable_no_adaptation": {"success": False, "min_tank_energy_J": 0.0, "passivity_ok": True}}
    assert all(c["holds"] for c in paper_checks(rows))
    rows["variable"]["peak_touchdown_force_N"] = 650.0      # only 8% below high's
    rows["low"]["success"] = True                            # low climbs, tracking 3.3x: still holds
    rows["variable_no_adaptation"]["passivity_ok"] = False          # the audit found an overdrawn window
    held = {c["check"].split(" (")[0]: c["holds"] for c in paper_checks(rows)}
    assert held["variable peak touchdown force at least 15% below high's"] is False
    assert held["low fails, or tracks at least 2x worse than variable"] is True
    assert held["tanks stay in [0, E_max] and the passivity audit passes in every variable run"] is False
    assert paper_checks({})[0]["holds"] is None             # nothing measured, nothing claimed
    # the Eq. 10 estimate (what the paper measured) is reported beside the checked ground truth
    rows["variable"]["peak_touchdown_force_est_N"], rows["high"]["peak_touchdown_force_est_N"] = 450.0, 600.0
    force = paper_checks(rows)[1]
    assert "450 vs 600 N (-25%)" in force["measured"] and force["holds"] is False


def test_shifted_steps_terrain_matches_the_builtin_and_moves_with_the_offset(tmp_path):
    from vsloco.sim.terrain import get_terrain
    from vsloco.studies.experiments.robustness_study import shifted_steps_toml
    builtin = get_terrain("steps")
    for offset in (0.0, 0.07):
        path = tmp_path / f"t{offset}.toml"
        path.write_text(shifted_steps_toml(offset))
        shifted = get_terrain(str(path))
        for x in (0.3, 0.59, 0.61, 1.39, 1.41, 2.5):
            assert abs(shifted.height_at(x + offset, 0.1) - builtin.height_at(x, 0.1)) < 1e-9


def test_steps_offsets_study_runs_each_shift_and_counts_successes(tmp_path, monkeypatch):
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig
    from vsloco.studies.experiments import robustness_study
    from vsloco.studies.config_io import load_config

    def fake_run(cfg, out_dir, progress=True):  # runs in a sweep worker process
        ok = cfg.distance > RunConfig().steps_goal_x
        return {"success": ok, "fell": not ok, "duration_s": 10.0, "distance_m": 1.0}
    monkeypatch.setattr(runner, "run", fake_run)
    out = robustness_study.run_steps_offsets(RunConfig(), tmp_path, figures=False, log=lambda s: None,
                                             offsets=(-0.05, 0.0, 0.05), progress=False)
    labels = [f"shift{o:+.2f}" for o in (-0.05, 0.0, 0.05)]
    seen = [load_config(tmp_path / label / "config.toml") for label in labels]
    assert [round(c.distance - RunConfig().steps_goal_x, 3) for c in seen] == [-0.05, 0.0, 0.05]
    assert [c.terrain for c in seen] == [str((tmp_path / label / "terrain.toml").resolve()) for label in labels]
    assert all((tmp_path / label / "terrain.toml").exists() for label in labels)
    text = (tmp_path / "robustness.md").read_text()
    assert "Succeeded: 1 of 3." in text and len(out["rows"]) == 3


def test_forces_of_a_run_that_fell_are_not_compared():
    from vsloco.studies.experiments.paper_study import paper_checks
    rows = {"variable": {"success": True, "peak_touchdown_force_N": 500.0, "joint_tracking_rms_rad": 0.01},
            "high": {"success": False, "peak_touchdown_force_N": 3000.0, "joint_tracking_rms_rad": 0.05}}
    checks = {c["check"].split(" (")[0]: c for c in paper_checks(rows)}
    force = checks["variable peak touchdown force at least 15% below high's"]
    assert force["holds"] is None and "high did not succeed" in force["measured"]


def test_offsets_that_put_a_wheel_inside_the_riser_are_refused():
    from vsloco.sim.config import RunConfig
    from vsloco.studies.experiments.robustness_study import OFFSETS_M, check_offset, run_steps_offsets
    for offset in OFFSETS_M:
        check_offset(offset, RunConfig().controller.stance_foot_x)   # the default sweep is valid
    with pytest.raises(ValueError, match="offset -0.100"):
        run_steps_offsets(RunConfig(), "/nonexistent/never-created", figures=False, log=lambda s: None,
                          offsets=(0.0, -0.10))
