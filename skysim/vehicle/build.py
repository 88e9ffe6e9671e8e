"""A build's decks on the simulated airframe: their mass on the body, their current on the
electronics (see :mod:`epds.core.drone`).

A deck's mass adds to the airframe's and comes off its maximum payload (the Crazyflie 2.1
lifts 15 g in all); its current adds to what the electronics draw, in flight and on a pad.
"""

from __future__ import annotations

from dataclasses import replace

from epds.core.drone import Build
from epds.core.units import GRAMS_PER_KG
from skysim.energy.power import PowerModel, load_power_model
from skysim.vehicle.airframe import Airframe, load_airframe


def build_airframe(build: Build) -> Airframe:
    """The build's airframe, carrying its decks."""
    bare = load_airframe(build.airframe_path())
    return replace(bare, mass_kg=bare.mass_kg + build.deck_mass_g / GRAMS_PER_KG,
                   max_payload_g=max(bare.max_payload_g - build.deck_mass_g, 0.0))


def build_power(build: Build, power: PowerModel | None = None) -> PowerModel:
    """The power model with the decks' current added to the electronics'."""
    base = power or load_power_model()
    return replace(base, electronics_current_a=base.electronics_current_a + build.deck_current_a)
