"""Which drone flies: an airframe, the decks it carries and its cell (``assets/drones/builds.toml``).

The paper's drones are Crazyflie 2.1s with a Lighthouse positioning deck and a Qi charging
deck; the public Crazyflie 2.0 battery flights carried three other decks. A deck is a part
with a mass and a current draw, and a build lists its decks by name. Both sides read builds
here: the simulator adds the decks to its airframe (:mod:`skysim.vehicle.build`) and
electronics (:func:`skysim.energy.power.build_power`), and the pads' charger and the planner
take the on-pad load from the same numbers.

>>> build = load_build("cf21_bare")
>>> build.deck_mass_g, build.deck_current_a
(0.0, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from epds.core.cell import load_cell_params
from epds.core.config import check_section, read_section, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.paths import shipped

BUILDS_FILE = ("assets", "drones", "builds.toml")


@dataclass(frozen=True)
class _BuildsFile:
    """The file's top level: the default build's name, the decks and the builds by name."""

    default: str = setting(str)
    decks: dict = setting(dict)
    builds: dict = setting(dict)


@dataclass(frozen=True)
class Deck:
    """An expansion deck: what it weighs and what it draws from the battery."""

    name: str
    mass_g: float = setting(float, minimum=0.0, maximum=15.0, unit="g")
    current_a: float = setting(float, minimum=0.0, maximum=1.0, unit="A")
    source: str = setting(str)


@dataclass(frozen=True)
class Build:
    """A drone as flown: its airframe's URDF, its decks and its cell parameter file."""

    name: str
    description: str = setting(str)
    airframe: str = setting(str)
    decks: tuple[Deck, ...] = setting(list)
    """Named in the file, the decks themselves here."""
    cell: str = setting(str)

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
    file = read_section(_BuildsFile, read_toml(path), where)
    decks = {name: read_section(Deck, raw, f"{where} [decks.{name}]", name=name) for name, raw in file.decks.items()}
    builds = {}
    for name, raw in file.builds.items():
        build = check_section(raw, spec_of(Build), f"{where} [builds.{name}]")
        unknown = [d for d in build["decks"] if d not in decks]
        if unknown:
            raise ConfigError(f"{where} [builds.{name}]: decks {unknown} are not defined; "
                              f"define them under [decks.NAME] or use one of {sorted(decks)}")
        builds[name] = Build(name=name, **build | {"decks": tuple(decks[d] for d in build["decks"])})
    if file.default not in builds:
        raise ConfigError(f"{where}: default build '{file.default}' is not one of {sorted(builds)}")
    return file.default, builds


def load_build(name: str | None = None, path: str | Path | None = None) -> Build:
    """The build called ``name`` (default: the file's default, the paper's drone)."""
    default, builds = load_builds(path)
    name = default if name is None else name
    if name not in builds:
        raise ConfigError(f"drone build '{name}' is unknown; use one of {sorted(builds)} (assets/drones/builds.toml)")
    return builds[name]


def checked_cell_file(path: str | Path) -> Path:
    """``path`` made absolute, once read and checked as cell parameters, so that a bad file stops
    a command before anything flies, and the path means the same file in a worker process."""
    path = Path(path).absolute()
    load_cell_params(path)
    return path


def with_cell(build: Build, path: str | Path | None) -> Build:
    """``build`` flying the cell parameter file ``path`` instead of its own (a user's calibrated
    pack, ``--cell``), its airframe and decks unchanged; None keeps its own cell."""
    if path is None:
        return build
    return replace(build, cell=str(checked_cell_file(path)))
