"""``cartseesaw reproduce`` and ``cartseesaw experiment list|run``: the paper's experiments."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from ._common import add_command
from ._experiment_runs import (
    ExperimentProgress,
    check_jobs,
    print_table,
    run_all,
    run_spec,
    write_experiment,
)

REPRODUCE_EXAMPLES = """  cartseesaw reproduce --out runs/paper
  cartseesaw reproduce --out runs/paper --jobs 0          # one process per CPU (up to 4)
  cartseesaw reproduce --out runs/paper --overwrite --trace-step 1
  cartseesaw reproduce --only fig10 --out runs/fig10
  cartseesaw reproduce --rig pneumatic --out runs/pneumatic
"""
EXPERIMENT_EXAMPLES = """  cartseesaw experiment list
  cartseesaw experiment run fig9
  cartseesaw experiment run fig10 --controller paper-supervisory --controller supervisory-smooth
  cartseesaw experiment run fig11 --out runs/fig11 --json
  cartseesaw experiment run fig9 --controller lqr-ff \
      --controller examples/custom_controller.py:SaturatedStateFeedback
  cartseesaw experiment run fig9 --rig pneumatic --out runs/fig9-pneumatic
"""
TRACE_STEP = 5
"""Default: write every 5th sample (200 Hz) to trace.csv; metrics always use every sample."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce`` and ``experiment``."""
    p = add_command(
        sub,
        "reproduce",
        "run the paper's experiments (fig9, fig10, fig11) and the transfer and saturation ones "
        "with every controller; "
        "write run folders, figures and report.html",
        REPRODUCE_EXAMPLES,
    )
    p.add_argument("--out", metavar="DIR", help="output folder (new or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace a previous reproduce folder")
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="NAME",
        help="run only this experiment (repeatable)",
    )
    _trace_arg(p)
    p.add_argument(
        "--rig",
        default="paper",
        metavar="PRESET",
        help="rig preset; 'pneumatic' runs every experiment on the realistic rig too and "
        "reports it next to the ideal rig",
    )
    p.add_argument("--json", action="store_true", help="print the metrics and findings as JSON")
    # (kept apart from the lines above so that options others add there merge cleanly)

    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="run experiments in N parallel processes (0: one per CPU, at most 4)",
    )
    p.set_defaults(func=run_reproduce)

    p = add_command(sub, "experiment", "list or run one named experiment", EXPERIMENT_EXAMPLES)
    esub = p.add_subparsers(dest="experiment_command", metavar="ACTION")
    lp = esub.add_parser("list", help="the shipped experiments")
    lp.add_argument("--json", action="store_true", help="print as JSON")
    lp.set_defaults(func=run_list)
    rp = esub.add_parser(
        "run",
        help="run one experiment",
        epilog="examples:\n" + EXPERIMENT_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rp.add_argument("name", metavar="NAME", help="experiment name (see 'experiment list')")
    rp.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="LABEL",
        help="run only this controller of the experiment (repeatable); PATH.py:ClassName adds "
        "your own",
    )
    rp.add_argument("--out", metavar="DIR", help="write run folders and the figure here")
    rp.add_argument("--overwrite", action="store_true", help="replace a previous run folder")
    _trace_arg(rp)
    rp.add_argument(
        "--rig",
        default="paper",
        metavar="PRESET",
        help="run on this rig preset ('pneumatic': with the Kalman filter and the retuned "
        "controllers; the folder gets pressures.png too)",
    )
    rp.add_argument("--json", action="store_true", help="print the metrics as JSON (SI)")
    rp.set_defaults(func=run_one)
    p.set_defaults(func=lambda args: _experiment_help(p))


def _trace_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dpi", type=int, default=100, metavar="DPI", help="resolution of figure.png")
    p.add_argument(
        "--trace-step",
        type=int,
        default=TRACE_STEP,
        metavar="N",
        help="write every Nth sample to each trace.csv (1: all; metrics use every sample)",
    )


