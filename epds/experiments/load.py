"""Load, beyond the paper: where each new approach's advantage over A* and EPDS starts and ends.

Load is drones per pad: a point flies ``drones_for(pads, drones_per_pad)`` drones, one request
each, on one network, with A* (landing report), EPDS and ``[load] new_approaches`` on the same
requests and replayed flights (:func:`epds.experiments.delivery.compare`). A new approach's
reduction against each baseline is paired by seed. Its advantage *starts* at the lightest load
whose 95 % interval of the reduction lies wholly above zero, and *ends* at the last load of the
unbroken run of such loads from there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from epds.experiments import delivery

LOAD_NAMES = ("network", "drones_per_pad")
LOAD_BASELINES = ("astar", "epds")
"""The paper's A* (landing report) and EPDS, the rows every new approach is set against."""


def drones_for(pads: int, drones_per_pad: float) -> int:
    """The drones of a load: drones per pad times the network's pads, rounded half up, at least one.

    >>> drones_for(53, 0.5), drones_for(10, 0.5), drones_for(10, 0.01)
    (27, 5, 1)
    """
    return max(1, math.floor(pads * drones_per_pad + 0.5))


def load_variants(grid: dict) -> tuple[str, ...]:
    """The baselines, then ``[load] new_approaches``."""
    return LOAD_BASELINES + tuple(grid["new_approaches"])


def load_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    """Every variant flown at one network and load for one seed."""
    p = unit["params"]
    run_settings = delivery.settings().with_values(seed=unit["seed"])
    net = delivery.network(context, p["network"], run_settings)
    pads = sum(net.pad_count(node) for node in net.nodes)
    result, timing = delivery.compare(context, p["network"], drones_for(pads, p["drones_per_pad"]), unit["seed"],
                                      load_variants(context["config"]["load"]),
                                      predictor=delivery.scheduler_predictor(context))
    return {**result, "pads": pads}, timing


def load_rows(records: list[dict], grid: dict) -> list[dict]:
    """Delivery time per network, load and variant, with each reduction against A* and EPDS."""
    rows = delivery.delivery_rows(records, LOAD_NAMES, load_variants(grid), LOAD_BASELINES)
    drones = {tuple(r["params"][n] for n in LOAD_NAMES): r["result"]["drones"] for r in records}
    return [{**row, "drones": drones[(row["network"], row["drones_per_pad"])]} for row in rows]


def advantage_span(rows: Sequence[dict], network: str, variant: str, baseline: str) -> tuple[float, float] | None:
    """The loads (drones per pad) where ``variant``'s advantage over ``baseline`` starts and ends:
    the lightest whose reduction's 95 % interval lies wholly above zero, and the last of the
    unbroken run of such loads from it; None where no load has one.

    >>> rows = [{"network": "n", "variant": "v", "drones_per_pad": x, "reduction_vs_astar_pct_low": low}
    ...         for x, low in ((0.5, -1.0), (1.0, 0.5), (2.0, 2.0), (4.0, -0.1), (8.0, 3.0))]
    >>> advantage_span(rows, "n", "v", "astar")
    (1.0, 2.0)
    """
    column = f"reduction_vs_{baseline}_pct_low"
    chosen = sorted((r for r in rows if r["network"] == network and r["variant"] == variant),
                    key=lambda r: r["drones_per_pad"])
    significant = [r["drones_per_pad"] for r in chosen if r.get(column) is not None and r[column] > 0.0]
    if not significant:
        return None
    loads = [r["drones_per_pad"] for r in chosen]
    start = loads.index(significant[0])
    end = start
    while end + 1 < len(loads) and loads[end + 1] in significant:
        end += 1
    return loads[start], loads[end]


def spans(rows: Sequence[dict], grid: dict) -> list[dict]:
    """Per network, new approach and baseline: where the advantage starts and ends (None: nowhere)."""
    found = []
    for network in dict.fromkeys(r["network"] for r in rows):
        for variant in grid["new_approaches"]:
            for baseline in LOAD_BASELINES:
                span = advantage_span(rows, network, variant, baseline)
                found.append({"network": network, "variant": variant, "baseline": baseline,
                              "starts": span[0] if span else None, "ends": span[1] if span else None})
    return found
