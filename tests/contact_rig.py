"""A single sphere in DART, touching boxes through `CompliantContact`: the physics tests' rig.

The rig steps exactly as `World` does for the robot's wheels: the contact force is computed
from the state at the start of the step and applied as an external force at the contact point.
"""
from __future__ import annotations

import dartpy as dart
import numpy as np

from vsloco.sim.contact import CompliantContact, ContactParams
from vsloco.sim.terrain import Box

GROUND = Box(position=(0.0, 0.0, -0.05), size=(4.0, 4.0, 0.1))


class SphereRig:
    """A sphere of mass `mass` and radius `radius` on a free joint (or a translational one,
    `rolling=False`: no rotation, as the robot's locked wheels)."""

    def __init__(self, params: ContactParams, boxes=(GROUND,), *, mass: float = 6.6,
                 radius: float = 0.078, dt: float = 0.0005, friction: float = 0.8,
                 gravity: bool = True, rolling: bool = True) -> None:
        self.world = dart.simulation.World()
        self.world.setTimeStep(dt)
        self.world.setGravity([0.0, 0.0, -9.81 if gravity else 0.0])
        self.skel = dart.dynamics.Skeleton("sphere")
        if rolling:
            _, self.body = self.skel.createFreeJointAndBodyNodePair(None)
        else:
            _, self.body = self.skel.createTranslationalJointAndBodyNodePair(None)
        shape = dart.dynamics.SphereShape(radius)
        self.body.createShapeNode(shape)
        inertia = dart.dynamics.Inertia()
        inertia.setMass(mass)
        inertia.setMoment(shape.computeInertia(mass))
        self.body.setInertia(inertia)
        self.world.addSkeleton(self.skel)
        self.rolling = rolling
        self.mass, self.radius, self.dt = mass, radius, dt
        self.contact = CompliantContact(params, boxes, radius, 1, dt, friction)

    def place(self, centre, velocity=(0.0, 0.0, 0.0)) -> None:
        off = 3 if self.rolling else 0
        pos = np.zeros(self.skel.getNumDofs())
        vel = np.zeros(self.skel.getNumDofs())
        pos[off:off + 3] = centre
        vel[off:off + 3] = velocity
        self.skel.setPositions(pos)
        self.skel.setVelocities(vel)

    @property
    def centre(self) -> np.ndarray:
        return np.array(self.body.getWorldTransform().translation())

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self.body.getLinearVelocity())

    def step(self, external=None) -> np.ndarray:
        """One step; returns the contact force on the sphere (world, N) applied in it."""
        c = self.centre
        total, _, force, point = self.contact.forces(c[None], self.velocity[None],
                                                     np.array(self.body.getAngularVelocity())[None])
        for f, p in zip(force, point):
            self.body.addExtForce(f, p, False, False)
        if external is not None:
            self.body.addExtForce(np.asarray(external, dtype=float), c, False, False)
        self.world.step()
        return total[0]

    def energy(self) -> float:
        """Kinetic plus gravitational potential energy (J); the contact spring's is left out."""
        return float(self.skel.computeKineticEnergy() - self.mass * self.world.getGravity()[2] * self.centre[2])
