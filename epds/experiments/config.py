"""``configs/experiments.toml``: the experiments' seeds, points and the paper's figures.

Every field is checked on load (type, range, list contents) so that a typo fails with the
file and the field named, before any work starts. ``[quick.<section>]`` tables replace
fields for ``--quick``; :func:`digest` fingerprints the values a run uses, which is what
marks an output folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from epds.core.file_io import digest_of
from epds.core.config import Field, check_section, check_value, read_toml
from epds.core.errors import ConfigError
from epds.core.limits import MAX_RUN_S
from epds.composition.approaches import PLANNERS, Discipline, approach
from epds.network import parse_network_name
from epds.core.paths import resolve, shipped

MODEL_NAMES = ("rnn-vbat", "bilstm-vbat", "bilstm-all", "bilstm-pca")
"""The paper's model table: model kind and feature selection."""
BEYOND_FCFS = tuple(str(d) for d in Discipline if d is not Discipline.FCFS)
"""The pad disciplines experiment 8 adds as rows beside the paper's first come, first served."""
PAPER_APPROACHES = {"gap": ("astar", "dijkstra", "bellman-ford", "epds"), "load": ("astar", "epds")}
"""The paper's planners each section already flies (under every regime in [gap], as the paper's
aliases in [load]): a new approach is none of them."""

_LENGTH = Field(int, minimum=2, maximum=1000)
_EPOCHS = Field(int, minimum=1, maximum=1000)
_DRONES = Field(int, minimum=1, maximum=10_000)

_SPECS: dict[str, dict[str, Field]] = {
    "run": {
        "seeds": Field(int, minimum=2, maximum=1000),
        "workers": Field(int, minimum=1, maximum=256),
        "campaign": Field(str),
    },
    "paper": {
        "delivery_reduction_pct": Field(float),
        "long_distance_fast_recharge_reduction_pct": Field(float),
        "rmse_rnn_vbat": Field(float, minimum=0.0),
        "rmse_bilstm_vbat": Field(float, minimum=0.0),
        "rmse_bilstm_all": Field(float, minimum=0.0),
        "rmse_bilstm_pca": Field(float, minimum=0.0),
        "ci_prediction_s": Field(list),
    },
    "models": {
        "hidden": Field(int, minimum=1, maximum=4096),
        "layers": Field(int, minimum=1, maximum=16),
        "lr": Field(float, minimum=0.0, exclusive_minimum=True, maximum=1.0),
        "patience": Field(int, minimum=1),
        "max_train_windows": Field(int, minimum=1),
    },
    "scheduler": {
        "kind": Field(str, choices=("bilstm", "rnn")),
        "features": Field(str, choices=("vbat", "all", "pca")),
        "len_in": _LENGTH,
        "len_pred": _LENGTH,
        "epochs": _EPOCHS,
        "split_seed": Field(int, minimum=0),
    },
    "rmse_table": {
        "models": Field(list),
        "len_in": _LENGTH,
        "len_pred": _LENGTH,
        "epochs": _EPOCHS,
    },
    "length_sweep": {
        "len_in": Field(list),
        "len_pred": Field(list),
        "ci_len_pred": Field(list),
        "epochs": _EPOCHS,
        "max_train_windows": Field(int, minimum=1),
        "network": Field(str),
        "drones": _DRONES,
    },
    "drones": {
        "networks": Field(list),
        "drones": Field(list),
        "timing_network": Field(str),
    },
    "speed_recharge": {
        "network": Field(str),
        "drones": _DRONES,
        "speed_mps": Field(list),
        "stop_recharge_s": Field(list),
    },
    "network_size": {
        "nodes": Field(list),
        "drones": _DRONES,
    },
    "regimes": {
        "networks": Field(list),
        "drones": Field(list),
        "speed_mps": Field(list),
        "stop_recharge_s": Field(list),
        "disciplines": Field(list),
        "new_planners": Field(list),
    },
    "gap": {
        "networks": Field(list),
        "drones": Field(list),
        "work_limit": Field(float, minimum=0.0, exclusive_minimum=True, maximum=86_400.0),
        "time_limit_s": Field(float, minimum=0.0, exclusive_minimum=True, maximum=86_400.0, unit="s"),
        "workers": Field(int, minimum=1, maximum=256),
        "new_approaches": Field(list),
        "target_ratio": Field(float, minimum=1.0),
    },
    "load": {
        "networks": Field(list),
        "drones_per_pad": Field(list),
        "new_approaches": Field(list),
    },
}

_LISTS: dict[tuple[str, str], Field] = {
    ("paper", "ci_prediction_s"): Field(float, minimum=0.0, exclusive_minimum=True),
    ("length_sweep", "len_in"): _LENGTH,
    ("length_sweep", "len_pred"): Field(int, minimum=1, maximum=1000),
    ("length_sweep", "ci_len_pred"): Field(int, minimum=1, maximum=1000),
    ("drones", "networks"): Field(str),
    ("drones", "drones"): _DRONES,
    ("speed_recharge", "speed_mps"): Field(float, minimum=0.0, exclusive_minimum=True, maximum=1.0),
    ("speed_recharge", "stop_recharge_s"): Field(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_RUN_S),
    ("network_size", "nodes"): Field(int, minimum=7, maximum=36),
    ("regimes", "networks"): Field(str),
    ("regimes", "drones"): _DRONES,
    ("regimes", "speed_mps"): Field(float, minimum=0.0, exclusive_minimum=True, maximum=1.0),
    ("regimes", "stop_recharge_s"): Field(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_RUN_S),
    ("rmse_table", "models"): Field(str, choices=MODEL_NAMES),
    ("gap", "networks"): Field(str),
    ("gap", "drones"): Field(int, minimum=1, maximum=200),
    ("gap", "new_approaches"): Field(str),
    ("regimes", "disciplines"): Field(str, choices=BEYOND_FCFS),
    ("regimes", "new_planners"): Field(str),
    ("load", "networks"): Field(str),
    ("load", "drones_per_pad"): Field(float, minimum=0.0, exclusive_minimum=True, maximum=100.0),
    ("load", "new_approaches"): Field(str),
}
"""Element specs of the list fields; every list must be non-empty and free of repeats."""


