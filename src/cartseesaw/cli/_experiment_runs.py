"""What ``reproduce`` and ``experiment run`` share: run, time, write and print experiments.

Both :mod:`cartseesaw.cli.experiments` and :mod:`cartseesaw.cli._rig_reproduce` import from here;
neither imports the other's helpers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import field_error

MAX_JOBS = 4
"""``--jobs 0`` starts one process per CPU, but at most this many (five experiments in all)."""


def decimate(result: Any, step: int) -> Any:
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


def run_named(name: str) -> tuple[Any, dict[str, float]]:
    """Run a shipped experiment by name (the unit of work of a worker process)."""
    from ..experiments import load_experiment

    return run_spec(load_experiment(name))


def run_all(names: list[str], jobs: int) -> dict[str, tuple[Any, dict[str, float]]]:
    """Run experiments, in ``jobs`` spawned processes when > 1; results in ``names`` order."""
    return run_in_processes(run_named, names, jobs)


def check_jobs(jobs: int) -> int:
    """``--jobs``: an integer >= 0 (0: one process per CPU, at most 4)."""
    if jobs < 0:
        raise field_error("--jobs", jobs, "an integer >= 0")
    return jobs


def run_in_processes(
    work: Callable[..., Any], names: list[str], jobs: int, *args: Any
) -> dict[str, Any]:
    """``work(name, *args)`` for every name, in ``jobs`` spawned processes when > 1 (``--jobs``).

    Results come back in ``names`` order; ``jobs == 0`` means one process per CPU, at most 4.
    """
    import os

    if jobs == 0:
        jobs = min(os.cpu_count() or 1, MAX_JOBS, len(names))
    if jobs <= 1 or len(names) <= 1:
        return {n: work(n, *args) for n in names}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn, not fork: forking a process that may hold threads (numba, BLAS) can deadlock
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {n: pool.submit(work, n, *args) for n in names}
        return {n: futures[n].result() for n in names}


def run_spec(spec: Any, labels: list[str] | None = None) -> tuple[Any, dict[str, float]]:
    """Run an experiment one controller at a time, timing each (the core has no clock)."""
    from ..experiments import ExperimentResult, run_experiment

    runs, walls = [], {}
    for label in labels or spec.labels():
        start = time.perf_counter()
        res = run_experiment(spec, [label])
        walls[label] = time.perf_counter() - start
        runs.extend(res.runs)
    return ExperimentResult(spec, tuple(runs)), walls


def write_experiment(
    folder: Path, res: Any, walls: dict[str, float], step: int, dpi: int = 100
) -> bytes:
    """Write one experiment's run folders and figure under ``folder``; return the PNG."""
    from ..analysis.plots import figure_png, plot_experiment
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
        write_run(d, decimate(run.result, step), run.metrics, dump_scenario(run.scenario), meta)
    png = figure_png(plot_experiment(res), dpi=dpi)
    (folder / "figure.png").write_bytes(png)
    (folder / "experiment.toml").write_text(res.spec.source)
    return png


def print_table(res: Any) -> None:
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
            v = m.get(key)
            if v is None or (isinstance(v, float) and math.isnan(v)):
                return "-"
            if isinstance(v, float) and math.isinf(v):
                return "inf"
            return fmt.format(v * factor)

        flag = "" if m.get("status") == "ok" else f"  ({m.get('status')})"
        print(
            f"  {run.entry.label:<26}{num('overshoot_r_worst'):>10}"
            f"{num('settling_time_r_worst'):>10}"
            f"{num('steady_state_error_r_worst', 1 / MM, '{:+.3f}'):>11}"
            f"{num('steady_state_error_theta_worst', 1 / DEG, '{:+.4f}'):>11}"
            f"{num('iae_r', 1 / MM, '{:.1f}'):>10}{num('peak_force', 1, '{:.3f}'):>8}"
            f"{num('switch_count', 1, '{:.0f}'):>8}{num('time_in_integral_mode', 1, '{:.1f}'):>7}"
            f"{flag}"
        )
