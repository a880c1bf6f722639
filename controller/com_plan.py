"""CoM planning (Sec. 2.1, Eq. 1-1a): the jerk MPC's inputs from the gait schedule, the plan
it returns, and the CoM reference between planner ticks.

At every planner tick the jerk MPC is solved over the planner's support schedule from the
reference CoM state, anchored to the robot (`anchored`, our addition): its position is pulled back
to within `planner.com_anchor_radius` of the measured CoM when the two diverge. The paper plans
from the reference alone; a reference that the robot does not follow (a stall against a riser,
a push, a body that sank) then runs away, and every later plan starts from a point the robot is
not at. The measured state alone would feed the IK's tracking error and the landings' jolts
(about 1 cm at 10 Hz) into every plan, so only the position is pulled, and only as far as the
radius: in a steady crawl the plan is the paper's, and a pushed or sunk robot is replanned from
where it is. Off by default (radius 1e9, see the field's docstring). Between ticks the CoM reference is the MPC's triple integrator evaluated at
the control time (`reference`). The polygon margin (Eq. 1a) shrinks each support polygon, but
never by more than half the centroid's distance to its nearest edge: a thin triangle (feet that
landed inward) would otherwise vanish.

The LIP is unstable (time constant sqrt(z/g) = 0.27 s): when the schedule changes late (a late
touchdown, a step-up reflex) the reference CoM may be moving too fast for its ZMP to stay in
its polygons. The jerk MPC softens Eq. 1a (`jerk_mpc.Params.soft_polygon`, an L1 and quadratic
penalty, exact where the hard problem's multipliers stay below `slack_l1`):
it then returns the plan whose ZMP leaves the shrunk polygons least, and its `zmp_violation`
says by how much (metres); where Eq. 1a can be met the plan is the hard one. Each accepted
plan's largest violation is kept, over its first step (the part of the plan followed until
the next tick) and over its whole horizon, and how often a plan had any slack. A solve that
fails all the same (numerically) keeps the previous plan and is counted as a failure.
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.planner import CrawlPlanner, convex_halfplanes
from vsloco.controller.solvers import solved

POLYGON_CACHE = 256
"""Shrunk support polygons kept between solves (keyed by their feet, exact): a crawl's horizon
meets the same few supports solve after solve; the cache starts over past this many."""

SLACK_ACTIVE_M = 1e-6
"""m. A plan whose ZMP leaves a shrunk polygon by more than this counts as using its slack."""


class CoMPlan:
    """The jerk MPC's plan and its statistics. `solver`: the jerk MPC by input name; `dt`,
    `horizon`, `halfplanes`: its Params' period [s], steps and half-planes per polygon."""

    def __init__(self, solver, com_xy: np.ndarray, com_height: float, com_offset: np.ndarray,
                 dt: float, horizon: int, halfplanes: int) -> None:
        self.solver = solver
        self.com_height = com_height
        """m. CoM height above the mean foot height in the nominal stance."""
        self.com_offset = com_offset
        """m. CoM minus the feet centroid (x, y) in the nominal stance (the base-centre term)."""
        self.dt, self.n, self.k = dt, horizon, halfplanes
        self.state = np.zeros((2, 3))   # [x, xd, xdd] per horizontal axis, reference
        self.state[:, 0] = com_xy
        self.t0 = 0.0
        self.jerk = np.zeros((horizon, 2))
        self._polygons: dict[tuple[bytes, float], tuple[np.ndarray, np.ndarray]] = {}
        """Shrunk support polygons (A, b) by (feet xy, margin): `inputs`, read only."""
        self.solves = 0
        """Planner solves (successful or not)."""
        self.slack_active = 0
        """Accepted plans whose largest ZMP violation exceeds SLACK_ACTIVE_M."""
        self.violation_max = 0.0
        """m. Largest ZMP violation of an accepted plan's first step (summary: mpc_zmp_violation_max_m)."""
        self.violation_horizon_max = 0.0
        """m. The same over the whole horizon (summary: mpc_zmp_violation_horizon_max_m)."""
        self.failures = 0

    def reference(self, t: float) -> np.ndarray:
        """Reference CoM [pos, vel, acc] (2x3) at t from the last MPC solution."""
        rows = self.state.tolist()  # per axis [pos, vel, acc], in floats: the elementwise
        tau = t - self.t0             # operations of the array form, term by term
        k = 0
        while tau > 1e-12 and k < self.n:
            h = min(tau, self.dt)
            for row, j in zip(rows, self.jerk[k].tolist()):
                p, v, a = row
                row[:] = (p + h * v + h * h / 2 * a + h**3 / 6 * j, v + h * a + h * h / 2 * j, a + h * j)
            tau -= h
            k += 1
        return np.array(rows)

    def inputs(self, t: float, planner: CrawlPlanner) -> dict:
        """The MPC's inputs at t over the planner's support schedule (module docstring)."""
        n, k = self.n, self.k
        A = np.zeros((n * k, 2))
        b = np.zeros(n * k)
        zmp_ref = np.zeros((n, 2))
        xb_ref = np.zeros((n, 2))
        margin = planner.p.polygon_margin
        polygons = self._polygons  # the horizon repeats its supports, and the next solve mostly too
        if len(polygons) > POLYGON_CACHE:
            polygons.clear()
        centres: dict[int, np.ndarray] = {}
        for i, (sup, feet, ref) in enumerate(planner.horizon_support(t, self.dt, n)):
            key = (sup.tobytes(), margin)
            if key not in polygons:
                Ai, bi = convex_halfplanes(sup, k)
                edges = np.any(Ai != 0.0, axis=1)
                depth = np.min(bi[edges] - Ai[edges] @ sup.mean(axis=0))
                bi[edges] -= min(margin, 0.5 * depth)
                polygons[key] = Ai, bi
            A[i * k:(i + 1) * k], b[i * k:(i + 1) * k] = polygons[key]
            zmp_ref[i] = ref
            xb = centres.get(id(feet))  # steps share their entries (`horizon_support`)
            if xb is None:
                xb = centres[id(feet)] = feet.mean(axis=0)
            xb_ref[i] = xb
        # the margin is applied above, per polygon, so the formulation's own margin stays 0
        return dict(x0=self.reference(t), zmp_ref=zmp_ref, xb_ref=xb_ref, com_height=self.com_height,
                    com_offset=self.com_offset, polygon_a=A, polygon_b=b, margin=0.0)

    @property
    def slack_active_fraction(self) -> float:
        """Fraction of the planner solves whose accepted plan used its slack (0 before any)."""
        return self.slack_active / self.solves if self.solves else 0.0

    @staticmethod
    def anchored(x0: np.ndarray, com_measured_xy: np.ndarray, radius: float) -> np.ndarray:
        """The initial state `x0` (2x3, per axis [pos, vel, acc]) with its position pulled back to
        within `radius` of the measured CoM (module docstring); velocity and acceleration kept."""
        gap = x0[:, 0] - com_measured_xy
        dist = float(np.hypot(gap[0], gap[1]))
        if not dist > radius:
            return x0
        out = x0.copy()
        out[:, 0] = com_measured_xy + gap * (radius / dist)
        return out

    def replan(self, t: float, planner: CrawlPlanner, com_measured: np.ndarray) -> None:
        """Solve Eq. 1 at t from the reference state anchored to `com_measured` (m, the measured
        CoM); keep the previous plan if the solve fails (module docstring)."""
        args = self.inputs(t, planner)
        args["x0"] = self.anchored(args["x0"], com_measured[:2], planner.p.com_anchor_radius)
        out = self.solver(**args)
        self.solves += 1
        if not solved(out, "jerk"):
            self.failures += 1
            return  # keep following the previous plan
        violation = np.asarray(out["zmp_violation"]).ravel()
        first = float(np.max(violation[:self.k]))
        whole = float(np.max(violation))
        self.violation_max = max(self.violation_max, first)
        self.violation_horizon_max = max(self.violation_horizon_max, whole)
        self.slack_active += int(whole > SLACK_ACTIVE_M)
        self.state, self.t0, self.jerk = args["x0"], t, out["jerk"].reshape(self.n, 2)
