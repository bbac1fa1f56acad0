"""Grid sweeps over controller settings or rig parameters, with the Pareto front.

Every grid point is one rollout of the scenario, exactly what ``cartseesaw simulate`` with the
same ``--set`` and ``--param`` flags runs (the controller is designed on that point's rig), so the
best design's command reproduces it. The objectives, all minimised, are the 2 % settling time of
r, the overshoot of r and the control effort ∫τ² dt.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.metrics import MIN_STEP
from ..analysis.verdict import settled_flags
from ..sim.compiled import STATUS_OK
from .executor import Pool
from .spec import GridAxis
from .tasks import ChunkTask, chunk_size_for, kernel_in_use, message, run_plan, write_table

OBJECTIVES = ("settling_time_r", "overshoot_r", "force_effort")
"""Minimised together; NaN overshoot (a step too small to measure) counts as 0."""
NO_STEP_NOTE = (
    f"no step in r: the cart starts within {MIN_STEP['r'] * 1e3:g} mm of its set point, so "
    "settling time and overshoot are 0 or n/a at every point and the front ranks effort only; "
    "give --x0 (e.g. --x0 0.08,0,0,0) or --setpoint-mm for a step response"
)
"""What a sweep without a step in r says instead of a front of identical points."""
MAX_POINTS = 1_000_000
"""Largest grid accepted."""


@dataclass(frozen=True)
class SweepPlan:
    """A grid over rig parameters and controller settings."""

    scenario: Any
    axes: tuple[GridAxis, ...]
    random: int | None = None
    """Draw this many random points over the axes' ranges instead of the full grid."""

    @property
    def n(self) -> int:
        """Number of points."""
        if self.random is not None:
            return self.random
        return int(np.prod([len(a.values) for a in self.axes]))

    def points(self) -> dict[str, np.ndarray]:
        """The value of every axis at every point (the cartesian product, or random draws)."""
        if self.random is not None:
            rng = np.random.default_rng([self.scenario.seed, 0x5EE7])
            return {a.name: a.draw(rng, self.random) for a in self.axes}
        combos = np.array(list(itertools.product(*[a.values for a in self.axes])), dtype=float)
        return {a.name: combos[:, j] for j, a in enumerate(self.axes)}

    def manifest(self, chunk_size: int) -> dict[str, Any]:
        """The settings a resumed sweep must share."""
        return {
            "kind": "sweep",
            "scenario": self.scenario.to_dict(),
            "axes": {a.name: list(a.values) for a in self.axes},
            "random": self.random,
            "chunk_size": chunk_size,
        }


def _toml(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(repr(float(v)) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def pareto_front(objectives: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``objectives`` (n, k) among ``candidate`` rows."""
    idx = np.flatnonzero(candidate)
    obj = objectives[idx]
    keep = []
    for a in range(idx.size):
        dominated = np.all(obj <= obj[a], axis=1) & np.any(obj < obj[a], axis=1)
        if not dominated.any():
            keep.append(idx[a])
    return np.array(keep, dtype=int)


def run_sweep(
    plan: SweepPlan,
    pool: Pool,
    *,
    workers: int,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    chunk_size: int | None = None,
    progress: bool | None = None,
    kernel: str = "fast",
    command_prefix: str = "cartseesaw simulate",
) -> dict[str, Any]:
    """Run every grid point; return the front, the best design and its command."""
    from ..controllers.registry import controller_spec
    from ..errors import field_error
    from .spec import apply_setting

    n = plan.n
    if n > MAX_POINTS:
        raise field_error("--grid", f"{n} points", f"at most {MAX_POINTS} points")
    points = plan.points()
    size = chunk_size_for(n, workers, chunk_size)
    data = plan.scenario.to_dict()
    seeds = np.full(n, plan.scenario.seed, dtype=np.int64)
    params = [a.name for a in plan.axes if a.kind == "param"]
    settings = [a.name for a in plan.axes if a.kind == "setting"]
    tasks = [
        ChunkTask(
            scenario=data,
            start=s,
            seeds=seeds[s : s + size],
            params={k: points[k][s : s + size] for k in params},
            settings={k: points[k][s : s + size] for k in settings},
            design_on_nominal=False,
            kernel=kernel,
        )
        for s in range(0, n, size)
    ]
    used, note = kernel_in_use(plan.scenario, kernel, tasks[0].params)
    if note:
        message(note)
    metrics = run_plan(
        tasks,
        plan.manifest(size) | {"kernel": kernel},
        pool,
        label="sweep",
        out=out,
        resume=resume,
        overwrite=overwrite,
        progress=progress,
    )
    obj = np.column_stack([np.nan_to_num(metrics[o], nan=0.0) for o in OBJECTIVES])
    candidate = (
        (metrics["status"] == STATUS_OK)
        & (settled_flags(metrics) == 1)
        & (metrics["within_stroke"] == 1)
        & np.all(np.isfinite(obj), axis=1)
    )
    front = pareto_front(obj, candidate)
    # Points with equal objectives do not dominate each other; list each objective tuple once.
    _, first = np.unique(obj[front], axis=0, return_index=True)
    front = front[np.sort(first)]
    has_step = bool(np.any(np.isfinite(metrics["overshoot_r"])))
    summary: dict[str, Any] = {
        "n": n,
        "axes": {a.name: list(a.values) for a in plan.axes},
        "controller": plan.scenario.controller,
        "objectives": list(OBJECTIVES),
        "fraction_settled": float(np.mean(candidate)),
        "step_r": has_step,
        "note": "" if has_step else NO_STEP_NOTE,
        "front": [],
        "best": None,
        "executor": pool.label,
        "kernel": used,
    }
    if note:
        summary["kernel_note"] = note

    base = {**controller_spec(plan.scenario.controller).settings,
            **plan.scenario.controller_settings}  # fmt: skip

    def describe(i: int) -> dict[str, Any]:
        point = base
        for k in settings:
            point = apply_setting(point, k, float(points[k][i]))
        changed = [k for k in point if point[k] != base[k]] or [k for k in base if k in settings]
        flags = [f"--set {k}={_toml(point[k])}" for k in changed]
        flags += [f"--param {k}={float(points[k][i])!r}" for k in params]
        return {
            "index": int(i),
            "values": {a.name: float(points[a.name][i]) for a in plan.axes},
            **{o: float(metrics[o][i]) for o in OBJECTIVES},
            "peak_force": float(metrics["peak_force"][i]),
            "command": " ".join([command_prefix, *flags]),
        }

    if front.size:
        summary["front"] = [describe(int(i)) for i in front[np.argsort(obj[front, 0])]]
        # The best design: the front point closest to the utopia point, each objective scaled
        # to [0, 1] over the front.
        f = obj[front]
        span = np.where(f.max(0) > f.min(0), f.max(0) - f.min(0), 1.0)
        score = np.sqrt((((f - f.min(0)) / span) ** 2).sum(1))
        summary["best"] = describe(int(front[int(np.argmin(score))]))
    if out is not None:
        write_table(out / "points.csv", {"index": np.arange(n), **points, **metrics})
        from ..plain import plain

        (out / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")
        from .report import sweep_report

        sweep_report(out / "report.html", summary, points, metrics, front)
        summary["report"] = str(out / "report.html")
    return summary
