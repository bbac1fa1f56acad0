"""The engine's workloads on two revisions, side by side in one run: is the new code slower?

Each workload runs in a fresh subprocess against a revision's ``src/`` (its numba cache warmed
by a first call), alternating A, B, A, B ... so machine noise hits both alike; the best of the
repeats is kept and the ratio B/A reported (< 1: B is faster).

Run:  python3 benchmarks/bench_engine_ab.py --base REV [--repeats 3] [--json FILE]

``--base`` is any git revision (checked out into a temporary worktree); B is this checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKLOADS = {
    "interpreted simulate, paper-lqr, 10 s, n_sub 1": """
        from cartseesaw.sim import simulate, Timing
        c = make_controller("paper-lqr", PAPER)
        run = lambda: simulate(PAPER, c, x0=X0, duration=10.0, timing=Timing(n_sub=1))
    """,
    "compiled single rollout, paper-lqr, 10 s, n_sub 1": """
        from cartseesaw.sim import simulate, Timing
        c = make_controller("paper-lqr", PAPER)
        run = lambda: simulate(PAPER, c, x0=X0, duration=10.0, timing=Timing(n_sub=1),
                               engine="compiled")
    """,
    "compiled single rollout, pneumatic, supervisory-smooth, 2 s, n_sub 10": """
        from cartseesaw.sim import simulate, Timing
        rig = preset("pneumatic")
        c = make_controller("supervisory-smooth", rig)
        run = lambda: simulate(rig, c, x0=X0, duration=2.0, engine="compiled")
    """,
    "batch exact, N 2000, lqr, 10 s, n_sub 1": """
        from cartseesaw.sim import Timing
        c = make_controller("lqr", PAPER)
        run = lambda: simulate_batch(PAPER, c, x0=X0, n=2000, duration=10.0,
                                     timing=Timing(n_sub=1), kernel="exact")
    """,
    "batch fast, N 20000, paper-lqr, 10 s, n_sub 1": """
        from cartseesaw.sim import Timing
        c = make_controller("paper-lqr", PAPER)
        run = lambda: simulate_batch(PAPER, c, x0=X0, n=20000, duration=10.0,
                                     timing=Timing(n_sub=1), kernel="fast")
    """,
    "lab session, ideal rig, 5,000 samples": """
        from cartseesaw.app.session import LabConfig, LabSession
        s = LabSession("bench", LabConfig())
        def run():
            s.reset(); s.set_setpoint(0.04)
            for _ in range(250):
                s.advance(20)
    """,
    "lab session, pneumatic rig, 2,000 samples": """
        from cartseesaw.app.session import LabConfig, LabSession
        s = LabSession("bench", LabConfig())
        s.set_rig("pneumatic", False)
        def run():
            s.reset(); s.set_setpoint(0.04)
            for _ in range(100):
                s.advance(20)
    """,
}

PRELUDE = """
import time, numpy as np
from cartseesaw.controllers.registry import make_controller
from cartseesaw.params import PAPER, preset
try:
    from cartseesaw.sim.batch import simulate_batch
except ImportError:
    from cartseesaw.sim.compiled import simulate_batch
X0 = np.array([0.08, 0.0, 0.0, 0.0])
"""

EPILOGUE = """
run()
times = []
for _ in range({inner}):
    t0 = time.perf_counter()
    run()
    times.append(time.perf_counter() - t0)
print(min(times))
"""


def time_workload(src: Path, body: str, inner: int, cache: Path) -> float:
    code = PRELUDE + textwrap.dedent(body) + EPILOGUE.format(inner=inner)
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--repeats", type=int, default=3, help="alternating subprocess pairs")
    ap.add_argument("--inner", type=int, default=3, help="timed calls per subprocess (best kept)")
    ap.add_argument("--only", default="", help="run the workloads whose name contains this")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(base), args.base],
            check=True,
        )
        try:
            trees = {"A": base / "src", "B": ROOT / "src"}
            caches = {k: Path(tmp) / f"cache-{k}" for k in trees}
            rows = []
            load = os.getloadavg()[0]
            for name, body in WORKLOADS.items():
                if args.only and args.only not in name:
                    continue
                best = {"A": float("inf"), "B": float("inf")}
                for _ in range(args.repeats):
                    for key in ("A", "B"):
                        t = time_workload(trees[key], body, args.inner, caches[key])
                        best[key] = min(best[key], t)
                ratio = best["B"] / best["A"]
                rows.append({"workload": name, "A_s": best["A"], "B_s": best["B"], "B/A": ratio})
                print(f"{name:70s} A {best['A'] * 1e3:9.2f} ms  B {best['B'] * 1e3:9.2f} ms  "
                      f"B/A {ratio:5.2f}", flush=True)  # fmt: skip
            print(f"load average at start: {load:.1f}; A = {args.base}, B = this checkout")
            if args.json:
                Path(args.json).write_text(json.dumps({"base": args.base, "rows": rows}, indent=1))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
