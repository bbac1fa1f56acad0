"""``cartseesaw run`` (a controller on a rig in real time) and ``cartseesaw recordings verify``."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ._common import add_command, add_scenario_args, fmt_deg, fmt_mm, print_json, scenario_from_args

EXAMPLES = """  cartseesaw run --rig virtual --controller state-feedback --setpoint-mm 20
  cartseesaw run scenario.toml --rig virtual-process --out runs/live1
  cartseesaw run --rig virtual-process --fault sensor_nan@2:theta --out runs/nan-fault
  cartseesaw run --rig nidaq --rig-config rig.toml --controller state-feedback --duration 30
"""
VERIFY_EXAMPLES = """  cartseesaw recordings verify runs/live1
  cartseesaw recordings verify runs/live1/trace.csv --json
"""
EXIT_SAFE_STATE = 3
"""Exit code of a run that ended in the safe state (a fault, an e-stop)."""
EXIT_SIGNAL = 130
"""Exit code of a run stopped by Ctrl-C or SIGTERM (it still ends in the safe state)."""
STATUS_HZ = 4.0
"""Live status line updates per second on a terminal."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands."""
    p = add_command(
        sub, "run", "run a controller on a rig in real time (virtual or NI-DAQmx)", EXAMPLES
    )
    add_scenario_args(p, preset_flags=("--preset",))
    p.add_argument(
        "--rig",
        dest="rig_kind",
        default="virtual",
        metavar="KIND",
        help="virtual (in process), virtual-process (its own process), or nidaq",
    )
    p.add_argument("--rig-config", metavar="FILE", help="rig TOML: runner, limits, NI channels")
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[@T][:CH][=V]",
        help="inject a fault on a virtual rig at plant time T (repeatable), e.g. "
        "sensor_nan@1.5:theta, valve_stuck@1=2.0, supply_lost@1, latency@1=0.05, rig_died@1",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="virtual rig: advance one sample per read, whatever the clock (replay)",
    )
    p.add_argument(
        "--realtime-priority",
        type=int,
        metavar="N",
        help="run the loop under SCHED_FIFO priority N (Linux, needs the privilege)",
    )
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/live-<time>)")
    p.add_argument("--no-record", action="store_true", help="write no run folder")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    p.add_argument("--no-status", action="store_true", help="no live status line")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON (SI)")
    p.set_defaults(func=run)

    rec = add_command(sub, "recordings", "inspect live-run recordings", VERIFY_EXAMPLES)
    rec_sub = rec.add_subparsers(dest="recordings_command", metavar="ACTION")
    v = add_command(
        rec_sub,
        "verify",
        "check a recording (run folder or trace.csv) and report where it ends",
        VERIFY_EXAMPLES,
    )
    v.add_argument("path", metavar="PATH", help="a run folder or its trace.csv")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    v.set_defaults(func=verify)
    rec.set_defaults(func=lambda args: rec.print_help() or 2)


