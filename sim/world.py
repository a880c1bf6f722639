"""The simulated world: DART with the project's robot description and a terrain of boxes.

DART is the plant; the controller never imports it. This module maps DART's state to the
controller's convention (`vsloco.controller.model`) explicitly:

- DART's root FreeJoint positions are [rotation vector (3), translation (3)]; its velocities are
  [angular, linear] velocity of the pelvis, both expressed in the WORLD frame (measured, and
  tested in tests/test_model_consistency.py).
- pinocchio's are q = [translation, quaternion xyzw, joints] and v = [linear, angular] in the
  BASE frame.

With R the base rotation, v_dart = T v_pin where T maps v_lin -> R v_lin and omega -> R omega,
and generalized forces map as tau_pin = T^T tau_dart.

Foot contacts are either compliant (default, `vsloco.sim.contact`: the feet' rigid collisions
are off and the project's Hunt-Crossley and bristle-friction forces are applied every physics step
at the contact points, so the ground-truth contact forces are those forces; `sim.physics_native`
computes the feet' state and the forces' generalized forces in C, else DART's external forces
serve, the same physics up to round-off) or
DART's rigid contacts, whose ground-truth forces (evaluation only) are recovered every physics
step from DART's generalized constraint forces: Jc_dart^T f = tau_constraint, solved for the 12
foot forces.
"""
from __future__ import annotations

import warnings

import dartpy as dart
import numpy as np

