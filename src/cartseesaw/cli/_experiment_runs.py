"""What ``reproduce`` and ``experiment run`` share: run, time, write and print experiments.

Both :mod:`cartseesaw.cli.experiments` and :mod:`cartseesaw.cli._rig_reproduce` import from here;
neither imports the other's helpers.
"""

from __future__ import annotations

import math
import sys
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


def run_all(
    names: list[str], jobs: int, progress: ExperimentProgress | None = None
) -> dict[str, tuple[Any, dict[str, float]]]:
    """Run experiments, in ``jobs`` spawned processes when > 1; results in ``names`` order."""

    def report(name: str, got: tuple[Any, dict[str, float]]) -> None:
        if progress:
            progress.finished(name, len(got[0].runs))

    return run_in_processes(run_named, names, jobs, on_done=report)


def check_jobs(jobs: int) -> int:
    """``--jobs``: an integer >= 0 (0: one process per CPU, at most 4)."""
    if jobs < 0:
        raise field_error("--jobs", jobs, "an integer >= 0")
    return jobs


def run_in_processes(
    work: Callable[..., Any],
    names: list[str],
    jobs: int,
    *args: Any,
    on_done: Callable[[str, Any], None] | None = None,
) -> dict[str, Any]:
    """``work(name, *args)`` for every name, in ``jobs`` spawned processes when > 1 (``--jobs``).

    Results come back in ``names`` order; ``jobs == 0`` means one process per CPU, at most 4.
    ``on_done(name, result)`` is called as each one finishes.
    """
    import os

    done = on_done or (lambda name, result: None)
    if jobs == 0:
        jobs = min(os.cpu_count() or 1, MAX_JOBS, len(names))
    if jobs <= 1 or len(names) <= 1:
        out = {}
        for n in names:
            out[n] = work(n, *args)
            done(n, out[n])
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: forking a process that may hold threads (numba, BLAS) can deadlock
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(work, n, *args): n for n in names}
        results = {}
        for f in as_completed(futures):
            results[futures[f]] = f.result()
            done(futures[f], results[futures[f]])
        return {n: results[n] for n in names}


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
        write_run(d, decimate(run.result, step), run.metrics, dump_scenario(run.scenario), meta)
    labels = None
    if split:
        if any(run.entry.is_paper for run in res.runs):
            (folder / "paper_view.png").write_bytes(figure_png(plot_paper_view(res), dpi=dpi))
        labels = [run.entry.label for run in res.runs if not run.entry.is_paper] or None
    png = figure_png(plot_experiment(res, labels), dpi=dpi)
    (folder / "figure.png").write_bytes(png)
    (folder / "experiment.toml").write_text(res.spec.source)
    return png


def print_table(res: Any) -> None:
    """Print an experiment's metrics table (display units; n/a where a verdict withholds)."""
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
