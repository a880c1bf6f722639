"""Timed pushes on the pelvis (`sim.pushes`): read from TOML, saved in the resolved config, and
applied by the World on the physics steps they cover."""
from __future__ import annotations

import numpy as np
import pytest

from vsloco.sim.config import Push, RunConfig
from vsloco.studies.config_io import load_config, load_run_config, save_config

PUSH_TOML = """
scenario = "stand"
terrain = "flat"
duration = 1.0

[[sim.pushes]]
t_s = 0.3
duration_s = 0.3
force_N = [0.0, 300.0, 0.0]

[[sim.pushes]]
t_s = 0.5
duration_s = 0.05
force_N = [50, 0, 0]
"""


def test_pushes_are_read_from_arrays_of_tables_and_saved(tmp_path):
    path = tmp_path / "in.toml"
    path.write_text(PUSH_TOML)
    cfg = load_run_config(path)
    assert cfg.sim.pushes == (Push(0.3, 0.3, (0.0, 300.0, 0.0)), Push(0.5, 0.05, (50.0, 0.0, 0.0)))
    save_config(cfg, tmp_path / "config.toml")
    assert load_run_config(tmp_path / "config.toml") == cfg
    assert load_config(None).sim.pushes == () == RunConfig().sim.pushes


def test_push_windows_and_their_sum():
    pytest.importorskip("dartpy")
    from vsloco.sim.terrain import get_terrain
    from vsloco.sim.world import World
    world = World(get_terrain("flat"), pushes=(Push(0.3, 0.3, (0.0, 300.0, 0.0)), Push(0.5, 0.05, (50.0, 0.0, 0.0))))
    np.testing.assert_array_equal(world.push_force(0.2999), 0.0)
    np.testing.assert_array_equal(world.push_force(0.3), [0.0, 300.0, 0.0])
    np.testing.assert_array_equal(world.push_force(0.52), [50.0, 300.0, 0.0])
    np.testing.assert_array_equal(world.push_force(0.6), 0.0)  # the window is half open


def test_a_push_moves_the_standing_robot_only_while_and_after_it_acts(tmp_path):
    pytest.importorskip("dartpy")
    from vsloco.sim import runner
    from vsloco.sim.runlog import LOG_NAME, load_log
    path = tmp_path / "in.toml"
    path.write_text(PUSH_TOML)
    pushed = load_run_config(path)
    calm = load_run_config(None, {"scenario": "stand", "terrain": "flat", "duration": 1.0})
    base = {}
    for name, cfg in (("calm", calm), ("pushed", pushed)):
        summary = runner.run(cfg, tmp_path / name, progress=False)
        assert not summary["fell"]
        log = load_log(tmp_path / name / LOG_NAME)
        base[name] = (np.asarray(log["t"]), np.asarray(log["base_pos"]))
    t, calm_pos = base["calm"]
    dy = base["pushed"][1][:, 1] - calm_pos[:, 1]
    assert np.all(dy[t <= 0.3] == 0.0)          # same run, bit for bit, before the push
    assert dy.max() > 0.02                       # 300 N to the left moves the base left (+y)
    assert np.argmax(dy) > np.searchsorted(t, 0.3)
