"""The ``cartseesaw`` command line: a thin ``main(argv) -> int`` over subcommand modules.

Each subcommand lives in its own module with a ``register(subparsers)`` function; heavy imports
happen inside the command, so ``cartseesaw --help`` stays fast. Errors the package raises on
purpose print as one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUBCOMMAND_MODULES = [
    "cartseesaw.cli.simulate",
    "cartseesaw.cli.model",
    "cartseesaw.cli.experiments",
    "cartseesaw.cli.design",
    "cartseesaw.cli.run",
    "cartseesaw.cli.lab",
    "cartseesaw.cli.montecarlo",
    "cartseesaw.cli.identify",
]
"""Modules that each add one or more subcommands."""

EPILOG = """examples:
  cartseesaw reproduce --out runs/paper
  cartseesaw experiment run fig10
  cartseesaw design lqr --q 100,1,10,100 --r 1 --json
  cartseesaw simulate --controller state-feedback --x0 0.08,0,0,0 --setpoint 0
  cartseesaw equilibrium --r 0.1
  cartseesaw linearize --r 0 --json
  cartseesaw info
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="cartseesaw",
        description="The pneumatic cart-seesaw: model, control, simulate, reproduce the paper.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"cartseesaw {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    from ..errors import CartSeesawError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except CartSeesawError as exc:
        print(f"cartseesaw: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cartseesaw: interrupted", file=sys.stderr)
        return 130
