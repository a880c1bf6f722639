"""CoM planning (Sec. 2.1, Eq. 1-1a): the jerk MPC's inputs from the gait schedule, its
retries, and the CoM reference between planner ticks.

At every planner tick the jerk MPC is solved over the planner's support schedule from the
reference CoM state, anchored to the robot (`anchored`, our addition): its position is pulled back
to within `planner.com_anchor_radius` of the measured CoM when the two diverge. The paper plans
from the reference alone; a reference that the robot does not follow (a stall against a riser,
a push, a body that sank) then runs away, and every later plan starts from a point the robot is
not at. The measured state alone would feed the IK's tracking error and the landings' jolts
(about 1 cm at 10 Hz) into every plan, so only the position is pulled, and only as far as the
radius: in a steady crawl the plan is the paper's, and a pushed or sunk robot is replanned from
where it is. Between ticks the CoM reference is the MPC's triple integrator evaluated at
the control time (`reference`). The polygon margin (Eq. 1a) shrinks each support polygon, but
never by more than half the centroid's distance to its nearest edge: a thin triangle (feet that
landed inward) would otherwise vanish and leave the MPC infeasible.

The LIP is unstable (time constant sqrt(z/g) = 0.27 s): when the schedule changes late (a late
touchdown, a step-up reflex) the reference CoM may be moving too fast to stay in its polygon,
and over a 7 s horizon DAQP and clarabel also call some feasible instances infeasible. An
infeasible solve is retried, each retry counted as such (not as a failure), in turn: every
polygon enlarged (`RETRY_GROWTH`: the plan stays close to the support instead of leaving it);
the plan re-anchored at the measured CoM at rest (a reference that ran away from the robot is
dropped; counted as a re-anchor too); the later polygons dropped. When every retry fails the
previous plan is kept and the failure is counted.
"""
from __future__ import annotations

import numpy as np

from vsloco.controller.planner import CrawlPlanner, convex_halfplanes
from vsloco.controller.solvers import solved

RETRY_GROWTH = (0.02, 0.05, 0.1)
"""m. Enlargements of every support polygon tried, in turn, when the jerk MPC is infeasible."""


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
        self.retries = 0
        self.reanchors = 0
        self.growth_max = 0.0
        """m. Largest polygon enlargement of an accepted retry (summary: mpc_polygon_growth_max_m)."""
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
        polygons: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # the horizon repeats its supports
        centres: dict[int, np.ndarray] = {}
        for i, (sup, feet, ref) in enumerate(planner.horizon_support(t, self.dt, n)):
            key = sup.tobytes()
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

    def retry_inputs(self, args: dict, com_measured: np.ndarray) -> list[tuple[dict, float, bool]]:
        """The retries in turn (module docstring): (inputs, polygon growth [m], re-anchored)."""
        x0, A, b = args["x0"], args["polygon_a"], args["polygon_b"]
        edges = np.any(A != 0.0, axis=1)
        at_rest = np.zeros((2, 3))
        at_rest[:, 0] = com_measured[:2]
        out = [({**args, "polygon_b": np.where(edges, b + grow, b)}, grow, False) for grow in RETRY_GROWTH]
        out += [({**args, "x0": at_rest, "polygon_b": np.where(edges, b + grow, b)}, grow, True)
                for grow in (0.0, *RETRY_GROWTH)]
        for keep in (self.n // 2, self.n // 3, self.n // 6):
            A2, b2 = A.copy(), b.copy()
            A2[keep * self.k:], b2[keep * self.k:] = 0.0, 1.0
            out.append(({**args, "x0": x0, "polygon_a": A2, "polygon_b": b2}, 0.0, False))
        return out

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
        """Solve Eq. 1 at t, with the retries if needed; keep the previous plan if all fail."""
        args = self.inputs(t, planner)
        args["x0"] = self.anchored(args["x0"], com_measured[:2], planner.p.com_anchor_radius)
        out = self.solver(**args)
        if not solved(out, "jerk"):
            for attempt, grow, reanchored in self.retry_inputs(args, com_measured):
                out = self.solver(**attempt)
                self.retries += 1
                if solved(out, "jerk"):
                    self.reanchors += int(reanchored)
                    # the plan's ZMP may leave the real polygon by this much (Eq. 1a relaxed)
                    self.growth_max = max(self.growth_max, grow)
                    args = attempt
                    break
        if not solved(out, "jerk"):
            self.failures += 1
            return  # keep following the previous plan
        self.state, self.t0, self.jerk = args["x0"], t, out["jerk"].reshape(self.n, 2)
