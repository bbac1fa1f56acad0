"""Batches on the compiled engines: N rollouts, each with its own rig, controller, state, seed.

The exact kernel (:func:`cartseesaw.sim.rollout.batch`) runs :func:`~cartseesaw.sim.rollout
.rollout` per rollout, so rollout i equals ``simulate(..., engine="compiled")`` with the same
inputs bit for bit. The fast kernel (:func:`cartseesaw.sim.fast.batch_fast`) advances lanes of
rollouts together; on the pneumatic rig
:func:`cartseesaw.sim.fast_pneumatic_batch.batch_pneumatic` does, equal to the exact kernel bit
for bit. Inputs are laid out as structure-of-arrays: row i of every table belongs to rollout i.
Per-rollout tables (pre-drawn noise, sampled references) are made for blocks of rollouts, so
memory stays bounded whatever N is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numba
import numpy as np

from ..controllers.base import AbstractController
from ..disturbances import Disturbance
from ..errors import field_error
from ..params import RigParams
from ..plant import mode_period
from ..sensors import N_NOISE, imperfect
from ..timing import Timing, check_initial_state, sample_count
from ..trajectories import SetPoint
from .compiled import kernel_of, log_layout
from .fast import LANES, batch_fast
from .fast_pneumatic_batch import batch_pneumatic
from .model import PLANT, RigModel, build_model
from .rollout import batch
from .sample import (
    WIRE,
    actuation_vector,
    extra_log_names,
    has_disturbance,
    is_piecewise,
    noise_table,
    pressure_noise_table,
    reference_schedule,
    trace_width,
    uses_noise,
)
from .streaming import METRIC_NAMES, N_METRICS
from .trace import status_text

BLOCK_BYTES = 128 * 2**20
"""Per-rollout tables are made for blocks of rollouts of at most this size (128 MiB)."""
MAX_BATCH_TRACE_BYTES = 512 * 2**20
"""Largest set of batch traces :func:`simulate_batch` allocates; decimate with trace_every."""
KERNELS = ("exact", "fast")


@dataclass(frozen=True, eq=False)
class BatchResult:
    """The outcome of :func:`simulate_batch`: one metrics row per rollout, traces if asked.

    Attributes
    ----------
    metrics : dict of str to ndarray, shape (N,)
        Every column of :data:`METRIC_NAMES` (SI units).
    seeds : ndarray, shape (N,)
        The noise seed of each rollout.
    trace_time : ndarray, shape (m,)
        Times of the kept trace samples [s] (empty without traces).
    traces : ndarray, shape (N, m, ncols) or None
        Columns as in :func:`rollout`; ``states``, ``force`` give the usual views.
    """

    metrics: dict[str, np.ndarray]
    seeds: np.ndarray
    trace_time: np.ndarray
    traces: np.ndarray | None
    nx: int
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of rollouts."""
        return int(self.seeds.size)

    @property
    def states(self) -> np.ndarray | None:
        """Kept mechanical states (N, m, 4), or None."""
        return None if self.traces is None else self.traces[:, :, :4]

    @property
    def force(self) -> np.ndarray | None:
        """Kept actuator forces (N, m), or None."""
        return None if self.traces is None else self.traces[:, :, self.nx]

    def status_text(self, i: int) -> str:
        """The status of rollout ``i`` in the words of :class:`SimResult`."""
        return status_text(int(self.metrics["status"][i]), float(self.metrics["t_stop"][i]))

    def row(self, i: int) -> dict[str, float]:
        """The metrics of rollout ``i`` as a dict."""
        return {name: float(col[i]) for name, col in self.metrics.items()}


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise field_error(name, value, "an integer >= 1")
    return int(value)


def _as_list(value: Any) -> list[Any] | None:
    if isinstance(value, (list, tuple)):
        return list(value)
    return None


