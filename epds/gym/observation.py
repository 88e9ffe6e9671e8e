"""The observation: a fixed-size vector of what the control center knows at a decision.

Three blocks, in this order (times in units of ``time_scale_s``, every value clipped to
``[-clip, clip]``; sizes from ``configs/gym.toml [observation]``):

1. the deciding drone, :data:`DRONE_FEATURES`:
   ``planned`` (1 at the control center's planned take-off, 0 when asked early),
   ``plan_wait`` (planned take-off - now), ``ready_for`` (now - the time it became ready),
   ``since_release`` (now - its request's release), ``flight`` (the network's flight time to
   its next node), ``battery`` (its charge over the capacity), ``segment_energy`` (the
   segment's planned energy over the capacity), ``leg_share`` (legs flown over its path's
   legs), ``legs_left`` (legs to go over ``max_nodes``), ``done_share`` (requests ended
   over all);
2. the network's pads, ``max_nodes`` x ``max_pads`` x :data:`PAD_FEATURES` (nodes in the
   network's order, pads by number, absent ones all zero):
   ``exists``, ``occupied`` (a drone is on it now), ``stays`` (stays on its timeline not yet
   ended, over 4), ``free_known`` (its availability is known), ``free_in`` (when it is free
   after all its reservations - now, 0 if free or unknown), ``free_halfwidth`` (half the
   width of that time's interval where the predictor gives one, else 0), ``next_node`` (the
   pad is at the deciding drone's next node), ``own_pad`` (the deciding drone's reservation
   is on it);
3. the drones in flight that hold a pad at the deciding drone's next node, soonest planned
   landing first, ``max_holders`` x (:data:`HOLDER_FEATURES` + ``vbat_samples``):
   ``present``, ``predicted`` (its energy has been predicted), ``predicted_energy`` (that
   prediction over the capacity), ``to_landing`` (its planned landing - now), ``in_flight``
   (now - its take-off), then its last ``vbat_samples`` vbat readings, oldest first, as
   ``(vbat - vbat_center_v) / vbat_scale_v`` (0 where the segment has fewer).
"""

from __future__ import annotations

import math

import numpy as np

from epds.core.errors import ConfigError
from epds.gym.config import ObservationSizes
from epds.gym.decisions import Decision, SteppedScheduler
from epds.definitions import RECHARGING

DRONE_FEATURES = ("planned", "plan_wait", "ready_for", "since_release", "flight", "battery", "segment_energy",
                  "leg_share", "legs_left", "done_share")
PAD_FEATURES = ("exists", "occupied", "stays", "free_known", "free_in", "free_halfwidth", "next_node", "own_pad")
HOLDER_FEATURES = ("present", "predicted", "predicted_energy", "to_landing", "in_flight")
STAYS_SCALE = 4.0
"""The ``stays`` count is divided by this (a pad rarely holds more stays ahead)."""


def observation_size(sizes: ObservationSizes) -> int:
    return (len(DRONE_FEATURES) + sizes.max_nodes * sizes.max_pads * len(PAD_FEATURES)
            + sizes.max_holders * (len(HOLDER_FEATURES) + sizes.vbat_samples))


def check_network_fits(network, sizes: ObservationSizes, where: str) -> None:
    """The network's nodes and pads fit the observation's sizes."""
    nodes = list(network.nodes)
    pads = max(network.pad_count(n) for n in nodes)
    if len(nodes) > sizes.max_nodes or pads > sizes.max_pads:
        raise ConfigError(f"network {network.name} has {len(nodes)} nodes with up to {pads} pads, more than the "
                          f"observation holds ({sizes.max_nodes} nodes, {sizes.max_pads} pads); raise max_nodes and "
                          f"max_pads in {where} [observation]")


