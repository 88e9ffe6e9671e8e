"""What the fleet's parts share: each drone's mode, place and motion, what it carries, how its
telemetry rows are labelled, the clock, and the events so far.

The fleet (:mod:`skysim.flight.fleet`) steps it; its pads (:mod:`skysim.flight.pads`), its
touchdown judge (:mod:`skysim.flight.touchdown`) and its telemetry sampler
(:mod:`skysim.flight.sampling`) read and change it, one drone at a time, so that none of them
needs another.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from epds.core.events import EventKind, Outcome


class Mode(IntEnum):
    """Where a drone is: out of the world (switched off), flying, on a pad, or wrecked."""

    PARKED = 0
    FLYING = 1
    ON_PAD = 2
    WRECKED = 3


PARKED, FLYING, ON_PAD, WRECKED = (int(mode) for mode in Mode)
"""The modes as plain ints for array comparisons: numpy compares an IntEnum member several
times slower than an int, and the fleet compares its modes at every controller update."""


@dataclass(frozen=True)
class FleetEvent:
    """Something that happened to a drone in the physics (see :class:`EventKind`)."""

    time_s: float
    drone: int
    kind: EventKind
    node: str | None
    detail: str = ""
    outcome: Outcome | None = None
    """For a ``crashed`` event: a crash, or a landing beside the pad or away from the roof."""


class FleetState:
    """``n`` drones' arrays, indexed by drone, and the physics clock (``dt`` seconds a step)."""

    def __init__(self, n: int, dt: float, mass_kg: float):
        self.n = n
        self.dt = dt
        self.step_count = 0
        self.window_steps = 0
        """Physics steps since the last telemetry instant: the batteries catch up on them at
        the next one."""
        self.mode = np.full(n, Mode.PARKED)
        self.mass = np.full(n, mass_kg)
        self.payload_g = np.zeros(n)
        self.node: list[str | None] = [None] * n
        self.pad: list[int | None] = [None] * n
        self.pos = np.zeros((n, 3))
        self.vel = np.zeros((n, 3))
        self.rot = np.tile(np.eye(3), (n, 1, 1))
        self.distance = np.zeros(n)
        self.course = np.zeros(n)
        self.flight_id = np.full(n, -1)
        self.segment = np.zeros(n, dtype=int)
        self.logging = np.zeros(n, dtype=bool)
        self.events: list[FleetEvent] = []
        self._flying: np.ndarray | None = None

    @property
    def now(self) -> float:
        return self.step_count * self.dt

    @property
    def last_sample_s(self) -> float:
        """The last telemetry instant, up to which the batteries are up to date."""
        return (self.step_count - self.window_steps) * self.dt

    def flying(self) -> np.ndarray:
        """The flying drones' numbers, worked out again only after a mode has changed."""
        if self._flying is None:
            self._flying = np.flatnonzero(self.mode == FLYING)
        return self._flying

    def set_mode(self, drone: int, mode: Mode) -> None:
        self.mode[drone] = mode
        self._flying = None

    def set_place(self, drone: int, mode: Mode, node: str | None = None, pad: int | None = None) -> None:
        """The drone's mode, and the node and pad it rests at (pad -1: the node's launch bay;
        None: it rests nowhere)."""
        self.node[drone], self.pad[drone] = node, pad
        self.set_mode(drone, mode)
