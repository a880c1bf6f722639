"""How a study's terrains follow the robot: lengths in the default robot's terrains are scaled to
another robot's legs, torques to its actuators.

The studies' terrains and noise are CENTAURO's (risers 15 cm ahead of its front wheels, steps of
2 to 16 cm, 1 Nm of torque noise). On another robot (`RunConfig.robot`) a study scales them by
`RobotScaling`: lengths by the ratio of the leg lengths (hip-pitch joint to foot-link origin in
the nominal stance, `step_height_study.leg_length_m`), so a step is the same fraction of leg
length on every robot, and x positions are taken from the robot's own front feet; torque noise by
the ratio of the largest peak torques. The default robot is not scaled at all (`for_config`
returns None): its studies are exactly what they were.
"""
from __future__ import annotations

import dataclasses
from functools import lru_cache

from vsloco.sim.config import RunConfig


@dataclasses.dataclass(frozen=True)
class RobotScaling:
    """A robot's lengths and torques against the default robot's."""

    robot: str
    scale: float
    """-. Leg length over the default robot's, rounded to 1e-4."""
    front_x_m: float
    """m. The robot's front contact points' x in its nominal stance (controller.stance_foot_x)."""
    default_front_x_m: float
    """m. The default robot's (the default config's controller.stance_foot_x)."""
    torque_ratio: float
    """-. The robot's largest peak torque over the default robot's."""

    def length(self, value_m: float) -> float:
        """m. A length of the default robot's terrains on this robot, rounded to 0.1 mm."""
        return round(value_m * self.scale, 4)

    def x(self, x_m: float) -> float:
        """m. An x position of the default robot's terrains (the robot starts at x = 0) on this
        robot: as far ahead of its front feet, scaled."""
        return round(self.front_x_m + (x_m - self.default_front_x_m) * self.scale, 4)

    def torque(self, value_nm: float) -> float:
        return round(value_nm * self.torque_ratio, 6)


@lru_cache(maxsize=16)
def _leg_and_torque(robot: str, stand_height: float, feet: tuple) -> tuple[float, float]:
    import numpy as np

    from vsloco.controller.model import RobotModel
    from vsloco.controller.stance import nominal_stance
    model = RobotModel(spec=robot)
    nominal_stance(model, stand_height, feet_xy=np.array(feet))
    leg = float(np.mean(np.linalg.norm(model.foot_origins() - model.hip_positions(), axis=1)))
    return leg, float(model.tau_max.max())


def for_config(base: RunConfig) -> RobotScaling | None:
    """The scaling of `base`'s robot; None on the default robot."""
    from vsloco.controller.robots import DEFAULT_ROBOT
    if base.robot == DEFAULT_ROBOT:
        return None
    ref = RunConfig()
    leg, tau = _leg_and_torque(base.robot, base.controller.stand_height, base.controller.stance_feet_xy())
    ref_leg, ref_tau = _leg_and_torque(ref.robot, ref.controller.stand_height, ref.controller.stance_feet_xy())
    return RobotScaling(base.robot, round(leg / ref_leg, 4), base.controller.stance_foot_x,
                        ref.controller.stance_foot_x, tau / ref_tau)
