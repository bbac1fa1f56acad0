"""The unit of work of a sweep (a chunk of rollouts) and the run folder it writes into.

A :class:`ChunkTask` is plain, picklable data: the scenario as a dict, the per-rollout rig
overrides and controller settings, and the seeds. :func:`run_chunk` runs it on the compiled
batch engine in whatever process receives it, a local worker or a Dask worker.
:func:`run_plan` is the one chunk/resume skeleton that Monte-Carlo studies and grid sweeps share.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import field_error
from ..plain import plain

MAX_CHUNK = 2000
"""Largest number of rollouts in one chunk."""
CHUNKS_PER_WORKER = 4
"""Aim for this many chunks per worker, so a lost chunk costs little and the load balances."""


@dataclass(frozen=True)
class ChunkTask:
    """Rollouts ``start`` … ``start + len(seeds) - 1`` of a sweep."""

    scenario: dict[str, Any]
    start: int
    seeds: np.ndarray
    params: dict[str, np.ndarray] = field(default_factory=dict)
    """Rig overrides per rollout [SI]."""
    settings: dict[str, np.ndarray] = field(default_factory=dict)
    """Controller settings per rollout [SI]."""
    design_on_nominal: bool = True
    """Build the controller once on the nominal rig (robustness), or on each rollout's rig."""
    kernel: str = "fast"
    """The batch kernel (:func:`~cartseesaw.sim.batch.simulate_batch`'s ``kernel``)."""


def check_compiled(scenario: Any) -> None:
    """Fail fast, in one line, if the compiled engine cannot run ``scenario``."""
    from ..controllers.registry import make_controller
    from ..sim.compiled import kernel_of

    if scenario.estimator != "ideal":
        raise field_error(
            "estimator",
            scenario.estimator,
            "the ideal estimator for the compiled batch engine",
            hint="montecarlo and sweep run compiled; use simulate to try an estimator",
        )
    kernel_of(make_controller(scenario.controller, scenario.rig(), scenario.controller_settings))


def kernel_in_use(
    scenario: Any, kernel: str = "fast", params: dict[str, np.ndarray] | None = None
) -> tuple[str, str]:
    """(the kernel a sweep of ``scenario`` runs on, the one-line note of a fall-back or '').

    Decided as :func:`~cartseesaw.sim.batch.simulate_batch` decides it for each chunk: on the
    nominal rig, and on the pneumatic rig also on the rigs of ``params`` (the overrides of the
    first chunk's rollouts [SI]), whose lane blocks share an actuator vector.
    """
    from ..params import with_overrides
    from ..sim.batch import KERNELS, fallback_note, fast_unsupported, sparse_groups
    from ..sim.model import build_model

    if kernel not in KERNELS:
        raise field_error("--kernel", kernel, "'fast' or 'exact'")
    if kernel == "exact":
        return "exact", ""
    nominal = scenario.rig()
    model = build_model(nominal, scenario.plant, scenario.linearize_at)
    why = fast_unsupported([model], model.pp[None, :])
    if not why and model.is_pneumatic and params:
        n = len(next(iter(params.values())))
        pa = [
            build_model(
                with_overrides(nominal, {k: float(v[j]) for k, v in params.items()}),
                scenario.plant,
                scenario.linearize_at,
            ).pa
            for j in range(n)
        ]
        why = sparse_groups(np.asarray(pa))
    return ("exact", fallback_note(why)) if why else ("fast", "")


def run_chunk_threaded(task: ChunkTask) -> dict[str, np.ndarray]:
    """:func:`run_chunk` on all cores (the in-process executor's chunks)."""
    return run_chunk(task, parallel=True)


