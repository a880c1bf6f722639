"""Run log: save/load round trip, partial logs, schema, summary.json, fall check, progress."""
from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from vsloco.sim.runlog import (BASIC_CHANNELS, SUMMARY_KEYS, Progress, RunLog, fall_check,
                               load_log, standard_channels, write_summary)


def write_synthetic_log(path, rows=600, dt=0.005, extra=("e_tank",), seed=0, save=True):
    """A log shaped like a walking run: one leg in swing at a time, random signals.
    Shared with test_figures and test_cli."""
    rng = np.random.default_rng(seed)
    log = RunLog(standard_channels(*BASIC_CHANNELS, *extra), capacity=rows // 3,
                 meta={"seed": seed, "config": {"scenario": "stand"}})
    for i in range(rows):
        contact = np.ones(4)
        if i % 100 > 50:
            contact[(i // 100) % 4] = 0.0
        q = rng.normal(size=20)
        f = np.tile([0.0, 0.0, 280.0], 4) * np.repeat(contact, 3)
        row = dict(t=i * dt, base_pos=(1e-3 * i, 0.0, 0.82), base_quat=(0, 0, 0, 1),
                   base_rpy=(0, 0, 0), q=q, qd=rng.normal(size=20), q_des=q + 0.01,
                   qd_des=np.zeros(20), tau_ff=rng.normal(size=20), tau=rng.normal(size=20),
                   kp=np.full(20, 2000.0), kd=np.full(20, 40.0), f_des=f, f_est=f + 5,
                   f_true=f - 5, contact=contact, phase=float(i // 100))
        if "e_tank" in extra:
            row["e_tank"] = np.full(4, 5.0)
        log.append(**row)
    if save:
        log.save(path)
    return log


def test_round_trip(tmp_path):
    path = tmp_path / "log.npz"
    log = write_synthetic_log(path, rows=250)  # capacity 83: grows twice
    data = load_log(path)
    for name in log.shapes:
        np.testing.assert_array_equal(data[name], log[name])
    assert data["q"].shape == (250, 20)
    assert data["t"].shape == (250,)
    assert data["meta"]["rows"] == 250 and data["meta"]["complete"] is True
    assert data["meta"]["seed"] == 0
    assert "numpy" in data["meta"]["versions"]


def test_schema_present(tmp_path):
    path = tmp_path / "log.npz"
    write_synthetic_log(path, rows=10)
    schema = load_log(path)["schema"]
    assert set(schema) == set(BASIC_CHANNELS) | {"e_tank"}
    assert schema["q"] == {"shape": [20], "unit": "rad",
                           "description": "measured actuated joint positions",
                           "columns": [f"{leg}_{joint}" for leg in ("lf", "rf", "lb", "rb")
                                       for joint in ("hip_yaw", "hip_pitch", "knee_pitch", "ankle_pitch", "ankle_yaw")]}
    assert schema["f_true"]["columns"][-3:] == ["rb.x", "rb.y", "rb.z"]
    assert "columns" not in schema["t"] and "columns" not in schema["phase"]  # scalars
    assert schema["t"]["shape"] == [] and schema["t"]["unit"] == "s"
    assert schema["f_true"]["unit"] == "N"


def test_partial_save_and_missing_values(tmp_path):
    log = RunLog({"t": (), "x": (2,), "custom": (3,)}, capacity=100,
                 info={"custom": ("W", "power per leg")})
    log.append(t=0.0, x=(1, 2))
    log.append(t=0.005, custom=(1, 2, 3))
    path = log.save(tmp_path / "partial.npz", complete=False, stop="interrupted")
    data = load_log(path)
    assert data["t"].tolist() == [0.0, 0.005]
    assert data["x"][0].tolist() == [1.0, 2.0] and np.isnan(data["x"][1]).all()
    assert np.isnan(data["custom"][0]).all()
    assert data["schema"]["custom"]["unit"] == "W"
    assert data["meta"]["complete"] is False and data["meta"]["stop"] == "interrupted"
    assert not list(tmp_path.glob("*.tmp"))
    # the log keeps filling after a save
    log.append(t=0.01)
    assert len(load_log(log.save(tmp_path / "more.npz"))["t"]) == 3


def test_empty_log_saves(tmp_path):
    data = load_log(RunLog({"t": ()}, capacity=10).save(tmp_path / "empty.npz"))
    assert data["t"].shape == (0,)


def test_bad_channel_and_shape():
    log = RunLog({"t": (), "q": (20,)}, capacity=4)
    with pytest.raises(KeyError, match="qq"):
        log.append(t=0.0, qq=np.zeros(20))
    with pytest.raises(ValueError):
        log.append(t=0.0, q=np.zeros(19))
    with pytest.raises(ValueError, match="'t'"):
        RunLog({"q": (20,)}, capacity=4)


def test_summary_json(tmp_path):
    summary = {"zeta": 1, "realtime_factor": np.float64(2.5), "fell": np.bool_(False),
               "scenario": "stand", "base_final_xyz": np.array([0.0, 0.1, 0.82]),
               "control_tick_median_ms": float("nan"), "n_ticks": np.int64(1000),
               "mode": "high"}
    path = write_summary(tmp_path / "summary.json", summary)
    text = path.read_text()
    data = json.loads(text)
    assert data["fell"] is False and data["n_ticks"] == 1000
    assert data["base_final_xyz"] == [0.0, 0.1, 0.82]
    assert data["control_tick_median_ms"] is None
    order = list(data)
    assert order[:6] == [k for k in SUMMARY_KEYS if k in summary]
    assert order[6:] == ["n_ticks", "zeta"]
    write_summary(tmp_path / "again.json", dict(reversed(list(summary.items()))))
    assert (tmp_path / "again.json").read_text() == text


@pytest.mark.parametrize("height, rpy, fell, word", [
    (0.82, (0.0, 0.0, 3.0), False, ""),
    (0.50, (0.0, 0.0, 0.0), True, "height"),
    (0.82, (math.radians(31), 0.0, 0.0), True, "tilt"),
    (0.82, (0.0, math.radians(-31), 0.0), True, "tilt"),
    (0.82, (math.radians(22), math.radians(22), 0.0), True, "tilt"),  # combined ~30.9 deg
    (0.82, (math.radians(20), math.radians(20), 1.0), False, ""),     # combined ~28.1 deg
    (float("nan"), (0.0, 0.0, 0.0), True, "height"),
])
def test_fall_check(height, rpy, fell, word):
    result, reason = fall_check(height, rpy, fall_height=0.55, fall_tilt_deg=30.0)
    assert result is fell
    assert word in reason and (reason == "") == (not fell)


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


def test_progress_disabled_is_silent():
    stream = _Stream(tty=True)
    progress = Progress(5.0, enabled=False, stream=stream)
    for i in range(100):
        progress.update(i * 0.05)
    progress.close()
    assert stream.getvalue() == ""


def test_progress_tty_and_lines():
    tty = _Stream(tty=True)
    with Progress(4.0, enabled=True, stream=tty, max_hz=1e9) as progress:
        progress.update(1.0)
        progress.update(2.0)
    out = tty.getvalue()
    assert out.count("\r") == 3 and out.endswith("\n")
    assert "50.0%" in out and "100.0%" not in out.split("\r")[1]
    assert "real-time factor" in out

    pipe = _Stream(tty=False)
    with Progress(4.0, enabled=True, stream=pipe, line_interval_s=3600) as progress:
        for i in range(50):
            progress.update(i * 0.08)
    lines = pipe.getvalue().splitlines()
    assert len(lines) == 1 and "\r" not in pipe.getvalue()  # throttled: only the final line
    assert "3.92/4.00 s" in lines[0]