class Encoder:
    """Writes the observation of a decision from the scheduler's state."""

    def __init__(self, sizes: ObservationSizes, network):
        self.sizes = sizes
        self.nodes = list(network.nodes)
        self.size = observation_size(sizes)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.size, dtype=np.float32)

    def encode(self, run: SteppedScheduler, decision: Decision) -> np.ndarray:
        sizes, tau = self.sizes, self.sizes.time_scale_s
        now = decision.time_s
        drone = run.drones[decision.drone]
        u, v = drone.segment
        capacity = run.settings.drone.capacity_mah
        speed = run.settings.speed_mps
        done = sum(1 for d in run.drones.values() if d.done) + len(run.initial.failures)
        total = len(run.drones) + len(run.initial.failures)
        legs = len(drone.path) - 1
        values = [
            float(decision.planned), (drone.takeoff_s - now) / tau, (now - drone.ready_s) / tau,
            (now - drone.request.release_s) / tau, run.network.flight_s(u, v, speed) / tau,
            drone.battery_mah / capacity, run.network.energy_mah(u, v, speed, drone.request.payload_g) / capacity,
            drone.leg / legs, (legs - drone.leg) / sizes.max_nodes, done / total,
        ]
        own = run.center.nodes[v].find(drone.id)
        for name in self.nodes[:sizes.max_nodes]:
            node = run.center.nodes[name]
            for pad in range(sizes.max_pads):
                if pad >= node.pad_count:
                    values.extend([0.0] * len(PAD_FEATURES))
                    continue
                values.extend(self._pad(node, pad, now, name == v, own is not None and name == v and own[0] == pad,
                                        run.halfwidths))
        values.extend([0.0] * ((sizes.max_nodes - len(self.nodes)) * sizes.max_pads * len(PAD_FEATURES)))
        values.extend(self._holders(run, v, now, capacity))
        out = np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0, posinf=sizes.clip, neginf=-sizes.clip)
        return np.clip(out, -sizes.clip, sizes.clip).astype(np.float32)

    def _pad(self, node, pad: int, now: float, next_node: bool, own_pad: bool,
             halfwidths: dict[int, float]) -> list[float]:
        tau = self.sizes.time_scale_s
        timeline = node.status[pad]
        occupied = any(i.status == RECHARGING and i.covers(now) for i in timeline)
        stays = sum(1 for i in timeline if i.end_s is None or i.end_s > now)
        free = node.pad_free_from(pad)
        known = free is not None
        free_in = max(free - now, 0.0) / tau if known and math.isfinite(free) else 0.0
        halfwidth = halfwidths.get(timeline[-1].drone, 0.0) / tau if timeline and known else 0.0
        return [1.0, float(occupied), stays / STAYS_SCALE, float(known), free_in, halfwidth, float(next_node),
                float(own_pad)]

    def _holders(self, run: SteppedScheduler, node: str, now: float, capacity: float) -> list[float]:
        sizes, tau = self.sizes, self.sizes.time_scale_s
        holders = []
        for drone_id, booking in run.center.bookings.items():
            if booking.airborne and booking.request.node == node:
                interval = run.center.nodes[node].interval(drone_id)
                holders.append((interval.start_s, drone_id))
        values: list[float] = []
        for _, drone_id in sorted(holders)[:sizes.max_holders]:
            other = run.drones[drone_id]
            predicted = other.predicted_mah
            departed = run.backend.departure_s(drone_id)
            u, v = other.segment
            landing = (departed if departed is not None else other.takeoff_s) + run.network.flight_s(
                u, v, run.settings.speed_mps)
            values.extend([1.0, float(predicted is not None), (predicted or 0.0) / capacity, (landing - now) / tau,
                           (now - (departed if departed is not None else now)) / tau])
            values.extend(self._vbat(run, drone_id))
        missing = sizes.max_holders - len(values) // (len(HOLDER_FEATURES) + sizes.vbat_samples)
        values.extend([0.0] * (missing * (len(HOLDER_FEATURES) + sizes.vbat_samples)))
        return values

    def _vbat(self, run: SteppedScheduler, drone_id: int) -> list[float]:
        sizes = self.sizes
        try:
            vbat = np.asarray(run.backend.telemetry(drone_id).get("vbat", ()), dtype=float)[-sizes.vbat_samples:]
        except (KeyError, ValueError):
            vbat = np.zeros(0)
        scaled = [(x - sizes.vbat_center_v) / sizes.vbat_scale_v for x in vbat]
        return [0.0] * (sizes.vbat_samples - len(scaled)) + scaled
