"""What a run guarantees whatever happens: the torque gate, signals, the solver cache, large
terrains, and a saved config.toml that says exactly what ran."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.contact import ContactParams
from vsloco.sim.runlog import CONFIG_NAME, SUMMARY_NAME, load_log

runner = pytest.importorskip("vsloco.sim.runner")
world_mod = pytest.importorskip("vsloco.sim.world")


def _checked_steps(monkeypatch) -> list[bool]:
    """World.step records whether every torque it was handed was finite."""
    seen: list[bool] = []
    original = world_mod.World.step

    def step(self, tau):
        seen.append(bool(np.all(np.isfinite(tau))))
        original(self, tau)
    monkeypatch.setattr(world_mod.World, "step", step)
    return seen


def test_a_non_finite_torque_never_reaches_the_simulator(tmp_path, monkeypatch):
    class Broken(runner.StandController):
        def tick(self, t, q, v, contact):
            cmd = super().tick(t, q, v, contact)
            if t >= 0.1:
                cmd.tau_ff = np.full(20, np.nan)
            return cmd

    monkeypatch.setattr(runner, "StandController", Broken)
    seen = _checked_steps(monkeypatch)
    summary = runner.run(RunConfig(scenario="stand", duration=0.5), tmp_path, progress=False)
    assert all(seen) and len(seen) == 200  # 0.1 s of 0.5 ms steps, then the gate
    assert summary["stop_reason"].startswith("non-finite torque at t = 0.1000 s")
    assert summary["stopped_early"] is True and summary["fell"] is False
    log = load_log(tmp_path / "log.npz")
    assert log["meta"]["stop_reason"] == summary["stop_reason"] and len(log["t"]) == 21


def _kill_self_at(monkeypatch, signums_at: dict[int, int]):
    """World.step sends itself signal signums_at[n] before its n-th call."""
    calls = {"n": 0}
    original = world_mod.World.step

    def step(self, tau):
        calls["n"] += 1
        if calls["n"] in signums_at:
            os.kill(os.getpid(), signums_at[calls["n"]])
        original(self, tau)
    monkeypatch.setattr(world_mod.World, "step", step)


def test_sigterm_leaves_a_partial_log(tmp_path, monkeypatch):
    _kill_self_at(monkeypatch, {300: signal.SIGTERM})
    with pytest.raises(runner.Interrupted) as info:
        runner.run(RunConfig(scenario="stand", duration=1.0), tmp_path, progress=False)
    assert info.value.signum == signal.SIGTERM
    log = load_log(tmp_path / "log.npz")
    assert log["meta"]["complete"] is False and 10 <= len(log["t"]) <= 40
    assert json.loads((tmp_path / SUMMARY_NAME).read_text())["stop_reason"] == "interrupted (SIGTERM)"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


def test_a_second_ctrl_c_during_the_save_still_leaves_the_log(tmp_path, monkeypatch):
    _kill_self_at(monkeypatch, {300: signal.SIGINT})
    original = runner.RunLog.save

    def save(self, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # the second Ctrl-C, while the log is being written
        return original(self, *args, **kwargs)
    monkeypatch.setattr(runner.RunLog, "save", save)
    with pytest.raises(KeyboardInterrupt):
        runner.run(RunConfig(scenario="stand", duration=1.0), tmp_path, progress=False)
    log = load_log(tmp_path / "log.npz")
    assert log["meta"]["complete"] is False and len(log["t"]) > 0
    assert (tmp_path / SUMMARY_NAME).is_file()


def test_the_command_exits_143_on_sigterm_with_its_log(tmp_path):
    code = textwrap.dedent(f"""
        import os, signal, sys
        from vsloco.sim import world
        original, calls = world.World.step, [0]
        def step(self, tau):
            calls[0] += 1
            if calls[0] == 300:
                os.kill(os.getpid(), signal.SIGTERM)
            original(self, tau)
        world.World.step = step
        from vsloco.studies import cli
        sys.exit(cli.main(["sim", "--scenario", "stand", "--duration", "2", "--no-progress",
                           "--out", {str(tmp_path / "run")!r}]))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 143, proc.stderr
    assert "Traceback" not in proc.stderr
    assert load_log(tmp_path / "run" / "log.npz")["meta"]["complete"] is False
    assert (tmp_path / "run" / CONFIG_NAME).is_file()


# -- the solver cache --------------------------------------------------------------------------