def run_chunk(task: ChunkTask, parallel: bool = False) -> dict[str, np.ndarray]:
    """Run one chunk on the compiled engine; return its metrics columns and its index range.

    ``parallel`` spreads the chunk over the cores (numba threads); a worker process of a pool
    runs its chunk on one thread.
    """
    from ..controllers.registry import controller_spec, make_controller
    from ..params import with_overrides
    from ..scenario import scenario_from_dict
    from ..sim.batch import simulate_batch
    from ..sim.model import build_model
    from .spec import apply_setting

    scenario = scenario_from_dict(task.scenario)
    check_compiled(scenario)
    nominal = scenario.rig()
    m = int(task.seeds.size)
    rigs = []
    for j in range(m):
        over = {name: float(values[j]) for name, values in task.params.items()}
        rig = with_overrides(nominal, over) if over else nominal
        rigs.append(build_model(rig, scenario.plant, scenario.linearize_at))
    base_settings = {
        **controller_spec(scenario.controller).settings,
        **scenario.controller_settings,
    }
    if task.design_on_nominal and not task.settings:
        controllers: Any = make_controller(scenario.controller, nominal, base_settings)
    else:
        controllers = []
        for j in range(m):
            settings = base_settings
            for k, v in task.settings.items():
                settings = apply_setting(settings, k, float(v[j]))
            rig = nominal if task.design_on_nominal else rigs[j].rig
            controllers.append(make_controller(scenario.controller, rig, settings))
    res = simulate_batch(
        rigs,
        controllers,
        x0=scenario.x0,
        reference=scenario.reference,
        duration=scenario.duration,
        timing=scenario.timing,
        disturbance=scenario.disturbance,
        seeds=task.seeds,
        parallel=parallel,
        kernel=task.kernel,
    )
    out = dict(res.metrics)
    out["index"] = task.start + np.arange(m)
    out["seed"] = task.seeds
    return out


def warm_up(task: ChunkTask) -> None:
    """Run a two-sample version of ``task`` in this process.

    numba then compiles (or loads) the kernels once, in the driver, and the local workers find
    them in the on-disk cache instead of all compiling at the same time.
    """
    short = dict(task.scenario)
    short["sim"] = {**short.get("sim", {}), "duration": 2 * short.get("sim", {}).get("dt", 1e-3)}
    short.pop("disturbance", None)
    one = ChunkTask(
        scenario=short,
        start=0,
        seeds=task.seeds[:1],
        params={k: v[:1] for k, v in task.params.items()},
        settings={k: v[:1] for k, v in task.settings.items()},
        design_on_nominal=task.design_on_nominal,
        kernel=task.kernel,
    )
    run_chunk(one)


def kernels_cached(task: ChunkTask | None = None) -> bool | None:
    """Whether numba's on-disk cache holds the batch kernel ``task`` runs (None: unknown).

    The kernel follows the task's rig and ``kernel`` as :func:`kernel_in_use` picks it: the
    ideal rig's lane kernel, the pneumatic rig's, or the exact one (no task: the ideal rig's
    lane kernel). False means the first chunk compiles it (half a minute to two); later runs
    load it.
    """
    from .._numba_cache import is_cached
    from ..scenario import scenario_from_dict
    from ..sim.fast import batch_fast
    from ..sim.model import build_model
    from ..sim.rollout import _batch_serial

    if task is None:
        return is_cached(batch_fast)
    scenario = scenario_from_dict(task.scenario)
    if kernel_in_use(scenario, task.kernel)[0] == "exact":
        return is_cached(_batch_serial)
    if build_model(scenario.rig(), scenario.plant, scenario.linearize_at).is_pneumatic:
        from ..sim.fast_pneumatic_batch import batch_pneumatic

        return is_cached(batch_pneumatic)
    return is_cached(batch_fast)


def message(text: str) -> None:
    """One line on stderr, prefixed ``cartseesaw:``."""
    sys.stderr.write(f"cartseesaw: {text}\n")
    sys.stderr.flush()


