"""The closed-loop, multi-rate run: DART physics, joint impedance, estimator, controller, planner.

Rates (Figure 2): physics and joint impedance every physics step (default 0.5 ms); contact
estimation at 400 Hz; the controller at 200 Hz; the planner at 10 Hz. Between controller ticks
the impedance holds tau_ff, q_des, qd_des, kp and kd from the last tick and is evaluated at
every physics step on the measured joint state:

    tau = sat(tau_ff + Kp (q_des - q) + Kd (qd_des - qd))     (Eq. 9, saturated at URDF efforts)

The measured joint torque is the applied torque, plus optional white noise (config). Ground-
truth contact forces (the compliant contact model's own forces, or DART's rigid constraint
forces recovered by least squares) are for evaluation only; the controller never sees them.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
import signal
import time
from pathlib import Path

import numpy as np

from vsloco.controller.command import Command, Controller, Report
from vsloco.controller.estimator import ContactEstimator
from vsloco.controller.model import RobotModel
from vsloco.controller.robots import RobotFileError
from vsloco.controller.stance import nominal_stance
from vsloco.controller.stand import StandController
from vsloco.controller.walk import WalkController
from vsloco.sim.config import GRAVITY, RunConfig
from vsloco.sim.folders import hold
from vsloco.sim.processes import Interrupted, Signals
from vsloco.sim.resolve import resolve
from vsloco.sim.runlog import (
    LOG_NAME, SUMMARY_NAME, Progress, RunLog, fall_check, robot_channels, standard_channels, write_summary,
)
from vsloco.sim.terrain import get_terrain
from vsloco.sim.world import World, quat_to_matrix

LOG_CHANNELS = ("t", "base_pos", "base_quat", "base_rpy", "q", "qd", "q_des", "qd_des", "tau_ff",
                "tau", "kp", "kd", "f_des", "f_est", "f_true", "contact")
def peak_channels(spec) -> dict:
    """The loop's own channels for robot `spec`: name -> (shape, unit, description, labels)."""
    legs = tuple(spec.leg_labels())
    return {
        "fz_true_peak": ((len(legs),), "N", "largest ground-truth vertical force per foot over the physics "
                         "steps since the previous tick (impacts last a few ms)", legs),
        "fz_true_mean": ((len(legs),), "N", "ground-truth vertical force per foot averaged over the physics "
                         "steps since the previous tick (impulse / control period)", legs),
    }


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """ZYX roll, pitch, yaw."""
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def _period_steps(rate_hz: float, dt: float) -> int:
    return int(round(1.0 / (rate_hz * dt)))


