"""The run configuration tree: one typed, frozen tree with the paper's values as defaults.

`RunConfig` composes the simulator's own settings with the controller's (and, once they exist,
the formulations') parameter dataclasses. TOML overrides are applied at the CLI boundary
(`vsloco.studies.config_io`), never here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from vsloco.controller.params import ControllerParams, check_non_negative, check_positive
from vsloco.controller.robot_description import RobotParams
from vsloco.controller.robots import DEFAULT_ROBOT, robot_names
from vsloco.controller.ik_tasks import WalkGains
from vsloco.controller.planner import PlannerParams
from vsloco.formulations import force_qp, ik_cascade, jerk_mpc, stiffness_qp

from vsloco.sim.contact import ContactParams
from vsloco.sim.scenarios import MODES, SCENARIOS  # noqa: F401  (re-exported)

GRAVITY = 9.81
"""m/s^2. Gravity of the simulated world; every formulation's gravity is resolved to it."""

MAX_PUSHES = 100
"""Most timed pushes one run may carry (`SimParams.pushes`)."""


@dataclass(frozen=True)
class Push:
    """A timed external force on the pelvis at its centre of mass, world frame: a disturbance
    (the paper applies none; `vsloco study tank` uses pushes during stance)."""

    t_s: float = 0.0
    """s. Start time of the push. Default 0. Range [0, 3600]: within the longest run
    (`duration`)."""
    duration_s: float = 0.1
    """s. How long the force acts: on every physics step that starts in [t_s, t_s + duration_s).
    Default 0.1. Range [0, 3600]: within the longest run (`duration`)."""
    force_N: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """N. The force, world frame (x forward, y left, z up). Default (0, 0, 0). Range [-1e4, 1e4]:
    every component; 1e4 N is nine times the robot's weight (1115 N)."""

    def __post_init__(self) -> None:
        check_non_negative("push.t_s", self.t_s)
        check_positive("push.duration_s", self.duration_s)
        if not all(math.isfinite(f) for f in self.force_N):
            raise ValueError(f"push.force_N: must be 3 finite numbers, got {self.force_N!r}")

    def active(self, t: float) -> bool:
        """Whether the physics step starting at `t` (s) lies in the push."""
        return self.t_s <= t < self.t_s + self.duration_s


