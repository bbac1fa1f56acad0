"""A run's trace table (the columns of :func:`cartseesaw.sim.sample.trace_offsets`) as a result.

Both engines fill the same table, row by row with :func:`cartseesaw.sim.sample.record`, and this
module turns it into the :class:`~cartseesaw.sim.result.SimResult`; the slicing exists once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .model import RigModel
from .result import SimResult
from .sample import extra_log_names, trace_offsets, trace_width
from .streaming import STATUS_FELL, STATUS_OK, STATUS_TEXT


def new_trace(model: RigModel, log_names: tuple[str, ...], rows: int) -> np.ndarray:
    """An empty (NaN) trace of ``rows`` samples for ``model`` and a controller's logs."""
    return np.full((rows, trace_width(model, log_names)), np.nan)


def unfilled_trace(model: RigModel, log_names: tuple[str, ...], rows: int) -> np.ndarray:
    """:func:`new_trace` left unfilled, for a loop that writes every cell of the rows it keeps.

    :func:`nan_after_stop` then marks the rows after a stop, as :func:`new_trace` leaves them.
    """
    return np.empty((rows, trace_width(model, log_names)))


def nan_after_stop(trace: np.ndarray, code: int, t_stop: float, dt: float, nx: int) -> None:
    """NaN in the rows of a full trace (every sample) that a run stopped at ``t_stop`` never wrote.

    A run that diverged or met a non-finite command wrote the rows before its stop; one that
    fell over also wrote the state (``nx`` columns) of the row at its stop.
    """
    if code == STATUS_OK:
        return
    k = int(round(t_stop / dt))
    if code == STATUS_FELL:
        trace[k, nx:] = np.nan
        k += 1
    trace[k:] = np.nan


def status_text(code: int, t_stop: float) -> str:
    """The status of a run in words (``ok``, or why and when it stopped)."""
    if code == STATUS_OK:
        return "ok"
    return f"{STATUS_TEXT[code]} at t = {t_stop:.6g} s"


def result_from_trace(
    trace: np.ndarray,
    *,
    model: RigModel,
    log_names: tuple[str, ...],
    time: np.ndarray,
    reference: np.ndarray,
    disturbance: np.ndarray,
    status: str,
    info: dict[str, Any],
) -> SimResult:
    """The :class:`SimResult` of a full trace (one row per sample)."""
    nx, nu = model.nx, model.nu
    c_force, c_cmd, c_meas, c_est, c_u, c_log, _ = trace_offsets(nx, nu, len(log_names))
    names = (*log_names, *extra_log_names(model))
    n_act = len(model.actuator_state_names)
    rows = trace.shape[0]
    return SimResult(
        time=time,
        states=trace[:, :4],
        actuator_states=trace[:, 4 : 4 + n_act],
        force=trace[:, c_force],
        force_cmd=trace[:, c_cmd],
        inputs=trace[:, c_u : c_u + nu] if model.input_names else np.zeros((rows, 0)),
        reference=reference,
        disturbance=disturbance,
        measurements=trace[:, c_meas : c_meas + 2],
        estimates=trace[:, c_est : c_est + 4],
        controller_log={name: trace[:, c_log + j] for j, name in enumerate(names)},
        actuator_state_names=model.actuator_state_names,
        input_names=model.input_names,
        status=status,
        params=model.rig,
        info=info,
    )


def run_info(model: RigModel, controller: Any, estimator: Any, timing: Any, seed: Any) -> dict:
    """The description every simulated result carries."""
    return {
        "rig": model.rig.name,
        "plant": model.plant_kind,
        "controller": controller.describe(),
        "estimator": getattr(estimator, "name", "ideal"),
        "dt": timing.dt,
        "n_sub": timing.n_sub,
        "delay_steps": timing.delay_steps,
        "seed": seed,
        "half_stroke": model.rig.seesaw.half_stroke,
    }