def measured_state(q: np.ndarray, v: np.ndarray, sp, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The joint positions and velocities as the robot's encoders report them: the true ones
    plus white noise (`sim.joint_position_noise_std`, `sim.joint_velocity_noise_std`). No draw
    is made for a zero standard deviation, so noise-free runs keep their random stream."""
    if sp.joint_position_noise_std > 0:
        q = q.copy()
        q[7:] += rng.normal(0.0, sp.joint_position_noise_std, q.size - 7)
    if sp.joint_velocity_noise_std > 0:
        v = v.copy()
        v[6:] += rng.normal(0.0, sp.joint_velocity_noise_std, v.size - 6)
    return q, v


class SetupError(ValueError):
    """A configuration the robot cannot start from (one-line message naming the keys)."""


def build_initial_state(model: RobotModel, cfg: RunConfig, ground_z: float) -> np.ndarray:
    """The nominal stance on the ground at `ground_z`; SetupError if the legs cannot reach it
    within their joint limits."""
    c = cfg.controller
    where = (f"controller.stand_height = {c.stand_height:g} m, controller.stance_foot_x = {c.stance_foot_x:g} m, "
             f"controller.stance_foot_y = {c.stance_foot_y:g} m")
    try:
        q0 = nominal_stance(model, c.stand_height, feet_xy=c.stance_feet_xy())
    except (RuntimeError, np.linalg.LinAlgError):
        raise SetupError(f"{where}: the legs cannot reach this stance") from None
    joints = q0[7:]
    outside = np.flatnonzero((joints < model.q_min - 1e-9) | (joints > model.q_max + 1e-9))
    if outside.size:
        raise SetupError(f"{where}: the stance puts joints {outside.tolist()} outside their limits")
    q0[2] += ground_z
    return q0


def contact_effective_mass(model: RobotModel) -> float:
    """kg. The smallest effective mass a foot's contact point presents at the model's state: the
    smallest eigenvalue of the operational inertia (J M^-1 J^T)^-1 over the feet."""
    M, Jc = model.mass_matrix(), model.contact_jacobian()
    smallest = math.inf
    for leg in range(model.spec.n_legs):
        J = Jc[3 * leg:3 * leg + 3]
        smallest = min(smallest, float(1.0 / np.linalg.eigvalsh(J @ np.linalg.solve(M, J.T)).max()))
    return smallest


CONTACT_MARGIN = 0.05
"""-. How far the robot's own foot effective mass may lie below sim.contact.effective_mass, and
its weight above sim.contact.design_load, before set-up refuses the config (`check_contact`):
CENTAURO's measured 1.495 kg and 1115.002 N against the config's 1.5 kg and 1115 N."""


def check_contact(model: RobotModel, cfg: RunConfig) -> None:
    """SetupError unless the compliant contact's stability check (`ContactParams.
    stability_violation`, made when the config is read) holds for this robot: its feet's
    effective mass at the model's state (the nominal stance) no more than CONTACT_MARGIN below
    sim.contact.effective_mass, its weight no more than that above sim.contact.design_load. A
    light robot's feet make the config's bound optimistic: explicit contact forces then pump
    energy into the feet."""
    contact = cfg.sim.contact
    if contact.model != "compliant":
        return
    m_eff, weight = contact_effective_mass(model), model.mass * GRAVITY
    if m_eff < (1.0 - CONTACT_MARGIN) * contact.effective_mass:
        raise SetupError(f"sim.contact.effective_mass: {contact.effective_mass:g} kg, but the feet of robot "
                         f"{cfg.robot!r} present {m_eff:.3g} kg at the nominal stance; set it to that, with "
                         f"dampings stable for it (the config check then says which)")
    if weight > (1.0 + CONTACT_MARGIN) * contact.design_load:
        raise SetupError(f"sim.contact.design_load: {contact.design_load:g} N, below the weight of robot "
                         f"{cfg.robot!r} ({weight:.4g} N); set it to that")


def check_start_state(cfg: RunConfig) -> None:
    """Raise SetupError if the robot cannot take its starting stance, or its contact would be
    unstable (checked before a run)."""
    try:
        model = RobotModel(spec=cfg.robot)
    except RobotFileError as exc:  # the description cannot be loaded (the extra is missing, say)
        raise SetupError(str(exc)) from None
    build_initial_state(model, cfg, 0.0)
    check_contact(model, cfg)


def make_controller(cfg: RunConfig, model: RobotModel, q0: np.ndarray, terrain) -> Controller:
    if cfg.scenario == "stand":
        return StandController(model, cfg.controller, q0, cfg.mode)
    from vsloco.controller.solvers import load_solvers
    # The formulations' parameters are the resolved ones (`vsloco.sim.resolve`), used as they are.
    params = {"jerk_mpc": cfg.mpc, "ik_cascade": cfg.ik, "force_qp": cfg.force_qp}
    if cfg.mode == "variable":  # Eq. 18 replaces Eq. 6 (which stays loaded as the fallback)
        params["stiffness_qp"] = cfg.stiffness_qp
    # Some calls (every 2 s) are kept for offline verification: `vsloco verify --run DIR`.
    solvers = load_solvers(params, record_every={"jerk_mpc": 20, "ik_cascade": 400, "force_qp": 400,
                                                 "stiffness_qp": 400})
    goal = cfg.steps_goal_x if terrain.name == "steps" else q0[0] + cfg.distance
    # The goal is on the base's x (the planner stops once the base has reached it).
    return WalkController(model, cfg.controller, cfg.planner, q0, cfg.mode, solvers, goal_x=goal,
                          mpc_params=cfg.mpc, stiffness_params=params.get("stiffness_qp"), gains=cfg.ik_tasks)


@dataclass
class Setup:
    """What a run is built from (`build`)."""

    cfg: RunConfig
    terrain: object
    model: RobotModel
    world: World
    controller: Controller
    estimator: ContactEstimator
    log: RunLog
    q0: np.ndarray
    tau_min: np.ndarray = field(init=False)
    """Nm. -tau_max, the saturation's lower bound."""

    def __post_init__(self) -> None:
        self.tau_min = -self.model.tau_max

    def impedance(self, cmd: Command) -> np.ndarray:
        """Eq. 9 on the measured joint state, saturated at the URDF efforts (a new array)."""
        pos, vel = self.world.joint_state()
        tau = cmd.tau_ff + cmd.kp * (cmd.q_des - pos) + cmd.kd * (cmd.qd_des - vel)
        # np.clip's arithmetic (max, then min; NaN stays NaN) without its Python wrapper.
        np.maximum(tau, self.tau_min, out=tau)
        return np.minimum(tau, self.model.tau_max, out=tau)


@dataclass
class LoopState:
    """What the loop carries between physics steps and hands to `summarize`."""

    cmd: Command | None = None
    tau: np.ndarray = field(default_factory=lambda: np.zeros(20))
    f_est: np.ndarray = field(default_factory=lambda: np.zeros(12))
    fz_peak: np.ndarray = field(default_factory=lambda: np.zeros(4))
    fz_sum: np.ndarray = field(default_factory=lambda: np.zeros(4))
    steps_in_tick: int = 0
    k: int = 0
    max_drift: float = 0.0
    fell: bool = False
    fall_reason: str = ""
    stop_reason: str = ""
    interrupted: bool = False
    error: Exception | None = None
    tick_ms: list = field(default_factory=list)
    wall: float = 0.0


def run(cfg: RunConfig, out_dir: Path | str, progress: bool = True) -> dict:
    """Run one scenario; writes log.npz and summary.json to `out_dir` and returns the summary.
    `cfg` is resolved first (`vsloco.sim.resolve`; a no-op on a resolved config, which is what
    the CLI saves): a bad value or terrain raises ValueError before anything is built. The run
    holds `out_dir` as its only writer (`vsloco.sim.folders.hold`: FolderBusy if another
    process does). SIGINT and SIGTERM (`vsloco.sim.processes.Signals`) stop it with its
    partial log saved, then raise `Interrupted`."""
    out_dir = Path(out_dir)
    terrain = get_terrain(cfg.terrain)
    cfg = resolve(cfg, terrain=terrain)
    meta = {"robot": cfg.robot, "scenario": cfg.scenario, "seed": cfg.seed, "terrain": terrain.name,
            "config": dataclasses.asdict(cfg)}
    with hold(out_dir, "a vsloco run"), Signals() as signals:
        try:
            setup = build(cfg, terrain, meta)
        except Interrupted as exc:  # during set-up (solvers may be compiling): an empty partial log
            signals.defer = True
            _save_empty(cfg, terrain.name, meta, out_dir, exc.signum)
            raise
        signals.defer = True
        state = loop(setup, signals, progress)
        report = setup.controller.report()
        summary = summarize(setup, state, report)
        setup.log.save(out_dir / LOG_NAME, complete=not summary["interrupted"], touchdowns=report.touchdowns,
                       stop_reason=summary["stop_reason"])
        if report.solvers:
            from vsloco.controller.solvers import FAILED_NAME, INSTANCES_NAME, save_recorded
            save_recorded(out_dir / INSTANCES_NAME, report.solvers)
            save_recorded(out_dir / FAILED_NAME, report.solvers, which="failed")
        write_summary(out_dir / SUMMARY_NAME, summary)
    if state.error is not None:
        raise state.error
    if signals.signum:
        raise Interrupted(signals.signum)
    if summary["interrupted"]:
        raise KeyboardInterrupt
    return summary


def _save_empty(cfg: RunConfig, terrain_name: str, meta: dict, out_dir: Path, signum: int) -> None:
    """The empty partial log and summary of a run interrupted during set-up."""
    reason = f"interrupted during set-up ({signal.Signals(signum).name})"
    RunLog(standard_channels(*LOG_CHANNELS), 1, meta=meta).save(out_dir / LOG_NAME, complete=False,
                                                                 stop_reason=reason)
    write_summary(out_dir / SUMMARY_NAME, {"robot": cfg.robot, "scenario": cfg.scenario, "mode": cfg.mode, "terrain": terrain_name,
                                           "duration_s": 0.0, "interrupted": True, "stopped_early": True,
                                           "stop_reason": reason, "seed": cfg.seed})


def build(cfg: RunConfig, terrain, meta: dict) -> Setup:
    """Model, world, controller, estimator and the empty log of a run."""
    sp = cfg.sim
    dt = sp.physics_dt
    model = RobotModel(spec=cfg.robot)
    q0 = build_initial_state(model, cfg, terrain.height_at(0.0, 0.0))
    check_contact(model, cfg)
    world = World(terrain, physics_dt=dt, friction=sp.friction, robot=sp.robot,  # the model stays nominal
                  contact=sp.contact, pushes=sp.pushes, spec=cfg.robot)
    world.set_state(q0, np.zeros(model.model.nv))
    controller = make_controller(cfg, model, q0, terrain)
    estimator = ContactEstimator(model, cfg.controller.estimator, _period_steps(sp.estimator_rate_hz, dt) * dt)
    n_steps = int(round(cfg.duration / dt))
    peak = peak_channels(model.spec)
    standard = robot_channels(model.spec)
    # name -> (shape, unit, description[, labels]); the standard ones of this robot, then the rest
    extra = {**{name: standard[name] for name in LOG_CHANNELS}, **peak, **controller.LOG_CHANNELS}
    channels = {name: spec[0] for name, spec in extra.items()}
    log = RunLog(channels, n_steps // _period_steps(sp.control_rate_hz, dt) + 2,
                 info={name: spec[1:] for name, spec in extra.items()}, meta=meta)
    return Setup(cfg, terrain, model, world, controller, estimator, log, q0)


def loop(s: Setup, signals: Signals, progress: bool) -> LoopState:
    """The multi-rate loop (module doc) until the duration, a fall, the goal, a signal or a
    non-finite torque."""
    n_legs = s.model.spec.n_legs
    sp, world = s.cfg.sim, s.world
    st = LoopState(tau=np.zeros(s.model.n_joints), f_est=np.zeros(3 * n_legs), fz_peak=np.zeros(n_legs),
                   fz_sum=np.zeros(n_legs))
    dt = sp.physics_dt
    est_steps, ctrl_steps, plan_steps = (_period_steps(r, dt) for r in
                                         (sp.estimator_rate_hz, sp.control_rate_hz, sp.planner_rate_hz))
    rng = np.random.default_rng(s.cfg.seed)
    impedance = s.impedance
    bar = Progress(s.cfg.duration, enabled=progress)
    wall0 = time.perf_counter()
    step, fz_peak_max, reduce_add = world.step, np.maximum, np.add.reduce
    try:
        for k in range(int(round(s.cfg.duration / dt))):
            st.k = k
            if signals.signum:
                raise KeyboardInterrupt
            est, ctrl = k % est_steps == 0, k % ctrl_steps == 0
            if est or ctrl:
                q, v = world.state()  # once per step, shared by the estimator and the controller
                q_meas, v_meas = measured_state(q, v, sp, rng)
                if est:
                    tau_meas = world.tau_applied + (rng.normal(0.0, sp.torque_noise_std, s.model.n_joints)
                                                    if sp.torque_noise_std > 0 else 0.0)
                    st.f_est = s.estimator.update(q_meas, v_meas, tau_meas)
            if k % plan_steps == 0:
                world.update_terrain(q[0], q[1])
                s.controller.planner_tick(k * dt)
            if ctrl:
                if _control_tick(s, st, k * dt, q, v, q_meas, v_meas):
                    break
                bar.update(k * dt)
            tau = st.tau = impedance(st.cmd)
            if not math.isfinite(reduce_add(tau)):  # the last gate: clipping keeps inf finite, not NaN
                bad = [int(j) for j in np.flatnonzero(~np.isfinite(tau))]
                st.stop_reason = f"non-finite torque at t = {k * dt:.4f} s on joints {bad}"
                break
            step(tau)
            fz = world.f_true[2::3]
            fz_peak_max(st.fz_peak, fz, out=st.fz_peak)
            st.fz_sum += fz
            st.steps_in_tick += 1
    except KeyboardInterrupt:
        st.interrupted = True
        st.stop_reason = f"interrupted ({signal.Signals(signals.signum).name})" if signals.signum else "interrupted"
    except Exception as exc:  # a bug mid-run: the rows so far are still saved, then it propagates
        st.interrupted, st.error = True, exc
        st.stop_reason = f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"
    st.wall = time.perf_counter() - wall0
    bar.close(_sim_time(s, st))
    return st


def _control_tick(s: Setup, st: LoopState, t: float, q, v, q_meas, v_meas) -> bool:
    """One controller tick and its log row; True when the run stops here (a fall, or done)."""
    t_tick = time.perf_counter()
    cmd = st.cmd = s.controller.tick(t, q_meas, v_meas, s.estimator.in_contact())
    st.tick_ms.append(1e3 * (time.perf_counter() - t_tick))
    R = quat_to_matrix(q[3:7])
    rpy = rpy_from_matrix(R)
    st.max_drift = max(st.max_drift, float(np.linalg.norm(q[:3] - s.q0[:3])))
    s.log.append(t=t, base_pos=q[:3], base_quat=q[3:7], base_rpy=rpy, q=q[7:], qd=v[6:],
                 q_des=cmd.q_des, qd_des=cmd.qd_des, tau_ff=cmd.tau_ff, tau=st.tau, kp=cmd.kp,
                 kd=cmd.kd, f_des=cmd.f_des, f_est=st.f_est, f_true=s.world.f_true,
                 contact=s.estimator.in_contact().astype(float), fz_true_peak=st.fz_peak,
                 fz_true_mean=st.fz_sum / max(st.steps_in_tick, 1), **cmd.extra)
    st.fz_peak, st.fz_sum, st.steps_in_tick = np.zeros(len(st.fz_peak)), np.zeros(len(st.fz_sum)), 0
    sp = s.cfg.sim
    st.fell, st.fall_reason = fall_check(q[2] - s.terrain.height_at(q[0], q[1]), rpy,
                                         sp.fall_height, sp.fall_tilt_deg)
    return st.fell or s.controller.finished(t)


def _sim_time(s: Setup, st: LoopState) -> float:
    """s. Simulated time: the steps taken (the last one too when the run went to its end)."""
    ended_early = st.fell or st.interrupted or bool(st.stop_reason)
    return (st.k + (0 if ended_early else 1)) * s.cfg.sim.physics_dt


def summarize(s: Setup, st: LoopState, report: Report) -> dict:
    """summary.json of a run: the loop's outcome, the controller's report, and for a walk its
    metrics (`vsloco.sim.metrics`), in mode variable the passivity audit, and after a fall the
    fall report (`vsloco.sim.falls`, key ``fall_report``)."""
    cfg, log = s.cfg, s.log
    sim_time = _sim_time(s, st)
    q, _ = s.world.state()
    summary = {
        "robot": cfg.robot, "scenario": cfg.scenario, "mode": cfg.mode, "terrain": s.terrain.name,
        "duration_s": sim_time, "sim_dt": cfg.sim.physics_dt, "fell": st.fell, "fall_reason": st.fall_reason,
        "base_final_xyz": q[:3], "base_max_drift_m": st.max_drift,
        "realtime_factor": sim_time / st.wall if st.wall > 0 else None,
        "control_tick_median_ms": float(np.median(st.tick_ms)) if st.tick_ms else None,
        **report.summary, "interrupted": st.interrupted,
        "stopped_early": st.fell or st.interrupted or bool(st.stop_reason),
        "stop_reason": st.stop_reason or st.fall_reason, "seed": cfg.seed,
    }
    if cfg.scenario == "walk" and len(log):  # a signal may come before the first tick
        from vsloco.sim.metrics import walk_summary
        summary.update(walk_summary(log, report.touchdowns, goal_x=report.goal_x, fell=st.fell,
                                    pitch_joints=s.model.pitch))
    if cfg.mode == "variable" and "e_tank" in log.shapes and len(log):
        from vsloco.sim.passivity import audit_summary
        summary.update(audit_summary(log, e_max=cfg.stiffness_qp.e_max, dt=cfg.controller.control_dt))
    if st.fell and len(log):
        from vsloco.sim.falls import fall_report
        summary["fall_report"] = fall_report(log, tau_c_leg=cfg.stiffness_qp.tau_c_leg)
    return summary
