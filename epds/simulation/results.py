"""What a delivery simulation returns: for each request the legs it flew and how it ended,
the schedule's decisions as they happened, and a summary."""

from __future__ import annotations

import math

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from epds.composition import Grant, InitialComposition
from epds.core.events import EventKind
from epds.definitions import ER, Node

DELIVERED = "delivered"
FAILED = "failed"


@dataclass(frozen=True)
class LegRecord:
    """One flown segment of a delivery, as it happened."""

    src: str
    dst: str
    ready_s: float
    takeoff_s: float
    arrival_s: float
    landing_s: float
    leave_s: float
    flight_s: float
    hover_s: float
    energy_mah: float
    hover_energy_mah: float
    recharge_s: float
    battery_at_takeoff_mah: float
    planned_energy_mah: float
    predicted_energy_mah: float | None
    pad: int


@dataclass(frozen=True)
class Outcome:
    """How a request ended; the times add up: delivery = ground wait + hover + flight + charging."""

    request: ER
    status: str
    reason: str | None
    message: str
    path: tuple[str, ...]
    legs: tuple[LegRecord, ...]
    delivery_s: float | None
    ground_wait_s: float
    hover_s: float
    flight_s: float
    charging_s: float
    energy_mah: float
    hovers: int


@dataclass(frozen=True)
class ScheduleEvent:
    """One decision or happening of the schedule, for review (recordings, reports).

    Kinds (:class:`~epds.core.events.EventKind`): ``reservation`` (a pad granted with a
    take-off time), ``takeoff_moved``, ``takeoff``, ``prediction``, ``hover_early`` (arrived
    before the pad was free), ``cleared`` (a holding drone may land), ``landed``, ``leave``
    (a stay ended), ``failed``.
    """

    time_s: float
    drone: int
    kind: EventKind
    text: str
    node: str | None = None
    pad: int | None = None


@dataclass(frozen=True)
class Reservation:
    """A ``pred_recharging`` pad interval reserved from an in-flight energy prediction."""

    node: str
    pad: int
    drone: int
    start_s: float
    end_s: float
    made_s: float


@dataclass(frozen=True)
class Forecast:
    """The predicted vbat for the rest of a segment, one value a ``period_s`` from ``made_s``."""

    drone: int
    made_s: float
    period_s: float
    vbat: np.ndarray


@dataclass(frozen=True)
class SimulationResult:
    approach: str
    network: str
    predictor: str | None
    backend: str
    outcomes: tuple[Outcome, ...]
    grants: tuple[Grant, ...]
    nodes: dict[str, Node]
    initial: InitialComposition
    summary: dict
    log: tuple[ScheduleEvent, ...] = ()
    reservations: tuple[Reservation, ...] = ()
    forecasts: tuple[Forecast, ...] = ()


def outcome(request: ER, path: tuple[str, ...], legs: tuple[LegRecord, ...], status: str, reason: str | None,
            message: str) -> Outcome:
    """How a request ended, its times summed over its legs (charging at intermediate stations
    only: the delivery ends at the last landing)."""
    delivery = legs[-1].landing_s - request.release_s if status == DELIVERED else None
    return Outcome(request, status, reason, message, path, legs, delivery,
                   sum((leg.takeoff_s - leg.ready_s for leg in legs), 0.0), sum((leg.hover_s for leg in legs), 0.0),
                   sum((leg.flight_s for leg in legs), 0.0), sum((leg.recharge_s for leg in legs[:-1]), 0.0),
                   sum((leg.energy_mah + leg.hover_energy_mah for leg in legs), 0.0),
                   sum(1 for leg in legs if leg.hover_s > 1e-9))


def prediction_warning(summary: dict) -> str | None:
    """The line a run prints when every prediction it made failed: the approach then planned by
    the no-prediction rule throughout, which its delivery figures alone do not show."""
    if not summary.get("all_predictions_failed"):
        return None
    return (f"all {summary['predictions']} energy predictions failed (the predictor gave no usable energy), so "
            "every segment fell back on the no-prediction rule; check the model")


TIMING_KEYS = ("planning_s", "scheduling_s", "prediction_s", "wall_s")
"""Summary values measured on the wall clock, which differ between identical runs: a run's
files and JSON hold them only when asked for (``--timings``)."""


def summarise(outcomes: Sequence[Outcome], *, planning_s: float, scheduling_s: float, prediction_s: float,
              predictions: int, failed_predictions: int, wall_s: float, events: int, late_predictions: int = 0,
              missed_predictions: int = 0) -> dict:
    """Averages over delivered requests; counts over all. Of the predictions: ``predictions``
    were made (``late_predictions`` of them after the share point, waiting for a full input
    window), ``failed_predictions`` of those gave nothing usable, and ``missed_predictions``
    segments landed before theirs was due. ``flown_stop_recharge_s`` is the recharge of a stop
    as flown (every landing that recharged), ``flown_recharge_per_flight_s`` those recharges
    over the flights that led to them."""
    delivered = [o for o in outcomes if o.status == DELIVERED]
    reasons: dict[str, int] = {}
    for o in outcomes:
        if o.status == FAILED:
            reasons[o.reason] = reasons.get(o.reason, 0) + 1

    def mean(values) -> float | None:
        values = list(values)
        return float(np.mean(values)) if values else None

    stops = [leg for o in outcomes for leg in o.legs if math.isfinite(leg.landing_s) and leg.recharge_s > 0]
    makespan = None
    if delivered:
        makespan = max(o.legs[-1].landing_s for o in delivered) - min(o.request.release_s for o in delivered)
    return {
        "requests": len(outcomes),
        "delivered": len(delivered),
        "failed": len(outcomes) - len(delivered),
        "failures": dict(sorted(reasons.items())),
        "average_delivery_s": mean(o.delivery_s for o in delivered),
        "average_ground_wait_s": mean(o.ground_wait_s for o in delivered),
        "average_hover_s": mean(o.hover_s for o in delivered),
        "average_flight_s": mean(o.flight_s for o in delivered),
        "average_charging_s": mean(o.charging_s for o in delivered),
        "makespan_s": makespan,
        "energy_mah": float(sum(o.energy_mah for o in outcomes)),
        "hovers": int(sum(o.hovers for o in outcomes)),
        "stops": len(stops),
        "flown_stop_recharge_s": mean(leg.recharge_s for leg in stops),
        "flown_recharge_per_flight_s": (sum(leg.recharge_s for leg in stops) / sum(leg.flight_s for leg in stops)
                                        if stops else None),
        "predictions": predictions,
        "failed_predictions": failed_predictions,
        "late_predictions": late_predictions,
        "missed_predictions": missed_predictions,
        "all_predictions_failed": predictions > 0 and failed_predictions == predictions,
        "planning_s": planning_s,
        "scheduling_s": scheduling_s,
        "prediction_s": prediction_s,
        "wall_s": wall_s,
        "events": events,
    }
