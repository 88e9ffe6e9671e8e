"""A build's decks on the simulated airframe: their mass on the body (see :mod:`epds.core.drone`).

A deck's mass adds to the airframe's and comes off its maximum payload (the Crazyflie 2.1
lifts 15 g in all). Its current is the energy wing's (:func:`skysim.energy.power.build_power`).
"""

from __future__ import annotations

from dataclasses import replace

from epds.core.drone import Build
from epds.core.units import GRAMS_PER_KG
from skysim.vehicle.airframe import Airframe, load_airframe


def build_airframe(build: Build) -> Airframe:
    """The build's airframe, carrying its decks."""
    bare = load_airframe(build.airframe_path())
    return replace(bare, mass_kg=bare.mass_kg + build.deck_mass_g / GRAMS_PER_KG,
                   max_payload_g=max(bare.max_payload_g - build.deck_mass_g, 0.0))
