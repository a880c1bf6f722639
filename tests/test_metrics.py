"""Walk metrics (sim/metrics.py) on synthetic logs with known touchdown spikes and errors."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsloco.sim.metrics import touchdown_peaks, walk_summary
from vsloco.sim.runlog import RunLog, load_log

DT = 0.005
ROWS = 400  # 2 s
PITCH = [leg * 5 + k for leg in range(4) for k in (1, 2, 3)]
BASELINE_N = 300.0
# (time, leg, force): spikes written into fz_true_peak on top of the baseline
SPIKES = (
    (0.45, 0, 800.0),   # before LF's touchdown at 0.5: not its impact
    (0.60, 0, 700.0),   # LF, 0.1 s after touchdown
    (1.10, 2, 450.0),   # LB, inside its window
    (1.31, 2, 900.0),   # LB, 0.31 s after touchdown: outside the 0.3 s window
    (1.80, 1, 650.0),   # RF, exactly 0.3 s after touchdown: the window is closed
    (0.90, 3, 5000.0),  # RB never touches down
)
TOUCHDOWNS = [
    {"t": 0.5, "leg": 0, "kind": "early", "pos": [0.4, 0.22, 0.0]},
    {"t": 1.0, "leg": 2, "kind": "late", "pos": [-0.4, 0.22, 0.0]},
    {"t": 1.5, "leg": 1, "kind": "early", "pos": [0.4, -0.22, 0.0]},
]
PITCH_ERR = (0.02, 0.04)  # first half, second half of the run


def synthetic_log(with_peak: bool = True) -> RunLog:
    channels = {"t": (), "base_pos": (3,), "q": (20,), "q_des": (20,), "f_true": (12,)}
    if with_peak:
        channels["fz_true_peak"] = (4,)
    log = RunLog(channels, capacity=50)  # grows: the view must follow
    q = np.linspace(-1.0, 1.0, 20)
    for i in range(ROWS):
        t = i * DT
        fz = np.full(4, BASELINE_N)
        for ts, leg, force in SPIKES:
            if abs(t - ts) < DT / 2:
                fz[leg] = force
        q_des = q + 1.0  # non-pitch joints: large errors that the metric must ignore
        q_des[PITCH] = q[PITCH] + PITCH_ERR[0 if i < ROWS // 2 else 1]
        f_true = np.zeros(12)
        f_true[2::3] = fz
        row = dict(t=t, base_pos=(0.48 * t, 0.0, 0.82 + 0.05 * t), q=q, q_des=q_des,
                   f_true=f_true)
        if with_peak:
            row["fz_true_peak"] = fz
        log.append(**row)
    return log


def _summary(log, touchdowns=TOUCHDOWNS, goal_x=1.0, fell=False):
    return walk_summary(log, touchdowns, goal_x=goal_x, fell=fell, pitch_joints=np.array(PITCH))


def test_known_spikes_counts_and_rms(tmp_path):
    log = synthetic_log()
    s = _summary(log)
    assert s["peak_touchdown_force_N"] == 700.0
    assert s["peak_touchdown_force_per_leg_N"] == [700.0, 650.0, 450.0, None]
    assert (s["touchdowns"], s["early_touchdowns"], s["late_touchdowns"]) == (3, 2, 1)
    assert s["joint_tracking_rms_rad"] == pytest.approx(math.sqrt((0.02**2 + 0.04**2) / 2), rel=1e-12)
    final_x = 0.48 * (ROWS - 1) * DT
    assert s["distance_m"] == pytest.approx(final_x)
    assert s["base_height_gain_m"] == pytest.approx(0.05 * (ROWS - 1) * DT)
    assert s["success"] is True and s["goal_x"] == 1.0
    # the same numbers from the saved and re-loaded log
    loaded = load_log(log.save(tmp_path / "log.npz"))
    assert _summary(loaded) == s


def test_spike_outside_window_not_counted():
    log = synthetic_log()
    only_lb = [TOUCHDOWNS[1]]
    assert _summary(log, only_lb)["peak_touchdown_force_N"] == 450.0  # not the 900 N at +0.31 s
    # a longer window takes it
    peaks = touchdown_peaks(log["t"], log["fz_true_peak"], only_lb, window=0.32)
    assert peaks[0][1] == 900.0 and peaks[0][0] == pytest.approx(1.31)


def test_success_needs_goal_and_no_fall():
    log = synthetic_log()
    final_x = 0.48 * (ROWS - 1) * DT  # 0.9552
    assert _summary(log, goal_x=final_x + 0.049)["success"] is True
    assert _summary(log, goal_x=final_x + 0.051)["success"] is False
    assert _summary(log, fell=True)["success"] is False


def test_no_touchdowns_and_fallback_to_f_true():
    s = _summary(synthetic_log(), touchdowns=[])
    assert s["peak_touchdown_force_N"] is None and s["peak_touchdown_force_per_leg_N"] is None
    assert s["touchdowns"] == 0
    # without fz_true_peak the sampled f_true z column is used: same spikes here
    s = _summary(synthetic_log(with_peak=False))
    assert s["peak_touchdown_force_per_leg_N"] == [700.0, 650.0, 450.0, None]


def test_touchdown_on_last_tick_and_nan_rows():
    log = synthetic_log()
    t_end = (ROWS - 1) * DT
    late = [{"t": t_end, "leg": 3, "kind": "nominal"}, {"t": t_end + 1.0, "leg": 0, "kind": "late"}]
    peaks = touchdown_peaks(log["t"], log["fz_true_peak"], late)
    assert peaks[0] == (pytest.approx(t_end), BASELINE_N)
    assert peaks[1] is None  # no logged tick in its window
    s = _summary(log, late)
    assert s["peak_touchdown_force_per_leg_N"] == [None, None, None, BASELINE_N]
    log.append(t=ROWS * DT, base_pos=(0.0, 0.0, 0.0))  # q, q_des NaN: skipped by the RMS
    assert _summary(log)["joint_tracking_rms_rad"] == pytest.approx(
        math.sqrt((0.02**2 + 0.04**2) / 2), rel=1e-12)


def test_touchdown_force_is_the_control_period_mean_and_the_step_peak_is_kept():
    # A 1-step impact of 4000 N inside a 10-step tick averages to 400 N over the tick.
    log = RunLog({"t": (), "base_pos": (3,), "q": (20,), "q_des": (20,), "f_true": (12,),
                  "fz_true_peak": (4,), "fz_true_mean": (4,)}, capacity=10)
    for i in range(200):
        t = i * DT
        peak, mean = np.full(4, BASELINE_N), np.full(4, BASELINE_N)
        if abs(t - 0.5) < DT / 2:
            peak[0], mean[0] = 4000.0, 400.0
        log.append(t=t, base_pos=(0.0, 0.0, 0.8), q=np.zeros(20), q_des=np.zeros(20),
                   f_true=np.zeros(12), fz_true_peak=peak, fz_true_mean=mean)
    s = walk_summary(log, TOUCHDOWNS[:1], goal_x=1.0, fell=False, pitch_joints=np.array(PITCH))
    assert s["peak_touchdown_force_N"] == 400.0
    assert s["peak_touchdown_force_step_N"] == 4000.0


def test_landing_peak_leaves_out_step_up_contacts():
    log = synthetic_log()
    events = [dict(TOUCHDOWNS[0], kind="step-up"), *TOUCHDOWNS[1:]]   # LF's 700 N spike: an edge hit
    s = _summary(log, touchdowns=events)
    assert s["peak_touchdown_force_N"] == 700.0 and s["step_up_reflexes"] == 1
    assert s["peak_landing_force_N"] == 650.0                        # RF's, the largest landing
    assert _summary(log)["peak_landing_force_N"] == 700.0           # no step-ups: the same peak


def test_estimated_touchdown_force_reads_the_z_rows_of_f_est():
    # The paper's forces are Eq. 10's estimate (no foot sensors, Sec. 2.4): same windows, f_est z.
    log = RunLog({"t": (), "base_pos": (3,), "q": (20,), "q_des": (20,), "fz_true_mean": (4,),
                  "fz_true_peak": (4,), "f_est": (12,)}, capacity=10)
    for i in range(200):
        t = i * DT
        f_est = np.zeros(12)
        f_est[2::3] = BASELINE_N
        f_est[0] = 900.0                     # a large x force on LF is not the vertical force
        if abs(t - 0.6) < DT / 2:
            f_est[2] = 520.0                 # LF's estimated impact, inside its window
        log.append(t=t, base_pos=(0.0, 0.0, 0.8), q=np.zeros(20), q_des=np.zeros(20),
                   fz_true_mean=np.full(4, BASELINE_N), fz_true_peak=np.full(4, BASELINE_N), f_est=f_est)
    s = walk_summary(log, TOUCHDOWNS[:1], goal_x=1.0, fell=False, pitch_joints=np.array(PITCH))
    assert s["peak_touchdown_force_est_N"] == 520.0
    assert s["peak_touchdown_force_N"] == BASELINE_N
    assert _summary(synthetic_log())["peak_touchdown_force_est_N"] is None   # no f_est channel


def test_stance_z_stiffness_is_the_median_over_stance_legs_only():
    from vsloco.sim.metrics import stance_z_stiffness
    kc = np.full((6, 4), 5e4)
    kc[:, 1] = 6e4
    swing = np.array([-1, 1, 1, 1, -1, np.nan])
    kc[1:4, 1] = 1e4          # RF softened while it swings: not a stance value
    log = {"kc_z": kc, "swing_leg": swing}
    assert stance_z_stiffness(log) == 5e4                       # 18 of 21 stance values are 5e4
    kc[:, [0, 2, 3]] = 2e4
    assert stance_z_stiffness(log) == 2e4
    assert stance_z_stiffness({"swing_leg": swing}) is None     # no kc_z channel (a stand log)


def test_stance_force_chatter_counts_settled_stance_ticks_only():
    """Leg 0 swings from 0.5 to 1.0 s; every other tick of leg 1 reads 0 N between 0.8 and
    0.9 s; leg 0 reads 0 N just after its touchdown (unsettled: not counted)."""
    from vsloco.sim.metrics import stance_force_chatter
    n = 400
    t = np.arange(n) * DT
    swing = np.where((t >= 0.5) & (t < 1.0), 0.0, -1.0)
    fz = np.full((n, 4), 250.0)
    fz[(t >= 0.8) & (t < 0.9) & (np.arange(n) % 2 == 0), 1] = 0.0   # 10 ticks
    fz[(t >= 1.0) & (t < 1.2), 0] = 5.0                               # within 0.3 s of touchdown
    f_true = np.zeros((n, 12))
    f_true[:, 2::3] = fz
    log = {"t": t, "swing_leg": swing, "f_true": f_true}
    m = 60  # 0.3 s of ticks
    # settled ticks: legs 1-3 have one stance run of n ticks; leg 0 has [0, 100) and [200, 400)
    settled = 3 * (n - 2 * m) + (100 - 2 * m if 100 > 2 * m else 0) + (200 - 2 * m)
    assert stance_force_chatter(log) == pytest.approx(10 / settled)
    assert stance_force_chatter({"t": t, "swing_leg": swing}) is None


def test_landing_force_median_is_the_median_of_landing_peaks():
    log = synthetic_log()
    log_mean = {name: log[name] for name in ("t", "base_pos", "q", "q_des", "f_true")}
    log_mean["fz_true_mean"] = log["fz_true_peak"]
    s = _summary(log_mean)
    assert s["landing_force_median_N"] == pytest.approx(np.median([700.0, 450.0, 650.0]))
