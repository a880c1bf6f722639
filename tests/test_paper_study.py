"""`vsloco study paper` machinery with a stand-in runner (no DART): the four configurations, the
comparison files and the paper's values beside the measured ones."""
from __future__ import annotations

import json

from test_runlog import write_synthetic_log
from vsloco.sim.config import RunConfig
from vsloco.studies import cli, paper_study


def test_the_four_runs_are_the_papers():
    configs = paper_study.study_configs(RunConfig(duration=12.0, seed=4))
    assert list(configs) == ["variable", "high", "low", "variable_no_adaptation"]
    assert [c.mode for c in configs.values()] == ["variable", "high", "low", "variable"]
    assert [c.planner.touchdown_adaptation for c in configs.values()] == [True, True, True, False]
    assert all(c.terrain == "steps" and c.scenario == "walk" and c.duration == 12.0 and c.seed == 4
               for c in configs.values())


def test_study_writes_the_comparison(monkeypatch, tmp_path, capsys):
    from vsloco.sim import runner
    calls = []

    def fake_run(cfg, out_dir, progress=True):
        calls.append(cfg)
        write_synthetic_log(out_dir / "log.npz", rows=60)
        summary = {"success": cfg.mode == "high", "fell": cfg.mode != "high", "distance_m": 0.5,
                   "peak_touchdown_force_N": 600.0 + len(calls), "solver_failures": 0, "duration_s": 3.0}
        if cfg.mode == "variable":
            summary.update(min_tank_energy_J=4.5, max_epsilon=0.01)
        return summary

    monkeypatch.setattr(runner, "run", fake_run)
    rc = cli.main(["study", "paper", "--out", str(tmp_path), "--duration", "3", "--no-figures",
                   "--set", "planner.t_swing=1.2"])
    assert rc == 0
    assert all(c.duration == 3.0 and c.planner.t_swing == 1.2 for c in calls) and len(calls) == 4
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
