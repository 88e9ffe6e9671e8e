"""Physics-based skyway simulator: Crazyflie-like quadrotors over a city mesh in PyBullet.

The names below load on first use: a delivery scenario (by file or shipped name) flown in
physics with the scheduler, as ``skysim run`` does.

>>> from skysim import load_scenario
>>> load_scenario("demo").drones
10
"""

from epds import __version__
from epds.core.exports import lazy_exports

_EXPORTS = {
    "load_scenario": "skysim.operation.scenario",
    "find_scenario": "skysim.operation.scenario",
    "run_scenario": "skysim.operation.run",
    "comparison_rows": "skysim.operation.report",
    "format_table": "skysim.operation.report",
}

__all__ = ["__version__", *_EXPORTS]

__getattr__ = lazy_exports("skysim", _EXPORTS)
