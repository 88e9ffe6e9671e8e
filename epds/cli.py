"""The ``epds`` command line: the commands of epds's packages under one program.

This module only assembles: each package that offers commands declares them, with their
handlers, in its own ``cli.py`` (``register(subparsers)``). Bad input ends with one line on
stderr and exit status 2 (:func:`epds.core.commands.run_command`).
"""

from __future__ import annotations

import argparse
import sys

from epds import __version__
from epds.core.commands import program, run_program
from epds.ecp.cli import register as register_ecp
from epds.experiments.cli import register as register_experiments
from epds.gym.cli import register as register_gym
from epds.network.cli import register as register_network
from epds.optimum.cli import register as register_optimum
from epds.planning.cli import register as register_planning
from epds.simulation.cli import register as register_simulation

COMMANDS = ("train", "evaluate", "predict", "fluctuation", "ecp-report", "transfer-report", "bench", "bench-ecp",
            "bench-day", "simulate", "optimum", "policy-eval", "experiments", "city", "bench-planning")
"""The commands in the order ``epds --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    return program("epds", "Energy-predictive drone delivery planning: energy prediction models and reports.",
                   __version__, (register_ecp, register_simulation, register_optimum, register_gym,
                                 register_experiments, register_network, register_planning), COMMANDS)


def main(argv: list[str] | None = None) -> int:
    return run_program(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