@dataclass(frozen=True)
class SimParams:
    """The simulated world and its multi-rate loop (rates of Sec. 2, Figure 2)."""

    physics_dt: float = 0.0005
    """s. Physics step; the joint impedance is evaluated at every step. Default 0.0005 (2 kHz):
    the 400 Hz estimator needs a whole number of steps per period, and explicit ankle-yaw PD is
    stable at 0.5 ms (reference README). Range [1e-5, 0.005]: below 10 us a second of simulation
    takes hours; above 5 ms the compliant contact (3e5 N/m on 1.5 kg) cannot be stepped and the 400
    Hz estimator has no whole period."""
    control_rate_hz: float = 200.0
    """Hz. Whole-body IK and torque feedforward (Sec. 2, Figure 2). Default 200. Range [10, 10000]:
    the IK must run ten times in a swing's tenth of a second at least; 10 kHz is above any
    torque-controlled robot's servo loop."""
    estimator_rate_hz: float = 400.0
    """Hz. Contact estimation (Sec. 2.4, Figure 2). Default 400. Range [10, 10000]: as the control
    rate: ten estimates in a tenth of a swing, up to above any robot's servo loop."""
    planner_rate_hz: float = 10.0
    """Hz. Cartesian motion planner and jerk MPC (Sec. 2.1, Figure 2). Default 10. Range [1, 1000]:
    at least one plan per second of a swing; the MPC's horizon (at most 300 steps) covers a crawl
    cycle only below a few tens of Hz anyway."""
    friction: float = 0.8
    """-. Ground friction coefficient. Default 0.8. Range [0, 5]: rubber on dry concrete is about 1;
    5 is beyond any tyre on any ground."""
    torque_noise_std: float = 0.0
    """Nm. Standard deviation of white noise on the measured joint torques. Default 0.
    Range [0, 100]: a third of the largest joint's peak effort (304 Nm)."""
    fall_height: float = 0.55
    """m. A pelvis lower than this above the ground under it is a fall. Default 0.55. Range [0, 2]:
    about twice the straight-leg pelvis height (0.934 m); it must also lie below
    controller.stand_height."""
    fall_tilt_deg: float = 30.0
    """deg. A base tilt larger than this is a fall. Default 30. Range [5, 90]: the crawl tilts the
    base by up to about 5 deg while it shifts its CoM and steps up (4.8 deg in the first 12 s up
    the steps, variable mode), so a smaller bound ends sound walks as falls; past 90 deg the base
    lies on its side."""
    contact: ContactParams = field(default_factory=ContactParams)
    """Wheel-ground contact model (`vsloco.sim.contact`)."""
    robot: RobotParams = field(default_factory=RobotParams)
    """The simulated robot's masses and pelvis CoM (model mismatch): only the DART world is
    built from it; the controller keeps the nominal model. Default: the nominal robot."""
    joint_position_noise_std: float = 0.0
    """rad. Standard deviation of white noise on the joint positions that the controller and the
    contact estimator read (the log keeps the true ones). Default 0. Range [0, 0.1]: 0.1 rad (5.7
    deg) is a hundred times a joint encoder's error; more and the measured pose is mostly noise."""
    joint_velocity_noise_std: float = 0.0
    """rad/s. Standard deviation of white noise on the joint velocities that the controller and
    the contact estimator read (the log keeps the true ones). Default 0. Range [0, 5]: more than
    half the slowest joint's velocity limit (8.1 rad/s) is no longer a measurement."""

    pushes: tuple[Push, ...] = ()
    """Timed pushes on the pelvis (`Push`), in TOML `[[sim.pushes]]` tables with t_s,
    duration_s and force_N. A disturbance for studies, not part of the paper's runs. Default:
    none."""

    def __post_init__(self) -> None:
        check_positive("sim.physics_dt", self.physics_dt)
        if len(self.pushes) > MAX_PUSHES:
            raise ValueError(f"sim.pushes: at most {MAX_PUSHES} pushes, got {len(self.pushes)}")
        if not all(isinstance(p, Push) for p in self.pushes):
            raise ValueError("sim.pushes: every entry must be a push (t_s, duration_s, force_N)")
        check_positive("sim.control_rate_hz", self.control_rate_hz)
        check_positive("sim.estimator_rate_hz", self.estimator_rate_hz)
        check_positive("sim.planner_rate_hz", self.planner_rate_hz)
        check_non_negative("sim.friction", self.friction)
        check_non_negative("sim.torque_noise_std", self.torque_noise_std)
        check_non_negative("sim.joint_position_noise_std", self.joint_position_noise_std)
        check_non_negative("sim.joint_velocity_noise_std", self.joint_velocity_noise_std)
        check_positive("sim.fall_tilt_deg", self.fall_tilt_deg)
        for name, rate in (("control_rate_hz", self.control_rate_hz),
                           ("estimator_rate_hz", self.estimator_rate_hz),
                           ("planner_rate_hz", self.planner_rate_hz)):
            steps = 1.0 / (rate * self.physics_dt)
            if not math.isfinite(steps) or abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                raise ValueError(f"sim.{name}: period must be a whole number of physics steps")
        violation = self.contact.stability_violation(self.physics_dt, self.contact.design_load)
        if violation:
            raise ValueError(violation)


FRICTION_PYRAMID_MU = 0.35
"""-. The friction coefficient of the force QPs' four-sided pyramid (Eq. 6a; `force_qp.mu`, which
`stiffness_qp.mu` follows). A pyramid's corner (|f_x| = |f_y| = mu f_z) asks for a tangential force
of sqrt(2) mu f_z, so the pyramid lies inside a ground's cone only when mu is at most the ground's
friction over sqrt(2). A blind robot does not know its ground: 0.35 is the pyramid inscribed in the
cone of the lowest friction the population study draws (0.5; 0.5 / sqrt(2) = 0.354). Measured (the
robust-crawl round, seed-0 population): with the earlier 0.5, whose corners reach 0.71, a stance
wheel's requested force sat on a corner and the wheel slid back 10 cm or more; of the runs on
ground below 0.7, high and variable crossed 3 of 10 each (against 9 and 8 of 10 above 0.7)."""

TANGENTIAL_REG = 1e-4
"""1/N^2. The weight of the force QPs' tangential regularization, w sum_i (f_x,i^2 + f_y,i^2)
(`force_qp.tangential_reg`, which `stiffness_qp.tangential_reg` follows; not in the paper: 0 is
Eq. 6). Eq. 6's torque term alone sends the forces of lightly loaded stance feet to the
pyramid's corners (|f_x| = |f_y| = mu f_z, along the leg towards the hip): a wheel on a
step-down's corner, whose contact normal leans 15 deg, or a hind wheel on a riser's upper tread
while the body pitches, then slid off under a load that fell short of the plan. At 1e-4, the torque term's
alpha2 (Table 2), a tangential force of 100 N costs as much as 100 Nm of joint torque.
Measured over the default population (20 terrains, high and variable, on 4028165's code): at
seed 0 variable succeeded on 20 of 20 with 1e-4 against 18 with 0, high on 19 against 20; at
seed 1 variable 18 and high 20 with either (other terrains fell); on the built-in steps the
stance-force chatter fell from 0.0032 to 0.0028 in high and from 0.0028 to 0.0025 in variable.
With planner.lift_guard on top, both modes succeeded on 20 of 20 at both seeds."""


