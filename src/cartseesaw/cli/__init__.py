"""The ``cartseesaw`` command line: a thin ``main(argv) -> int`` over subcommand modules.

Each subcommand lives in its own module with a ``register(subparsers)`` function; heavy imports
happen inside the command, so ``cartseesaw --help`` stays fast. Errors the package raises on
purpose print as one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import re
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
    "cartseesaw.cli.envs",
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


EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT), the shell's convention."""
EXIT_TERMINATED = 143
"""Exit code after SIGTERM (128 + SIGTERM)."""
EXIT_BROKEN_PIPE = 141
"""Exit code when the reader of stdout went away, e.g. ``| head`` (128 + SIGPIPE)."""


class Terminated(BaseException):
    """Raised by the SIGTERM handler :func:`main` installs, so the command unwinds cleanly."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code.

    Errors raised on purpose print one line and exit 2. Ctrl-C, SIGTERM and a closed stdout
    pipe also end in one line (or, for the pipe, silently), never a traceback. (The real-time
    runner installs its own SIGINT/SIGTERM handlers while it drives a rig, to reach the safe
    state first; these cover the rest of the command.)
    """
    import signal

    previous = signal.getsignal(signal.SIGTERM)
    own_handler = previous in (signal.SIG_DFL, None)
    try:
        if own_handler:
            signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals alone
        own_handler = False
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("cartseesaw: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("cartseesaw: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError as exc:
        if not _stdout_gone():  # a socket or a child's pipe, not our reader: say so
            print(f"cartseesaw: error: a connection closed unexpectedly ({exc})", file=sys.stderr)
            return 1
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    finally:
        if own_handler:
            signal.signal(signal.SIGTERM, previous)


NEGATIVE_VALUE = re.compile(r"-(\d|\.\d)")
"""A token that starts like a negative number: ``-0.1,0,0,0``, ``-3+3j,-3-3j``, ``-1e-3``."""


def join_negative_values(argv: list[str]) -> list[str]:
    """Attach a value that starts with a minus to the long option before it (``--x0=-0.1,0``).

    argparse takes ``-0.1,0,0,0`` for an option (only plain numbers like ``-0.1`` pass as
    values), so ``--x0 -0.1,0,0,0`` would fail with "expected one argument". No option of this
    command line starts with a digit, so such a token after ``--flag`` is always its value.

    Examples
    --------
    >>> join_negative_values(["simulate", "--x0", "-0.1,0,0,0", "--setpoint", "-0.02"])
    ['simulate', '--x0=-0.1,0,0,0', '--setpoint=-0.02']
    >>> join_negative_values(["design", "place", "--poles=-3,-4,-5,-6", "--", "-1"])
    ['design', 'place', '--poles=-3,-4,-5,-6', '--', '-1']
    """
    out: list[str] = []
    for token in argv:
        prev = out[-1] if out else ""
        if (
            NEGATIVE_VALUE.match(token)
            and prev.startswith("--")
            and prev != "--"
            and "=" not in prev
            and "--" not in out
        ):
            out[-1] = f"{prev}={token}"
        else:
            out.append(token)
    return out


def _stdout_gone() -> bool:
    """Whether the reader of stdout has gone (a pipe whose read end is closed reports POLLERR)."""
    import select

    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):  # stdout replaced by an object: trust the error
        return True
    poller = select.poll()
    poller.register(fd, select.POLLOUT)
    return any(event & (select.POLLERR | select.POLLHUP) for _, event in poller.poll(0))


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's last flush does not fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout replaced (tests) or already closed
        pass


def _main(argv: Sequence[str] | None) -> int:
    from ..errors import CartSeesawError

    parser = build_parser()
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        from ._validate import check_args

        check_args(args)
        return int(args.func(args) or 0)
    except CartSeesawError as exc:
        print(f"cartseesaw: error: {exc}", file=sys.stderr)
        return 2
