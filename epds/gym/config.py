"""The environment's parameters (``configs/gym.toml``) and its scenarios (``configs/gym/*.toml``),
validated on load."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from epds.composition.approaches import PLANNERS, Discipline, Regime
from epds.core.config import check_sections, check_value, field_values, read_section, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.limits import MAX_DRONES, MAX_NODES, MAX_PADS, MAX_RUN_S, MAX_SEED
from epds.core.paths import resolve, shipped

MAX_WAIT_S = 3_600.0
"""An hour: a longer wait on the ground is a typing slip."""


@dataclass(frozen=True)
class EnvSection:
    """The ``[env]`` section: the default scenario and how long an episode may run."""

    scenario: str = setting(str)
    max_steps_per_request: int = setting(int, minimum=1, maximum=100_000)


@dataclass(frozen=True)
class ActionsSection:
    """The ``[actions]`` section: the discrete waits and the continuous action's scale."""

    wait_bins_s: tuple[float, ...] = setting(list)
    max_wait_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_WAIT_S, unit="s")
    go_below_s: float = setting(float, minimum=0.0, maximum=MAX_WAIT_S, unit="s")


@dataclass(frozen=True)
class RewardSection:
    """The ``[reward]`` section: the prices of hovering and of failing."""

    hover_penalty_s_per_mah: float = setting(float, minimum=0.0, maximum=1e6)
    failure_penalty_s: float = setting(float, minimum=0.0, maximum=1e9, unit="s")


@dataclass(frozen=True)
class ObservationSizes:
    """The ``[observation]`` section: the sizes and scales of the fixed observation."""

    max_nodes: int = setting(int, minimum=1, maximum=MAX_NODES)
    max_pads: int = setting(int, minimum=1, maximum=MAX_PADS)
    max_holders: int = setting(int, minimum=0, maximum=64)
    vbat_samples: int = setting(int, minimum=1, maximum=1_000)
    time_scale_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=1e6, unit="s")
    vbat_center_v: float = setting(float, minimum=0.0, maximum=10.0, unit="V")
    vbat_scale_v: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=10.0, unit="V")
    clip: float = setting(float, minimum=1.0, maximum=1e6)


@dataclass(frozen=True)
class GymConfig(RewardSection, ActionsSection, EnvSection):
    """The validated ``configs/gym.toml``. Its bases name the sections last first: a dataclass
    takes its bases' fields from the last base on, so the fields keep the file's order."""

    observation: ObservationSizes
    source: str


@dataclass(frozen=True)
class Scenario:
    """What an episode flies: the network, its requests (``drones`` of them from ``seed``), the
    planner of their paths, the control center's information regime and its pad discipline."""

    network: str = setting(str)
    drones: int = setting(int, minimum=1, maximum=MAX_DRONES)
    seed: int = setting(int, minimum=0, maximum=MAX_SEED)
    planner: str = setting(str, choices=PLANNERS)
    regime: str = setting(str, choices=tuple(str(r) for r in Regime))
    discipline: str = setting(str, default=str(Discipline.FCFS), choices=tuple(str(d) for d in Discipline))
    model: str = setting(str, default="")
    stop_recharge_s: float | None = setting(float, default=None, minimum=1.0, maximum=MAX_RUN_S, unit="s")
    speed_mps: float | None = setting(float, default=None, minimum=0.0, exclusive_minimum=True, unit="m/s")
    dataset: str | None = setting(str, default=None)
    simulation_config: str | None = setting(str, default=None)
    source: str = "given"

    @property
    def approach(self) -> str:
        """The approach name of ``epds simulate`` that flies this scenario's plan unchanged."""
        if self.discipline == str(Discipline.FCFS):
            return f"{self.planner}/{self.regime}"
        return f"{self.planner}/{self.regime}/{self.discipline}"

    def with_values(self, **values: Any) -> Scenario:
        """The same scenario with some fields replaced (and checked)."""
        spec = spec_of(Scenario)
        for name, value in values.items():
            if name not in spec:
                raise ConfigError(f"'{name}' is not a scenario field; valid: {sorted(spec)}")
            if value is not None or spec[name].required:
                values[name] = check_value(value, spec[name], f"scenario field '{name}'")
        return replace(self, **values)


def load_gym_config(path: str | Path | None = None) -> GymConfig:
    """Read and validate the environment's parameters (default ``configs/gym.toml``)."""
    path = Path(path) if path is not None else shipped("configs", "gym.toml")
    raw = read_toml(path)
    where = str(path)
    check_sections(raw, ("env", "actions", "reward", "observation"), where)
    env = field_values(EnvSection, raw["env"], f"{where} [env]")
    actions = field_values(ActionsSection, raw["actions"], f"{where} [actions]")
    reward = field_values(RewardSection, raw["reward"], f"{where} [reward]")
    observation = read_section(ObservationSizes, raw["observation"], f"{where} [observation]")
    bins = _wait_bins(actions.pop("wait_bins_s"), f"{where} [actions] wait_bins_s")
    if actions["go_below_s"] >= actions["max_wait_s"]:
        raise ConfigError(f"{where} [actions]: go_below_s {actions['go_below_s']:g} s must be below max_wait_s "
                          f"{actions['max_wait_s']:g} s, else every continuous action takes off at once")
    return GymConfig(wait_bins_s=bins, observation=observation, source=where, **env, **actions, **reward)


def _wait_bins(values: list, where: str) -> tuple[float, ...]:
    """Waits of the discrete actions: one or more, rising, each checked as max_wait_s is."""
    wait = spec_of(ActionsSection)["max_wait_s"]
    bins = tuple(check_value(v, wait, f"{where}[{i}]") for i, v in enumerate(values))
    if not bins:
        raise ConfigError(f"{where} is empty; give one or more waits in seconds, e.g. [10.0, 60.0]")
    if any(b <= a for a, b in zip(bins, bins[1:])):
        raise ConfigError(f"{where} must rise strictly, got {list(bins)}; sort them and drop repeats")
    return bins


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (the ``[scenario]`` table of ``configs/gym/cbd7_10.toml``)."""
    path = Path(path)
    raw = read_toml(path)
    where = str(path)
    check_sections(raw, ("scenario",), where)
    return read_section(Scenario, raw["scenario"], f"{where} [scenario]", source=where)


def scenario_from(given: Scenario | str | Path | dict | None, config: GymConfig) -> Scenario:
    """The scenario an environment is made with: a :class:`Scenario`, a file, a table of
    fields over the default scenario's, or None for the default (``[env] scenario``)."""
    if isinstance(given, Scenario):
        return given
    if isinstance(given, (str, Path)):
        return load_scenario(given if Path(given).exists() else resolve(given))
    default = load_scenario(resolve(config.scenario))
    if given is None:
        return default
    if isinstance(given, dict):
        return default.with_values(**given)
    raise ConfigError(f"scenario must be a scenario file, a table of {sorted(f.name for f in fields(Scenario))} "
                      f"or a Scenario, not {type(given).__name__}")
