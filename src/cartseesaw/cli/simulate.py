"""``cartseesaw simulate``."""

from __future__ import annotations

import argparse
import time

from ._common import (
    add_command,
    add_scenario_args,
    fmt_deg,
    fmt_mm,
    print_json,
    scenario_from_args,
    step_lines,
)

EXAMPLES = """  cartseesaw simulate --controller lqr --setpoint-mm 50
  cartseesaw simulate --controller state-feedback --x0 0.08,0,0,0 --setpoint 0 --duration 10
  cartseesaw simulate scenario.toml --setpoint-mm 50 --out runs/demo
  cartseesaw simulate --controller constant --set force=0.2 --duration 2 --json
  cartseesaw simulate --controller examples/custom_controller.py:SaturatedStateFeedback
  cartseesaw simulate --controller lqr-ff --setpoint-mm 40 --engine compiled
  cartseesaw simulate --rig pneumatic --controller pid --setpoint-mm 50 --estimator kalman
"""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = add_command(sub, "simulate", "simulate one scenario on the simulated rig", EXAMPLES)
    add_scenario_args(p)
    p.add_argument(
        "--engine",
        choices=["interpreted", "compiled"],
        help="simulation engine (default interpreted; a PATH.py:ClassName controller needs it)",
    )
    p.add_argument("--out", metavar="DIR", help="write a run folder here")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON (SI)")
    p.set_defaults(func=run)


def _say_if_compiling(engine: str) -> None:
    """One line on stderr when this run is the one that compiles the numba kernels."""
    import sys

    from .._numba_cache import COMPILING_NOTICE, is_cached

    if engine == "compiled":
        from ..sim.rollout import rollout as probe
    else:
        from ..sim.sample import actuate as probe
    if is_cached(probe) is False:
        sys.stderr.write(f"cartseesaw: {COMPILING_NOTICE}\n")
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    """Simulate and report."""
    import numpy as np

    from ..analysis.metrics import compute_metrics
    from ..controllers.user import is_user_reference
    from ..errors import field_error
    from ..io.config import dump_scenario
    from ..io.runfolder import prepare_out_dir, run_meta, write_run, write_run_folder
    from ..scenario import run_scenario

    scenario = scenario_from_args(args)
    engine = args.engine or "interpreted"
    if engine == "compiled" and is_user_reference(scenario.controller):
        raise field_error(
            "--engine", engine, "interpreted for a controller from a file (PATH.py:ClassName)"
        )
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    _say_if_compiling(engine)
    start = time.perf_counter()
    result = run_scenario(scenario, engine=engine)
    wall = time.perf_counter() - start
    metrics = compute_metrics(result)
    if args.out:
        meta = run_meta(scenario.seed, wall)
        write_run_folder(
            args.out,
            lambda d: write_run(d, result, metrics, dump_scenario(scenario), meta),
            overwrite=args.overwrite,
        )
    if args.json:
        print_json(metrics)
        return 0
    x_end = result.states[-1]
    print(
        f"controller {scenario.controller} on rig '{scenario.preset}', "
        f"{scenario.duration:g} s at dt = {scenario.timing.dt * 1e3:g} ms: {metrics['verdict']}"
    )
    if metrics["verdict"] != "ok":
        print(f"  {metrics['verdict_detail']}")
    print(f"  final r     {fmt_mm(x_end[0])}   (reference {fmt_mm(result.reference[-1, 0])})")
    print(f"  final theta {fmt_deg(x_end[2])} (reference {fmt_deg(result.reference[-1, 2])})")
    for line in step_lines(metrics):
        print(f"  {line}")
    if scenario.controller == "none" and not metrics["max_abs_r"] and not metrics["peak_force"]:
        print(
            "  note: controller 'none' from rest: nothing moves; give one, e.g. "
            "--controller lqr --setpoint-mm 50"
        )
    if "p_a" in result.actuator_state_names and scenario.estimator == "ideal":
        print("  note: velocities came from the true state; the real rig needs --estimator kalman")
    if "p_a" in result.actuator_state_names:
        cols = result.columns()
        pa, pb = cols["p_a"] / 1e5, cols["p_b"] / 1e5
        va, vb = cols["valve_a_volts"], cols["valve_b_volts"]
        print(
            f"  chamber pressures A {np.nanmin(pa):.3f}-{np.nanmax(pa):.3f} bar abs, "
            f"B {np.nanmin(pb):.3f}-{np.nanmax(pb):.3f} bar abs; valve commands "
            f"A {np.nanmin(va):.2f}-{np.nanmax(va):.2f} V, "
            f"B {np.nanmin(vb):.2f}-{np.nanmax(vb):.2f} V"
        )
    print(f"  wall time {wall * 1e3:.0f} ms")
    print(f"  run folder: {args.out}" if args.out else "  (no --out given: nothing written)")
    return 0
