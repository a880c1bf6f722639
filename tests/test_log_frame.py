"""Logs for analysis tools: a run's log and a sweep's results table as pandas DataFrames, one
named column per scalar (`vsloco.sim.runlog.to_frame`, `vsloco.studies.sweep.results_frame`)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from vsloco.controller.robot_description import JOINTS_PER_LEG, LEG_NAMES, joint_names
from vsloco.sim.runlog import LOG_NAME, RunLog, column_names, load_log, to_frame

pd = pytest.importorskip("pandas")  # in the `test` extra: CI runs these


@pytest.fixture(scope="module")
def walk_dir(tmp_path_factory):
    """A short variable-mode walk (its log carries the walk's and Eq. 18's channels)."""
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig
    out = tmp_path_factory.mktemp("walk")
    runner.run(RunConfig(scenario="walk", terrain="flat", duration=0.5, mode="variable"), out, progress=False)
    return out


def _urdf_index(leg: str, joint: str) -> int:
    """The actuated index of a joint by its URDF name (hip_pitch_1 ...): independent of the labels."""
    return joint_names().index(f"{joint}_{LEG_NAMES.index(leg) + 1}")


def test_a_runs_log_loads_with_named_columns(walk_dir):
    data = load_log(walk_dir / LOG_NAME)
    frame = to_frame(walk_dir)
    rows = len(data["t"])
    assert frame.shape[0] == rows > 50
    channels = [name for name in data if name not in ("schema", "meta")]
    assert frame.shape[1] == sum(int(np.prod(data[name].shape[1:])) for name in channels)
    assert frame.columns.is_unique and frame.columns[0] == "t"
    # named columns against the channel's own index (legs LF RF LB RB, xyz per leg)
    expected = {
        "q.lf_hip_pitch": data["q"][:, _urdf_index("LF", "hip_pitch")],
        "tau.rb_ankle_yaw": data["tau"][:, _urdf_index("RB", "ankle_yaw")],
        "f_true.rb.z": data["f_true"][:, 3 * 3 + 2],
        "feet_pos.lf.x": data["feet_pos"][:, 0],
        "com_des.z": data["com_des"][:, 2],
        "base_rpy.roll": data["base_rpy"][:, 0],
        "base_quat.w": data["base_quat"][:, 3],
        "kp_pitch.rf_knee_pitch": data["kp_pitch"][:, 3 + 1],
        "e_tank.lb": data["e_tank"][:, 2],
        "fz_true_peak.rf": data["fz_true_peak"][:, 1],
        "phase": data["phase"],
    }
    for column, values in expected.items():
        np.testing.assert_array_equal(frame[column].to_numpy(), values, err_msg=column)
    # every channel comes back whole, in its row-major order
    for name in channels:
        cols = column_names(name, data["schema"][name])
        np.testing.assert_array_equal(frame[cols].to_numpy(), data[name].reshape(rows, -1), err_msg=name)
    assert [c for c in frame.columns if c.split(".")[-1].isdigit()] == []  # every channel of a run has labels
    assert frame.attrs["units"]["f_true.rb.z"] == "N" and frame.attrs["units"]["q.lf_hip_pitch"] == "rad"
    assert frame.attrs["meta"]["rows"] == rows


def test_joint_columns_follow_the_robot_description():
    names = column_names("q", RunLog({"t": (), "q": (20,)}, 1).schema["q"])
    assert names[:5] == [f"q.lf_{j}" for j in JOINTS_PER_LEG]
    assert len(names) == 20 and names[-1] == "q.rb_ankle_yaw"


def test_unnamed_components_are_numbered_and_a_runlog_loads_as_it_is():
    log = RunLog({"t": (), "x": (2,), "grid": (2, 3), "named": (2,)}, capacity=4,
                 info={"x": ("m", "no labels"), "named": ("W", "with labels", ("left", "right"))})
    log.append(t=0.0, x=(1, 2), grid=np.arange(6).reshape(2, 3), named=(7, 8))
    log.append(t=0.1)
    frame = to_frame(log)
    assert list(frame.columns) == ["t", "x.0", "x.1", "grid.0.0", "grid.0.1", "grid.0.2", "grid.1.0", "grid.1.1",
                                   "grid.1.2", "named.left", "named.right"]
    assert frame.loc[0, "grid.1.0"] == 3.0 and np.isnan(frame.loc[1, "named.right"])
    assert frame.attrs["units"]["named.left"] == "W"


def test_labels_that_do_not_fit_the_shape_are_refused():
    with pytest.raises(ValueError, match="'x'"):
        RunLog({"t": (), "x": (3,)}, 1, info={"x": ("m", "", ("a", "b"))})
    with pytest.raises(ValueError, match="distinct"):
        RunLog({"t": (), "x": (2,)}, 1, info={"x": ("m", "", ("a", "a"))})


def test_a_sweeps_results_table_loads_typed(tmp_path):
    from vsloco.studies.sweep import RESULTS_NAME, results_frame, write_table
    rows = [{"label": "a", "status": "ok", "success": True, "peak_N": 812.5, "forces_N": [1.0, 2.5]},
            {"label": "b", "status": "error", "success": None, "peak_N": None, "forces_N": [],
             "reason": "ValueError: x"}]
    write_table(rows, tmp_path / RESULTS_NAME)
    frame = results_frame(tmp_path)
    assert list(frame["label"]) == ["a", "b"] and frame.shape == (2, 6)
    assert frame.loc[0, "peak_N"] == 812.5 and np.isnan(frame.loc[1, "peak_N"])
    assert frame.loc[0, "forces_N"] == [1.0, 2.5] and frame.loc[1, "forces_N"] == []
    assert frame.loc[0, "success"] is True or frame.loc[0, "success"] == True  # noqa: E712 (numpy bool)
    assert results_frame(tmp_path / RESULTS_NAME).equals(frame)


def test_controller_and_sim_need_no_pandas():
    code = textwrap.dedent("""
        import importlib, pkgutil, sys

        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "pandas":  # as if not installed
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None

        sys.meta_path.insert(0, Block())
        for package in ("vsloco.controller", "vsloco.sim"):
            pkg = importlib.import_module(package)
            for m in pkgutil.iter_modules(pkg.__path__):
                importlib.import_module(f"{package}.{m.name}")
        from vsloco.sim.runlog import RunLog, to_frame
        try:
            to_frame(RunLog({"t": ()}, 1))
        except ModuleNotFoundError as exc:
            print(exc)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'pip install "vsloco[analysis]"' in proc.stdout
