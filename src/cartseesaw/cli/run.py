"""``cartseesaw run`` (a controller on a rig in real time) and ``cartseesaw recordings verify``."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ._common import add_command, add_scenario_args, fmt_deg, fmt_mm, print_json, scenario_from_args

EXAMPLES = """  cartseesaw run --controller lqr-ff --setpoint-mm 20 --duration 5
  cartseesaw run scenario.toml --backend virtual-process --out runs/live1
  cartseesaw run --backend virtual-process --controller lqr-ff --setpoint-mm 30 \\
      --fault sensor_nan@2:theta --out runs/nan-fault
  cartseesaw run --rig pneumatic --controller paper-supervisory --estimator kalman --setpoint-mm 30
  cartseesaw run --backend nidaq --rig-config examples/rigs/nidaq.toml --estimator kalman \\
      --controller state-feedback --duration 30
"""
DEPRECATED_RIG_KIND = (
    "cartseesaw: note: 'run --rig {kind}' is now 'run --backend {kind}'; --rig names the rig "
    "preset in every command"
)
"""Printed when the old spelling, ``run --rig virtual|virtual-process|nidaq``, is used."""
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
    add_scenario_args(p, preset_flags=("--rig", "--preset"))
    p.add_argument(
        "--backend",
        dest="rig_kind",
        default="virtual",
        metavar="KIND",
        help="what runs the rig: virtual (the simulated rig, in process), virtual-process (in "
        "its own process, over a socket), or nidaq (the real rig through NI-DAQmx)",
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


def make_session(args: argparse.Namespace) -> Any:
    """Validate everything (scenario, rig kind, rig config, faults) before anything is opened."""
    from ..errors import field_error
    from ..params import preset_names
    from ..rig import RIG_KINDS
    from ..rig.config import load_rig_config
    from ..rig.session import LiveSession
    from ..rig.virtual import parse_fault

    if args.preset in RIG_KINDS and args.preset not in preset_names():
        print(DEPRECATED_RIG_KIND.format(kind=args.preset), file=sys.stderr)
        args.rig_kind, args.preset = args.preset, None
    if args.rig_kind not in RIG_KINDS:
        raise field_error("--backend", args.rig_kind, f"one of {', '.join(RIG_KINDS)}")
    scenario = scenario_from_args(args)
    config = load_rig_config(args.rig_config) if args.rig_config else None
    if args.rig_kind == "nidaq" and (config is None or config.nidaq is None):
        raise field_error("--rig-config", args.rig_config, "a rig TOML with a [nidaq] table")
    faults = [parse_fault(text) for text in args.fault]
    if args.rig_kind == "virtual" and any(f.kind == "rig_died" for f in faults):
        raise field_error(
            "--fault", "rig_died", "--backend virtual-process (a rig process to kill)"
        )
    out = None
    if not args.no_record:
        out = args.out or f"runs/live-{time.strftime('%Y%m%d-%H%M%S')}"
        if args.out is None:  # (a given --out was checked before the command started)
            from ._validate import check_out_path

            check_out_path(out)
    return LiveSession(
        scenario,
        rig=args.rig_kind,
        config=config,
        faults=faults,
        out=out,
        overwrite=args.overwrite,
        lockstep=args.lockstep,
        realtime_priority=args.realtime_priority,
    )


def run(args: argparse.Namespace) -> int:
    """Run live and report."""
    session = make_session(args)
    if sys.stdout.isatty() and not (args.no_status or args.json):
        session.subscribe(StatusLine(sys.stdout))
    outcome = session.run()
    return report(args, session.scenario, outcome, session.out)


def report(args: argparse.Namespace, scenario: Any, outcome: Any, out: Any) -> int:
    """Print the outcome and choose the exit code."""
    timing = outcome.timing
    code = 0
    if outcome.fault is not None and outcome.fault["kind"] != "stop":
        reason = outcome.fault["detail"]
        code = EXIT_SIGNAL if outcome.fault["kind"] == "e-stop" and reason.startswith("SIG") else 0
        code = code or EXIT_SAFE_STATE
    verdict = None
    if outcome.status == "ok" and outcome.result.time.size > 2:
        from ..analysis.verdict import judge

        verdict = judge(outcome.result)
    if args.json:
        print_json(
            {
                "status": outcome.status,
                "verdict": verdict.text if verdict else outcome.status,
                "verdict_detail": verdict.explanation if verdict else outcome.status,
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
        f"{res.time.size} samples at {timing['period_s'] * 1e3:g} ms: "
        + (verdict.text if verdict else outcome.status)
    )
    if verdict and not verdict.ok:
        print(f"  {verdict.explanation}")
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
        if getattr(self, "_finished", False):
            return
        self._finished = done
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
