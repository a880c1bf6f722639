"""Figures from a synthetic log: the right PNGs, non-empty, only for channels present."""
from __future__ import annotations

import numpy as np
from PIL import Image

from test_runlog import write_synthetic_log
from vsloco.sim.runlog import RunLog
from vsloco.studies.figures import make_figures
from vsloco.studies.log_analysis import swing_intervals

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _check_png(path):
    assert path.read_bytes()[:8] == PNG_MAGIC
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("L"))
    assert pixels.shape[0] > 100 and pixels.shape[1] > 100
    assert pixels.std() > 1.0  # something is drawn, not a blank canvas


def test_all_figures_from_full_log(tmp_path):
    log_path = tmp_path / "log.npz"
    write_synthetic_log(log_path, rows=400)
    paths = make_figures(log_path, tmp_path / "figs")
    names = sorted(p.stem for p in paths)
    assert names == ["base", "contact_forces", "joint_tracking", "stiffness", "tank_energy",
                     "tau_ff"]
    for path in paths:
        _check_png(path)


def test_only_channels_present(tmp_path):
    log = RunLog({"t": (), "base_pos": (3,), "f_est": (12,)}, capacity=10)
    for i in range(20):
        log.append(t=0.005 * i, base_pos=(0.0, 0.0, 0.8 + 1e-3 * i), f_est=np.full(12, i))
    log_path = log.save(tmp_path / "log.npz")
    paths = make_figures(log_path, tmp_path)
    assert sorted(p.stem for p in paths) == ["base", "contact_forces"]
    for path in paths:
        _check_png(path)


def test_empty_log_gives_no_figures(tmp_path):
    log_path = RunLog({"t": (), "base_pos": (3,)}, capacity=1).save(tmp_path / "log.npz")
    assert make_figures(log_path, tmp_path) == []


def test_swing_intervals():
    t = np.arange(10) * 0.1
    contact = np.array([1, 0, 0, 1, 1, 0, 1, 1, 1, 0], dtype=float)
    spans = swing_intervals(t, contact)
    np.testing.assert_allclose(spans, [(0.1, 0.3), (0.5, 0.6), (0.9, 1.0)])
    assert swing_intervals(t, np.ones(10)) == []