def run_plan(
    tasks: Sequence[ChunkTask],
    manifest: dict[str, Any],
    pool: Any,
    *,
    label: str,
    out: Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool | None = None,
    notify: Callable[[str], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run a plan's chunks on ``pool``, in ``out/chunks`` (resumable) or a temporary folder.

    Returns every metric column of :data:`~cartseesaw.sim.compiled.METRIC_NAMES`, in rollout
    order. On a local process pool one worker first runs a two-sample warm-up, so numba compiles
    (or loads) the kernels once and the other workers find them cached; when the cache is cold
    and the progress bar is on, it says so. In process, chunks run one after another on all
    cores. ``notify`` (default: a line on stderr) hears what a
    resume reused and every damaged chunk recomputed.
    """
    from ..sim.compiled import METRIC_NAMES
    from .executor import Progress, plan_hash, run_chunks

    notify = notify or message
    if out is not None:
        prepare_folder(out, manifest, resume, overwrite)
    bar = Progress(len(tasks), label, enabled=progress)

    def warm() -> None:
        if not pool.local:
            return
        if bar.enabled and kernels_cached(tasks[0]) is False:
            notify("compiling kernels (first run only, up to two minutes) ...")
        if pool.in_process:
            return  # the first chunk compiles or loads them, in this process
        start = time.perf_counter()
        pool.executor.submit(warm_up, tasks[0]).result()
        bar.start += time.perf_counter() - start  # the bar times the chunks, not the warm-up

    with tempfile.TemporaryDirectory(prefix=f"cartseesaw-{label}-") as tmp:
        folder = (out / "chunks") if out is not None else Path(tmp)
        results = run_chunks(
            run_chunk_threaded if getattr(pool, "in_process", False) else run_chunk,
            tasks,
            folder,
            pool,
            resume=resume,
            progress=bar,
            digest=plan_hash(manifest),
            notify=notify,
            before_first=warm,
        )
    return {name: np.concatenate([r[name] for r in results]) for name in METRIC_NAMES}


def chunk_size_for(n: int, workers: int, requested: int | None = None) -> int:
    """Rollouts per chunk: the requested size, or enough chunks to balance ``workers``."""
    if requested is not None:
        if isinstance(requested, bool) or not isinstance(requested, int) or requested < 1:
            raise field_error("--chunk-size", requested, "an integer >= 1")
        return requested
    return max(1, min(MAX_CHUNK, math.ceil(n / (CHUNKS_PER_WORKER * max(1, workers)))))


def prepare_folder(out: Path, manifest: dict[str, Any], resume: bool, overwrite: bool) -> None:
    """Create ``out`` for a sweep, or check that ``--resume`` continues the same sweep."""
    path = out / "manifest.json"
    text = json.dumps(plain(manifest), indent=2, sort_keys=True)
    if out.exists() and any(out.iterdir()):
        if resume:
            if not path.exists():
                raise field_error(
                    "--out", str(out), "a sweep folder (with manifest.json) to resume"
                )
            if json.loads(path.read_text()) != json.loads(text):
                raise field_error(
                    "--resume",
                    str(out),
                    "the same command as the sweep being resumed",
                    hint="its manifest.json records the settings it was started with",
                )
            return
        if not overwrite:
            raise field_error(
                "--out",
                str(out),
                "a new or empty directory",
                hint="pass --resume to continue the sweep there, or --overwrite to replace it",
            )
        if not path.exists():
            raise field_error(
                "--out", str(out), "a sweep folder (with manifest.json) before --overwrite"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n")


def write_table(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write equal-length columns as CSV (one row per rollout)."""
    names = list(columns)
    n = len(next(iter(columns.values()))) if columns else 0
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for i in range(n):
            writer.writerow([_cell(columns[name][i]) for name in names])


def _cell(value: Any) -> Any:
    if isinstance(value, (np.integer, int)):
        return int(value)
    v = float(value)
    return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")


def distribution(values: np.ndarray) -> dict[str, float | int]:
    """Mean, spread and quantiles of the finite values; counts of the infinite and NaN ones."""
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    out: dict[str, float | int] = {
        "count": int(finite.size),
        "n_inf": int(np.count_nonzero(np.isinf(v))),
        "n_nan": int(np.count_nonzero(np.isnan(v))),
    }
    if finite.size:
        q = np.quantile(finite, [0.0, 0.05, 0.5, 0.95, 1.0])
        out |= {
            "mean": float(finite.mean()),
            "std": float(finite.std()),
            "min": float(q[0]),
            "p05": float(q[1]),
            "median": float(q[2]),
            "p95": float(q[3]),
            "max": float(q[4]),
        }
    return out
