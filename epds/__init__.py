"""Energy-predictive drone service planning: skyway network, planners, prediction, composition.

This package knows nothing of the physics engine; it talks to flights through the
flight-backend protocol only. The names below are what a script or notebook needs; they load
on first use, so ``import epds`` stays light.

>>> from epds import run_simulation
>>> result = run_simulation(network="cbd7", drones=5, approach_name="astar")
>>> result.summary["delivered"]
5
"""

from epds.core.exports import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "run_simulation": "epds.simulation",
    "simulate": "epds.simulation",
    "SimulationResult": "epds.simulation.results",
    "load_settings": "epds.simulation.settings",
    "load_network": "epds.simulation.settings",
    "load_ecp_predictor": "epds.composition.predictors",
    "APPROACHES": "epds.composition",
    "shipped": "epds.core.paths",
    "SkywayError": "epds.core.errors",
}

__all__ = ["__version__", *_EXPORTS]

__getattr__ = lazy_exports("epds", _EXPORTS)
