"""Start-up cost of the command line: ``cartseesaw --help`` against ``import numpy``.

Each command runs in a fresh interpreter, alternating, ``--repeat`` times; the table gives the
median wall time and the ratio to ``python -c "import numpy"`` (issue #12: ``--help`` must cost
no more than importing NumPy). ``python -c pass`` is the interpreter's own floor.

    PYTHONPATH=src python3 benchmarks/bench_cli.py --repeat 15
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    'python -c "import numpy"': [sys.executable, "-c", "import numpy"],
    "cartseesaw --help": [sys.executable, "-m", "cartseesaw", "--help"],
    "cartseesaw simulate --help": [sys.executable, "-m", "cartseesaw", "simulate", "--help"],
    "before #12: import cartseesaw (eager)": [
        sys.executable,
        "-c",
        "import cartseesaw.controllers, cartseesaw.scenario, cartseesaw.sim, cartseesaw.cli",
    ],
}
"""The last row is what ``cartseesaw --help`` imported before the package's exports were made
lazy (``cartseesaw/__init__.py`` imported the controllers, the scenario and the engine)."""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "PYTHONPATH": src}
    times: dict[str, list[float]] = {k: [] for k in COMMANDS}
    for _ in range(args.repeat):
        for name, cmd in COMMANDS.items():
            start = time.perf_counter()
            subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, check=True)
            times[name].append(time.perf_counter() - start)
    base = statistics.median(times['python -c "import numpy"'])
    print(f"{'command':<40}{'median':>10}{'min':>10}{'vs numpy':>10}   ({args.repeat} runs)")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:<40}{med * 1e3:>8.0f} ms{min(ts) * 1e3:>7.0f} ms{med / base:>10.2f}")


if __name__ == "__main__":
    main()