def prepare(args: argparse.Namespace) -> dict[str, Any]:
    """Validate everything (scenario, rig kind, rig config, faults) before anything is opened."""
    from ..controllers.registry import make_controller
    from ..errors import field_error
    from ..estimators import make_estimator
    from ..rig import RIG_KINDS
    from ..rig.config import RigConfig, load_rig_config, rig_config_from_dict
    from ..rig.virtual import parse_fault
    from ..sim.model import build_model
    from ..sim.sampled_data import Timing

    if args.rig_kind not in RIG_KINDS:
        raise field_error("--rig", args.rig_kind, f"one of {', '.join(RIG_KINDS)}")
    scenario = scenario_from_args(args)
    if args.rig_config:
        config = load_rig_config(args.rig_config)
    else:
        config = RigConfig()
    if config.period_given:
        t = scenario.timing
        scenario = scenario.replace(
            timing=Timing(dt=config.runner.dt, n_sub=t.n_sub, delay_steps=t.delay_steps)
        )
    settings = rig_config_from_dict({}, dt=scenario.timing.dt).runner
    if args.rig_config:
        import dataclasses

        settings = dataclasses.replace(config.runner, dt=scenario.timing.dt)
    if args.realtime_priority is not None:
        import dataclasses

        settings = dataclasses.replace(settings, realtime_priority=args.realtime_priority)
    faults = [parse_fault(text) for text in args.fault]
    if args.rig_kind == "nidaq" and (faults or args.lockstep):
        flag = "--fault" if faults else "--lockstep"
        raise field_error(flag, args.fault or True, "a virtual rig (--rig virtual...)")
    if args.rig_kind == "nidaq" and config.nidaq is None:
        raise field_error("--rig-config", args.rig_config, "a rig TOML with a [nidaq] table")
    if args.rig_kind == "virtual" and any(f.kind == "rig_died" for f in faults):
        raise field_error("--fault", "rig_died", "--rig virtual-process (a rig process to kill)")
    rig_params = scenario.rig()
    model = build_model(rig_params, scenario.plant, scenario.linearize_at)
    controller = make_controller(scenario.controller, rig_params, scenario.controller_settings)
    estimator = make_estimator(scenario.estimator, model, scenario.timing.dt)
    if estimator is None and args.rig_kind == "nidaq":
        raise field_error(
            "estimator",
            "ideal",
            "a real estimator for --rig nidaq (the real rig has no true state to give)",
        )
    out = None
    if not args.no_record:
        from pathlib import Path

        from ..io.runfolder import prepare_out_dir

        out = Path(args.out or f"runs/live-{time.strftime('%Y%m%d-%H%M%S')}")
        prepare_out_dir(out, args.overwrite)
    return {
        "scenario": scenario,
        "config": config,
        "settings": settings,
        "faults": faults,
        "controller": controller,
        "estimator": estimator,
        "rig_params": rig_params,
        "out": out,
    }


def run(args: argparse.Namespace) -> int:
    """Run live and report."""
    from ..analysis.metrics import compute_metrics
    from ..io.config import dump_scenario
    from ..io.recorder import LiveRecorder
    from ..io.runfolder import run_meta
    from ..rig import Runner, open_rig

    p = prepare(args)
    scenario = p["scenario"]
    start = time.perf_counter()
    with open_rig(
        args.rig_kind,
        scenario,
        config=p["config"],
        faults=p["faults"],
        lockstep=args.lockstep,
        realtime_priority=p["settings"].realtime_priority,
    ) as rig:
        runner = Runner(
            rig,
            p["controller"],
            rig_params=p["rig_params"],
            controller_name=scenario.controller,
            controller_settings=scenario.controller_settings,
            reference=scenario.reference,
            duration=scenario.duration,
            settings=p["settings"],
            limits=p["config"].limits,
            estimator=p["estimator"],
            delay_steps=scenario.timing.delay_steps,
            initial_estimate=scenario.x0 if rig.has_truth else None,
        )
        recorder = None
        if p["out"] is not None:
            meta = run_meta(scenario.seed, 0.0, {"rig": rig.describe()})
            recorder = LiveRecorder(
                p["out"],
                runner.columns,
                runner.dt,
                dump_scenario(scenario),
                meta,
                overwrite=args.overwrite,
                realtime_priority=p["settings"].realtime_priority,
            )
            runner.recorder = recorder
        if sys.stdout.isatty() and not (args.no_status or args.json):
            runner.subscribe(StatusLine(sys.stdout))
        try:
            outcome = runner.run()
        except BaseException as exc:
            if recorder is not None:
                recorder.close({"status": f"error: {type(exc).__name__}: {exc}"}, {})
            raise
        wall = time.perf_counter() - start
        if recorder is not None:
            metrics = live_metrics(outcome.result, compute_metrics)
            recorder.close(
                {
                    "status": outcome.status,
                    "wall_time_s": wall,
                    "timing": outcome.timing,
                    "commands": outcome.commands,
                    "fault": outcome.fault,
                    "rig_status": outcome.rig_status,
                    "runner": _settings_dict(p["settings"]),
                    "limits": _settings_dict(p["config"].limits),
                },
                {"metrics.json": metrics, "timing.json": outcome.timing},
            )
    return report(args, scenario, outcome, p["out"])


