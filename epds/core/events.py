"""One vocabulary for what happens to a drone and what the scheduler decides.

The fleet (:class:`skysim.flight.fleet_state.FleetEvent`), the flight backends
(:class:`epds.backend.FlightEvent`) and the schedule log
(:class:`epds.simulation.ScheduleEvent`) all name their events with :class:`EventKind`, so
one word means one thing everywhere: in code, in ``summary.json`` and in recordings. The
values are plain strings (``EventKind.LANDED == "landed"``), as they are written.
"""

from __future__ import annotations

from enum import StrEnum


class EventKind(StrEnum):
    """Happenings of a drone (first five) and decisions of the schedule (the rest)."""

    TAKEOFF = "takeoff"
    """The drone left its pad (or its station's launch bay)."""
    ARRIVED = "arrived"
    """The drone holds on its lane outside its destination's airspace, waiting to be cleared."""
    LANDED = "landed"
    """Touchdown on a pad."""
    CRASHED = "crashed"
    """The drone hit something, or was given up; it flies no more."""
    CHARGED = "charged"
    """The pad's charger filled the cell (rested at 4.15 V): the stay on the pad is over."""

    RESERVATION = "reservation"
    """A pad was granted, with a take-off time."""
    TAKEOFF_MOVED = "takeoff_moved"
    """A granted take-off time changed."""
    PREDICTION = "prediction"
    """An energy prediction reserved the pad ahead of the landing (``pred_recharging``)."""
    HOVER_EARLY = "hover_early"
    """The drone arrived before its pad was free and hovers."""
    CLEARED = "cleared"
    """A hovering drone may land now."""
    LEAVE = "leave"
    """The drone's stay on its pad ended (recharged, or nothing to recharge at its destination)."""
    FAILED = "failed"
    """The delivery failed, with a reason."""



class Outcome(StrEnum):
    """How a flown segment ended: its outcome in datasets, and the reason a delivery fails."""

    OK = "ok"
    """Touched down on its pad."""
    CRASH = "crash"
    """Hit something, or was given up."""
    OFF_PAD = "off_pad"
    """Came down on the right roof but beside its pad (farther than the pad's radius)."""
    BLOWN_AWAY = "blown_away"
    """Came down away from its destination's roof."""
