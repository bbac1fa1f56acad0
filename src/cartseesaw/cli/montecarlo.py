"""``cartseesaw montecarlo`` and ``cartseesaw sweep``: many rollouts on the compiled engine."""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from ._common import add_command, add_scenario_args, fmt_mm, print_json, scenario_from_args

MC_EXAMPLES = """  cartseesaw montecarlo --controller state-feedback --x0 0.08,0,0,0 --n 1000 \\
      --vary cart_mass=10% --vary spring_stiffness=5%
  cartseesaw montecarlo scenario.toml --n 100000 --vary seesaw_inertia=normal:5% --out runs/mc
  cartseesaw montecarlo --controller lqr --setpoint-mm 50 --n 2000 --vary cart_mass=20% \\
      --dask-local 2 --out runs/mc --json
  cartseesaw montecarlo --controller lqr --setpoint-mm 50 --n 2000 --vary cart_mass=20% \\
      --out runs/mc --resume
  cartseesaw montecarlo --controller lqr --setpoint-mm 50 --n 2000 --vary cart_mass=20% \\
      --rerun 17
"""
SWEEP_EXAMPLES = """  cartseesaw sweep --controller state-feedback --x0 0.08,0,0,0 \\
      --grid cart_mass=0.3:0.45:lin:4 --grid spring_stiffness=6:12:lin:4
  cartseesaw sweep scenario.toml --controller lqr --grid q_r=1:1000:log:7 --out runs/sweep
  cartseesaw sweep --controller constant --grid force=-0.2,0,0.2 --json
  cartseesaw sweep --controller lqr-ff --grid q_r=1:1000:log:2 --grid r=0.1:10:log:2 --random 200
"""


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="DIR", help="write chunks, tables, summary and report here")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    p.add_argument("--overwrite", action="store_true", help="replace a previous sweep in --out")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (SI)")
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes (default: none; chunks run in this process on all cores)",
    )
    p.add_argument(
        "--dask-local", type=int, metavar="N", help="start a Dask LocalCluster of N workers"
    )
    p.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="send chunks to an existing Dask cluster"
    )
    p.add_argument("--chunk-size", type=int, metavar="N", help="rollouts per chunk")
    p.add_argument(
        "--kernel",
        choices=["fast", "exact"],
        default="fast",
        help="batch kernel: fast (lanes; the exact one runs where it does not apply, and says "
        "so) or exact (bit for bit with simulate) (default: %(default)s)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands."""
    p = add_command(
        sub,
        "montecarlo",
        "Monte-Carlo robustness: N rollouts with rig parameters drawn around nominal",
        MC_EXAMPLES,
    )
    add_scenario_args(p)
    p.add_argument("--n", type=int, required=True, metavar="N", help="number of rollouts")
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="NAME=SPREAD",
        help="vary a rig parameter: 10%% (uniform ±10 %%), uniform:10%%, normal:5%% (σ)",
    )
    p.add_argument(
        "--rerun", type=int, metavar="I", help="rerun rollout I alone (interpreted) and report it"
    )
    _executor_args(p)
    p.set_defaults(func=run_montecarlo_cmd)

    p = add_command(
        sub,
        "sweep",
        "grid sweep over controller settings or rig parameters, with the Pareto front",
        SWEEP_EXAMPLES,
    )
    add_scenario_args(p)
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=LO:HI:log:N",
        help="a grid axis: LO:HI:log:N, LO:HI:lin:N or V1,V2,... (repeatable)",
    )
    p.add_argument(
        "--random",
        type=int,
        metavar="N",
        help="random search: N points drawn over the axes' ranges (log axes log-uniformly)",
    )
    _executor_args(p)
    p.set_defaults(func=run_sweep_cmd)


def _scenario_flags(args: argparse.Namespace, scenario: Any) -> list[str]:
    """The flags that rebuild the same scenario (for the commands the summary prints)."""
    flags: list[str] = [args.scenario] if args.scenario else []
    flags += ["--controller", scenario.controller]
    for text in args.settings:
        flags += ["--set", text]
    names = ("q", "r", "x0", "setpoint", "setpoint_mm", "rig", "plant", "estimator", "duration")
    for name in (*names, "dt", "n_sub"):
        value = getattr(args, name, None)
        if value is not None:
            flags += [f"--{name.replace('_', '-')}", str(value)]
    for text in args.param:
        flags += ["--param", text]
    if args.delay is not None:
        flags += ["--delay", str(args.delay)]
    flags += ["--seed", str(scenario.seed)]
    return flags


def _workers(args: argparse.Namespace) -> int:
    from ..errors import field_error

    if args.workers is not None and args.workers < 1:
        raise field_error("--workers", args.workers, "an integer >= 1")
    if args.dask_local is not None:
        return max(1, args.dask_local)
    if args.scheduler is not None:
        return os.cpu_count() or 1
    return args.workers or 1  # in process: one chunk at a time, on all cores


