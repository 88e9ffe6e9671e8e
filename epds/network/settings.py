"""The network generators' parameters: the ``[network]`` and ``[flight]`` sections of
``configs/simulation.toml``, checked on load."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from epds.core.config import check_section, read_section, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.flight_plan import PlanSettings, load_plan_settings
from epds.core.paths import resolve, shipped


@dataclass(frozen=True)
class NetworkSettings:
    """The ``[network]`` and ``[flight]`` sections of ``configs/simulation.toml``."""

    cbd36_ground: tuple[float, float, float, float] = setting(list)
    cbd36_nodes: int = setting(int, minimum=8, maximum=500)
    cbd36_seed: int = setting(int, minimum=0)
    min_spacing_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    max_segment_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    roof_min_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    roof_max_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    two_pad_share: float = setting(float, minimum=0.0, maximum=1.0)
    clearance_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    random_density_per_m2: float = setting(float, minimum=0.0, exclusive_minimum=True)
    random_radius_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    random_seed: int = setting(int, minimum=0)
    kinematics: PlanSettings
    city: str = setting(str, default="assets/cities/city.toml")
    """The city generator's parameter file (:func:`epds.network.cities.load_city_settings`)."""


@dataclass(frozen=True)
class _FlightSection:
    """The ``[flight]`` section: the flight plan file every segment's kinematics come from."""

    plan: str = setting(str)


def network_settings(network: dict, flight: dict, where: str) -> NetworkSettings:
    """Validate the ``[network]`` and ``[flight]`` tables."""
    values = check_section(network, spec_of(NetworkSettings), f"{where} [network]")
    ground = values["cbd36_ground"]
    if len(ground) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in ground):
        raise ConfigError(f"{where} [network] cbd36_ground must be [xmin, xmax, ymin, ymax], got {ground!r}")
    xmin, xmax, ymin, ymax = (float(v) for v in ground)
    if xmin >= xmax or ymin >= ymax:
        raise ConfigError(f"{where} [network] cbd36_ground {ground} is empty; use xmin < xmax, ymin < ymax")
    if values["roof_min_m"] > values["roof_max_m"]:
        raise ConfigError(f"{where} [network] roof_min_m is above roof_max_m; swap them")
    values["cbd36_ground"] = (xmin, xmax, ymin, ymax)
    plan = read_section(_FlightSection, flight, f"{where} [flight]").plan
    return NetworkSettings(kinematics=load_plan_settings(resolve(plan)), **values)


def load_network_settings(path: str | Path | None = None) -> NetworkSettings:
    path = Path(path) if path is not None else shipped("configs", "simulation.toml")
    raw = read_toml(path)
    for section in ("network", "flight"):
        if section not in raw:
            raise ConfigError(f"{path}: missing section [{section}]")
    return network_settings(raw["network"], raw["flight"], str(path))
