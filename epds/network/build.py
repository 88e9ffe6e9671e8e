"""A network by name: the one dispatcher over the network kinds, generated cities and skyway
files, above them all so that none of them imports it."""

from __future__ import annotations

from epds.core.errors import ConfigError
from epds.core.paths import resolve
from epds.definitions import DroneSpec
from epds.network.cities import city_geometry, load_city_settings
from epds.network.graph import SkywayNetwork
from epds.network.kinds import cbd7, cbd36, full, random_geometric
from epds.network.measurements import Measurements
from epds.network.names import network_file, parse_network_name
from epds.network.segments import generated
from epds.network.settings import NetworkSettings, load_network_settings
from epds.network.sites import Corridor, Site
from epds.network.skyway_files import read_skyway


def skyway_geometry(spec: str, settings: NetworkSettings) -> tuple[str, list[Site], list[Corridor]]:
    """The name, sites and corridors of a ``city:`` or file network name."""
    kind, count, seed = parse_network_name(spec)
    city = load_city_settings(resolve(settings.city))
    if kind == "city":
        seed = city.seed if seed is None else seed
        sites, corridors = city_geometry(count, seed, city, settings)
        return f"city:{count}:{seed}", sites, corridors
    path = network_file(spec)
    if path is None:
        raise ConfigError(f"network '{spec}' is neither a city nor a skyway file; use city:N[:SEED] or file:PATH")
    sites, corridors = read_skyway(path, city, settings)
    return f"file:{path}", sites, corridors


def build_network(spec: str, drone: DroneSpec, measurements: Measurements,
                  settings: NetworkSettings | None = None) -> SkywayNetwork:
    """A network by name: ``cbd7``, ``cbd36``, ``full:N``, ``random:N[:SEED]``, ``city:N[:SEED]``
    or ``file:PATH``.

    >>> from epds.network import load_measurements
    >>> from epds.simulation import load_settings
    >>> s = load_settings()
    >>> net = build_network("cbd7", s.drone, load_measurements(s.dataset, s.drone), s.network)
    >>> len(net.nodes), net.graph.number_of_edges()
    (7, 24)
    """
    settings = settings or load_network_settings()
    kind, count, seed = parse_network_name(spec)
    if kind == "cbd7":
        return cbd7(drone, measurements, settings)
    if kind == "cbd36":
        return cbd36(drone, measurements, settings)
    if kind == "full":
        return full(count, drone, measurements, settings)
    if kind in ("city", "file"):
        name, sites, corridors = skyway_geometry(spec, settings)
        return generated(name, sites, corridors, drone, measurements, settings)
    return random_geometric(count, settings.random_seed if seed is None else seed, drone, measurements, settings)
