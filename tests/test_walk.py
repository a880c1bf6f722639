"""The blind crawl in closed loop: invariants of short headless runs.

The whole walks (56 s on flat ground, 75 s up the steps) are too long for the suite: their
figures come from `vsloco sim` and `vsloco study`. Here: the first swing lifts, lands (a
touchdown the planner detects from the estimated force) and the robot keeps its balance, with
every solver call succeeding or falling back; and on the steps the first front wheel, which
meets the first riser's edge, is placed on the tread by the step-up reflex.
"""
import numpy as np
import pytest

from factories import short_walk
from vsloco.sim.config import RunConfig


@pytest.fixture(scope="module")
def walk_run(tmp_path_factory):
    return short_walk(tmp_path_factory, "walk", mode="high", terrain="flat", duration=4.0)


def test_first_swing_lands_and_the_robot_stays_up(walk_run):
    summary, log, _ = walk_run
    assert summary["fell"] is False
    assert summary["touchdowns"] >= 1
    first = log["meta"]["touchdowns"][0]
    assert first["leg"] == 0 and first["kind"] in ("early", "nominal", "late")
    # the swing foot really went up and came back down
    lf_z = log["feet_pos"][:, 2]
    assert lf_z.max() > 0.08 and abs(lf_z[-1]) < 0.01


def test_commands_stay_finite_and_within_limits(walk_run):
    _, log, _ = walk_run
    from vsloco.controller.model import RobotModel
    tau_max = RobotModel().tau_max
    assert np.all(np.isfinite(log["tau"])) and np.all(np.isfinite(log["q_des"]))
    assert np.all(np.abs(log["tau"]) <= tau_max + 1e-9)


def test_walk_summary_has_the_issue_fields(walk_run):
    summary, _, _ = walk_run
    for key in ("success", "distance_m", "base_height_gain_m", "touchdowns", "early_touchdowns",
                "late_touchdowns", "peak_touchdown_force_N", "joint_tracking_rms_rad", "solver_failures"):
        assert key in summary, key


def test_recorded_closed_loop_instances_verify_against_the_reference(walk_run):
    """`vsloco verify --run DIR`: problems met in closed loop re-solved by the cvxpy models."""
    from vsloco.controller.solvers import load_recorded
    from vsloco.studies.verify import verify_all
    instances, params = load_recorded(walk_run[2] / "solver_instances.npz")
    assert set(instances) == {"jerk_mpc", "ik_cascade", "force_qp"}
    assert params["ik_cascade"].n_task1 == 22  # the walk's task layout, not the default
    lines = []
    rc = verify_all(n_instances=1, formulations=sorted(instances), ipopt_instances=0,
                    extra_instances=instances, params=params, log=lines.append)
    assert rc == 0, "\n".join(lines)


@pytest.fixture(scope="module")
def steps_run(tmp_path_factory):
    return short_walk(tmp_path_factory, "steps", mode="high", terrain="steps", duration=3.0)[:2]


def test_first_front_wheel_is_placed_on_the_first_tread(steps_run):
    summary, log = steps_run
    assert summary["fell"] is False and summary["solver_failures"] == 0
    events = log["meta"]["touchdowns"]
    lf = [e for e in events if e["leg"] == 0]
    assert [e["kind"] for e in lf][:1] == ["step-up"]            # the first contact: the riser's edge
    assert lf[-1]["kind"] in ("early", "nominal", "late")
    assert lf[0]["pos"][2] < 0.06 - 0.01                           # below the tread: on the edge
    from vsloco.sim.terrain import STEP1_HEIGHT, STEP1_X
    x, _, z = lf[-1]["pos"]
    assert abs(z - STEP1_HEIGHT) < 0.01 and x > STEP1_X - 0.01   # on the tread, not the edge
    # DART's ground truth agrees: the wheel carries load on the tread at the end
    assert log["fz_true_mean"][-1, 0] > 100.0 and abs(log["feet_pos"][-1, 2] - STEP1_HEIGHT) < 0.01



def test_fixed_modes_log_the_cartesian_z_stiffness_of_their_gains(walk_run):
    """kc_z (Eq. 19-20) in a fixed mode: A_p at the measured state times the fixed pitch gains."""
    from vsloco.controller.model import RobotModel
    from vsloco.controller.variable_stiffness import z_stiffness_map
    from vsloco.formulations.stiffness_qp import Params
    summary, log, _ = walk_run
    model, pitch = RobotModel(), Params().pitch_index
    kp_pitch = np.tile(RunConfig().controller.gains.kp_high, 4)
    for k in (10, 200, 500):
        model.update(np.concatenate([log["base_pos"][k], log["base_quat"][k], log["q"][k]]), np.zeros(26))
        kc = z_stiffness_map(model.contact_jacobian()[:, 6:], pitch, 4) @ kp_pitch
        np.testing.assert_allclose(log["kc_z"][k], kc, rtol=1e-6)
    assert summary["stance_kc_z_median_N_m"] > 0.0
