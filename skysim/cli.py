"""``skysim`` command line: fly routes, benchmark, fit the battery, replay real logs.

Bad input is one line on stderr and exit status 2; Ctrl-C ends with one line and 130
(:func:`epds.core.commands.run_guarded`). Every number an option takes is checked on the way
in: finite, in its range, with its documented upper bound (:mod:`epds.core.limits`).

This module only assembles: each wing that offers commands declares them, with their handlers,
in its own ``cli.py`` (``register(subparsers)``).
"""

from __future__ import annotations

import sys

from epds.core.commands import Parser, add_version, run_command

COMMANDS = ("fly", "dataset", "demo", "run", "fit-battery", "replay-log", "validate", "plot-current",
            "view-recording", "segment-energy", "endurance", "fidelity", "bench", "bench-operation")
"""The commands in the order ``skysim --help`` lists them."""


def build_parser() -> Parser:
    from skysim import __version__
    from skysim.campaign.cli import register as register_campaign
    from skysim.energy.cli import register as register_energy
    from skysim.operation.cli import register as register_operation
    from skysim.output.cli import register as register_output

    parser = Parser(prog="skysim", description=__doc__.splitlines()[0])
    add_version(parser, __version__)
    sub = parser.add_subparsers(dest="command", required=True)
    for register in (register_campaign, register_energy, register_output, register_operation):
        register(sub)
    sub.arrange(COMMANDS)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command(build_parser(), argv, lambda args: args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