from vsloco.controller.robot_description import RobotParams
from vsloco.controller.robots import RobotSpec, check_layout, description_text, robot_spec
from vsloco.sim import physics_native
from vsloco.sim.contact import CompliantContact, ContactParams
from vsloco.sim.config import GRAVITY
from vsloco.sim.terrain import Terrain


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(r))
    if th < 1e-12:
        return np.eye(3) + _skew(r)
    k = _skew(r / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def _matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-9:
        return w / 2
    if np.pi - th < 1e-6:  # near pi: axis from the symmetric part
        axis = np.sqrt(np.maximum((np.diag(R) + 1) / 2, 0.0))
        axis *= np.sign(w + (w == 0))
        return axis * th
    return w * th / (2 * np.sin(th))


def quat_to_matrix(qxyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = qxyzw
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """xyzw, w >= 0."""
    tr = np.trace(R)
    if tr > 0:
        s = 2 * np.sqrt(tr + 1)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[i] = s / 4
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    return q if q[3] >= 0 else -q


def velocity_map(R: np.ndarray, nv: int = 26) -> np.ndarray:
    """T (nv x nv) with v_dart = T v_pin at base rotation R (nv = 6 + the actuated joints)."""
    T = np.eye(nv)
    T[0:6, 0:6] = 0.0
    T[0:3, 3:6] = R   # DART angular (world) from pinocchio angular (base)
    T[3:6, 0:3] = R   # DART linear (world) from pinocchio linear (base)
    return T


class World:
    """DART world: the robot on a terrain, stepped with joint torques."""

    def __init__(self, terrain: Terrain, *, physics_dt: float = 0.0005, friction: float = 0.8,
                 robot: RobotParams | None = None, contact: ContactParams | None = None,
                 pushes: tuple = (), spec: RobotSpec | str | None = None) -> None:
        spec = robot_spec() if spec is None else robot_spec(spec) if isinstance(spec, str) else spec
        check_layout(spec)
        self.spec = spec
        self.terrain = terrain
        self.dt = physics_dt
        self.pushes = tuple(pushes)
        """Timed forces on the pelvis CoM (`vsloco.sim.config.Push`), applied by `step`."""
        self._steps = 0
        mu = terrain.friction if terrain.friction is not None else friction
        self.friction = mu
        self.world = dart.simulation.World()
        self.world.setTimeStep(physics_dt)
        self.world.setGravity([0.0, 0.0, -GRAVITY])
        loader = dart.utils.DartLoader()
        self.skel = loader.parseSkeletonString(description_text(spec, robot), "")
        if self.skel is None:
            raise RuntimeError("DART could not parse the robot description")
        self.world.addSkeleton(self.skel)
        self.skel.disableSelfCollisionCheck()
        names = spec.joint_names()
        dof_names = [self.skel.getDof(i).getName() for i in range(self.skel.getNumDofs())]
        # DART's dof order (tree order) mapped by name to the project's joint order.
        self.joint_dofs = np.array([dof_names.index(n) for n in names])
        if dof_names[:6] != ["rootJoint_rot_x", "rootJoint_rot_y", "rootJoint_rot_z",
                             "rootJoint_pos_x", "rootJoint_pos_y", "rootJoint_pos_z"]:
            raise RuntimeError(f"unexpected DART root dofs: {dof_names[:6]}")
        self.feet = [self.skel.getBodyNode(n) for n in spec.foot_links()]
        self.base_body = self.skel.getBodyNode(spec.base_link)
        self.contact_radius = spec.contact_radius
        self.contact_params = contact if contact is not None else ContactParams()
        self._foot_shapes(mu)
        self.contact: CompliantContact | None = None
        if self.contact_params.model == "compliant":
            for foot in self.feet:
                foot.setCollidable(False)
            self.contact = CompliantContact(self.contact_params, terrain.boxes, spec.contact_radius,
                                            len(self.feet), physics_dt, mu)
        self._add_terrain(terrain, mu)
        self.mass = self.skel.getMass()
        self.tau_applied = np.zeros(len(names))
        self.f_true = np.zeros(3 * len(self.feet))
        self._forces = np.zeros(self.skel.getNumDofs())
        self._world_frame = dart.dynamics.Frame.World()
        self._pos, self._vel = np.zeros(self.skel.getNumDofs()), np.zeros(self.skel.getNumDofs())
        """DART's positions and velocities as `joint_state` last read them."""
        self._pv_time: float | None = None  # DART's time at that read; None once the state moved
        self._dart_time = self.world.getTime
        self._pv_ptrs = (self._pos.ctypes.data, self._vel.ctypes.data)
        self.physics = self._physics_kernel()
        """The compliant step's C kernel (`sim.physics_native`), None where it is not used: rigid
        contact, no C compiler, or `VSLOCO_PHYSICS_NATIVE=0` or `VSLOCO_CONTACT_NATIVE=0`."""

    def _physics_kernel(self) -> physics_native.PhysicsModel | None:
        if self.contact is None or self.contact.native is None:
            return None
        fn = physics_native.load()
        if fn is None:
            return None
        try:
            return physics_native.PhysicsModel(fn, self.skel, self.feet, self.contact.centres_in,
                                               self.contact.spatial_in, self._forces)
        except ValueError as exc:  # a tree the kernel does not take: DART's own path serves
            warnings.warn(f"physics kernel not used: {exc}", RuntimeWarning, stacklevel=3)
            return None

    TERRAIN_RADIUS = (2.0, 3.0)
    """m. Rigid contact: a box takes part in collisions once its footprint comes within the first radius of
    the base, and leaves them beyond the second (`update_terrain`, at every planner tick). The
    robot reaches less than 1 m from its base and moves a few cm per tick, so it only ever
    touches boxes that take part: the physics is that of the whole terrain. DART's costs grow
    with the number of colliding shapes: set-up about quadratically (10,000 boxes at once: 1.7
    to 2.4 s), each physics step linearly (2.6 ms with 6,000 boxes, 0.1 ms on flat ground)."""

    def _foot_shapes(self, mu: float) -> None:
        """The feet's collision spheres for DART's rigid contacts (a description without
        collision shapes, example-robot-data's stripped, gets one of the contact radius), with the
        ground friction."""
        for foot in self.feet:
            if self.contact_params.model != "compliant" and foot.getNumShapeNodes() == 0:
                node = foot.createShapeNode(dart.dynamics.SphereShape(max(self.contact_radius, 1e-3)))
                node.createCollisionAspect()
                node.createDynamicsAspect()
            for k in range(foot.getNumShapeNodes()):
                sn = foot.getShapeNode(k)
                if sn.hasDynamicsAspect():
                    sn.getDynamicsAspect().setFrictionCoeff(mu)

    def _add_terrain(self, terrain: Terrain, mu: float) -> None:
        # One static body carrying the boxes as shape nodes: DART adds a body node to a skeleton
        # in time growing with the skeleton's size (10,000 boxes as bodies: 28.6 s).
        ground = dart.dynamics.Skeleton("terrain")
        _, self._terrain_body = ground.createWeldJointAndBodyNodePair(None)
        self._terrain_body.setName("terrain")
        self._terrain_mu = mu
        xy = np.array([b.position[:2] for b in terrain.boxes], dtype=float).reshape(-1, 2)
        half = np.array([b.size[:2] for b in terrain.boxes], dtype=float).reshape(-1, 2) / 2
        self._box_lo, self._box_hi = xy - half, xy + half
        self._box_nodes: list = [None] * len(terrain.boxes)
        self.box_active = np.zeros(len(terrain.boxes), dtype=bool)
        """Which terrain boxes take part in collisions now."""
        self.update_terrain(0.0, 0.0)  # the robot starts over the origin
        ground.setMobile(False)
        self.world.addSkeleton(ground)
        self.ground = ground

    def update_terrain(self, x: float, y: float) -> None:
        """Boxes near the base at (x, y) take part in collisions, far ones leave (TERRAIN_RADIUS).
        Under compliant contact no box ever does: the feet, the robot's only collision shapes,
        touch the terrain through `CompliantContact`, so DART has nothing to collide."""
        if self.contact is not None:
            return
        p = np.array([x, y])
        gap = np.maximum(np.maximum(self._box_lo - p, p - self._box_hi), 0.0)
        d2 = np.einsum("ij,ij->i", gap, gap)
        r_in, r_out = self.TERRAIN_RADIUS
        for k in np.flatnonzero(~self.box_active & (d2 <= r_in ** 2)):
            node = self._box_nodes[k]
            if node is None:
                box = self.terrain.boxes[k]
                node = self._box_nodes[k] = self._terrain_body.createShapeNode(dart.dynamics.BoxShape(np.array(box.size)))
                tf = dart.math.Isometry3()
                tf.set_translation(np.array(box.position))
                node.setRelativeTransform(tf)
                node.createDynamicsAspect().setFrictionCoeff(self._terrain_mu)
                node.createVisualAspect()
            node.createCollisionAspect()
            self.box_active[k] = True
        for k in np.flatnonzero(self.box_active & (d2 > r_out ** 2)):
            self._box_nodes[k].removeCollisionAspect()
            self.box_active[k] = False

    # -- state in the controller's convention ---------------------------------------------
    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        R = quat_to_matrix(q[3:7])
        n = len(self.joint_dofs)
        pos = np.zeros(6 + n)
        pos[0:3] = _matrix_to_rotvec(R)
        pos[3:6] = q[0:3]
        pos[self.joint_dofs] = q[7:]
        self.skel.setPositions(pos)
        vel = velocity_map(R, 6 + n) @ np.concatenate([v[:6], np.zeros(n)])
        vel[self.joint_dofs] = v[6:]
        self.skel.setVelocities(vel)
        self._pv_time = None

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        pos = self.skel.getPositions()
        vel = self.skel.getVelocities()
        R = _rotvec_to_matrix(pos[0:3])
        q = np.empty(7 + len(self.joint_dofs))
        q[0:3] = pos[3:6]
        q[3:7] = matrix_to_quat(R)
        q[7:] = pos[self.joint_dofs]
        v = np.empty(6 + len(self.joint_dofs))
        v[0:3] = R.T @ vel[3:6]
        v[3:6] = R.T @ vel[0:3]
        v[6:] = vel[self.joint_dofs]
        return q, v

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Actuated joint positions and velocities (one per actuated joint), cheaper than state(). The next
        `step` reuses this read of DART's state: change the state only through `set_state` and
        `step` in between."""
        pos, vel = self._pos, self._vel
        pos[:] = self.skel.getPositions()
        vel[:] = self.skel.getVelocities()
        self._pv_time = self._dart_time()
        jd = self.joint_dofs
        return pos[jd], vel[jd]

    def base_rotation(self) -> np.ndarray:
        return _rotvec_to_matrix(self.skel.getPositions()[0:3])

    # -- stepping ---------------------------------------------------------------------------
    def _contact_jacobian_dart(self) -> np.ndarray:
        """3L x nv contact-point Jacobian in DART's coordinates (world frame)."""
        rows = []
        for foot in self.feet:
            R = foot.getWorldTransform().rotation()
            offset = R.T @ np.array([0.0, 0.0, -self.contact_radius])
            rows.append(self.skel.getLinearJacobian(foot, offset, dart.dynamics.Frame.World()))
        return np.vstack(rows)

    def step(self, tau: np.ndarray) -> None:
        """One physics step with joint torques `tau` (one per actuated joint, project order), exactly as applied."""
        self._forces[self.joint_dofs] = tau
        if self.pushes:
            self._apply_pushes(self._steps * self.dt)
        self._steps += 1
        if self.physics is not None:
            self._step_native(tau)
            return
        self._pv_time = None
        self.skel.setForces(self._forces)
        if self.contact is not None:
            self._step_compliant(tau)
            return
        Jc = self._contact_jacobian_dart()  # constraint impulses act at the pre-step state
        self.world.step()
        self.tau_applied = np.array(tau, dtype=float)
        gen = self.skel.getConstraintForces()
        f, *_ = np.linalg.lstsq(Jc.T, gen, rcond=None)
        self.f_true = f

    def push_force(self, t: float) -> np.ndarray:
        """N. The sum of the pushes acting on the physics step that starts at `t` (world frame)."""
        total = np.zeros(3)
        for push in self.pushes:
            if push.active(t):
                total += push.force_N
        return total

    def _apply_pushes(self, t: float) -> None:
        force = self.push_force(t)
        if force.any():  # DART clears external forces after every step
            self.base_body.addExtForce(force, self.base_body.getLocalCOM(), False, True)

    def _step_native(self, tau: np.ndarray) -> None:
        """The compliant step by the C kernel: the feet' state from DART's generalized state,
        the pair loop, and the contact forces as generalized forces beside the joint torques
        (`sim.physics_native`); the Python paths of `CompliantContact` serve the steps the
        kernel's pair loop leaves to them (the broad phase due, a centre inside a box)."""
        ph, contact = self.physics, self.contact
        if self._pv_time != self._dart_time():  # else joint_state's read is of this state
            self._pos[:] = self.skel.getPositions()
            self._vel[:] = self.skel.getVelocities()
        self._pv_time = None
        args = contact._native_args
        if args is not None and contact._touching is contact._native_touch:
            m = ph.step(ph.ptr, ph.contact_words(args), *self._pv_ptrs)
        else:  # the pair loop's arguments are due, or a Python path ran last
            ph.fk(self._pos, self._vel)
            m = -3
        if m >= 0:
            total = contact._native_total
        else:
            which, force, point, total = contact.contacts_buffered()
            ph.jtf(which, force, point)
        self.skel.setForces(ph.gen)
        self.world.step()
        self.tau_applied = np.array(tau, dtype=float)
        self.f_true = np.array(total, dtype=float)

    def _step_compliant(self, tau: np.ndarray) -> None:
        world, feet, contact = self._world_frame, self.feet, self.contact
        # getTransform() is DART's world transform, read without the copy getWorldTransform makes;
        # the spatial velocity is [angular, linear], both at the foot centre, world frame.
        if contact.native is not None:
            for i, foot in enumerate(feet):
                contact.centres_in[i] = foot.getTransform().translation()
                contact.spatial_in[i] = foot.getSpatialVelocity(world, world)
            which, force, point, total = contact.contacts_buffered()
        else:
            centres = [foot.getTransform().translation().tolist() for foot in feet]
            spatial = [foot.getSpatialVelocity(world, world).tolist() for foot in feet]
            out = contact.contacts(centres, spatial)
            if out is None:  # a centre inside a box: the array version
                sv = np.array(spatial)
                total, which, force, point = contact.forces_arrays(np.array(centres), sv[:, 3:], sv[:, :3],
                                                                   refreshed=True)
                which, total = which.tolist(), total.reshape(-1)
            else:
                which, force, point, total = out
        for i, f, p in zip(which, force, point):
            feet[i].addExtForce(f, p, False, False)
        self.world.step()
        self.tau_applied = np.array(tau, dtype=float)
        self.f_true = np.array(total, dtype=float)

    def contact_forces_true(self) -> np.ndarray:
        """4x3 ground-reaction forces on the feet (world) during the last step. Evaluation only."""
        return self.f_true.reshape(4, 3)

    @property
    def time(self) -> float:
        return self.world.getTime()
