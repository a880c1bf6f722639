"""Walk figures, comparison figures and the side-view GIF from synthetic walk logs (no DART)."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from test_figures import _check_png
from vsloco.controller.model import RobotModel
from vsloco.controller.stance import nominal_stance
from vsloco.sim.runlog import BASIC_CHANNELS, RunLog, load_log, standard_channels
from vsloco.studies.animation import frame_rows, make_gif
from vsloco.studies.figures import GIF_NAME, make_figures
from vsloco.studies.comparison_figures import comparison_figures
from vsloco.studies.log_analysis import log_touchdowns
from vsloco.studies.walk_figures import make_walk_figures

DT = 0.005
FEET_XY = ((0.4, 0.2224), (0.4, -0.2224), (-0.4, 0.2224), (-0.4, -0.2224))
WALK_FIGS = ["contact_forces_fig6", "feet_and_com", "joint_tracking_fig10", "touchdown_forces_fig11"]


@pytest.fixture(scope="module")
def stance():
    return nominal_stance(RobotModel(), 0.82, feet_xy=FEET_XY)


def walk_log(q0, seconds=3.0, err=0.01, impact=600.0, terrain="steps", seed=0) -> RunLog:
    """A crawl-shaped log: the base moves forward, legs swing in turn (0.4 s each, 0.35 s of
    all-stance between), with an impact spike on the leg that touches down."""
    rng = np.random.default_rng(seed)
    rows = int(round(seconds / DT))
    walk = {"fz_true_peak": (4,), "feet_pos": (12,), "feet_des": (12,), "com_pos": (3,),
            "com_des": (3,), "swing_leg": ()}
    channels = {**standard_channels(*BASIC_CHANNELS), **walk}
    log = RunLog(channels, rows, meta={"config": {"scenario": "walk", "terrain": terrain}})
    feet = np.array([[x, y, 0.0] for x, y in FEET_XY])
    order, period, swing = (0, 3, 1, 2), 150, 80  # rows: 0.75 s a step, the last 0.4 s swing
    touchdowns = []
    for i in range(rows):
        t = i * DT
        k, r = divmod(i, period)
        leg = order[k % 4] if r >= period - swing else -1
        contact = np.ones(4)
        fz = np.full(4, 280.0)
        feet_des = feet.copy()
        if leg >= 0:
            contact[leg] = 0.0
            fz[leg] = 0.0
            feet_des[leg, 2] = 0.08 * np.sin(np.pi * (r - (period - swing)) / swing)
        elif k > 0 and r == 0:  # first tick after a swing: touchdown, with an impact spike
            landed = order[(k - 1) % 4]
            fz[landed] = impact
            touchdowns.append({"t": t, "leg": landed, "kind": "early" if k % 2 else "nominal",
                               "pos": feet[landed].tolist()})
        base = q0[:3] + [0.1 * t, 0.0, 0.0]
        q = q0[7:] + 0.02 * np.sin(t + np.arange(20))
        f = np.zeros(12)
        f[2::3] = fz
        log.append(t=t, base_pos=base, base_quat=q0[3:7], base_rpy=np.zeros(3), q=q,
                   qd=np.zeros(20), q_des=q + err * rng.standard_normal(20), qd_des=np.zeros(20),
                   tau_ff=rng.normal(size=20), tau=np.zeros(20), kp=np.full(20, 2000.0),
                   kd=np.full(20, 40.0), f_des=f, f_est=f + 3.0, f_true=f - 3.0, contact=contact,
                   phase=1.0 if leg >= 0 else 0.0, fz_true_peak=fz, feet_pos=feet.ravel(),
                   feet_des=feet_des.ravel(), com_pos=base + [0.08, 0.0, -0.13],
                   com_des=base + [0.08, 0.0, -0.13], swing_leg=float(leg))
    log.meta["touchdowns"] = touchdowns
    return log


def test_walk_figures_nonempty(tmp_path, stance):
    log = walk_log(stance)
    paths = make_walk_figures(log, tmp_path)  # the in-memory RunLog
    assert sorted(p.stem for p in paths) == WALK_FIGS
    for path in paths:
        _check_png(path)


def test_touchdowns_from_swing_leg_when_meta_has_none(stance):
    log = walk_log(stance)
    events = log.meta.pop("touchdowns")
    data = {name: log[name] for name in log.shapes}
    data["meta"] = {}
    derived = log_touchdowns(data)
    assert [(e["leg"], e["t"]) for e in derived] == [(e["leg"], pytest.approx(e["t"])) for e in events]


def test_comparison_figures(tmp_path, stance):
    logs = {"high": walk_log(stance, err=0.005, impact=700.0),
            "low": walk_log(stance, err=0.05, impact=400.0, seed=1),
            "variable": walk_log(stance, err=0.01, impact=550.0, seed=2)}
    saved = {"high": logs["high"].save(tmp_path / "high.npz")}  # a path works too
    paths = comparison_figures({**logs, **saved}, tmp_path / "cmp")
    assert [p.name for p in paths] == ["joint_tracking_comparison_fig10.png",
                                       "touchdown_forces_comparison_fig11.png",
                                       "comparison_bars.png", "swing_landing_comparison.png"]
    for path in paths:
        _check_png(path)
    with pytest.raises(ValueError, match="lacks"):
        comparison_figures({"bare": {"t": np.zeros(3)}}, tmp_path)


def test_gif_has_frames_and_the_robot_moves(tmp_path, stance):
    log = walk_log(stance, seconds=2.0)
    path = make_gif(log, tmp_path / "walk.gif", fps=10)
    with Image.open(path) as gif:
        assert gif.size == (640, 360)
        assert gif.n_frames == 21  # one every 0.1 s of the 2 s, plus the last row
        first = np.asarray(gif.convert("L"), dtype=float)
        gif.seek(10)
        middle = np.asarray(gif.convert("L"), dtype=float)
    assert first.std() > 1.0
    assert np.abs(first - middle).mean() > 0.1  # legs swing: frames differ


def test_frame_rows_thin_long_runs():
    t = np.arange(12000) * DT  # 60 s
    rows = frame_rows(t, fps=10, every=None, max_frames=300)
    assert len(rows) <= 301 and rows[0] == 0 and rows[-1] == len(t) - 1
    assert np.all(np.diff(rows)[:-1] == 40)
    assert np.all(np.diff(frame_rows(t[:400], fps=10, every=None, max_frames=300))[:-1] == 20)


def test_make_figures_dispatches_walk_logs(tmp_path, stance):
    log_path = walk_log(stance, seconds=1.6, terrain="flat").save(tmp_path / "log.npz")
    paths = make_figures(log_path, tmp_path / "figs", dpi=60)
    names = sorted(p.name for p in paths)
    assert GIF_NAME in names
    assert {f"{n}.png" for n in WALK_FIGS} <= set(names)
    assert "base.png" in names and "contact_forces.png" in names  # the run figures stay
    assert len(load_log(log_path)["meta"]["touchdowns"]) == 2


def test_swing_profiles_and_landing_speeds_measure_the_swing_foot(stance):
    from vsloco.studies.log_analysis import as_log, landing_speeds, swing_profiles
    # the synthetic crawl's feet stay on the ground while their references rise 8 cm in 0.4 s
    times, z_err, vz_err = swing_profiles(as_log(walk_log(stance)))
    assert z_err.shape == vz_err.shape == (3, len(times))    # the 4th swing is cut by the log's end
    assert times[-1] == pytest.approx(0.375) and np.isfinite(z_err).all()   # 80 rows: 0 .. 0.395 s
    mid = int(np.argmin(np.abs(times - 0.2)))
    assert np.allclose(z_err[:, mid], -0.08, atol=1e-3) and np.allclose(z_err[:, 0], 0.0, atol=4e-3)
    assert np.all(vz_err[:, 2] < 0) and np.all(vz_err[:, -2] > 0)  # the reference rises, then descends
    # one swing of LF (0.2 s) that descends at 0.2 m/s onto the ground and lands with 700 N
    n, td = 80, 50
    t = np.arange(n) * DT
    z = np.where(np.arange(n) < td, 0.2 * DT * (td - np.arange(n)), 0.0)
    feet = np.zeros((n, 12))
    feet[:, 2] = z
    fz = np.full((n, 4), 280.0)
    fz[td, 0] = 700.0
    log = {"t": t, "swing_leg": np.where((np.arange(n) >= 10) & (np.arange(n) < td), 0.0, -1.0),
           "feet_pos": feet, "feet_des": feet, "fz_true_mean": fz,
           "meta": {"touchdowns": [{"t": float(t[td]), "leg": 0, "kind": "early"}]}}
    (landing,) = landing_speeds(log)
    assert landing == {"leg": 0, "kind": "early", "vz": pytest.approx(-0.2), "force": 700.0}
    times, z_err, _ = swing_profiles(log)
    assert z_err.shape == (1, len(times)) and np.all(z_err[np.isfinite(z_err)] == 0.0)


def test_gif_drawn_in_a_second_process_is_the_serial_one(tmp_path, stance):
    log_path = walk_log(stance, seconds=0.6, terrain="flat").save(tmp_path / "log.npz")
    parallel = make_figures(log_path, tmp_path / "par", dpi=40, parallel=True)
    serial = make_figures(log_path, tmp_path / "ser", dpi=40, parallel=False)
    assert [p.name for p in parallel] == [p.name for p in serial]
    assert (tmp_path / "par" / GIF_NAME).read_bytes() == (tmp_path / "ser" / GIF_NAME).read_bytes()
