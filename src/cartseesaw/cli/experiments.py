"""``cartseesaw reproduce`` and ``cartseesaw experiment list|run``: the paper's experiments."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from ._common import add_command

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
        help="run only this controller of the experiment (repeatable)",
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


def _decimate(result: Any, step: int) -> Any:
    """A copy of a SimResult with every ``step``-th row (for a lighter trace.csv)."""
    import dataclasses

    if step == 1:
        return result
    sl = slice(None, None, step)
    return dataclasses.replace(
        result,
        time=result.time[sl],
        states=result.states[sl],
        actuator_states=result.actuator_states[sl],
        force=result.force[sl],
        force_cmd=result.force_cmd[sl],
        inputs=result.inputs[sl],
        reference=result.reference[sl],
        disturbance=result.disturbance[sl],
        measurements=result.measurements[sl],
        estimates=result.estimates[sl],
        controller_log={k: v[sl] for k, v in result.controller_log.items()},
    )


def _run_named(name: str) -> tuple[Any, dict[str, float]]:
    """Run a shipped experiment by name (the unit of work of a worker process)."""
    from ..experiments import load_experiment

    return _run_spec(load_experiment(name))


class ExperimentProgress:
    """One line per finished experiment on stderr, with the time left estimated.

    The estimate weighs each experiment by its simulated time × its number of controllers
    (the cost of the interpreted engine is about proportional to both).
    """

    def __init__(self, names: list[str], stream: Any = None):
        from ..experiments import load_experiment

        self.stream = stream or sys.stderr
        specs = {n: load_experiment(n) for n in names}
        self.weight = {n: s.scenario.duration * len(s.labels()) for n, s in specs.items()}
        self.total = sum(self.weight.values())
        self.done_weight = 0.0
        self.count = 0
        self.n = len(names)
        self.start = time.perf_counter()
        sims = sum(len(s.labels()) for s in specs.values())
        self.stream.write(
            f"reproduce: {self.n} experiment{'s' if self.n != 1 else ''}, {sims} simulations "
            "(the first run also compiles the kernels) ...\n"
        )
        self.stream.flush()

    def finished(self, name: str, controllers: int) -> None:
        """Report experiment ``name`` as done."""
        self.count += 1
        self.done_weight += self.weight[name]
        elapsed = time.perf_counter() - self.start
        left = self.total - self.done_weight
        eta = f", about {elapsed / self.done_weight * left:.0f} s left" if left > 0 else ""
        self.stream.write(
            f"  [{self.count}/{self.n}] {name}: {controllers} controllers, "
            f"{elapsed:.1f} s elapsed{eta}\n"
        )
        self.stream.flush()


def _run_all(
    names: list[str], jobs: int, progress: ExperimentProgress | None = None
) -> dict[str, tuple[Any, dict[str, float]]]:
    """Run experiments, in ``jobs`` spawned processes when > 1; results in ``names`` order."""
    import os

    def report(name: str, got: tuple[Any, dict[str, float]]) -> tuple[Any, dict[str, float]]:
        if progress:
            progress.finished(name, len(got[0].runs))
        return got

    if jobs == 0:
        jobs = min(os.cpu_count() or 1, 4, len(names))
    if jobs <= 1 or len(names) <= 1:
        return {n: report(n, _run_named(n)) for n in names}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: forking a process that may hold threads (numba, BLAS) can deadlock
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(_run_named, n): n for n in names}
        done = {futures[f]: report(futures[f], f.result()) for f in as_completed(futures)}
        return {n: done[n] for n in names}


def _run_spec(spec: Any, labels: list[str] | None = None) -> tuple[Any, dict[str, float]]:
    """Run an experiment one controller at a time, timing each (the core has no clock)."""
    from ..experiments import ExperimentResult, run_experiment

    runs, walls = [], {}
    for label in labels or spec.labels():
        start = time.perf_counter()
        res = run_experiment(spec, [label])
        walls[label] = time.perf_counter() - start
        runs.extend(res.runs)
    return ExperimentResult(spec, tuple(runs)), walls


def _write_experiment(
    folder: Path, res: Any, walls: dict[str, float], step: int, dpi: int = 100, split: bool = False
) -> bytes:
    """Write one experiment's run folders and figure under ``folder``; return figure.png.

    With ``split``, ``paper_view.png`` shows the paper's controllers as the paper does (r and θ)
    and ``figure.png`` the others in detail; without, ``figure.png`` shows every controller.
    """
    from ..analysis.plots import figure_png, plot_experiment, plot_paper_view
    from ..io.config import dump_scenario
    from ..io.runfolder import run_meta, write_run

    folder.mkdir(parents=True, exist_ok=True)
    for run in res.runs:
        d = folder / run.entry.label
        d.mkdir()
        meta = run_meta(
            run.scenario.seed,
            walls.get(run.entry.label, math.nan),
            {"experiment": res.spec.name, "controller_label": run.entry.label, "trace_step": step},
        )
        write_run(d, _decimate(run.result, step), run.metrics, dump_scenario(run.scenario), meta)
    labels = None
    if split:
        if any(run.entry.is_paper for run in res.runs):
            (folder / "paper_view.png").write_bytes(figure_png(plot_paper_view(res), dpi=dpi))
        labels = [run.entry.label for run in res.runs if not run.entry.is_paper] or None
    png = figure_png(plot_experiment(res, labels), dpi=dpi)
    (folder / "figure.png").write_bytes(png)
    (folder / "experiment.toml").write_text(res.spec.source)
    return png


def _print_table(res: Any) -> None:
    from ..analysis.verdict import withheld
    from ..units import DEG, MM

    print(
        f"\n{res.spec.name}: {res.spec.title}"
        + (f" ({res.spec.paper_figure})" if res.spec.paper_figure else "")
    )
    head = (
        f"  {'controller':<26}{'overshoot':>10}{'settling':>10}{'sse r':>11}{'sse θ':>11}"
        f"{'IAE r':>10}{'peak τ':>8}{'switch':>8}{'t_int':>7}"
    )
    print(head)
    units = ("[%]", "[s]", "[mm]", "[deg]", "[mm·s]", "[N]", "", "[s]")
    widths = (10, 10, 11, 11, 10, 8, 8, 7)
    print(f"  {'':<26}" + "".join(f"{u:>{w}}" for u, w in zip(units, widths, strict=True)))
    for run in res.runs:
        m = run.metrics

        def num(key: str, factor: float = 1.0, fmt: str = "{:.2f}", m: dict = m) -> str:
            if withheld(m, key):
                return "n/a"
            v = m.get(key)
            if v is None or (isinstance(v, float) and math.isnan(v)):
                return "-"
            if isinstance(v, float) and math.isinf(v):
                return "inf"
            return fmt.format(v * factor)

        verdict = m.get("verdict", m.get("status"))
        flag = "" if verdict == "ok" else f"  ({verdict})"
        print(
            f"  {run.entry.label:<26}{num('overshoot_r_worst'):>10}"
            f"{num('settling_time_r_worst'):>10}"
            f"{num('steady_state_error_r_worst', 1 / MM, '{:+.3f}'):>11}"
            f"{num('steady_state_error_theta_worst', 1 / DEG, '{:+.4f}'):>11}"
            f"{num('iae_r', 1 / MM, '{:.1f}'):>10}{num('peak_force', 1, '{:.3f}'):>8}"
            f"{num('switch_count', 1, '{:.0f}'):>8}{num('time_in_integral_mode', 1, '{:.1f}'):>7}"
            f"{flag}"
        )
    if any(run.metrics.get("verdict", "ok") != "ok" for run in res.runs):
        print(
            "  n/a: a step metric of a signal that still rings or drifts at the end, or of a run "
            "on an end stop or saturated (see verdict_detail in metrics.json)"
        )


def run_one(args: argparse.Namespace) -> int:
    """``experiment run NAME``."""
    from ..analysis.metrics import json_safe
    from ..experiments import load_experiment
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder

    step = _check_step(args.trace_step)
    spec = load_experiment(args.name)
    rig_name = getattr(args, "rig", "paper")
    if rig_name != "paper":
        from ..experiments.pneumatic import on_rig
        from ..params import preset

        preset(rig_name)  # validates the name
        spec = on_rig(spec, preset=rig_name)
    labels = [spec.entry(c).label for c in args.controller] or None
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    start = time.perf_counter()
    res, walls = _run_spec(spec, labels)
    if args.out:

        def writer(tmp: Path) -> None:
            _write_experiment(tmp, res, walls, step, args.dpi, split=rig_name == "paper")
            if "p_a" in res.runs[0].result.actuator_state_names:
                from ..analysis.plots import figure_png
                from ..analysis.pneumatic_report import plot_pneumatics

                png = figure_png(plot_pneumatics(res), dpi=args.dpi)
                (tmp / "pressures.png").write_bytes(png)
            meta = run_meta(None, time.perf_counter() - start, {"experiment": spec.name})
            (tmp / "meta.json").write_text(json.dumps(json_safe(meta), indent=2) + "\n")

        write_run_folder(args.out, writer, overwrite=args.overwrite)
    if args.json:
        from ._common import print_json

        print_json({"experiment": spec.name, "metrics": res.metrics_table()})
        return 0
    _print_table(res)
    print(f"\n  wall time {time.perf_counter() - start:.1f} s")
    print(f"  written to {args.out}/" if args.out else "  (no --out given: nothing written)")
    return 0


def run_reproduce(args: argparse.Namespace) -> int:
    """``reproduce``: every experiment, run folders, figures, report."""
    from ..analysis.findings import compute_findings
    from ..analysis.metrics import json_safe
    from ..analysis.report import build_report
    from ..experiments import experiment_names, load_experiment
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder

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
    if args.jobs < 0:
        from ..errors import field_error

        raise field_error("--jobs", args.jobs, "an integer >= 0")
    start = time.perf_counter()
    results, walls = {}, {}
    progress = ExperimentProgress(names)
    for name, (res, wall) in _run_all(names, args.jobs, progress).items():
        results[name], walls[name] = res, wall
        if not args.json:
            _print_table(res)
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
                main = _write_experiment(tmp / n, r, walls[n], step, split=True)
                view = tmp / n / "paper_view.png"
                figures[n] = [view.read_bytes(), main] if view.exists() else [main]
            import matplotlib

            meta = run_meta(
                None,
                time.perf_counter() - start,
                {"experiments": names, "matplotlib": matplotlib.__version__},
            )
            (tmp / "meta.json").write_text(json.dumps(json_safe(meta), indent=2) + "\n")
            (tmp / "summary.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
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
