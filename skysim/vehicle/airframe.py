"""The quadrotor's physical and aerodynamic coefficients, read from its URDF.

One URDF holds everything about the airframe: mass and inertia in ``<inertial>`` (used by
Bullet), motor, propeller and drag coefficients in ``<skysim_properties>`` (used by skysim).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.errors import ConfigError
from epds.core.paths import shipped

_PROPERTY_FIELDS = (
    "arm_m", "kf", "km", "prop_radius_m", "thrust_to_weight", "pwm_to_rpm_slope",
    "pwm_to_rpm_offset", "pwm_min", "pwm_max", "motor_tau_s", "rotor_drag_xy", "rotor_drag_z",
    "parasitic_cd", "parasitic_area_m2", "max_payload_g", "figure_of_merit", "induced_power_factor",
    "profile_power_k", "ground_effect_min_height_radii", "wake_spread_half_angle_deg",
    "wake_core_length_diameters",
)
MAX_WAKE_SPREAD_DEG = 45.0
"""The rotor wake model screens drones with a 45-degree cone around each wake's axis, so
the jet's own cone must be narrower."""


@dataclass(frozen=True)
class Airframe:
    """Coefficients of one quadrotor type; see the URDF for their sources."""

    urdf_path: Path
    mass_kg: float
    inertia_diag: tuple[float, float, float]
    body_half_extents: tuple[float, float, float]
    arm_m: float
    kf: float
    km: float
    prop_radius_m: float
    thrust_to_weight: float
    pwm_to_rpm_slope: float
    pwm_to_rpm_offset: float
    pwm_min: float
    pwm_max: float
    motor_tau_s: float
    rotor_drag_xy: float
    rotor_drag_z: float
    parasitic_cd: float
    parasitic_area_m2: float
    max_payload_g: float
    figure_of_merit: float
    induced_power_factor: float
    profile_power_k: float
    ground_effect_min_height_radii: float
    wake_spread_half_angle_deg: float
    wake_core_length_diameters: float

    @property
    def induced_power_share(self) -> float:
        """Share of a rotor's hover shaft power that is induced power: kappa times FM."""
        return self.induced_power_factor * self.figure_of_merit

    @property
    def rotor_plane_height_m(self) -> float:
        """Height of the rotor discs above the centre of mass: the top of the body box."""
        return self.body_half_extents[2]

    @property
    def rpm_min(self) -> float:
        return self.pwm_to_rpm_slope * self.pwm_min + self.pwm_to_rpm_offset

    @property
    def rpm_max(self) -> float:
        return self.pwm_to_rpm_slope * self.pwm_max + self.pwm_to_rpm_offset

    def hover_rpm(self, gravity: float, payload_g: float = 0.0) -> float:
        """Rotor speed at which four motors carry the drone and its payload."""
        weight = (self.mass_kg + payload_g / 1000.0) * gravity
        return math.sqrt(weight / (4.0 * self.kf))

    @property
    def rest_height_m(self) -> float:
        """Height of the centre of mass above a pad when the drone sits on it."""
        return self.body_half_extents[2]

    @property
    def motor_positions(self) -> np.ndarray:
        """Body-frame (x, y) of the four motors, X layout: front-right, back-right, back-left,
        front-left; directions of spin alternate."""
        a = self.arm_m / math.sqrt(2.0)
        return np.array([[a, -a], [-a, -a], [-a, a], [a, a]])

    @property
    def spin_directions(self) -> np.ndarray:
        """Sign of each rotor's drag (reaction) torque about body z; alternating, so that
        speed differences between the diagonal pairs steer yaw."""
        return np.array([-1.0, 1.0, -1.0, 1.0])

    def check_payload(self, payload_g: float) -> None:
        if payload_g < 0:
            raise ConfigError(f"payload {payload_g} g is negative; give a mass in grams >= 0")
        if payload_g > self.max_payload_g:
            raise ConfigError(
                f"payload {payload_g} g exceeds the maximum payload of {self.max_payload_g} g "
                f"for {self.urdf_path.name}; carry at most {self.max_payload_g} g"
            )


def load_airframe(path: str | Path | None = None) -> Airframe:
    """Parse a quadrotor URDF; every coefficient must be present and positive."""
    path = Path(path) if path is not None else shipped("assets", "drones", "cf21x.urdf")
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"cannot read airframe URDF {path}: {exc}") from exc
    link = root.find("link")
    props = root.find("skysim_properties")
    if link is None or props is None:
        raise ConfigError(f"{path} needs a <link> and a <skysim_properties> element")
    inertial = link.find("inertial")
    box = link.find("collision/geometry/box")
    if inertial is None or box is None:
        raise ConfigError(f"{path}: base link needs <inertial> and a <collision> box")
    try:
        mass = float(inertial.find("mass").attrib["value"])
        inertia = inertial.find("inertia").attrib
        inertia_diag = (float(inertia["ixx"]), float(inertia["iyy"]), float(inertia["izz"]))
        size = [float(v) for v in box.attrib["size"].split()]
    except (AttributeError, KeyError, ValueError) as exc:
        raise ConfigError(f"{path}: malformed <inertial> or collision box ({exc})") from exc
    values = {}
    unknown = set(props.attrib) - set(_PROPERTY_FIELDS)
    if unknown:
        raise ConfigError(f"{path}: unknown skysim_properties {sorted(unknown)}")
    for name in _PROPERTY_FIELDS:
        if name not in props.attrib:
            raise ConfigError(f"{path}: skysim_properties lacks '{name}'")
        try:
            values[name] = float(props.attrib[name])
        except ValueError as exc:
            raise ConfigError(f"{path}: skysim_properties '{name}' is not a number") from exc
        if values[name] <= 0:
            raise ConfigError(f"{path}: skysim_properties '{name}' must be positive")
    if mass <= 0 or min(inertia_diag) <= 0 or len(size) != 3:
        raise ConfigError(f"{path}: mass, inertia and box size must be positive")
    _check_rotor_properties(values, path)
    return Airframe(
        urdf_path=path,
        mass_kg=mass,
        inertia_diag=inertia_diag,
        body_half_extents=tuple(s / 2.0 for s in size),
        **values,
    )


def _check_rotor_properties(values: dict[str, float], path: Path) -> None:
    """The rotor coefficients must describe a possible rotor."""
    if values["figure_of_merit"] > 1.0:
        raise ConfigError(f"{path}: skysim_properties 'figure_of_merit' is {values['figure_of_merit']}; "
                          "a rotor's figure of merit lies in (0, 1]")
    if values["induced_power_factor"] < 1.0:
        raise ConfigError(f"{path}: skysim_properties 'induced_power_factor' is {values['induced_power_factor']}; "
                          "a real rotor needs at least the ideal induced power, so give a value >= 1")
    share = values["induced_power_factor"] * values["figure_of_merit"]
    if share > 1.0:
        raise ConfigError(f"{path}: induced_power_factor x figure_of_merit is {share:.3f}; induced power cannot "
                          "exceed the shaft power, so their product must be <= 1")
    if values["wake_spread_half_angle_deg"] >= MAX_WAKE_SPREAD_DEG:
        raise ConfigError(f"{path}: skysim_properties 'wake_spread_half_angle_deg' is "
                          f"{values['wake_spread_half_angle_deg']}; give a jet half-angle below "
                          f"{MAX_WAKE_SPREAD_DEG:g} degrees (a round jet spreads at about 10)")
