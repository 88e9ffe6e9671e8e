"""Delivery scenarios flown in physics: the one wing that imports the scheduler
(:mod:`epds.simulation`, :mod:`epds.composition`) and joins it to the physics backend."""


def approaches_help() -> str:
    """The approaches a scenario can fly, in words (for ``skysim run --help``)."""
    from epds.composition.approaches import describe_approaches

    return describe_approaches()
