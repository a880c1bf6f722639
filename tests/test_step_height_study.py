"""`vsloco study step-height`: the step terrains, the success rule (a step down counts only with
all four wheels below), the statistics and the page on synthetic results, the CLI's refusals,
a stand-in sweep through the CLI, and one short real `--quick` run that resumes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vsloco.controller.robot_description import WHEEL_RADIUS
from vsloco.sim.config import RunConfig
from vsloco.sim.runlog import LOG_NAME, RunLog
from vsloco.sim.terrain import get_terrain
from vsloco.studies import cli
from vsloco.studies.experiments import step_height_study as sh
from vsloco.studies.config_io import load_config
from vsloco.studies.statistics import wilson_interval


def _terrain(tmp_path, spec):
    path = tmp_path / f"{spec.direction}.toml"
    path.write_text(sh.step_toml(spec))
    return get_terrain(str(path))


def test_step_terrains_have_their_height_direction_and_riser(tmp_path):
    up = _terrain(tmp_path, sh.StepSpec("up", 0.10, 0.04))
    down = _terrain(tmp_path, sh.StepSpec("down", 0.06, 0.0))
    # riser at 0.60 m + shift; heights sampled 1 cm either side of it, and far along each tread
    for x, z in ((0.0, 0.0), (0.63, 0.0), (0.65, 0.10), (2.6, 0.10)):
        assert up.height_at(x, 0.3) == pytest.approx(z), x
    for x, z in ((0.0, 0.06), (-2.9, 0.06), (0.59, 0.06), (0.61, 0.0), (2.5, 0.0)):
        assert down.height_at(x, -0.3) == pytest.approx(z), x
    assert down.height_at(2.7, 0.0) == -np.inf  # no infinite ground: the far tread ends 2 m past the riser
    spec = sh.StepSpec("down", 0.16, 0.12)
    assert (spec.riser_x_m, spec.start_level_m, spec.far_level_m) == pytest.approx((0.72, 0.16, 0.0))


def test_the_plan_spans_heights_shifts_seeds_and_modes(tmp_path):
    base = RunConfig(seed=5)
    plan = sh.study_plan(base)
    assert plan.heights_m == pytest.approx([0.02 * k for k in range(1, 9)])
    assert plan.shifts_m == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])  # one 0.20 m step length
    assert plan.seeds == (5, 6) and plan.modes == ("high", "low", "variable")
    assert (plan.runs_per_cell, plan.n_runs) == (10, 480)
    runs = sh.study_runs(base, tmp_path, plan)
    assert len(runs) == 480 and len({r.label for r in runs}) == 480
    for r in runs:
        cfg, tags = r.config, r.tags
        assert cfg.distance == pytest.approx(tags["riser_x_m"] + sh.GOAL_PAST_RISER_M)
        assert cfg.sim.torque_noise_std == sh.TORQUE_NOISE_STD_NM and cfg.scenario == "walk"
        assert cfg.mode == tags["mode_label"] and cfg.planner.touchdown_adaptation
        assert cfg.terrain == str((tmp_path / r.label / "terrain.toml").resolve())
    cell = [r for r in runs if r.tags["mode_label"] == "low" and r.tags["direction"] == "down"
            and r.tags["height_m"] == 0.1]
    assert sorted((r.tags["shift_m"], r.config.seed) for r in cell) == [(s, k) for s in plan.shifts_m for k in (5, 6)]
    quick = sh.study_plan(base, quick=True)
    assert quick.n_runs == 4 and quick.modes == ("high",)
    assert sh.study_plan(base, ["variable", "high"], quick=True).modes == ("variable", "high")


@pytest.mark.parametrize("direction", sh.DIRECTIONS)
def test_the_highest_step_with_the_nearest_riser_still_lets_the_robot_start(tmp_path, direction):
    from vsloco.sim.resolve import resolve
    run = next(r for r in sh.study_runs(RunConfig(), tmp_path, sh.study_plan(RunConfig(), ["high"]))
               if r.tags["direction"] == direction and r.tags["height_m"] == 0.16 and r.tags["shift_m"] == 0.0)
    Path(run.config.terrain).parent.mkdir(parents=True)
    Path(run.config.terrain).write_text(run.files["terrain.toml"])
    resolve(run.config)  # raises if a wheel has no support or the riser reaches into the robot


def test_leg_length_is_hip_pitch_to_wheel_centre_in_the_nominal_stance():
    # From the description at zero hip yaw: the hip-pitch origin at (0.25, 0.125 + 0.1146, -0.0566 -
    # 0.0625) m from the pelvis (hip-yaw and hip-pitch joint origins), the wheel centre at the stance's
    # (0.45, 0.2224) m, a wheel radius above the ground; the pelvis at stand_height 0.74 m.
    c = RunConfig().controller
    expected = np.linalg.norm([c.stance_foot_x - 0.25, 0.125 + 0.1146 - c.stance_foot_y,
                               c.stand_height - 0.0566 - 0.0625 - WHEEL_RADIUS])
    assert sh.leg_length_m(RunConfig()) == pytest.approx(expected, abs=1e-6)


def test_a_step_down_succeeds_only_with_all_four_wheels_below():
    riser, r = 0.70, WHEEL_RADIUS
    below = [[1.5, 0.22, 0.0], [1.5, -0.22, 0.001], [r + riser + 0.2, 0.22, 0.0], [riser + r + 0.01, -0.22, 0.0]]
    assert sh.feet_on_level(below, riser, 0.0) is True
    on_corner = [*below[:3], [riser + 0.03, -0.22, 0.025]]  # a hind wheel resting on the edge
    assert sh.feet_on_level(on_corner, riser, 0.0) is False
    near_but_high = [*below[:3], [riser + r + 0.01, -0.22, 0.03]]  # past the edge, not down (in the air)
    assert sh.feet_on_level(near_but_high, riser, 0.0) is False
    assert sh.feet_on_level(None, riser, 0.0) is None
    ok = {"success": True, "fell": False}
    assert sh.run_outcome({**ok, "final_feet_xyz": below}, riser, 0.0) == {
        "success": True, "run_success": True, "feet_on_level": True, "failure": None}
    assert sh.run_outcome({**ok, "final_feet_xyz": on_corner}, riser, 0.0)["failure"] == "feet off the level"
    assert sh.run_outcome({"success": False, "fell": True, "final_feet_xyz": below}, riser, 0.0)["failure"] == "fell"
    assert sh.run_outcome({"success": False, "fell": False}, riser, 0.0)["failure"] == "short of goal"
    # a step up: the same wheels at 8 cm stand on an 8 cm tread, not on a 10 cm one
    up = [[x, y, 0.08] for x, y, _ in below]
    assert sh.feet_on_level(up, riser, 0.08) and not sh.feet_on_level(up, riser, 0.10)


SUCCESSES = {("high", "up"): [10, 10, 10, 8, 6, 4, 2, 0], ("high", "down"): [4, 3, 2, 1, 0, 0, 0, 0],
             ("variable", "up"): [10] * 8, ("variable", "down"): [10, 4, 10, 10, 9, 9, 8, 9]}
"""Successes of 10 runs per height (2 .. 16 cm) for the synthetic results."""


def synthetic_rows(plan):
    rows = []
    for (mode, d), counts in SUCCESSES.items():
        for h, k in zip(plan.heights_m, counts):
            for i in range(plan.runs_per_cell):
                rows.append({"mode_label": mode, "direction": d, "height_m": h, "status": "ok",
                             "success": i < k, "failure": None if i < k else ("fell" if i % 2 else "short of goal")})
    rows[0]["status"] = "error"  # high up 2 cm: one run ended in error (a success lost)
    return rows


def test_statistics_and_the_50_percent_crossings_on_synthetic_results(tmp_path):
    plan = sh.Plan(sh.HEIGHTS_M, (0.0, 0.04, 0.08, 0.12, 0.16), (0, 1), ("high", "variable"))
    stats = sh.study_statistics(synthetic_rows(plan), plan)
    c = stats["cells"]["high"]["up"][0.10]
    assert (c["runs"], c["errors"], c["successes"], c["success_rate"]) == (10, 0, 6, 0.6)
    assert c["success_rate_ci"] == pytest.approx(list(wilson_interval(6, 10)))
    assert c["failures"] == {"fell": 2, "short of goal": 2, "feet off the level": 0}
    first = stats["cells"]["high"]["up"][0.02]
    assert (first["runs"], first["errors"], first["successes"], first["success_rate"]) == (10, 1, 9, 1.0)
    below = stats["below_half"]
    # high up: 0.6 at 10 cm, 0.4 at 12 cm: the line crosses 0.5 half way, at 11 cm
    assert below["high"]["up"]["first_below_m"] == 0.12
    assert below["high"]["up"]["crossing_m"] == pytest.approx(0.11)
    assert below["high"]["down"] == {"first_below_m": 0.02, "crossing_m": None}
    assert below["variable"]["up"] == {"first_below_m": None, "crossing_m": None}
    # variable down dips at 4 cm (0.4) and recovers: the first fall below counts, at 2 + 2 * 0.5 / 0.6 cm
    assert below["variable"]["down"]["first_below_m"] == 0.04
    assert below["variable"]["down"]["crossing_m"] == pytest.approx(0.02 + 0.02 * 0.5 / 0.6)
    meta = {"command": "vsloco study step-height --modes high,variable", "leg_length_m": 0.5, "stand_height_m": 0.74,
            "step_length_m": 0.2, "duration_limit_s": 150.0}
    md = sh.step_height_markdown(stats, plan, meta)
    lo, hi = wilson_interval(6, 10)
    assert f"| 10 | 0.200 | 6/10, 0.60 [{lo:.2f}, {hi:.2f}] |" in md
    assert "| 2 | 0.040 | 9/9, 1.00 [" in md and "(1 error)" in md
    assert "| high | up | below 50% from 12 cm (crossing 50% at 11.0 cm) |" in md
    assert "| high | down | below 50% from the lowest height (2 cm) |" in md
    assert "| variable | up | not below 50% up to 16 cm |" in md
    assert "`vsloco study step-height --modes high,variable`" in md and "20 runs per cell" not in md
    assert "10 runs per cell, 320 runs" in md and "Leg length" in md and "0.500 m" in md
    png = sh.step_height_figure(stats, plan, 0.5, tmp_path)
    assert png.stat().st_size > 10_000


def test_the_cli_refuses_what_the_study_does_not_take(tmp_path, capsys):
    out = tmp_path / "never"
    for argv, word in ((["--n", "7"], "--n 7"), (["--n", "0"], "--n"), (["--reference", str(tmp_path)], "--reference"),
                       (["--modes", "medium"], "--modes medium: unknown"),
                       (["--set", "sim.torque_noise_std=0"], "sim.torque_noise_std"),
                       (["--set", "distance=2"], "distance"), (["--jobs", "0"], "--jobs")):
        assert cli.main(["study", "step-height", "--out", str(out), *argv]) == 2, argv
        err = capsys.readouterr().err
        assert word in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    assert cli.main(["study", "paper", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "--quick" in err and "step-height" in err and "population" in err
    assert cli.main(["study", "contact-stiffness", "--modes", "high"]) == 2
    assert "--modes" in capsys.readouterr().err


def fake_run(cfg, out_dir, progress=True):
    """Stand-in walk (in the sweep's worker): every run reaches its goal without falling; up, all
    four wheels end on the tread; down, the hind wheels stay on the platform."""
    terrain = get_terrain(cfg.terrain)
    far = terrain.height_at(cfg.distance, 0.0)
    riser = cfg.distance - sh.GOAL_PAST_RISER_M
    down = terrain.height_at(0.0, 0.0) > far
    hind_x = riser - 0.1 if down else riser + 0.3
    hind_z = terrain.height_at(hind_x, 0.0)
    feet = [[cfg.distance + 0.45, 0.2, far], [cfg.distance + 0.45, -0.2, far], [hind_x, 0.2, hind_z], [hind_x, -0.2, hind_z]]
    log = RunLog({"t": (), "feet_pos": (12,)}, 3)
    for k in range(3):
        log.append(t=0.005 * k, feet_pos=np.ravel(feet))
    log.save(Path(out_dir) / LOG_NAME)
    return {"success": True, "fell": False, "duration_s": cfg.duration, "goal_x": cfg.distance,
            "base_final_xyz": [cfg.distance, 0.0, 0.74]}


def test_a_stand_in_sweep_counts_up_and_down_by_the_feet(tmp_path, monkeypatch, capsys):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    out = tmp_path / "study"
    argv = ["study", "step-height", "--quick", "--modes", "high,variable", "--out", str(out), "--no-progress",
            "--jobs", "2", "--no-figures"]
    assert cli.main(argv) == 0
    data = json.loads((out / "step_height.json").read_text())
    assert data["n_runs"] == 8 and data["modes"] == ["high", "variable"]
    for cell in data["cells"]:
        assert cell["runs"] == 1 and cell["successes"] == (cell["direction"] == "up")
        assert cell["failures"]["feet off the level"] == (cell["direction"] == "down")
    assert all(len(r["final_feet_xyz"]) == 4 for r in data["runs"])
    assert data["below_half"]["high"]["down"] == {"first_below_m": 0.04, "crossing_m": None}
    cfg = load_config(out / "high-down-h12-s0-r0" / "config.toml")
    assert cfg.duration == sh.QUICK_DURATION_S and cfg.sim.torque_noise_std == sh.TORQUE_NOISE_STD_NM
    md = (out / "step_height.md").read_text()
    assert "`vsloco study step-height --quick --modes high,variable" in md


def test_quick_study_runs_for_real_and_resumes(tmp_path, capsys):
    out = tmp_path / "quick"
    argv = ["study", "step-height", "--quick", "--duration", "1.5", "--out", str(out), "--no-progress", "--jobs", "2"]
    assert cli.main(argv) == 0
    data = json.loads((out / "step_height.json").read_text())
    assert data["n_runs"] == 4 and [r["status"] for r in data["runs"]] == ["ok"] * 4
    assert {(r["direction"], r["height_m"]) for r in data["runs"]} == {
        (d, h) for d in ("up", "down") for h in sh.QUICK_HEIGHTS_M}
    for r in data["runs"]:  # 1.5 s is far from the goal; a crawl swings one leg at a time
        assert r["success"] is False and r["failure"] in ("short of goal", "fell")
        z = np.array(r["final_feet_xyz"])[:, 2]
        on_a_tread = (np.abs(z) < 0.005) | (np.abs(z - r["height_m"]) < 0.005)
        assert on_a_tread.sum() >= 3, z
    assert (out / "step_height.png").stat().st_size > 10_000 and (out / "step_height.md").exists()
    capsys.readouterr()
    assert cli.main(argv) == 0
    assert "4 of 4 runs already complete" in capsys.readouterr().out


def test_n_sets_the_runs_per_cell():
    base = RunConfig()
    assert sh.study_plan(base).runs_per_cell == sh.N_SHIFTS * sh.N_SEEDS  # the default: 5 x 2
    two = sh.study_plan(base, n=2)
    assert two.shifts_m == (0.0, base.planner.step_length / 2) and two.seeds == (base.seed,)
    assert two.n_runs == len(sh.DEFAULT_MODES) * 2 * len(sh.HEIGHTS_M) * 2
    fifteen = sh.study_plan(base, n=15)
    assert len(fifteen.shifts_m) == sh.N_SHIFTS and len(fifteen.seeds) == 3
    assert sh.command_line(two, base, quick=False) == "vsloco study step-height --n 2"
    for bad in (0, 7, sh.MAX_N + 5):
        with pytest.raises(sh.StepHeightError, match=f"--n {bad}"):
            sh.study_plan(base, n=bad)