@dataclass(frozen=True)
class ExperimentsConfig:
    """The validated experiments configuration, one dict per section."""

    sections: dict
    source: str
    quick: bool

    def __getitem__(self, section: str) -> dict:
        return self.sections[section]

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(range(self["run"]["seeds"]))

    def campaign_path(self) -> Path:
        return resolve(self["run"]["campaign"])

    def values(self) -> dict:
        """Plain values of every section (what the digest and the report record)."""
        return json.loads(json.dumps(self.sections, sort_keys=True))


DEFAULT_CONFIG = ("configs", "experiments.toml")


def load_config(path: str | Path | None = None, *, quick: bool = False) -> ExperimentsConfig:
    """Read and validate the configuration; ``quick`` applies the ``[quick.*]`` replacements."""
    path = Path(path) if path is not None else shipped(*DEFAULT_CONFIG)
    raw = read_toml(path)
    where = str(path)
    overrides = raw.pop("quick", {})
    unknown = sorted(set(raw) - set(_SPECS))
    if unknown:
        raise ConfigError(f"{where}: unknown section(s) {unknown}; valid sections are {sorted(_SPECS)} and [quick.*]")
    if not isinstance(overrides, dict):
        raise ConfigError(f"{where}: [quick] must hold tables such as [quick.run]")
    bad = sorted(set(overrides) - set(_SPECS))
    if bad:
        raise ConfigError(f"{where}: unknown quick table(s) {['quick.' + b for b in bad]}; "
                          f"valid: {['quick.' + s for s in sorted(_SPECS)]}")
    sections = {}
    for name, spec in _SPECS.items():
        if name not in raw:
            raise ConfigError(f"{where}: missing section [{name}]")
        values = check_section(raw[name], spec, f"{where} [{name}]")
        optional = {k: Field(f.kind, f.minimum, f.maximum, f.choices, False, None, f.exclusive_minimum)
                    for k, f in spec.items()}
        if quick and name in overrides:
            replacement = overrides[name]
            if not isinstance(replacement, dict):
                raise ConfigError(f"{where}: [quick.{name}] must be a table of fields")
            checked = check_section(replacement, optional, f"{where} [quick.{name}]")
            values.update({k: v for k, v in checked.items() if k in replacement})
        elif name in overrides:
            check_section(overrides[name], optional, f"{where} [quick.{name}]")
        sections[name] = values
    for (section, name), element in _LISTS.items():
        sections[section][name] = _check_list(sections[section][name], element,
                                              f"{where} [{section}] {name}")
    _check_relations(sections, where)
    return ExperimentsConfig(sections, where, quick)


def _check_list(values: list, element: Field, where: str) -> list:
    if not values:
        raise ConfigError(f"{where} must list at least one value")
    checked = [check_value(v, element, f"{where} item {i + 1}") for i, v in enumerate(values)]
    if len(set(checked)) != len(checked):
        raise ConfigError(f"{where} lists a value twice: {values}")
    return checked


def _check_relations(sections: dict, where: str) -> None:
    """Checks that span fields: networks that exist, bands drawn on swept lengths."""
    sweep = sections["length_sweep"]
    missing = [n for n in sweep["ci_len_pred"] if n not in sweep["len_pred"]]
    if missing:
        raise ConfigError(f"{where} [length_sweep] ci_len_pred {missing} must be among len_pred "
                          f"{sweep['len_pred']}: a band is drawn through swept points")
    for section, name in (("length_sweep", "network"), ("speed_recharge", "network"),
                          ("drones", "timing_network")):
        _check_network(sections[section][name], f"{where} [{section}] {name}")
    for section in ("drones", "regimes", "gap", "load"):
        for name in sections[section]["networks"]:
            _check_network(name, f"{where} [{section}] networks")
    if sections["drones"]["timing_network"] not in sections["drones"]["networks"]:
        raise ConfigError(f"{where} [drones] timing_network '{sections['drones']['timing_network']}' "
                          f"must be one of networks {sections['drones']['networks']}")


    for section in ("gap", "load"):
        _check_new_approaches(sections[section]["new_approaches"], PAPER_APPROACHES[section],
                              f"{where} [{section}] new_approaches")
    paper_planners = PAPER_APPROACHES["load"]
    for name in sections["regimes"]["new_planners"]:
        if name not in PLANNERS or name in paper_planners:
            raise ConfigError(f"{where} [regimes] new_planners: '{name}' is not a new planner; choose among "
                              f"{[p for p in PLANNERS if p not in paper_planners]}")


def _check_new_approaches(names: list[str], paper: tuple[str, ...], where: str) -> None:
    """Each name is an approach (:func:`epds.composition.approach`) the section does not fly already."""
    for name in names:
        try:
            chosen = approach(name)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if chosen.planner in paper and chosen.discipline is Discipline.FCFS:
            raise ConfigError(f"{where}: '{name}' is one of the paper's rows already; name an approach beyond "
                              "them (another planner, or a discipline as a third part)")


def _check_network(name: str, where: str) -> None:
    try:
        parse_network_name(name)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def digest(config: ExperimentsConfig, extra: dict) -> str:
    """SHA-256 of the configuration's values and ``extra`` (the dataset's identity)."""
    return digest_of({"config": config.values(), "quick": config.quick, **extra})
