"""Monte-Carlo robustness: N rollouts of a scenario with rig parameters drawn around nominal.

The controller is built once, on the nominal rig, and every rollout runs it against its own
perturbed rig: how a design fares when M, J, k or friction are off. Rollout ``i`` uses the noise
seed ``seed + i``; the draws depend only on ``seed``, so any rollout can be rerun alone
(:func:`rerun_one`) and a stopped run resumes where it left off.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.verdict import judge_metrics, settled_flags
from ..sim.compiled import METRIC_NAMES, STATUS_OK
from .executor import Pool
from .spec import Variation, draw_values
from .tasks import (
    ChunkTask,
    chunk_size_for,
    distribution,
    kernel_in_use,
    message,
    run_plan,
    write_table,
)

WORST_COUNT = 5
"""Worst cases listed in the summary."""
SUMMARY_METRICS = tuple(m for m in METRIC_NAMES if m not in ("status", "t_stop"))


@dataclass(frozen=True)
class MonteCarloPlan:
    """What a Monte-Carlo run does, before it runs."""

    scenario: Any
    variations: tuple[Variation, ...]
    n: int
    seed: int

    def values(self) -> dict[str, np.ndarray]:
        """The drawn parameter values, (n,) per varied parameter [SI]."""
        return draw_values(list(self.variations), self.scenario.rig(), self.n, self.seed)

    def seeds(self) -> np.ndarray:
        """Noise seed of each rollout."""
        return self.seed + np.arange(self.n, dtype=np.int64)

    def manifest(self, chunk_size: int) -> dict[str, Any]:
        """The settings a resumed run must share."""
        return {
            "kind": "montecarlo",
            "scenario": self.scenario.to_dict(),
            "variations": [v.text() for v in self.variations],
            "n": self.n,
            "seed": self.seed,
            "chunk_size": chunk_size,
        }


def check_count(n: Any) -> int:
    """N must be an integer >= 1."""
    from ..errors import field_error

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise field_error("--n", n, "a number of rollouts >= 1")
    return n


def run_montecarlo(
    plan: MonteCarloPlan,
    pool: Pool,
    *,
    workers: int,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    chunk_size: int | None = None,
    progress: bool | None = None,
    kernel: str = "fast",
    rerun_hint: str = "",
) -> dict[str, Any]:
    """Run the plan on ``pool``; return the summary (and write the run folder if ``out``).

    ``kernel`` is the batch kernel (``"fast"``, or ``"exact"``); where the fast kernel does not
    cover the scenario the exact one runs and one line on stderr says so.
    """
    values = plan.values()
    seeds = plan.seeds()
    size = chunk_size_for(plan.n, workers, chunk_size)
    scenario_data = plan.scenario.to_dict()
    tasks = [
        ChunkTask(
            scenario=scenario_data,
            start=a,
            seeds=seeds[a : a + size],
            params={k: v[a : a + size] for k, v in values.items()},
            kernel=kernel,
        )
        for a in range(0, plan.n, size)
    ]
    used, note = kernel_in_use(plan.scenario, kernel, tasks[0].params)
    if note:
        message(note)
    metrics = run_plan(
        tasks,
        plan.manifest(size) | {"kernel": kernel},
        pool,
        label="montecarlo",
        out=out,
        resume=resume,
        overwrite=overwrite,
        progress=progress,
    )
    summary = summarize(plan, values, seeds, metrics, rerun_hint)
    summary["executor"] = pool.label
    summary["chunks"] = len(tasks)
    summary["kernel"] = used
    if note:
        summary["kernel_note"] = note
    if out is not None:
        columns: dict[str, np.ndarray] = {"index": np.arange(plan.n), "seed": seeds}
        columns |= values
        columns |= metrics
        write_table(out / "samples.csv", columns)
        from ..plain import plain

        (out / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")
        from .report import montecarlo_report

        montecarlo_report(out / "report.html", summary, values, metrics)
        summary["report"] = str(out / "report.html")
    return summary


def badness(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """Sort key of the worst cases: stopped, then not settled, then past the stroke, then IAE."""
    iae = np.nan_to_num(metrics["iae_r"], nan=np.inf)
    return (
        (metrics["status"] != STATUS_OK) * 1e12
        + (settled_flags(metrics) == 0) * 1e9
        + (metrics["within_stroke"] == 0) * 1e6
        + np.minimum(iae, 1e5)
    )


def _ok_mask(metrics: dict[str, np.ndarray]) -> np.ndarray:
    """Rollouts whose verdict is ``ok``: completed, settled, never past the stroke."""
    return (
        (metrics["status"] == STATUS_OK)
        & (settled_flags(metrics) == 1)
        & (metrics["within_stroke"] == 1)
    )


def summarize(
    plan: MonteCarloPlan,
    values: dict[str, np.ndarray],
    seeds: np.ndarray,
    metrics: dict[str, np.ndarray],
    rerun_hint: str = "",
) -> dict[str, Any]:
    """Distribution of every metric, fractions settled and within stroke, the worst cases.

    Each worst case carries its verdict (:func:`cartseesaw.analysis.verdict.judge_metrics`):
    ``ok`` only for a rollout that completed, settled and stayed off the end stops.
    """
    status = metrics["status"]
    order = np.argsort(-badness(metrics), kind="stable")[:WORST_COUNT]
    worst = []
    for i in order:
        verdict = judge_metrics(metrics, int(i))
        worst.append(
            {
                "index": int(i),
                "seed": int(seeds[i]),
                "params": {k: float(v[i]) for k, v in values.items()},
                "status": verdict.explanation,
                "verdict": verdict.text,
                "settled": bool(settled_flags(metrics)[i]),
                "within_stroke": bool(metrics["within_stroke"][i]),
                "iae_r": float(metrics["iae_r"][i]),
                "settling_time_r": float(metrics["settling_time_r"][i]),
                "peak_force": float(metrics["peak_force"][i]),
                "max_abs_r": float(metrics["max_abs_r"][i]),
                "rerun": f"{rerun_hint} --rerun {int(i)}" if rerun_hint else "",
            }
        )
    return {
        "n": plan.n,
        "seed": plan.seed,
        "controller": plan.scenario.controller,
        "variations": [v.text() for v in plan.variations],
        "fraction_completed": float(np.mean(status == STATUS_OK)),
        "fraction_settled": float(np.mean(settled_flags(metrics) == 1)),
        "fraction_ok": float(np.mean(_ok_mask(metrics))),
        "fraction_within_stroke": float(np.mean(metrics["within_stroke"] == 1)),
        "parameters": {k: distribution(v) for k, v in values.items()},
        "metrics": {m: distribution(metrics[m]) for m in SUMMARY_METRICS},
        "worst": worst,
    }


def rerun_one(plan: MonteCarloPlan, index: int) -> tuple[Any, Any]:
    """Rerun rollout ``index`` alone on the interpreted engine: (its rig, its SimResult)."""
    from ..controllers.registry import make_controller
    from ..errors import field_error
    from ..estimators import make_estimator
    from ..params import with_overrides
    from ..sim.model import build_model
    from ..sim.sampled_data import simulate

    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < plan.n:
        raise field_error("--rerun", index, f"a rollout index 0 … {plan.n - 1}")
    s = plan.scenario
    values = plan.values()
    nominal = s.rig()
    rig = with_overrides(nominal, {k: float(v[index]) for k, v in values.items()})
    model = build_model(rig, s.plant, s.linearize_at)
    controller = make_controller(s.controller, nominal, s.controller_settings)
    result = simulate(
        model,
        controller,
        x0=s.x0,
        reference=s.reference,
        duration=s.duration,
        timing=s.timing,
        disturbance=s.disturbance,
        estimator=make_estimator(s.estimator, model, s.timing.dt),
        seed=int(plan.seeds()[index]),
        info={"montecarlo_index": index},
    )
    return rig, result
