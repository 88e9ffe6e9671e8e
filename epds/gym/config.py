"""The environment's parameters (``configs/gym.toml``) and its scenarios (``configs/gym/*.toml``),
validated on load."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from epds.composition.approaches import PLANNERS, Regime
from epds.core.config import Field, check_section, check_sections, check_value, read_toml
from epds.core.errors import ConfigError
from epds.core.limits import MAX_DRONES, MAX_NODES, MAX_PADS, MAX_RUN_S, MAX_SEED
from epds.core.paths import resolve, shipped

MAX_WAIT_S = 3_600.0
"""An hour: a longer wait on the ground is a typing slip."""

_ENV = {
    "scenario": Field(str),
    "max_steps_per_request": Field(int, minimum=1, maximum=100_000),
}
_ACTIONS = {
    "wait_bins_s": Field(list),
    "max_wait_s": Field(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_WAIT_S, unit="s"),
    "go_below_s": Field(float, minimum=0.0, maximum=MAX_WAIT_S, unit="s"),
}
_REWARD = {
    "hover_penalty_s_per_mah": Field(float, minimum=0.0, maximum=1e6),
    "failure_penalty_s": Field(float, minimum=0.0, maximum=1e9, unit="s"),
}
_OBSERVATION = {
    "max_nodes": Field(int, minimum=1, maximum=MAX_NODES),
    "max_pads": Field(int, minimum=1, maximum=MAX_PADS),
    "max_holders": Field(int, minimum=0, maximum=64),
    "vbat_samples": Field(int, minimum=1, maximum=1_000),
    "time_scale_s": Field(float, minimum=0.0, exclusive_minimum=True, maximum=1e6, unit="s"),
    "vbat_center_v": Field(float, minimum=0.0, maximum=10.0, unit="V"),
    "vbat_scale_v": Field(float, minimum=0.0, exclusive_minimum=True, maximum=10.0, unit="V"),
    "clip": Field(float, minimum=1.0, maximum=1e6),
}
_SCENARIO = {
    "network": Field(str),
    "drones": Field(int, minimum=1, maximum=MAX_DRONES),
    "seed": Field(int, minimum=0, maximum=MAX_SEED),
    "planner": Field(str, choices=PLANNERS),
    "regime": Field(str, choices=tuple(str(r) for r in Regime)),
    "model": Field(str, required=False, default=""),
    "stop_recharge_s": Field(float, minimum=1.0, maximum=MAX_RUN_S, required=False, default=None, unit="s"),
    "speed_mps": Field(float, minimum=0.0, exclusive_minimum=True, required=False, default=None, unit="m/s"),
    "dataset": Field(str, required=False, default=None),
    "simulation_config": Field(str, required=False, default=None),
}


@dataclass(frozen=True)
class ObservationSizes:
    """The ``[observation]`` section: the sizes and scales of the fixed observation."""

    max_nodes: int
    max_pads: int
    max_holders: int
    vbat_samples: int
    time_scale_s: float
    vbat_center_v: float
    vbat_scale_v: float
    clip: float


@dataclass(frozen=True)
class GymConfig:
    """The validated ``configs/gym.toml``."""

    scenario: str
    max_steps_per_request: int
    wait_bins_s: tuple[float, ...]
    max_wait_s: float
    go_below_s: float
    hover_penalty_s_per_mah: float
    failure_penalty_s: float
    observation: ObservationSizes
    source: str


@dataclass(frozen=True)
class Scenario:
    """What an episode flies: the network, its requests (``drones`` of them from ``seed``), the
    planner of their paths and the control center's information regime."""

    network: str
    drones: int
    seed: int
    planner: str
    regime: str
    model: str = ""
    stop_recharge_s: float | None = None
    speed_mps: float | None = None
    dataset: str | None = None
    simulation_config: str | None = None
    source: str = "given"

    @property
    def approach(self) -> str:
        """The approach name of ``epds simulate`` that flies this scenario's plan unchanged."""
        return f"{self.planner}/{self.regime}"

    def with_values(self, **values: Any) -> Scenario:
        """The same scenario with some fields replaced (and checked)."""
        for name, value in values.items():
            if name not in _SCENARIO:
                raise ConfigError(f"'{name}' is not a scenario field; valid: {sorted(_SCENARIO)}")
            if value is not None or _SCENARIO[name].required:
                values[name] = check_value(value, _SCENARIO[name], f"scenario field '{name}'")
        return replace(self, **values)


def load_gym_config(path: str | Path | None = None) -> GymConfig:
    """Read and validate the environment's parameters (default ``configs/gym.toml``)."""
    path = Path(path) if path is not None else shipped("configs", "gym.toml")
    raw = read_toml(path)
    where = str(path)
    check_sections(raw, ("env", "actions", "reward", "observation"), where)
    env = check_section(raw["env"], _ENV, f"{where} [env]")
    actions = check_section(raw["actions"], _ACTIONS, f"{where} [actions]")
    reward = check_section(raw["reward"], _REWARD, f"{where} [reward]")
    observation = ObservationSizes(**check_section(raw["observation"], _OBSERVATION, f"{where} [observation]"))
    bins = _wait_bins(actions.pop("wait_bins_s"), f"{where} [actions] wait_bins_s")
    if actions["go_below_s"] >= actions["max_wait_s"]:
        raise ConfigError(f"{where} [actions]: go_below_s {actions['go_below_s']:g} s must be below max_wait_s "
                          f"{actions['max_wait_s']:g} s, else every continuous action takes off at once")
    return GymConfig(wait_bins_s=bins, observation=observation, source=where, **env, **actions, **reward)


def _wait_bins(values: list, where: str) -> tuple[float, ...]:
    """Waits of the discrete actions: one or more, positive, rising."""
    spec = Field(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_WAIT_S, unit="s")
    bins = tuple(check_value(v, spec, f"{where}[{i}]") for i, v in enumerate(values))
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
    return Scenario(source=where, **check_section(raw["scenario"], _SCENARIO, f"{where} [scenario]"))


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
