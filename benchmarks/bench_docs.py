"""Time the lab sheets and a clean build of the documentation site (issue #17's floors).

Run from the repository root (needs the ``docs`` extra)::

    python3 benchmarks/bench_docs.py

It executes every teacher's sheet with ``courseware/run_sheets.py`` (one kernel per sheet, one
after another) and then a clean ``sphinx -j 2 -W`` build, which executes the sheets again, and
prints wall and CPU times with the machine's load average before and after.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(command: list[str]) -> tuple[float, float, int]:
    """Run ``command``; return (wall [s], CPU of the children [s], exit code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    code = subprocess.run(command, cwd=ROOT).returncode
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, code


def main() -> int:
    """Run the two timings and print them."""
    print(f"load average before: {os.getloadavg()}")
    sheets = timed([sys.executable, "courseware/run_sheets.py", "--limit", "60"])
    wall, cpu, code = sheets
    print(f"lab sheets (run_sheets.py): wall {wall:.1f} s, CPU {cpu:.1f} s, rc {code}")
    for generated in ("docs/_build", "docs/labs", "docs/api/generated"):
        shutil.rmtree(ROOT / generated, ignore_errors=True)
    build = [sys.executable, "-m", "sphinx", "-j", "2", "-W", "--keep-going", "-q", "-b", "html"]
    site = timed([*build, "docs", "docs/_build/html"])
    print(f"clean docs build (-j 2 -W): wall {site[0]:.1f} s, CPU {site[1]:.1f} s, rc {site[2]}")
    print(f"load average after: {os.getloadavg()}")
    return 0 if sheets[2] == 0 and site[2] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
