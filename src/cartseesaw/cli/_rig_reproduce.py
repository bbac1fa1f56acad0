"""``cartseesaw reproduce --rig pneumatic``: the experiments on the realistic rig, beside the ideal.

Used by :mod:`cartseesaw.cli.experiments`; not a subcommand module of its own. Writes
``ideal/<experiment>/...`` and ``pneumatic/<experiment>/...`` run folders (with ``figure.png``,
and ``pressures.png`` on the pneumatic side), ``summary.json`` and ``report.html``.

The realistic rig is homed first, as a real rig is at power-up: the homing run
(:func:`~cartseesaw.experiments.pneumatic.homing_scenario`, written to
``pneumatic/homing/``) measures the sensors' offsets, and every experiment on that rig runs with
them as its zero correction (docs/identification.md, "Homing").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from ._experiment_runs import (
    check_jobs,
    print_table,
    run_in_processes,
    run_spec,
    write_experiment,
)


def run_reproduce_on_rig(args: argparse.Namespace, step: int, names: list[str]) -> int:
    """Run ``names`` on the ideal rig and on ``args.rig``; print, write, report."""
    from ..analysis.plots import figure_png
    from ..analysis.pneumatic_report import (
        build_pneumatic_report,
        plot_pneumatics,
        pneumatic_findings,
    )
    from ..experiments.pneumatic import replay_estimators
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder
    from ..params import preset
    from ..plain import plain

    rig = preset(args.rig)
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    jobs = check_jobs(getattr(args, "jobs", 1))
    start = time.perf_counter()
    homing, home = _home(args.rig)
    calibration = home.zeros()
    if not args.json:
        print(f"homing the {args.rig} rig: {home.line()}")
    ideal, pneumatic_runs, walls_i, walls_p = {}, {}, {}, {}
    for name, ((ideal[name], walls_i[name]), (pneumatic_runs[name], walls_p[name])) in _run_pairs(
        names, args.rig, jobs, calibration
    ).items():
        if not args.json:
            print_table(ideal[name])
            print_table(pneumatic_runs[name])
    estimators = None
    anchor = next(
        (
            n
            for n in ("fig9", *names)
            if n in pneumatic_runs
            and "paper-lqr" in (r.entry.label for r in pneumatic_runs[n].runs)
        ),
        None,
    )
    if anchor is not None:
        where = f"{anchor}, paper-lqr on the {args.rig} rig"
        errors = replay_estimators(pneumatic_runs[anchor].run("paper-lqr").result)
        estimators = {"errors": errors, "where": where}
    findings = pneumatic_findings(ideal, pneumatic_runs, estimators)
    if not args.json:
        print("\nfindings (realistic rig):")
        for f in findings:
            print(f"  [{'holds' if f.passed else 'FAILS'}] {f.title}")
            print(f"      {f.text}")
    summary = {
        "rig": args.rig,
        "homing": home.as_dict(),
        "ideal": {n: r.metrics_table() for n, r in ideal.items()},
        args.rig: {n: r.metrics_table() for n, r in pneumatic_runs.items()},
        "estimators": estimators,
        "findings": [
            {"key": f.key, "title": f.title, "passed": f.passed, "text": f.text} for f in findings
        ],
    }
    if args.out:

        def writer(tmp: Path) -> None:
            write_homing(tmp / args.rig / "homing", homing, home)
            figures: dict[str, dict[str, Any]] = {}
            for name in names:
                figs = figures.setdefault(name, {})
                dpi = getattr(args, "dpi", 100)
                figs["ideal"] = write_experiment(
                    tmp / "ideal" / name, ideal[name], walls_i[name], step, dpi
                )
                figs["pneumatic"] = write_experiment(
                    tmp / args.rig / name, pneumatic_runs[name], walls_p[name], step, dpi
                )
                png = figure_png(plot_pneumatics(pneumatic_runs[name]), dpi=dpi)
                (tmp / args.rig / name / "pressures.png").write_bytes(png)
                figs["pressures"] = png
            meta = run_meta(
                None, time.perf_counter() - start, {"experiments": names, "rig": args.rig}
            )
            (tmp / "meta.json").write_text(json.dumps(plain(meta), indent=2) + "\n")
            (tmp / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")
            (tmp / "report.html").write_text(
                build_pneumatic_report(ideal, pneumatic_runs, figures, findings, rig, meta)
            )

        write_run_folder(args.out, writer, overwrite=args.overwrite)
    if args.json:
        from ._common import print_json

        print_json(summary)
        return 0
    print(f"\nwall time {time.perf_counter() - start:.1f} s")
    if args.out:
        print(f"report: {Path(args.out) / 'report.html'}")
    else:
        print("(no --out given: nothing written)", file=sys.stderr)
    return 0 if all(f.passed for f in findings) else 1


def _home(rig: str) -> tuple[Any, Any]:
    """The homing run on ``rig`` and its estimate of the sensor zeros."""
    from ..experiments.pneumatic import homing_scenario
    from ..identification.homing import homing_estimate
    from ..scenario import run_scenario

    scenario = homing_scenario(rig)
    t0 = time.perf_counter()
    result = run_scenario(scenario)
    wall = time.perf_counter() - t0
    return (scenario, result, wall), homing_estimate(
        result.time, result.measurements, scenario, f"{rig}/homing"
    )


def write_homing(folder: Path, homing: tuple[Any, Any, float], home: Any) -> None:
    """The homing run's folder (an ordinary run folder) with its ``homing.json``."""
    from ..analysis.metrics import compute_metrics
    from ..io.config import dump_scenario
    from ..io.runfolder import run_meta, write_run
    from ..plain import plain

    scenario, result, wall = homing
    folder.mkdir(parents=True, exist_ok=True)
    meta = run_meta(scenario.seed, wall)
    write_run(folder, result, compute_metrics(result), dump_scenario(scenario), meta)
    (folder / "homing.json").write_text(json.dumps(plain(home.as_dict()), indent=2) + "\n")


def _run_pair(name: str, rig: str, calibration: dict[str, float]) -> tuple[Any, Any]:
    """One experiment on the ideal rig and on ``rig`` (the unit of work of a worker process)."""
    from ..experiments import load_experiment
    from ..experiments.pneumatic import on_rig

    spec = load_experiment(name)
    return run_spec(spec), run_spec(on_rig(spec, preset=rig, calibration=calibration))


def _run_pairs(
    names: list[str], rig: str, jobs: int, calibration: dict[str, float]
) -> dict[str, tuple[Any, Any]]:
    """Every experiment's pair of runs, in ``jobs`` spawned processes when > 1 (as ``--jobs``)."""
    return run_in_processes(_run_pair, names, jobs, rig, calibration)
