"""Stand-in solvers for the walk parts' unit tests."""
from __future__ import annotations

import numpy as np
import pytest


class Solver:
    """Answers each call with the next of `answers` (the last one repeated); keeps the inputs."""

    def __init__(self, *answers):
        self.answers, self.calls = list(answers), []

    def __call__(self, **inputs):
        self.calls.append(inputs)
        return self.answers[min(len(self.calls), len(self.answers)) - 1]


def ok(**outputs):
    """A successful solve's outputs."""
    return {"success": np.array([[1.0]]), **{k: np.asarray(v, float) for k, v in outputs.items()}}


FAILED = {"success": np.array([[0.0]])}


@pytest.fixture(scope="module")
def robot():
    """(RobotModel, the nominal stance q0)."""
    from vsloco.controller.model import RobotModel
    from vsloco.controller.params import ControllerParams
    from vsloco.controller.stance import nominal_stance
    model = RobotModel()
    c = ControllerParams()
    return model, nominal_stance(model, c.stand_height, feet_xy=c.stance_feet_xy())