def _check_out(args: argparse.Namespace) -> Path | None:
    from ..errors import field_error

    if args.resume and not args.out:
        raise field_error("--resume", True, "an --out folder to resume")
    return Path(args.out) if args.out else None


def run_montecarlo_cmd(args: argparse.Namespace) -> int:
    """Run the Monte-Carlo study and report it."""
    from ..errors import field_error
    from ..sweep.montecarlo import MonteCarloPlan, check_count, run_montecarlo
    from ..sweep.spec import parse_variation
    from ..sweep.tasks import check_compiled

    n = check_count(args.n)
    scenario = scenario_from_args(args)
    check_compiled(scenario)
    rig = scenario.rig()
    variations = tuple(parse_variation(t, rig) for t in args.vary)
    varied = [v.name for v in variations]
    if len(set(varied)) != len(varied):
        twice = next(name for name in varied if varied.count(name) > 1)
        raise field_error("--vary", twice, "each parameter varied once (it was given twice)")
    plan = MonteCarloPlan(scenario, variations, n, scenario.seed)
    flags = _scenario_flags(args, scenario) + ["--n", str(n)]
    for v in variations:
        flags += ["--vary", v.text()]
    hint = shlex.join(["cartseesaw", "montecarlo", *flags])
    if args.rerun is not None:
        return _rerun(plan, args, hint)
    plan.values()  # a non-physical draw fails here, before any worker starts
    out = _check_out(args)
    from ..sweep.executor import open_pool

    start = time.perf_counter()
    with open_pool(args.workers, args.dask_local, args.scheduler) as pool:
        summary = run_montecarlo(
            plan,
            pool,
            workers=_workers(args),
            out=out,
            resume=args.resume,
            overwrite=args.overwrite,
            chunk_size=args.chunk_size,
            rerun_hint=hint,
            kernel=args.kernel,
        )
    summary["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print_json(summary)
        return 0
    _print_mc(summary)
    return 0


def _rerun(plan: Any, args: argparse.Namespace, hint: str) -> int:
    from ..analysis.metrics import compute_metrics
    from ..sweep.montecarlo import rerun_one

    rig, result = rerun_one(plan, args.rerun)
    metrics = compute_metrics(result)
    if args.out:
        from ..io.config import dump_scenario
        from ..io.runfolder import run_meta, write_run, write_run_folder

        meta = run_meta(int(plan.seeds()[args.rerun]), 0.0)
        meta = {**meta, "montecarlo_index": args.rerun, "command": f"{hint} --rerun {args.rerun}"}
        scenario = plan.scenario
        write_run_folder(
            args.out,
            lambda d: write_run(d, result, metrics, dump_scenario(scenario), meta),
            overwrite=args.overwrite,
        )
    values = {k: float(v[args.rerun]) for k, v in plan.values().items()}
    if args.json:
        print_json({"index": args.rerun, "params": values, "metrics": metrics})
        return 0
    params = ", ".join(f"{k} = {v:.6g}" for k, v in values.items()) or "nominal"
    seed = int(plan.seeds()[args.rerun])
    print(f"rollout {args.rerun} ({params}), seed {seed}: {metrics['verdict']}")
    if metrics["verdict"] != "ok":
        print(f"  {metrics['verdict_detail']}")
    settle = metrics["settling_time_r"] if metrics["verdict"] == "ok" else math.nan
    print(
        f"  iae r {metrics['iae_r']:.4g} m*s, settling r "
        + (f"{settle:.3f} s" if math.isfinite(settle) else f"n/a ({metrics['verdict']})")
        + f", max |r| {fmt_mm(metrics['max_abs_r'])}, peak force {metrics['peak_force']:.3f} N"
    )
    print(f"  run folder: {args.out}" if args.out else "  (no --out given: nothing written)")
    return 0


def _print_mc(s: dict[str, Any]) -> None:
    out = sys.stdout
    out.write(
        f"Monte-Carlo: controller {s['controller']}, N = {s['n']}, "
        f"{', '.join(s['variations']) or 'no variation'} ({s['executor']}, "
        f"{s['kernel']} kernel, {s['wall_time_s']:.1f} s)\n"
    )
    out.write(
        f"  ok {s['fraction_ok'] * 100:.1f} % (completed, settled, off the end stops); "
        f"settled {s['fraction_settled'] * 100:.1f} %, within stroke "
        f"{s['fraction_within_stroke'] * 100:.1f} %, "
        f"completed {s['fraction_completed'] * 100:.1f} %\n"
    )
    out.write(f"  {'metric':<26}{'median':>11}{'p05':>11}{'p95':>11}{'max':>11}  not finite\n")
    for name in ("iae_r", "settling_time_r", "overshoot_r", "peak_force", "max_abs_r"):
        d = s["metrics"][name]
        if d["count"]:
            out.write(
                f"  {name:<26}{d['median']:>11.4g}{d['p05']:>11.4g}{d['p95']:>11.4g}"
                f"{d['max']:>11.4g}  {d['n_inf'] + d['n_nan']}\n"
            )
    out.write("  worst cases:\n")
    for w in s["worst"][:3]:
        params = ", ".join(f"{k}={v:.5g}" for k, v in w["params"].items())
        out.write(f"    #{w['index']} ({params}): {w['status']}, iae r {w['iae_r']:.4g}\n")
        out.write(f"      rerun: {w['rerun']}\n")
    out.write(f"  report: {s['report']}\n" if "report" in s else "  (no --out: nothing written)\n")


def _parse_axis(text: str, scenario: Any, settings: dict[str, Any]) -> Any:
    """One ``--grid`` axis; an axis that is another controller's setting says which controller."""
    from ..controllers.registry import controller_names, controller_spec
    from ..errors import ParameterError, field_error
    from ..sweep.spec import grid_settings, parse_grid

    try:
        return parse_grid(text, scenario.rig(), settings)
    except ParameterError:
        name = text.split("=", 1)[0].strip()
        owners = [
            c for c in controller_names() if name in grid_settings(controller_spec(c).settings)
        ]
        if not owners or name in grid_settings(settings):
            raise
        first = "lqr" if "lqr" in owners else owners[0]
        raise field_error(
            "--grid",
            name,
            f"a rig parameter or a setting of controller '{scenario.controller}'",
            hint=f"{name} is a setting of {', '.join(owners)}: add --controller {first}",
        ) from None


def run_sweep_cmd(args: argparse.Namespace) -> int:
    """Run the grid sweep and report the front and the best design."""
    from ..controllers.registry import controller_spec
    from ..errors import field_error
    from ..sweep.executor import open_pool
    from ..sweep.grid import SweepPlan, run_sweep
    from ..sweep.spec import check_axes
    from ..sweep.tasks import check_compiled

    scenario = scenario_from_args(args)
    check_compiled(scenario)
    if not args.grid:
        raise field_error(
            "--grid", None, "at least one grid axis, e.g. --grid cart_mass=0.3:0.4:lin:5"
        )
    settings = {**controller_spec(scenario.controller).settings, **scenario.controller_settings}
    axes = tuple(_parse_axis(t, scenario, settings) for t in args.grid)
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise field_error("--grid", names, "each axis named once")
    check_axes(axes, scenario)
    if args.random is not None and args.random < 1:
        raise field_error("--random", args.random, "a number of points >= 1")
    plan = SweepPlan(scenario, axes, args.random)
    out = _check_out(args)
    prefix = shlex.join(["cartseesaw", "simulate", *_scenario_flags(args, scenario)])
    start = time.perf_counter()
    with open_pool(args.workers, args.dask_local, args.scheduler) as pool:
        summary = run_sweep(
            plan,
            pool,
            workers=_workers(args),
            out=out,
            resume=args.resume,
            overwrite=args.overwrite,
            chunk_size=args.chunk_size,
            command_prefix=prefix,
            kernel=args.kernel,
        )
    summary["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print_json(summary)
        return 0
    print(
        f"sweep: controller {summary['controller']}, {summary['n']} points over "
        f"{', '.join(summary['axes'])} ({summary['executor']}, {summary['kernel']} kernel, "
        f"{summary['wall_time_s']:.1f} s)"
    )
    print(f"  {summary['fraction_settled'] * 100:.1f} % settled within the stroke")
    if summary["note"]:
        print(f"  note: {summary['note']}")
    print(
        f"  Pareto front ({len(summary['front'])} points): settling r [s], overshoot r [%], effort"
    )
    for row in summary["front"][:10]:
        values = ", ".join(f"{k}={v:.4g}" for k, v in row["values"].items())
        over = row["overshoot_r"]
        print(
            f"    {values}: {row['settling_time_r']:.3f} s, "
            + (f"{over:.1f} %" if math.isfinite(over) else "n/a")
            + f", {row['force_effort']:.4g} N^2*s"
        )
    best = summary["best"]
    if best:
        print(f"  best design: {', '.join(f'{k}={v:.4g}' for k, v in best['values'].items())}")
        print(f"    reproduce: {best['command']}")
    else:
        print("  no settled design within the stroke on this grid")
    print(
        f"  report: {summary['report']}" if "report" in summary else "  (no --out: nothing written)"
    )
    return 0
