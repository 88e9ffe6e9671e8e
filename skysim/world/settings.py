"""Physics settings of the simulator (rates, gravity, air density), from ``assets/sim.toml``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from epds.core.config import read_section, read_toml, setting
from epds.core.errors import ConfigError
from epds.core.paths import shipped
from epds.core.telemetry import TELEMETRY_PERIOD_S

@dataclass(frozen=True)
class PhysicsSettings:
    """The validated ``assets/sim.toml``: Bullet's step, the controller's rate, constants."""

    physics_hz: int = setting(int, minimum=60, maximum=2000)
    control_decimation: int = setting(int, minimum=1, maximum=20)
    gravity_mps2: float = setting(float, minimum=0.0, exclusive_minimum=True)
    air_density_kgpm3: float = setting(float, minimum=0.0, exclusive_minimum=True)

    @property
    def telemetry_period_s(self) -> float:
        """The telemetry schema's period (100 ms), which every rate here must divide."""
        return TELEMETRY_PERIOD_S

    @property
    def dt(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_dt(self) -> float:
        return self.control_decimation / self.physics_hz

    @property
    def steps_per_telemetry(self) -> int:
        return round(self.telemetry_period_s * self.physics_hz)


def load_physics_settings(path: str | Path | None = None) -> PhysicsSettings:
    """Read and validate the physics settings (default ``assets/sim.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "sim.toml")
    settings = read_section(PhysicsSettings, read_toml(path), str(path))
    steps = settings.telemetry_period_s * settings.physics_hz
    if abs(steps - round(steps)) > 1e-9 or round(steps) % settings.control_decimation:
        raise ConfigError(
            f"{path}: the telemetry period ({TELEMETRY_PERIOD_S} s) x physics_hz must be a whole multiple "
            f"of control_decimation ({steps:g} steps per sample, decimation {settings.control_decimation})"
        )
    return settings