def _experiment_help(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def _check_step(n: int) -> int:
    from ..errors import field_error

    if n < 1:
        raise field_error("--trace-step", n, "an integer >= 1")
    return n


def run_list(args: argparse.Namespace) -> int:
    """Print the experiments."""
    from ..experiments import experiment_names, load_experiment

    specs = [load_experiment(n) for n in experiment_names()]
    if args.json:
        from ._common import print_json

        print_json(
            [
                {
                    "name": s.name,
                    "title": s.title,
                    "paper_figure": s.paper_figure,
                    "summary": s.summary,
                    "controllers": s.labels(),
                    "duration": s.scenario.duration,
                }
                for s in specs
            ]
        )
        return 0
    for s in specs:
        fig = f" [{s.paper_figure}]" if s.paper_figure else ""
        print(f"{s.name:<9} {s.title}{fig}")
        print(f"{'':<9} {s.summary}; {s.scenario.duration:g} s")
        print(f"{'':<9} controllers: {', '.join(s.labels())}")
    return 0


def run_one(args: argparse.Namespace) -> int:
    """``experiment run NAME``."""
    from ..experiments import load_experiment
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder
    from ..plain import plain

    step = _check_step(args.trace_step)
    spec = load_experiment(args.name)
    rig_name = getattr(args, "rig", "paper")
    if rig_name != "paper":
        from ..experiments.pneumatic import on_rig
        from ..params import preset

        preset(rig_name)  # validates the name
        spec = on_rig(spec, preset=rig_name)
    # A PATH.py:ClassName controller joins the experiment's own, labelled by its class name.
    from ..controllers.user import is_user_reference
    from ..experiments import ControllerEntry

    own = {c: c.rpartition(":")[2] for c in args.controller if is_user_reference(c)}
    added = tuple(ControllerEntry(c, label) for c, label in own.items())
    spec = dataclasses.replace(spec, controllers=spec.controllers + added) if added else spec
    labels = [spec.entry(own.get(c, c)).label for c in args.controller] or None
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    start = time.perf_counter()
    res, walls = run_spec(spec, labels)
    if args.out:

        def writer(tmp: Path) -> None:
            write_experiment(tmp, res, walls, step, args.dpi, split=rig_name == "paper")
            if "p_a" in res.runs[0].result.actuator_state_names:
                from ..analysis.plots import figure_png
                from ..analysis.pneumatic_report import plot_pneumatics

                png = figure_png(plot_pneumatics(res), dpi=args.dpi)
                (tmp / "pressures.png").write_bytes(png)
            meta = run_meta(None, time.perf_counter() - start, {"experiment": spec.name})
            (tmp / "meta.json").write_text(json.dumps(plain(meta), indent=2) + "\n")

        write_run_folder(args.out, writer, overwrite=args.overwrite)
    if args.json:
        from ._common import print_json

        print_json({"experiment": spec.name, "metrics": res.metrics_table()})
        return 0
    print_table(res)
    print(f"\n  wall time {time.perf_counter() - start:.1f} s")
    print(f"  written to {args.out}/" if args.out else "  (no --out given: nothing written)")
    return 0


def run_reproduce(args: argparse.Namespace) -> int:
    """``reproduce``: every experiment, run folders, figures, report."""
    from ..analysis.findings import compute_findings
    from ..analysis.report import build_report
    from ..experiments import experiment_names, load_experiment
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder
    from ..plain import plain

    step = _check_step(args.trace_step)
    names = experiment_names()
    if args.only:
        for n in args.only:
            load_experiment(n)  # validates the name
        names = [n for n in names if n in args.only]
    if getattr(args, "rig", "paper") != "paper":
        from ..params import preset
        from ._rig_reproduce import run_reproduce_on_rig

        preset(args.rig)  # validates the name
        return run_reproduce_on_rig(args, step, names)
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    check_jobs(args.jobs)
    start = time.perf_counter()
    results, walls = {}, {}
    progress = ExperimentProgress(names)
    for name, (res, wall) in run_all(names, args.jobs, progress).items():
        results[name], walls[name] = res, wall
        if not args.json:
            print_table(res)
    rig = next(iter(results.values())).spec.scenario.rig()
    findings = compute_findings(results, rig)
    if not args.json:
        print("\nfindings:")
        for f in findings:
            print(f"  [{'holds' if f.passed else 'FAILS'}] {f.title}")
    summary = {
        "experiments": {n: r.metrics_table() for n, r in results.items()},
        "findings": [
            {
                "key": f.key,
                "title": f.title,
                "passed": f.passed,
                "text": f.text,
                "numbers": f.numbers,
            }
            for f in findings
        ],
    }
    if args.out:

        def writer(tmp: Path) -> None:
            figures: dict[str, list[bytes]] = {}
            for n, r in results.items():
                main = write_experiment(tmp / n, r, walls[n], step, split=True)
                view = tmp / n / "paper_view.png"
                figures[n] = [view.read_bytes(), main] if view.exists() else [main]
            import matplotlib

            meta = run_meta(
                None,
                time.perf_counter() - start,
                {"experiments": names, "matplotlib": matplotlib.__version__},
            )
            (tmp / "meta.json").write_text(json.dumps(plain(meta), indent=2) + "\n")
            (tmp / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")
            (tmp / "report.html").write_text(build_report(results, figures, findings, rig, meta))

        write_run_folder(args.out, writer, overwrite=args.overwrite)
    if args.json:
        from ._common import print_json

        print_json(summary)
        return 0
    print(f"\nwall time {time.perf_counter() - start:.1f} s")
    if args.out:
        print(f"report: {Path(args.out) / 'report.html'}")
        print(
            "figures: "
            + ", ".join(str(Path(args.out) / n / "paper_view.png") for n in names)
            + " (the paper's view); figure.png beside each (the improved controllers)"
        )
    else:
        print("(no --out given: nothing written)", file=sys.stderr)
    return 0 if all(f.passed for f in findings) else 1