@dataclass(frozen=True)
class RunConfig:
    """One closed-loop run."""

    robot: str = DEFAULT_ROBOT
    """Which robot: the name of a robot file (`vsloco.controller.robots`; `vsloco config robot`
    lists them). The controller's model and the simulated world are built from its description.
    Default 'centauro' (the shipped parameter table; others may need the extra vsloco[robots])."""
    scenario: str = "walk"
    """Which scenario: 'stand' or 'walk'. Default 'walk' (the blind crawl)."""
    mode: str = "variable"
    """Pitch-joint stiffness mode: 'variable' (Eq. 18 with tanks), 'high' or 'low' (fixed gains,
    Sec. 4.2.2); standing uses the high gains in variable mode: it has no stiffness QP. Default
    'variable', the paper's pipeline."""
    terrain: str = "steps"
    """'flat', 'steps' or the path of a TOML file listing boxes. Default 'steps' (the paper's
    two steps, Sec. 4.2)."""
    duration: float = 150.0
    """s. Simulated time limit; a walk stops earlier, one second after its planner reaches the
    goal. Default 150 (the crawl up the steps takes about 75 s). Range [0, 3600]: an hour of
    simulated time (the log is also capped, `sim.resolve.MAX_LOG_ROWS`)."""
    seed: int = 0
    """Seed of every random number in the run (noise). Default 0. Range [0, 9223372036854775807]:
    numpy's seeds are non-negative; 64 bits, so the saved config and the summary keep it exactly."""
    distance: float = 1.5
    """m. Walk goal on flat ground: the base travels this far forward. Default 1.5. Range [0, 100]:
    farther than the robot crawls in the longest run (3600 s at 0.2 m per 7.2 s crawl cycle)."""
    steps_goal_x: float = 2.0
    """m. Walk goal on the steps terrain: base x at which all four feet are on the top step
    (its riser is at x = 1.40 m, the back feet 0.25 m behind the base). Default 2.0.
    Range [-100, 100]: as `distance`: farther than the longest run crawls."""
    sim: SimParams = field(default_factory=SimParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    ik_tasks: WalkGains = field(default_factory=WalkGains)
    """The whole-body IK's task stack (Eq. 2): task gains, joint bounds, the reach limit and the
    terrain pitch of the body (`vsloco.controller.ik_tasks.WalkGains`)."""
    mpc: jerk_mpc.Params = field(default_factory=jerk_mpc.Params)
    """Jerk MPC (Eq. 1). Resolved before the run (`vsloco.sim.resolve`): t_all_stance / t_swing
    from `planner`, dt from `sim.planner_rate_hz`, n_legs and gravity from the robot and the
    world, and a horizon not given stretched to cover one crawl cycle."""
    ik: ik_cascade.Params = field(default_factory=ik_cascade.Params)
    """IK cascade (Eq. 2). Resolved before the run: its sizes from the robot model and the
    controller's task layout (n_task1 22), dt from `controller.control_dt`."""
    force_qp: force_qp.Params = field(default_factory=lambda: force_qp.Params(
        mu=FRICTION_PYRAMID_MU, tangential_reg=TANGENTIAL_REG))
    """Contact-force QP (Eq. 6), with the friction pyramid FRICTION_PYRAMID_MU and the tangential
    regularization TANGENTIAL_REG (see there)."""
    stiffness_qp: stiffness_qp.Params = field(default_factory=stiffness_qp.Params)
    """Stiffness-and-force QP (Eq. 18), Table 2 (used by the variable mode). Resolved before
    the run: its Eq. 6 part from `force_qp`, kd_leg from `controller.gains.kd_pitch`, dt from
    `controller.control_dt`."""

    def __post_init__(self) -> None:
        if self.robot not in robot_names():
            raise ValueError(f"robot: no robot file {self.robot!r} (robots: {', '.join(robot_names())})")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario: must be one of {', '.join(SCENARIOS)}, got {self.scenario!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        check_positive("duration", self.duration)
        check_positive("distance", self.distance)
