"""Skyway networks: rooftop nodes with pads, and directed segments with time and energy.

Networks by name (:func:`build_network`): ``cbd7``, ``cbd36``, ``full:N``, ``random:N[:SEED]``
(:mod:`~epds.network.kinds`), ``city:N[:SEED]`` (a city-sized skyway,
:mod:`~epds.network.cities`) and ``file:PATH`` (a skyway read from a GeoJSON or CSV file,
:mod:`~epds.network.skyway_files`, also named by a path ending in .geojson, .json or .csv).
Every one takes its segments' times and energies from :func:`~epds.network.segments.assemble`.

From the bottom up: ``settings`` (the ``[network]`` and ``[flight]`` sections), ``sites``
(rooftop sites and corridors), ``measurements`` (the dataset's recorded segments), ``graph``
(:class:`SkywayNetwork` and its derived tables), ``segments`` (every segment's time and
energy), ``names`` (network names parsed), ``kinds``, ``cities``, ``skyway_files``, ``build``
(the dispatcher above them) and ``cli`` (``epds city``). The names below load on first use.
"""

from epds.core.exports import lazy_exports

_EXPORTS = {
    "NetworkSettings": "epds.network.settings",
    "load_network_settings": "epds.network.settings",
    "network_settings": "epds.network.settings",
    "Corridor": "epds.network.sites",
    "Site": "epds.network.sites",
    "gabriel_pairs": "epds.network.sites",
    "level_corridor": "epds.network.sites",
    "Measurements": "epds.network.measurements",
    "RecordedSegment": "epds.network.measurements",
    "load_measurements": "epds.network.measurements",
    "SkywayNetwork": "epds.network.graph",
    "Reference": "epds.network.segments",
    "assemble": "epds.network.segments",
    "best_match": "epds.network.segments",
    "cosine_similarity": "epds.network.segments",
    "generated": "epds.network.segments",
    "layout_sites": "epds.network.segments",
    "NETWORK_KINDS": "epds.network.names",
    "SKYWAY_FILE_SUFFIXES": "epds.network.names",
    "network_file": "epds.network.names",
    "parse_network_name": "epds.network.names",
    "cbd7": "epds.network.kinds",
    "cbd36": "epds.network.kinds",
    "cbd36_sites": "epds.network.kinds",
    "full": "epds.network.kinds",
    "random_geometric": "epds.network.kinds",
    "CitySettings": "epds.network.cities",
    "city_geometry": "epds.network.cities",
    "load_city_settings": "epds.network.cities",
    "CSV_COLUMNS": "epds.network.skyway_files",
    "read_skyway": "epds.network.skyway_files",
    "write_skyway": "epds.network.skyway_files",
    "build_network": "epds.network.build",
    "skyway_geometry": "epds.network.build",
}

__all__ = [*_EXPORTS]

__getattr__ = lazy_exports("epds.network", _EXPORTS)
