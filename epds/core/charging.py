"""The stations' charging pads as both sides know them: the charger's parameters and the
pads' time scale, read from one file (``assets/charging.toml``).

The simulator's chargers (:mod:`skysim.energy.charger`) run the CC-CV charge these
parameters describe on each drone's simulated cell; the planner and the replay estimate a
stop's recharge from the same constant current (:meth:`ChargerParams.battery_current_a`): a
drone that left its last pad full tops up within the constant-current phase.

The Crazyflie's charger feeds the electronics first and the cell with what is left of its
input limit, so a drone that stays powered on its pad (as the paper's do) charges more
slowly than one switched off.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from epds.core.config import Field, check_section, read_section, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.paths import shipped
from epds.core.units import MAH_PER_AMP_SECOND


@dataclass(frozen=True)
class ChargerParams:
    """A CC-CV charger: constant current up to the regulation voltage, then a taper.

    ``cc_current_a`` is what the charger delivers with nothing else on its input; a drone
    powered on its pad (``powered_on_pad``) takes its electronics' current out of it first.
    """

    source: str = setting(str)
    cc_current_a: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="A")
    powered_on_pad: bool = setting(bool)
    cv_voltage_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    termination_current_a: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="A")
    full_voltage_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    empty_rest_voltage_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")

    def battery_current_a(self, on_pad_load_a: float = 0.0) -> float:
        """The constant current into the cell of a drone whose electronics draw ``on_pad_load_a``
        while it sits on the pad (ignored when drones are switched off on their pads)."""
        current = self.cc_current_a - (on_pad_load_a if self.powered_on_pad else 0.0)
        if current <= self.termination_current_a:
            raise ConfigError(f"a drone drawing {on_pad_load_a:.3f} A on its pad leaves {current:.3f} A of the "
                              f"charger's {self.cc_current_a} A for its cell, no more than the termination current "
                              f"{self.termination_current_a} A: it would never charge; check assets/charging.toml "
                              "and the build's decks (assets/drones/builds.toml)")
        return current


@dataclass(frozen=True)
class ChargingSettings:
    """The validated ``assets/charging.toml``.

    ``charge_time_scale`` speeds the pads up: a simulated second on a pad stands for that
    many real seconds (1.0, the default, is real time). Nothing else changes a charge's length.
    """

    charge_time_scale: float = setting(float, minimum=0.0, maximum=1000.0, exclusive_minimum=True)
    charger: ChargerParams = setting(dict)
    source: str

    def time_scale_field(self) -> Field:
        """The configuration field of a run's time scale: within this file's bounds, default its scale."""
        return replace(spec_of(ChargingSettings)["charge_time_scale"], required=False, default=self.charge_time_scale)

    def recharge_rate_mah_per_s(self, on_pad_load_a: float) -> float:
        """Charge put back per simulated second during the constant-current phase."""
        return self.charger.battery_current_a(on_pad_load_a) * MAH_PER_AMP_SECOND * self.charge_time_scale


def load_charging(path: str | Path | None = None) -> ChargingSettings:
    """Read and validate the charging settings (default: the shipped ``assets/charging.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "charging.toml")
    where = str(path)
    values = check_section(read_toml(path), spec_of(ChargingSettings), where)
    charger = read_section(ChargerParams, values["charger"], f"{where} [charger]")
    if not charger.source.strip():
        raise ConfigError(f"{where} [charger]: field 'source' is empty; say where the numbers come from")
    if charger.termination_current_a >= charger.cc_current_a:
        raise ConfigError(f"{where} [charger]: field 'termination_current_a' must be below cc_current_a; "
                          "the taper ends below the charge current")
    if charger.full_voltage_v > charger.cv_voltage_v:
        raise ConfigError(f"{where} [charger]: field 'full_voltage_v' must not exceed cv_voltage_v; the charger "
                          "never goes above its regulation voltage")
    return ChargingSettings(values["charge_time_scale"], charger, where)