def test_a_damaged_cached_library_is_rebuilt(tmp_path):
    from vsloco.formulations import codegen, force_qp, ik_cascade
    other = codegen.build_library(ik_cascade, cache_dir=tmp_path, log=lambda m: None).read_bytes()
    cases = (("truncated", lambda good: good[: len(good) // 2]), ("empty", lambda good: b""),
             ("not a 64-bit ELF", lambda good: b"not a library"), ("not the library built here", lambda good: other))
    for k, (words, damage) in enumerate(cases):
        # a library of its own per case: the dynamic loader reuses a path it has loaded once
        params = force_qp.Params(mu=0.6 + 0.01 * k)
        so = codegen.build_library(force_qp, params, cache_dir=tmp_path, log=lambda m: None)
        assert codegen.library_problem(so) is None
        so.write_bytes(damage(so.read_bytes()))
        said: list[str] = []
        fun, kind = codegen.get_solver(force_qp, params, cache_dir=tmp_path, log=said.append)
        assert kind == "generated" and codegen.library_problem(so) is None
        assert sum("rebuilding" in line for line in said) == 1 and words in said[0], said
        out = fun(p_foot_com=np.zeros(12), mass=100.0, com_acc_des=np.zeros(3),
                  jc_act=np.zeros((12, 20)), contact_mask=np.ones(4))
        assert np.all(np.isfinite(np.array(out["f_contact"])))


def test_a_damaged_library_without_building_or_an_unusable_cache_falls_back(tmp_path):
    from vsloco.formulations import codegen, force_qp
    params = force_qp.Params(mu=0.45)  # a key of its own: no other test loads this library
    so = codegen.library_path(force_qp, params, cache_dir=tmp_path)
    so.write_bytes(b"\x7fELF" + bytes(100))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, kind = codegen.get_solver(force_qp, params, cache_dir=tmp_path, build=False, log=lambda m: None)
        assert kind == "interpreted"
        (tmp_path / "file").write_text("")
        _, kind = codegen.get_solver(force_qp, force_qp.Params(mu=0.46), cache_dir=tmp_path / "file" / "cache",
                                     log=lambda m: None)
        assert kind == "interpreted"
    messages = [str(w.message) for w in caught if issubclass(w.category, codegen.CodegenFallbackWarning)]
    assert any("not a 64-bit ELF" in m for m in messages) and any("Not a directory" in m for m in messages)
    assert all("\n" not in m for m in messages)


# -- large terrains --------------------------------------------------------------------------

RIGID = ContactParams(model="rigid")


def test_under_compliant_contact_no_terrain_box_collides_in_dart():
    from vsloco.sim.terrain import steps
    world = world_mod.World(steps())
    world.update_terrain(0.0, 0.0)
    assert not world.box_active.any() and world.ground.getBodyNode(0).getNumShapeNodes() == 0

def test_terrain_boxes_are_shape_nodes_of_one_static_body():
    from vsloco.sim.terrain import steps
    terrain = steps()
    world = world_mod.World(terrain, contact=RIGID)  # only DART's rigid contacts collide with boxes
    body = world.ground.getBodyNode(0)
    assert world.ground.getNumBodyNodes() == 1 and body.getNumShapeNodes() == len(terrain.boxes)
    assert world.box_active.all()
    for k, box in enumerate(terrain.boxes):
        node = body.getShapeNode(k)
        np.testing.assert_allclose(node.getRelativeTransform().translation(), box.position)
        np.testing.assert_allclose(node.getShape().getSize(), box.size)


def test_only_boxes_near_the_base_collide():
    from vsloco.sim.terrain import Terrain
    from vsloco.studies.bench import terrain_boxes
    terrain = Terrain("tiles", terrain_boxes(2500))  # 5 m x 5 m of tiles from x = 0.6 m
    world = world_mod.World(terrain, contact=RIGID)
    r_in, r_out = world.TERRAIN_RADIUS

    def distances(x):
        return np.array([math.hypot(max(abs(b.position[0] - x) - b.size[0] / 2, 0.0),
                                    max(abs(b.position[1]) - b.size[1] / 2, 0.0)) for b in terrain.boxes])
    for x in (0.0, 2.0, 4.5, 1.0):
        world.update_terrain(x, 0.0)
        d = distances(x)
        assert world.box_active[d <= r_in].all() and not world.box_active[d > r_out].any()
    world.step(np.zeros(20))
    group = world.world.getConstraintSolver().getCollisionGroup()
    assert group.getNumShapeFrames() == world.box_active.sum() + 4  # the four wheels
    big = Terrain("tiles", terrain_boxes(2000))
    assert big.height_at(0.65, 0.0) == pytest.approx(0.02) and big.height_at(0.7, 0.0) == 0.0


def test_far_boxes_change_nothing(tmp_path):
    # the steps terrain, alone and with 400 tiles 10 m away: the same log
    from vsloco.sim.terrain import STEP1_HEIGHT, steps
    boxes = "".join(f"[[box]]\nposition = {list(b.position)}\nsize = {list(b.size)}\n" for b in steps().boxes[1:])
    tiles = "".join(f"[[box]]\nposition = [{10.0 + 0.1 * (k % 20)}, {0.1 * (k // 20)}, 0.01]\n"
                    f"size = [0.09, 0.09, 0.02]\n" for k in range(400))
    logs = []
    for name, text in (("alone", boxes), ("with_tiles", boxes + tiles)):
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        runner.run(RunConfig(scenario="stand", duration=0.3, terrain=str(path)), tmp_path / name, progress=False)
        logs.append(load_log(tmp_path / name / "log.npz"))
    assert STEP1_HEIGHT > 0 and len(logs[0]["t"]) == 60
    for channel in ("q", "tau", "f_true", "base_pos"):
        np.testing.assert_array_equal(logs[0][channel], logs[1][channel])


# -- the saved config is the one that ran --------------------------------------------------------

@pytest.mark.parametrize("mode", ["variable", "high", "low"])
def test_every_value_the_walk_uses_is_the_saved_one(tmp_path, monkeypatch, mode):
    from vsloco.studies import cli
    from vsloco.studies.config_io import load_config
    made = {}
    original_make, original_world = runner.make_controller, runner.World

    def make_controller(cfg, *args):
        made["controller"] = original_make(cfg, *args)
        return made["controller"]

    def world(terrain, **kwargs):
        made["world"] = kwargs
        return original_world(terrain, **kwargs)
    monkeypatch.setattr(runner, "make_controller", make_controller)
    monkeypatch.setattr(runner, "World", world)
    out = tmp_path / mode
    assert cli.main(["sim", "--scenario", "walk", "--mode", mode, "--terrain", "flat", "--duration", "0.2",
                     "--no-progress", "--no-figures", "--out", str(out)]) == 0
    saved = load_config(out / CONFIG_NAME)
    c = made["controller"]
    used = {name: solver.params for name, solver in c.solvers.items()}
    assert used["jerk_mpc"] == saved.mpc and used["ik_cascade"] == saved.ik and used["force_qp"] == saved.force_qp
    if mode == "variable":
        assert used["stiffness_qp"] == saved.stiffness_qp == c.feedforward.stiffness.p
    else:
        assert "stiffness_qp" not in used
    assert (c.com.dt, c.com.n, c.com.k) == (saved.mpc.dt, saved.mpc.horizon, saved.mpc.n_halfplanes)
    assert c.params == saved.controller and c.planner.p == saved.planner and c.ik.dt == saved.controller.control_dt
    gains = saved.controller.gains
    kp_pitch = gains.kp_low if mode == "low" else gains.kp_high
    kp = c.feedforward.base_kp if mode == "variable" else c.feedforward.kp
    np.testing.assert_array_equal(kp[c.model.pitch], np.tile(kp_pitch, 4))
    np.testing.assert_array_equal(c.kd[c.model.pitch], np.tile(gains.kd_pitch, 4))
    assert made["world"] == {"physics_dt": saved.sim.physics_dt, "friction": saved.sim.friction,
                             "robot": saved.sim.robot, "contact": saved.sim.contact, "pushes": saved.sim.pushes,
                             "spec": saved.robot}
    assert load_log(out / "log.npz")["meta"]["config"] == json.loads(json.dumps(dataclasses.asdict(saved)))


def test_a_signal_during_set_up_leaves_an_empty_partial_log(tmp_path, monkeypatch):
    original = runner.make_controller

    def make_controller(*args):
        os.kill(os.getpid(), signal.SIGTERM)  # while the solvers would be loading or compiling
        return original(*args)
    monkeypatch.setattr(runner, "make_controller", make_controller)
    with pytest.raises(runner.Interrupted):
        runner.run(RunConfig(scenario="stand", duration=1.0), tmp_path, progress=False)
    log = load_log(tmp_path / "log.npz")
    assert log["meta"]["complete"] is False and len(log["t"]) == 0
    assert log["meta"]["stop_reason"] == "interrupted during set-up (SIGTERM)"
