"""Composing drone services (the paper's section "EPDS Composite Service Optimization").

- :mod:`~epds.composition.approaches`: the approaches (a planner, an information regime and a
  pad discipline);
- :mod:`~epds.composition.initial`: the initial FCFS composition (Algorithm 2, lines 1-9);
- :mod:`~epds.composition.control_center`: pad reservations and take-off times as the
  schedule executes (Algorithm 2, lines 10-16);
- :mod:`~epds.composition.predictors`: the energy prediction as the scheduler sees it.
"""

from epds.composition.approaches import (
    ALIASES,
    APPROACHES,
    EVERY_APPROACH,
    PLANNERS,
    PRIORITY_APPROACHES,
    REASON_CRASH,
    REASON_INVALID,
    REASON_NO_DRONE,
    REASON_PAYLOAD,
    REASON_UNREACHABLE,
    Approach,
    Discipline,
    Regime,
    approach,
    regime,
)
from epds.composition.control_center import Changes, ControlCenter, Grant
from epds.composition.initial import (
    Failure,
    InitialComposition,
    classify,
    compose,
    fcfs_key,
    initial_composition,
    plan_one,
    plan_requests,
    replan,
)
from epds.composition.predictors import (
    EcpSegmentPredictor,
    RecordedEnergyPredictor,
    SegmentInfo,
    SegmentMeanPredictor,
    SegmentPredictor,
    load_ecp_predictor,
    usable_energy,
)

__all__ = [
    "ALIASES", "APPROACHES", "EVERY_APPROACH", "PLANNERS", "PRIORITY_APPROACHES", "Approach", "Discipline",
    "REASON_CRASH", "REASON_INVALID", "REASON_NO_DRONE",
    "REASON_PAYLOAD", "REASON_UNREACHABLE", "Changes",
    "ControlCenter", "EcpSegmentPredictor", "Failure", "Grant", "InitialComposition", "RecordedEnergyPredictor",
    "Regime", "SegmentInfo", "SegmentMeanPredictor", "SegmentPredictor", "approach", "classify", "compose", "fcfs_key",
    "initial_composition", "load_ecp_predictor", "plan_one", "plan_requests", "regime", "replan", "usable_energy",
]
