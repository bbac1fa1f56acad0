"""Cost of keying numba's cache on the sources: the sha256 of every .py file, per process.

Run: ``PYTHONPATH=src python3 benchmarks/bench_cache_hash.py``. Each repeat is a fresh
interpreter (cold Python, warm page cache) that times the first and a second ``source_hash()``.
"""

import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 15
CODE = """
import importlib.util, json, os, time
os.environ["NUMBA_CACHE_DIR"] = "unused"  # so that loading the module does not hash already
spec = importlib.util.spec_from_file_location("nc", {path!r})
m = importlib.util.module_from_spec(spec)
spec.loader.exec_module(m)
t = time.perf_counter(); m.source_hash(); first = time.perf_counter() - t
t = time.perf_counter(); m.source_hash(); second = time.perf_counter() - t
files = sum(1 for _ in m.PACKAGE_DIR.rglob("*.py"))
size = sum(p.stat().st_size for p in m.PACKAGE_DIR.rglob("*.py"))
print(json.dumps({{"first": first, "second": second, "files": files, "bytes": size}}))
"""


def main() -> None:
    """Print the median and the spread of the hash time over fresh processes."""
    code = CODE.format(path=str(ROOT / "src" / "cartseesaw" / "_numba_cache.py"))
    runs = [
        json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                  text=True, check=True).stdout)
        for _ in range(REPEATS)
    ]  # fmt: skip
    first = sorted(r["first"] * 1e3 for r in runs)
    second = sorted(r["second"] * 1e3 for r in runs)
    print(f"source hash over {runs[0]['files']} files, {runs[0]['bytes'] / 1e3:.0f} kB, "
          f"{REPEATS} fresh processes:")  # fmt: skip
    for name, values in (("first call", first), ("second call", second)):
        print(f"- {name}: median {statistics.median(values):.2f} ms, "
              f"min {values[0]:.2f} ms, max {values[-1]:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
