"""`vsloco study population` with a stand-in runner (in the sweep's worker processes): the
terrain family, the statistics, the paired comparison, the files, and a rerun that runs nothing."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from test_late_swing_study import landing_log
from vsloco.sim.runlog import LOG_NAME
from vsloco.studies import cli
from vsloco.studies.experiments import population_study as pop
from vsloco.studies.config_io import load_config
from vsloco.studies.statistics import wilson_interval


def test_terrain_family_spans_the_ranges_and_is_reproducible():
    terrains = pop.sample_terrains(40, family_seed=7)
    assert terrains[:5] == pop.sample_terrains(5, family_seed=7)  # terrain k does not depend on n
    assert terrains != pop.sample_terrains(40, family_seed=8)
    for t in terrains:
        assert pop.SHIFT_RANGE_M[0] <= t.shift1_m <= pop.SHIFT_RANGE_M[1]
        assert pop.SHIFT_RANGE_M[0] <= t.shift2_m <= pop.SHIFT_RANGE_M[1]
        assert all(pop.HEIGHT_RANGE_M[0] <= abs(r) <= pop.HEIGHT_RANGE_M[1] for r in (t.rise1_m, t.rise2_m))
        assert pop.FRICTION_RANGE[0] <= t.friction <= pop.FRICTION_RANGE[1]
        assert pop.TORQUE_NOISE_RANGE_NM[0] <= t.torque_noise_std <= pop.TORQUE_NOISE_RANGE_NM[1]
    rises = np.array([[t.rise1_m, t.rise2_m] for t in terrains])
    assert (rises < 0).any() and (rises > 0).any()  # steps down as well as up
    shifts = np.array([t.shift1_m for t in terrains])
    assert shifts.max() - shifts.min() > 0.15  # most of a gait cycle


def test_terrain_file_has_the_sampled_risers_and_levels(tmp_path):
    from vsloco.sim.terrain import get_terrain
    t = pop.TerrainSample(0, shift1_m=0.05, shift2_m=-0.03, rise1_m=-0.07, rise2_m=0.04, friction=0.6,
                          torque_noise_std=1.0, seed=1)
    path = tmp_path / "t.toml"
    path.write_text(pop.terrain_toml(t))
    terrain = get_terrain(str(path))
    r1, r2 = t.riser_x
    assert (r1, r2) == pytest.approx((0.65, 1.37))
    for x, z in ((-0.5, 0.0), (0.0, 0.0), (r1 - 0.01, 0.0), (r1 + 0.01, -0.07), (r2 - 0.01, -0.07),
                 (r2 + 0.01, -0.03), (r2 + 1.5, -0.03)):
        assert terrain.height_at(x, 0.3) == pytest.approx(z), x


def test_paired_differences_use_the_same_terrains():
    def row(k, ok, rms, force):
        return {"terrain.index": k, "status": "ok", "success": ok, "joint_tracking_rms_rad": rms,
                "landing_forces_N": [force, force]}
    by_mode = {"high": [row(0, True, 0.01, 400.0), row(1, True, 0.01, 400.0), row(2, False, 0.05, 900.0)],
               "variable": [row(0, True, 0.02, 350.0), row(1, False, 0.03, 300.0), row(2, True, 0.02, 500.0)],
               "low": [{"terrain.index": 0, "status": "error"}]}
    d = pop.paired_differences(by_mode)
    assert d["variable"]["pairs"] == 3 and d["variable"]["pairs_both_succeeded"] == 1
    assert d["variable"]["success_rate_difference"]["value"] == pytest.approx(0.0)
    assert d["variable"]["landing_force_median_difference_N"]["value"] == pytest.approx(-50.0)
    assert d["variable"]["tracking_rms_difference_rad"]["value"] == pytest.approx(0.01)
    assert d["low"]["pairs"] == 0 and d["low"]["success_rate_difference"]["value"] is None


def fake_run(cfg, out_dir, progress=True):
    """Stand-in walk: high always climbs, low never, variable when the first step goes up;
    landings harder in high. Counts its calls in calls.txt beside the study folder."""
    with open(Path(out_dir).parent.parent / "calls.txt", "a") as f:
        f.write(Path(out_dir).name + "\n")
    terrain = (Path(out_dir) / "terrain.toml").read_text()
    up = "rises +" in terrain
    ok = cfg.mode == "high" or (cfg.mode == "variable" and up and cfg.planner.touchdown_adaptation)
    force = {"high": 500.0, "variable": 400.0, "low": 300.0}[cfg.mode] + 100.0 * cfg.sim.friction
    landing_log(0.2, force).save(Path(out_dir) / LOG_NAME)
    return {"success": ok, "fell": not ok, "duration_s": cfg.duration, "peak_landing_force_N": force,
            "joint_tracking_rms_rad": {"high": 0.006, "variable": 0.011, "low": 0.013}[cfg.mode],
            "solver_failures": 0, "mpc_zmp_violation_max_m": 0.01 * cfg.sim.friction,
            "mpc_zmp_violation_horizon_max_m": 0.02, "mpc_slack_active_fraction": 0.1 if up else 0.0,
            "stance_force_chatter": 0.002}


def test_population_study_writes_its_table_statistics_and_figures(tmp_path, monkeypatch):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    out = tmp_path / "study"
    argv = ["study", "population", "--n", "4", "--out", str(out), "--no-progress", "--seed", "3",
            "--duration", "5", "--jobs", "2"]
    assert cli.main(argv) == 0
    calls = (tmp_path / "calls.txt").read_text().split()
    counts = pop.mode_counts(4)
    assert counts == {"variable": 4, "high": 4, "low": 4, "variable_no_adaptation": 2}
    assert len(calls) == sum(counts.values())
    # paired: terrain k is the same file, friction, noise and seed in every mode
    for k in range(4):
        cfgs = [load_config(out / pop.run_label(m, k) / "config.toml") for m in ("variable", "high", "low")]
        texts = {(out / pop.run_label(m, k) / "terrain.toml").read_text() for m in ("variable", "high", "low")}
        assert len(texts) == 1
        assert len({(c.sim.friction, c.sim.torque_noise_std, c.seed, c.distance) for c in cfgs}) == 1
        assert [c.mode for c in cfgs] == ["variable", "high", "low"] and all(c.duration == 5.0 for c in cfgs)
    assert not load_config(out / pop.run_label("variable_no_adaptation", 0) / "config.toml").planner.touchdown_adaptation
    data = json.loads((out / "population.json").read_text())
    stats = data["stats"]
    assert stats["high"]["successes"] == 4 and stats["low"]["successes"] == 0
    ups = sum(t["terrain.rise1_m"] > 0 for t in data["terrains"])
    assert stats["variable"]["successes"] == ups
    assert stats["high"]["success_rate_ci"] == pytest.approx(list(wilson_interval(4, 4)))
    assert stats["high"]["landings"] == 4  # one landing per stand-in log (the step-up contact left out)
    frictions = [t["terrain.friction"] for t in data["terrains"]]
    assert stats["high"]["landing_force_median_N"]["value"] == pytest.approx(500.0 + 100.0 * np.median(frictions))
    assert stats["low"]["landing_force_median_N"]["value"] is None  # no successful run
    assert stats["high"]["tracking_rms_median_rad"]["value"] == pytest.approx(0.006)
    paired = data["paired_vs_high"]
    assert paired["low"]["success_rate_difference"]["value"] == pytest.approx(-1.0)
    md = (out / "population.md").read_text()
    assert "| high | 4 | 0 | 4 | 1.00 [" in md and "Paired differences against high" in md
    # the jerk MPC's largest accepted ZMP violation over the mode's runs, and its softened plans
    assert stats["high"]["mpc_zmp_violation_max_m"] == pytest.approx(0.01 * max(frictions))
    assert stats["high"]["runs_with_mpc_slack"] == ups and stats["high"]["solver_failures"] == 0
    assert f"| high | 0 | {0.01 * max(frictions):.3f} | 0.020 | {ups} | 0.0020 |" in md
    for name in ("population_success.png", "population_landing_forces.png", "population_tracking.png"):
        assert (out / name).stat().st_size > 1000
    table = (out / "results.csv").read_text().splitlines()
    assert len(table) == 1 + len(calls)
    for column in ("config.mode", "config.sim.friction", "terrain.rise1_m", "terrain.shift2_m", "landing_forces_N"):
        assert column in table[0].split(",")
    # a second run of the same study runs nothing and gives the same statistics
    (tmp_path / "calls.txt").unlink()
    assert cli.main(argv) == 0
    assert not (tmp_path / "calls.txt").exists()
    assert json.loads((out / "population.json").read_text())["stats"] == stats


def test_quick_population_is_small_and_short(tmp_path, monkeypatch):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    out = tmp_path / "q"
    assert cli.main(["study", "population", "--quick", "--out", str(out), "--no-progress", "--no-figures"]) == 0
    labels = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert labels == sorted(pop.run_label(m, k) for m, n in pop.mode_counts(pop.QUICK_N).items() for k in range(n))
    assert all(load_config(out / label / "config.toml").duration == pop.QUICK_DURATION_S for label in labels)


def test_population_refuses_the_keys_it_sets(capsys):
    assert cli.main(["study", "population", "--set", "sim.friction=0.3"]) == 2
    assert "sim.friction" in capsys.readouterr().err


def test_a_variant_of_one_mode_runs_alone_and_borrows_the_others_from_a_reference(tmp_path, monkeypatch, capsys):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    ref = tmp_path / "ref"
    common = ["--n", "3", "--no-progress", "--no-figures", "--seed", "3", "--duration", "5", "--jobs", "2"]
    assert cli.main(["study", "population", "--out", str(ref), *common]) == 0
    ref_stats = json.loads((ref / "population.json").read_text())["stats"]
    (tmp_path / "calls.txt").unlink()
    out = tmp_path / "variant"
    assert cli.main(["study", "population", "--out", str(out), "--modes", "variable", "--reference", str(ref),
                     "--set", "controller.cartesian_stiffness.target=relative", *common]) == 0
    calls = (tmp_path / "calls.txt").read_text().split()
    assert len(calls) == 3                                          # the variable runs only
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == [pop.run_label("variable", k) for k in range(3)]
    assert load_config(out / pop.run_label("variable", 0) / "config.toml").controller.cartesian_stiffness.target \
        == "relative"
    data = json.loads((out / "population.json").read_text())
    assert data["modes_run"] == ["variable"] and data["reference"] == str(ref)
    assert data["stats"]["high"] == ref_stats["high"] and data["stats"]["low"] == ref_stats["low"]
    assert "high" not in data["paired_vs_high"] and data["paired_vs_high"]["variable"]["pairs"] == 3
    assert "relative (1 / 0.333" in (out / "population.md").read_text()
    # without a reference the other modes are left out
    alone = tmp_path / "alone"
    assert cli.main(["study", "population", "--out", str(alone), "--modes", "variable", *common]) == 0
    assert list(json.loads((alone / "population.json").read_text())["stats"]) == ["variable"]
    # a reference of another family, and an unknown mode, are one-line errors
    capsys.readouterr()
    assert cli.main(["study", "population", "--out", str(tmp_path / "x"), "--modes", "variable",
                     "--reference", str(ref), *[a if a != "3" else "4" for a in common]]) == 2
    assert "--reference" in capsys.readouterr().err
    assert cli.main(["study", "population", "--modes", "medium"]) == 2
    err = capsys.readouterr().err
    assert "--modes medium: unknown" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["study", "paper", "--modes", "variable"]) == 2
