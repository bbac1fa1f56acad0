"""Checks the command line makes before any command computes anything.

:func:`check_args` runs once, in :func:`cartseesaw.cli.main`, on every parsed command line. It
looks at the options by name (``out``, ``dpi``, ``controller``, ...), whichever subcommand they
belong to, so every command gets the same checks and the same one-line errors (exit 2), and a bad
output folder is refused before a long computation, not after it.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from ..errors import field_error

MAX_DPI = 1200
"""Largest ``--dpi``: print quality; a 10 x 6 in figure is already 12000 x 7200 pixels."""
REALTIME_PRIORITIES = (1, 99)
"""The ``SCHED_FIFO`` priorities Linux accepts (``sched_get_priority_min/max``)."""
WEIGHT_RATIO_LIMIT = 1e12
"""Largest ratio between R and max(Q) (either way) handed to the Riccati solver: at 1e-14 the
CARE residual of the paper's rig is already O(1)."""


def check_out_path(text: Any, flag: str = "--out") -> Path:
    """Check that ``text`` names a folder this process can create or write; return it.

    The folder itself may be missing (it and its missing parents are created later), but the
    nearest folder above it that exists must be a writable directory, with no file in the way.
    The check writes and removes an empty probe folder there, so it also catches read-only file
    systems and pseudo file systems such as ``/proc``, which permission bits do not show.
    """
    if not isinstance(text, str | os.PathLike) or not str(text).strip():
        raise field_error(flag, text, "a folder path", hint=f"leave out {flag} to write nothing")
    path = Path(text)
    try:
        if path.exists() and not path.is_dir():
            raise field_error(flag, str(text), "a folder path, not an existing file")
        target = path.absolute()
        anchor = target if target.is_dir() else target.parent
        while not anchor.exists():
            anchor = anchor.parent
    except OSError as exc:  # e.g. a folder above it that cannot be searched
        raise field_error(flag, str(text), "a folder that can be created", hint=str(exc)) from None
    if not anchor.is_dir():
        raise field_error(
            flag, str(text), "a folder path", hint=f"{anchor} is a file, not a folder"
        )
    import tempfile

    try:
        os.rmdir(tempfile.mkdtemp(prefix=".cartseesaw-probe-", dir=anchor))
    except OSError as exc:
        raise field_error(
            flag,
            str(text),
            "a folder that can be created and written",
            hint=f"cannot write in {anchor}: {exc.strerror or exc}",
        ) from None
    return path


def check_args(args: argparse.Namespace) -> None:
    """Check the options every command shares, by name, before the command runs."""
    out = getattr(args, "out", None)
    if out is not None:
        check_out_path(out)
    dpi = getattr(args, "dpi", None)
    if dpi is not None and not 1 <= dpi <= MAX_DPI:
        raise field_error("--dpi", dpi, f"an integer from 1 to {MAX_DPI} [dots per inch]")
    priority = getattr(args, "realtime_priority", None)
    lo, hi = REALTIME_PRIORITIES
    if priority is not None and not lo <= priority <= hi:
        raise field_error(
            "--realtime-priority", priority, f"a SCHED_FIFO priority from {lo} to {hi}"
        )
    controllers = getattr(args, "controller", None)
    for name in controllers if isinstance(controllers, list) else [controllers]:
        if name is not None and not name.strip():
            raise field_error(
                "--controller", name, "a controller name", hint="see 'cartseesaw info'"
            )


def check_lqr_weights(q: list[float], r: float, r_text: Any) -> None:
    """Refuse an input weight R so far from the state weights that the Riccati solve is noise."""
    scale = max((abs(v) for v in q), default=0.0) or 1.0
    if r > 0 and not 1 / WEIGHT_RATIO_LIMIT <= r / scale <= WEIGHT_RATIO_LIMIT:
        raise field_error(
            "--r",
            r_text,
            f"an input weight within {WEIGHT_RATIO_LIMIT:.0e} of the largest state weight "
            f"({scale:g})",
            hint="beyond that the Riccati equation is too ill-conditioned to solve",
        )


def lqr_weights_error(exc: Exception, q_text: Any, r_text: Any) -> Exception:
    """Say which flag a failed LQR design comes from (``--q``, ``--r``), in the flags' terms.

    The design reports the unstable gain it found as the value received; here the gain becomes
    the reason, and the value received is what the user typed. Other errors pass unchanged.
    """
    import re

    from ..errors import ParameterError

    text = str(exc)
    with_r = f" (with --r {r_text})" if r_text is not None else ""
    unstable = re.search(
        r"^q: got (\[[^\]]*\]), expected gains .*\(closed-loop pole (\S+) is (.*)\)$", text
    )
    if unstable and q_text is not None:
        gains, pole, where = unstable.groups()
        return ParameterError(
            f"--q: got {q_text!r}{with_r}, expected weights that give a stabilising gain; they "
            f"give K = {gains}, whose closed-loop pole {pole} is {where} (weight every mode, "
            "e.g. --q 100,1,10,100)"
        )
    if text.startswith("q: got [") and ", expected " in text and q_text is not None:
        reason = text.split(", expected ", 1)[1]
        return ParameterError(f"--q: got {q_text!r}{with_r}, expected {reason}")
    if text.startswith("r: got ") and r_text is not None:
        return ParameterError("--r: " + text[len("r: ") :])
    return exc
