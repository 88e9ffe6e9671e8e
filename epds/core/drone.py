"""Which drone flies: an airframe, the decks it carries and its cell (``assets/drones/builds.toml``).

The paper's drones are Crazyflie 2.1s with a Lighthouse positioning deck and a Qi charging
deck; the public Crazyflie 2.0 battery flights carried three other decks. A deck is a part
with a mass and a current draw, and a build lists its decks by name. Both sides read builds
here: the simulator adds the decks to its airframe and electronics
(:mod:`skysim.vehicle.build`), and the pads' charger and the planner take the on-pad load
from the same numbers.

>>> build = load_build("cf21_bare")
>>> build.deck_mass_g, build.deck_current_a
(0.0, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from epds.core.config import Field, check_section, read_toml
from epds.core.errors import ConfigError
from epds.core.paths import shipped

BUILDS_FILE = ("assets", "drones", "builds.toml")

_DECK_SPEC = {
    "mass_g": Field(float, minimum=0.0, maximum=15.0, unit="g"),
    "current_a": Field(float, minimum=0.0, maximum=1.0, unit="A"),
    "source": Field(str),
}
_BUILD_SPEC = {
    "description": Field(str),
    "airframe": Field(str),
    "decks": Field(list),
    "cell": Field(str),
}
_FILE_SPEC = {"default": Field(str), "decks": Field(dict), "builds": Field(dict)}


@dataclass(frozen=True)
class Deck:
    """An expansion deck: what it weighs and what it draws from the battery."""

    name: str
    mass_g: float
    current_a: float
    source: str


@dataclass(frozen=True)
class Build:
    """A drone as flown: its airframe's URDF, its decks and its cell parameter file."""

    name: str
    description: str
    airframe: str
    decks: tuple[Deck, ...]
    cell: str

    @property
    def deck_mass_g(self) -> float:
        return float(sum(d.mass_g for d in self.decks))

    @property
    def deck_current_a(self) -> float:
        return float(sum(d.current_a for d in self.decks))

    def airframe_path(self) -> Path:
        return shipped("assets", "drones", self.airframe)

    def cell_path(self) -> Path:
        return shipped(*Path(self.cell).parts)


def load_builds(path: str | Path | None = None) -> tuple[str, dict[str, Build]]:
    """The default build's name and every build in the file, validated."""
    path = Path(path) if path is not None else shipped(*BUILDS_FILE)
    where = str(path)
    values = check_section(read_toml(path), _FILE_SPEC, where)
    decks = {}
    for name, raw in values["decks"].items():
        deck = check_section(raw, _DECK_SPEC, f"{where} [decks.{name}]")
        decks[name] = Deck(name, deck["mass_g"], deck["current_a"], deck["source"])
    builds = {}
    for name, raw in values["builds"].items():
        build = check_section(raw, _BUILD_SPEC, f"{where} [builds.{name}]")
        unknown = [d for d in build["decks"] if d not in decks]
        if unknown:
            raise ConfigError(f"{where} [builds.{name}]: decks {unknown} are not defined; "
                              f"define them under [decks.NAME] or use one of {sorted(decks)}")
        builds[name] = Build(name, build["description"], build["airframe"],
                             tuple(decks[d] for d in build["decks"]), build["cell"])
    if values["default"] not in builds:
        raise ConfigError(f"{where}: default build '{values['default']}' is not one of {sorted(builds)}")
    return values["default"], builds


def load_build(name: str | None = None, path: str | Path | None = None) -> Build:
    """The build called ``name`` (default: the file's default, the paper's drone)."""
    default, builds = load_builds(path)
    name = default if name is None else name
    if name not in builds:
        raise ConfigError(f"drone build '{name}' is unknown; use one of {sorted(builds)} (assets/drones/builds.toml)")
    return builds[name]