def live_metrics(result: Any, compute: Any) -> dict[str, Any]:
    """The simulator's metrics of a live trace (only the status if it is too short for them)."""
    if result.time.size < 2:
        return {"status": result.status}
    try:
        return compute(result)
    except (ValueError, IndexError) as exc:
        return {"status": result.status, "metrics_error": str(exc)}


def _settings_dict(obj: Any) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(obj)


def report(args: argparse.Namespace, scenario: Any, outcome: Any, out: Any) -> int:
    """Print the outcome and choose the exit code."""
    timing = outcome.timing
    code = 0
    if outcome.fault is not None:
        reason = outcome.fault["detail"]
        code = EXIT_SIGNAL if outcome.fault["kind"] == "e-stop" and "SIG" in reason else 0
        code = code or EXIT_SAFE_STATE
    if args.json:
        print_json(
            {
                "status": outcome.status,
                "fault": outcome.fault,
                "timing": timing,
                "out": str(out) if out else None,
                "rows": int(outcome.result.time.size),
            }
        )
        return code
    res = outcome.result
    print(
        f"controller {scenario.controller} on the {args.rig_kind} rig, "
        f"{res.time.size} samples at {timing['period_s'] * 1e3:g} ms: {outcome.status}"
    )
    if res.time.size:
        print(f"  last r     {fmt_mm(res.states[-1, 0])}   theta {fmt_deg(res.states[-1, 2])}")
    us = 1e6
    print(
        f"  lateness p50 {timing['lateness_p50_s'] * us:.0f} us, p99 "
        f"{timing['lateness_p99_s'] * us:.0f} us, max {timing['lateness_max_s'] * us:.0f} us; "
        f"overruns {timing['overruns']}, missed periods {timing['missed_periods']}"
    )
    print(f"  run folder: {out}" if out else "  (--no-record: nothing written)")
    return code


class StatusLine:
    """A telemetry subscriber that rewrites one status line on a terminal a few times a second."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self._last = 0.0

    def __call__(self, batch: Any) -> None:
        """Print the newest sample of ``batch`` at most :data:`STATUS_HZ` times a second."""
        now = time.monotonic()
        st = batch.status
        done = st["state"] != "running"
        if not len(batch.rows) and not done:
            return
        if now - self._last < 1.0 / STATUS_HZ and not done:
            return
        self._last = now
        if len(batch.rows):
            row = dict(zip(batch.names, batch.rows[-1], strict=True))
            self._row = row
        row = getattr(self, "_row", None)
        if row is None:
            return
        lateness_max = st["max_lateness"] * 1e6
        text = (
            f"\r  t {row['t']:7.3f}/{st['duration']:g} s  r {fmt_mm(row['r_meas'])}  "
            f"theta {fmt_deg(row['theta_meas'])}  force {row['force']:+.3f} N  "
            f"late {st['late_periods']}  max {lateness_max:.0f} us  [{st['state']}]"
        )
        self.stream.write(text + ("\n" if done else ""))
        self.stream.flush()


def verify(args: argparse.Namespace) -> int:
    """Check a recording; exit 0 if intact up to where it ends, 1 if damaged."""
    from ..io.recorder import verify_recording

    report_ = verify_recording(args.path)
    if args.json:
        import dataclasses

        print_json({**dataclasses.asdict(report_), "intact": report_.intact})
    else:
        print(report_.summary())
    return 0 if report_.intact else 1
