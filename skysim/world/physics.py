"""One PyBullet world: the city's static boxes and the drones' rigid bodies.

The world only moves bodies; it knows nothing of control or plans. Calls into Bullet are
batched per step: one state read per drone per controller update, one force and one torque
per flying drone per physics step, one contact query per controller update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skysim.world.bullet import pybullet as p

from epds.core.layout import CityLayout
from skysim.vehicle.airframe import Airframe
from skysim.world.city import add_city_to_bullet
from skysim.world.settings import PhysicsSettings

_ORIGIN = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Contact:
    """A drone touching something: another drone, a building, or the ground."""

    drone: int
    kind: str
    name: str

    def describe(self) -> str:
        if self.kind == "ground":
            return "hit the ground"
        if self.kind == "drone":
            return f"hit {self.name}"
        return f"hit {self.kind} {self.name}"


class World:
    """Bullet client holding the city and ``n_drones`` quadrotor bodies.

    Each body weighs the airframe's mass (a build's decks included), not the URDF's bare one.
    """

    def __init__(self, layout: CityLayout, airframe: Airframe, settings: PhysicsSettings,
                 n_drones: int):
        self.settings = settings
        self.airframe = airframe
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setPhysicsEngineParameter(fixedTimeStep=settings.dt, numSubSteps=0,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -settings.gravity_mps2, physicsClientId=cid)
        self.city = add_city_to_bullet(cid, layout)
        self.bodies: list[int] = []
        for i in range(n_drones):
            body = p.loadURDF(str(airframe.urdf_path), basePosition=(0.0, 0.0, -10.0 - i),
                              flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
            p.changeDynamics(body, -1, mass=airframe.mass_kg, localInertiaDiagonal=airframe.inertia_diag,
                             linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
            self.bodies.append(body)
        self.drone_of_body = {b: i for i, b in enumerate(self.bodies)}
        self.out_of_play: set[int] = set()

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def set_mass(self, drone: int, mass_kg: float) -> None:
        """Carry a payload: the body's mass changes, its inertia is kept (small package).

        Bullet recomputes a body's inertia from its collision box when only the mass is
        changed, so the file's inertia is passed again each time."""
        p.changeDynamics(self.bodies[drone], -1, mass=mass_kg, localInertiaDiagonal=self.airframe.inertia_diag,
                         physicsClientId=self.client)

    def place(self, drone: int, position, yaw: float = 0.0) -> None:
        quat = p.getQuaternionFromEuler((0.0, 0.0, yaw))
        body = self.bodies[drone]
        p.resetBasePositionAndOrientation(body, position, quat, physicsClientId=self.client)
        p.resetBaseVelocity(body, _ORIGIN, _ORIGIN, physicsClientId=self.client)

    def remove_from_play(self, drone: int) -> None:
        """Take a drone out of the world (crashed, stowed or gone): parked far below,
        colliding with nothing, static."""
        body = self.bodies[drone]
        p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=self.client)
        self.place(drone, (0.0, 0.0, -100.0 - drone))
        p.changeDynamics(body, -1, mass=0.0, physicsClientId=self.client)
        self.out_of_play.add(drone)

    def return_to_play(self, drone: int, mass_kg: float) -> None:
        """Undo :meth:`remove_from_play`: Bullet's default filter for a dynamic body (group
        1, colliding with everything) and its mass back."""
        body = self.bodies[drone]
        p.setCollisionFilterGroupMask(body, -1, 1, -1, physicsClientId=self.client)
        p.changeDynamics(body, -1, mass=mass_kg, localInertiaDiagonal=self.airframe.inertia_diag,
                         physicsClientId=self.client)
        self.out_of_play.discard(drone)

    def read(self, drones) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (k,3), attitude matrices (k,3,3), linear and angular velocities (k,3),
        world frame. Bullet converts the quaternion: cheaper than doing it in numpy for few
        drones, and no dearer for many. (Arguments go to Bullet by position: its keyword
        parsing costs as much as the call.)"""
        cid = self.client
        bodies = self.bodies
        pose, velocity, matrix = p.getBasePositionAndOrientation, p.getBaseVelocity, p.getMatrixFromQuaternion
        states = []
        for d in drones:
            body = bodies[d]
            pos, quat = pose(body, cid)
            lin, ang = velocity(body, cid)
            states.append(pos + lin + ang + matrix(quat))
        arr = np.array(states, dtype=float).reshape(-1, 18)
        return arr[:, 0:3], arr[:, 9:18].reshape(-1, 3, 3), arr[:, 3:6], arr[:, 6:9]

    def step(self, drones, forces_body: list, torques_body: list) -> None:
        """Apply one body-frame force and torque per listed drone, then advance one step."""
        self.run_steps(drones, [forces_body], [torques_body])

    def run_steps(self, drones, forces_body: list, torques_body: list) -> None:
        """Advance ``len(forces_body)`` steps; before step k apply ``forces_body[k][i]`` and
        ``torques_body[k][i]`` (body frame) to the i-th listed drone. Bullet clears external
        forces after every step, so each step needs its own."""
        cid = self.client
        link = p.LINK_FRAME
        force, torque, step = p.applyExternalForce, p.applyExternalTorque, p.stepSimulation
        bodies = [self.bodies[d] for d in drones]
        for forces, torques in zip(forces_body, torques_body):
            for body, f, m in zip(bodies, forces, torques):
                force(body, -1, f, _ORIGIN, link, cid)
                torque(body, -1, m, link, cid)
            step(cid)

    def step_idle(self) -> None:
        p.stepSimulation(physicsClientId=self.client)

    def contacts(self) -> list[Contact]:
        """Every drone's current contacts, one entry per (drone, thing touched). (Bullet's
        defaults by position: any body, any link.)"""
        points = p.getContactPoints(-1, -1, -2, -2, self.client)
        if not points:
            return []
        seen = set()
        out = []
        for point in points:
            a, b = point[1], point[2]
            for me, other in ((a, b), (b, a)):
                drone = self.drone_of_body.get(me)
                if drone is None or (drone, other) in seen:
                    continue
                seen.add((drone, other))
                out.append(Contact(drone, *self.describe(other)))
        return out

    def describe(self, body: int) -> tuple[str, str]:
        if body in self.drone_of_body:
            return "drone", f"drone {self.drone_of_body[body]}"
        if body == self.city.ground_body:
            return "ground", "ground"
        building = self.city.body_to_building.get(body)
        if building is not None:
            return "building", building
        return "body", f"body {body}"
