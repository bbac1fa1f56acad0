"""Real-time loop timing against the virtual rig in its own process.

Runs the runner at 1 kHz for ``--duration`` seconds (60 by default) against ``ProcessRig``
(the virtual rig over a Unix socket), first on an otherwise idle machine, then with a second
process spinning on the CPU beside it, and prints one markdown table with p50/p99/max lateness,
late, overrun and missed periods, and the execution time per sample.

    PYTHONPATH=src python3 benchmarks/bench_realtime.py            # 60 s per case
    PYTHONPATH=src python3 benchmarks/bench_realtime.py --duration 10 --spin-ms 0.2,0.5

The results go in docs/benchmarks.md ("Real-time runner"). The machine is shared: note its load.
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
import time

from cartseesaw.controllers.registry import make_controller
from cartseesaw.rig import Limits, Runner, RunnerSettings
from cartseesaw.rig.process import ProcessRig
from cartseesaw.scenario import scenario_from_dict

BUSY = "while True: pass"


def one_run(duration: float, spin: float, priority: int, rig_spin: float) -> dict:
    scenario = scenario_from_dict(
        {
            "initial": {"r_mm": 40.0},
            "controller": {"name": "state-feedback", "feedforward": True},
            "reference": {"setpoint_mm": 20.0},
            "sim": {"duration": duration, "seed": 1},
        }
    )
    rig_params = scenario.rig()
    controller = make_controller(scenario.controller, rig_params, scenario.controller_settings)
    settings = RunnerSettings(
        dt=1e-3,
        spin=spin,
        realtime_priority=priority,
        max_lateness=10.0,  # measure, do not trip
        max_late_periods=10**9,
    )
    with ProcessRig(scenario, realtime_priority=priority, spin=rig_spin) as rig:
        runner = Runner(
            rig,
            controller,
            rig_params=rig_params,
            reference=scenario.reference,
            duration=duration,
            settings=settings,
            limits=Limits(),
        )
        cpu0 = time.process_time()
        out = runner.run()
        cpu = time.process_time() - cpu0
    t = out.timing
    applied = next(e for e in out.events if e["event"] == "os")
    return {**t, "status": out.status, "cpu_s": cpu, "priority": applied["realtime_priority"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--spin-ms", default="0.5", help="comma-separated spin margins [ms]")
    ap.add_argument("--priority", default="0", help="comma-separated SCHED_FIFO priorities")
    ap.add_argument("--rig-spin-ms", default="0", help="comma-separated rig-process spin [ms]")
    args = ap.parse_args()
    spins = [float(s) * 1e-3 for s in args.spin_ms.split(",")]
    priorities = [int(p) for p in args.priority.split(",")]
    rig_spins = [float(s) * 1e-3 for s in args.rig_spin_ms.split(",")]
    print(f"# {args.duration:g} s at 1 kHz per case; load average {os.getloadavg()}")
    print(
        "| neighbour | spin | rig spin | FIFO prio | p50 µs | p99 µs | max µs | late (>0.5 ms) "
        "| overruns | missed | exec p99 µs | loop CPU % | status |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for busy in (False, True):
        for spin in spins:
            for prio, rig_spin in itertools.product(priorities, rig_spins):
                hog = subprocess.Popen([sys.executable, "-c", BUSY]) if busy else None
                try:
                    r = one_run(args.duration, spin, prio, rig_spin)
                finally:
                    if hog is not None:
                        hog.kill()
                        hog.wait()
                print(
                    f"| {'busy process' if busy else 'idle'} | {spin * 1e3:g} ms | "
                    f"{rig_spin * 1e3:g} ms | "
                    f"{r['priority'] or '-'} | {r['lateness_p50_s'] * 1e6:.0f} | "
                    f"{r['lateness_p99_s'] * 1e6:.0f} | {r['lateness_max_s'] * 1e6:.0f} | "
                    f"{r['late_periods']} | {r['overruns']} | {r['missed_periods']} | "
                    f"{r['exec_p99_s'] * 1e6:.0f} | {100 * r['cpu_s'] / args.duration:.0f} | "
                    f"{r['status']} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
