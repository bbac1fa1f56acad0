"""Execute lab sheets in a plain Python environment (no Jupyter front end), and time them.

Usage::

    python3 courseware/run_sheets.py                       # every teacher's sheet
    python3 courseware/run_sheets.py student-labs/01_*.md  # your own (student) sheets

Each sheet runs in a fresh IPython kernel (``ipykernel``) through ``nbclient``, in its own folder.
The first failing cell (a checkpoint that does not hold, or a task not done) stops the sheet; the
command prints its error and exits with 1. ``--limit`` [s] fails a sheet that runs longer.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jupytext
import nbclient
from nbclient.exceptions import CellExecutionError

HERE = Path(__file__).resolve().parent


def run_sheet(path: Path, timeout: float = 120.0) -> tuple[bool, float, str]:
    """Execute one sheet; return (ok, wall time [s], the error text or "")."""
    notebook = jupytext.read(path, fmt="md:myst")
    client = nbclient.NotebookClient(
        notebook,
        timeout=int(timeout),
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    start = time.perf_counter()
    try:
        client.execute()
    except CellExecutionError as exc:
        return False, time.perf_counter() - start, str(exc)
    return True, time.perf_counter() - start, ""


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sheets", nargs="*", type=Path, help="sheets (default: all in courseware/)")
    parser.add_argument("--limit", type=float, default=60.0, help="time limit per sheet [s]")
    args = parser.parse_args(argv)
    sheets = args.sheets or sorted(HERE.glob("[0-9][0-9]_*.md"))
    failed = 0
    total = 0.0
    for path in sheets:
        ok, wall, error = run_sheet(path, timeout=max(args.limit, 1.0) * 2)
        total += wall
        slow = wall > args.limit
        verdict = "ok" if ok and not slow else ("too slow" if ok else "FAILED")
        print(f"{path.name:<40} {wall:6.1f} s  {verdict}", flush=True)
        if not ok:
            print(error.strip().splitlines()[-1] if error.strip() else "", file=sys.stderr)
        failed += (not ok) or slow
    print(f"{len(sheets)} sheets in {total:.1f} s, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