def simulate_batch(
    rigs: RigParams | RigModel | Sequence[RigParams | RigModel],
    controller: AbstractController | Sequence[AbstractController],
    *,
    x0: Any = (0.0, 0.0, 0.0, 0.0),
    reference: Any = None,
    duration: float = 10.0,
    timing: Timing | None = None,
    disturbance: Disturbance | None = None,
    seeds: Any = 0,
    n: int | None = None,
    trace_every: int = 0,
    parallel: bool = True,
    kernel: str = "fast",
) -> BatchResult:
    """Run N rollouts on the compiled engine, each with its own rig, controller, state and seed.

    Parameters
    ----------
    rigs : RigParams, RigModel, or a sequence of them (length N)
        The rig of each rollout; one is shared by all.
    controller : AbstractController or a sequence of them (length N)
        Controllers of one compiled family (see :func:`compiled_families`); one is shared.
    x0 : array_like, shape (4,) or (N, 4)
        Initial mechanical states [r, r_dot, theta, theta_dot] (SI).
    reference : SetPoint, SetPointSequence or None
        The reference (shared); its nominal rows are evaluated on each rollout's own plant.
    duration : float
        Simulated time [s].
    timing : Timing
        dt, n_sub, delay (shared).
    disturbance : Disturbance
        Load-torque and cart-force schedule (shared).
    seeds : int or array_like of int, shape (N,)
        Noise seed of each rollout; an int ``s`` gives rollout i the seed ``s + i``. Rollout i
        sees the noise ``simulate(..., seed=seeds[i])`` sees.
    n : int, optional
        Number of rollouts when every other argument is shared.
    trace_every : int
        Keep every ``trace_every``-th sample of each rollout's trace (0: none).
    parallel : bool
        Spread rollouts over the cores (numba ``prange``).
    kernel : {"fast", "exact"}
        ``"fast"`` (the default): lanes of :data:`~cartseesaw.sim.fast.LANES` rollouts in
        structure-of-arrays with a polynomial sin/cos and FMA contraction
        (:func:`~cartseesaw.sim.fast.batch_fast`), for every built-in controller on the ideal
        rigid rig (sensor noise, ADC, offsets, any reference, disturbances, delay); it agrees
        with ``"exact"`` to round-off (docs/batch.md gives the measured difference); and on the
        pneumatic rig with friction, lanes of rollouts that share the actuator parameters
        (:func:`~cartseesaw.sim.fast_pneumatic_batch.batch_pneumatic`), equal to ``"exact"``
        bit for bit. Where it does not cover the batch (friction on the ideal rig, the
        pneumatic rig without friction, the linear plant, traces, actuator parameters too
        varied to fill lane blocks) the exact kernel runs instead, and ``info["kernel_note"]``
        says why in one line.
        ``"exact"``: the loop of :func:`~cartseesaw.sim.rollout.rollout`, equal bit for bit to
        ``simulate``. ``info["kernel"]`` names the kernel that ran.

    Returns
    -------
    BatchResult
    """
    if kernel not in KERNELS:
        raise field_error("kernel", kernel, "'exact' or 'fast'")
    timing = timing or Timing()
    reference = reference if reference is not None else SetPoint(0.0)
    disturbance = disturbance or Disturbance()
    n_steps = sample_count(duration, timing.dt)

    rig_list = _as_list(rigs)
    ctl_list = _as_list(controller)
    x0_arr = np.asarray(x0, dtype=float)
    sizes = {}
    if rig_list is not None:
        sizes["rigs"] = len(rig_list)
    if ctl_list is not None:
        sizes["controller"] = len(ctl_list)
    if x0_arr.ndim == 2:
        sizes["x0"] = x0_arr.shape[0]
    seeds_arr = None if np.isscalar(seeds) else np.asarray(seeds)
    if seeds_arr is not None:
        sizes["seeds"] = seeds_arr.size
    if n is not None:
        sizes["n"] = _count("n", n)
    if not sizes:
        sizes["n"] = 1
    count = max(sizes.values())
    for name, size in sizes.items():
        if size != count:
            raise field_error(name, f"length {size}", f"length {count} like the other inputs")
    if count < 1:
        raise field_error("n", count, "an integer >= 1")

    # Rigs: build each distinct one once; rollout i runs on uniq[rig_index[i]].
    built: dict[Any, RigModel] = {}
    uniq: list[RigModel] = []
    slot: dict[int, int] = {}

    def model_of(r: Any) -> int:
        m = r if isinstance(r, RigModel) else built.get(r)
        if m is None:
            m = built[r] = build_model(r)
        if id(m) not in slot:
            slot[id(m)] = len(uniq)
            uniq.append(m)
        return slot[id(m)]

    rig_items = rig_list if rig_list is not None else [rigs]
    rig_index = np.array([model_of(r) for r in rig_items], dtype=np.int64)
    if rig_index.size == 1:
        rig_index = np.zeros(count, dtype=np.int64)
    first = uniq[0]
    for m in uniq:
        if (
            m.nx != first.nx
            or m.nu != first.nu
            or m.pp.size != first.pp.size
            or extra_log_names(m) != extra_log_names(first)
        ):
            raise field_error("rigs", m.rig.name, "rigs with the same actuator kind in one batch")
    pp = np.ascontiguousarray(np.stack([m.pp for m in uniq])[rig_index])
    pa = np.ascontiguousarray(np.stack([m.pa for m in uniq])[rig_index])
    ps = np.ascontiguousarray(np.stack([m.ps for m in uniq])[rig_index])
    period = np.array([mode_period(m.rig.seesaw) for m in uniq])[rig_index]
    pw = np.ascontiguousarray(np.stack([actuation_vector(m, timing) for m in uniq])[rig_index])
    time = np.arange(n_steps + 1) * timing.dt
    piecewise = is_piecewise(reference)
    if piecewise:
        schedules = [reference_schedule(reference, m, time) for m in uniq]
        ref_times = schedules[0][0]
        ref_all = np.ascontiguousarray(np.stack([rows for _, rows in schedules]))
        ref_of = rig_index
        if np.array_equal(ref_all, np.broadcast_to(ref_all[:1], ref_all.shape)):
            ref_all, ref_of = ref_all[:1], np.zeros_like(rig_index)  # one table for all
    else:
        ref_times = time

    # Controllers: one family.
    ctl_items: list[AbstractController] = (
        ctl_list if ctl_list is not None else [cast(AbstractController, controller)]
    )
    family = kernel_of(ctl_items[0]).family
    packed = []
    for c in ctl_items:
        k = kernel_of(c)
        if k.family != family:
            raise field_error("controller", c.name, f"the same family as '{ctl_items[0].name}'")
        packed.append((k.params[0], k.initial_state()))
    if len(packed) == 1:
        # Writable copies always (a broadcast of an empty state row stays a read-only view,
        # and a read-only argument is another numba specialisation: a second compile).
        pc = np.repeat(packed[0][0].reshape(1, -1), count, axis=0)
        cs0 = np.repeat(packed[0][1].reshape(1, -1), count, axis=0)
    else:
        pc = np.ascontiguousarray(np.stack([p for p, _ in packed]))
        cs0 = np.ascontiguousarray(np.stack([c for _, c in packed]))
    logs = log_layout(ctl_items[0])

    # Initial states.
    rows = x0_arr if x0_arr.ndim == 2 else x0_arr.reshape(1, -1)
    x_full = np.empty((count, first.nx))
    if rows.shape[0] == 1 and len(uniq) == 1:
        x_full[:] = first.initial_state(check_initial_state(rows[0], first.rig.seesaw.half_stroke))
    else:
        for i in range(count):
            m = uniq[rig_index[i]]
            xi = rows[i if rows.shape[0] > 1 else 0]
            x_full[i] = m.initial_state(check_initial_state(xi, m.rig.seesaw.half_stroke))

    if seeds_arr is None:
        if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 0:
            raise field_error("seeds", seeds, "an integer >= 0 or one per rollout")
        seeds_arr = int(seeds) + np.arange(count, dtype=np.int64)
    else:
        if seeds_arr.dtype.kind not in "iu" or np.any(seeds_arr < 0):
            raise field_error("seeds", seeds, "integers >= 0, one per rollout")
        seeds_arr = seeds_arr.astype(np.int64).reshape(count)

    every = int(trace_every)
    if every < 0:
        raise field_error("trace_every", trace_every, "an integer >= 0 (0: no traces)")
    ncols = trace_width(first, tuple(ctl_items[0].log_names))
    m_rows = n_steps // every + 1 if every else 0
    if count * m_rows * ncols * 8 > MAX_BATCH_TRACE_BYTES:
        raise field_error(
            "trace_every",
            trace_every,
            f"a decimation that keeps the traces under {MAX_BATCH_TRACE_BYTES / 2**20:.0f} MiB",
            hint=f"{count} rollouts x {m_rows} samples x {ncols} columns do not fit",
        )
    dist_times, dist_values = disturbance.schedule()
    why = fast_unsupported(uniq, pp, every) if kernel == "fast" else ""
    if kernel == "fast" and not why and first.is_pneumatic:
        why = sparse_groups(pa)
    use_fast = kernel == "fast" and not why
    traces = np.full((count, m_rows, ncols), np.nan)  # (N, 0, ncols) without traces
    out = np.zeros((count, N_METRICS))
    use_noise = uses_noise(ps)
    # Per-rollout tables (noise, a reference that is not piecewise constant) are made for
    # blocks of rollouts, so memory stays bounded whatever N is.
    use_pressure = bool(np.any(pw[:, WIRE.use_pressure] != 0.0))
    per_rollout = (
        (n_steps + 1)
        * 8
        * ((N_NOISE if use_noise else 0) + (2 if use_pressure else 0) + (0 if piecewise else 5))
    )
    block = max(1, BLOCK_BYTES // per_rollout) if per_rollout else count
    if use_fast and block < count:
        block = max(LANES, block // LANES * LANES)
    grid = (timing.dt, timing.n_sub, n_steps)
    for a in range(0, count, block):
        b = min(count, a + block)
        if piecewise:
            ref_rows, ref_idx = ref_all, ref_of[a:b]
        else:
            used, ref_idx = np.unique(rig_index[a:b], return_inverse=True)
            ref_rows = np.ascontiguousarray(
                np.stack([reference_schedule(reference, uniq[u], time)[1] for u in used])
            )
            ref_idx = ref_idx.astype(np.int64)
        if use_noise:
            noise = np.stack([noise_table(int(s), n_steps) for s in seeds_arr[a:b]])
        else:
            noise = np.zeros((b - a, 1, N_NOISE))
        if use_pressure:
            p_noise = np.stack(
                [pressure_noise_table(int(s), n_steps, True) for s in seeds_arr[a:b]]
            )
        else:
            p_noise = np.zeros((b - a, 1, 2))
        if use_fast:
            _run_fast(
                parallel, family, pc[a:b], cs0[a:b], x_full[a:b],
                (pp[a:b], pa[a:b], ps[a:b], pw[a:b]),
                (ref_times, ref_rows, ref_idx, dist_times, dist_values), noise, p_noise, grid,
                timing.delay_steps != 0, period[a:b], logs, out[a:b],
            )  # fmt: skip
            continue
        batch(
            parallel, family, pc[a:b], cs0[a:b], x_full[a:b], (pp[a:b], pa[a:b], ps[a:b], pw[a:b]),
            (ref_times, ref_rows, np.ascontiguousarray(ref_idx), dist_times, dist_values), noise,
            p_noise, grid, period[a:b], logs, every, traces[a:b], out[a:b],
        )  # fmt: skip
    metrics = {name: out[:, i].copy() for i, name in enumerate(METRIC_NAMES)}
    info = {"controller": ctl_items[0].describe(), "dt": timing.dt, "n_sub": timing.n_sub,
            "kernel": "fast" if use_fast else "exact"}  # fmt: skip
    if why:
        info["kernel_note"] = fallback_note(why)
    return BatchResult(
        metrics=metrics,
        seeds=seeds_arr,
        trace_time=(np.arange(m_rows) * every) * timing.dt if every else np.zeros(0),
        traces=traces if every else None,
        nx=first.nx,
        info=info,
    )


def fallback_note(why: str) -> str:
    """The one line that says the exact kernel ran instead of the fast one, and why."""
    return f"the fast kernel does not cover this batch ({why}); it ran on the exact kernel"


def fast_unsupported(models: Sequence[RigModel], pp: np.ndarray, every: int = 0) -> str:
    """Why the fast kernel cannot run a batch on ``models`` ('' when it can).

    It covers the ideal actuator on the rigid nonlinear plant without friction
    (:func:`~cartseesaw.sim.fast.batch_fast`) and the pneumatic actuator with friction on the
    nonlinear plant (:func:`~cartseesaw.sim.fast_pneumatic_batch.batch_pneumatic`).
    """
    rigid = all(m.nx == 4 and not m.is_pneumatic and not m.rig.friction.enabled for m in models)
    pneumatic = all(m.is_pneumatic and m.rig.friction.enabled for m in models)
    if not (rigid or pneumatic) or np.any(pp[:, PLANT.linear] != 0.0):
        return (
            "it runs the nonlinear plant with the ideal actuator without friction or the "
            "pneumatic actuator with friction"
        )
    if every:
        return "it keeps no traces (trace_every = 0)"
    return ""


def _pa_groups(pa: np.ndarray) -> np.ndarray:
    """The group of each rollout: rollouts with equal actuator vectors share a group."""
    _, inverse = np.unique(pa, axis=0, return_inverse=True)
    return np.asarray(inverse, dtype=np.int64).reshape(-1)


def sparse_groups(pa: np.ndarray) -> str:
    """Why grouping the pneumatic rollouts by actuator vector into lane blocks does not pay.

    Each block of :data:`LANES` lanes shares one actuator vector; a group is padded to whole
    blocks. When the padding would more than double the work, the exact kernel runs instead.
    """
    sizes = np.bincount(_pa_groups(pa))
    padded = int(np.sum(-(-sizes // LANES) * LANES))
    if sizes.size > 1 and padded > 2 * max(pa.shape[0], LANES):
        return (
            f"its lanes share the actuator parameters, and {sizes.size} different actuator "
            f"parameter sets in {pa.shape[0]} rollouts leave its blocks mostly empty"
        )
    return ""


def _run_fast(
    parallel: bool,
    family: int,
    pc: np.ndarray,
    cs0: np.ndarray,
    x_full: np.ndarray,
    rig: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    schedule: tuple[np.ndarray, ...],
    noise: np.ndarray,
    p_noise: np.ndarray,
    grid: tuple[float, int, int],
    delay: bool,
    period: np.ndarray,
    logs: tuple[int, int],
    out: np.ndarray,
) -> None:
    """One block on the fast kernel, padded to whole lanes with copies of its last rollout.

    The pneumatic rig's rollouts are grouped by actuator vector first (the lanes of a block
    share it), each group padded with copies of its last rollout; results go back in order.
    """
    count = x_full.shape[0]
    pp, pa, ps, pw = rig
    pneumatic = bool(pw[0, WIRE.pneumatic] != 0.0)
    if pneumatic:
        groups = _pa_groups(pa)
        order = np.argsort(groups, kind="stable")
        take_list = []
        for g in range(int(groups.max()) + 1):
            members = order[groups[order] == g]
            padded_g = -(-members.size // LANES) * LANES
            take_list.append(members[np.minimum(np.arange(padded_g), members.size - 1)])
        take = np.concatenate(take_list)
    else:
        padded_n = -(-count // LANES) * LANES
        take = np.minimum(np.arange(padded_n), count - 1)
    padded = take.size
    identity = padded == count and np.array_equal(take, np.arange(count))

    def pad(a: np.ndarray) -> np.ndarray:
        # C-contiguous and writable, padded or not: one numba specialisation
        return np.require(a if identity else a[take], requirements=("C", "W"))

    ref_times, ref_rows, ref_idx, dist_times, dist_values = schedule
    has_dist = bool(has_disturbance(dist_times, dist_values))
    sched = (ref_times, ref_rows, pad(np.asarray(ref_idx, dtype=np.int64)), dist_times,
             dist_values)  # fmt: skip
    res = np.zeros((padded, N_METRICS))
    threads = numba.get_num_threads()
    if not parallel:
        numba.set_num_threads(1)
    try:
        if pneumatic:
            batch_pneumatic(
                family, pad(pc), pad(cs0), pad(x_full), (pad(pp), pad(pa), pad(ps), pad(pw)),
                sched, pad(noise), pad(p_noise), grid, (has_dist,),
                pad(np.asarray(period, dtype=float)), logs, res,
            )  # fmt: skip
        else:
            flags = (bool(delay), imperfect(ps), has_dist)
            batch_fast(
                family, pad(pc), pad(cs0), pad(x_full), (pad(pp), pad(pa), pad(ps)), sched,
                pad(noise), grid, flags, pad(np.asarray(period, dtype=float)), logs, res,
            )  # fmt: skip
    finally:
        numba.set_num_threads(threads)
    out[take] = res  # a padded copy writes its rollout's own metrics again
