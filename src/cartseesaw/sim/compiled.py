"""The compiled engine: one rollout of a built-in controller as one numba loop.

``simulate(..., engine="compiled")`` lands here. The loop is :func:`cartseesaw.sim.rollout
.rollout`, which runs the sample of :mod:`cartseesaw.sim.sample` and the controller kernels of
:mod:`cartseesaw.controllers.kernels`, the same functions the interpreted engine calls, so the two
traces are equal bit for bit. Batches are :func:`cartseesaw.sim.batch.simulate_batch`.

A controller runs here when it is a :class:`~cartseesaw.controllers.base.AbstractKernelController`
(every built-in family); a controller written in plain Python takes the interpreted loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers.base import AbstractController, AbstractKernelController
from ..disturbances import Disturbance, held_rows
from ..errors import ParameterError, field_error
from ..params import RigParams
from ..plant import mode_period
from ..timing import Timing, check_initial_state, sample_count
from .fast import LANES as LANES
from .fast import fast_sincos as fast_sincos
from .model import RigModel
from .result import SimResult
from .rollout import rollout
from .sample import (
    actuation_vector,
    noise_table,
    pressure_noise_table,
    reference_schedule,
    uses_noise,
)
from .streaming import METRIC_NAMES as METRIC_NAMES
from .streaming import N_METRICS, STATUS_NONFINITE
from .streaming import STATUS_OK as STATUS_OK
from .streaming import STATUS_TEXT as STATUS_TEXT
from .trace import nan_after_stop, result_from_trace, run_info, status_text, unfilled_trace


def kernel_of(controller: AbstractController) -> AbstractKernelController:
    """``controller`` if a compiled engine can run it; a clear error otherwise."""
    if isinstance(controller, AbstractKernelController):
        return controller
    name = getattr(controller, "name", type(controller).__name__)
    raise field_error(
        "controller",
        name,
        f"a controller with a compiled kernel ({', '.join(compiled_controller_names())})",
        hint="it runs on the interpreted engine: engine='interpreted', or --engine interpreted",
    )


def compiled_controller_names(rig: RigParams | None = None) -> list[str]:
    """Registered controllers whose default build runs on the compiled engines (on ``rig``)."""
    from ..controllers.registry import controller_names, make_controller
    from ..params import PAPER

    names = []
    for name in controller_names():
        try:
            controller = make_controller(name, rig or PAPER)
        except ValueError:
            continue
        if isinstance(controller, AbstractKernelController):
            names.append(name)
    return names


def log_layout(controller: AbstractController) -> tuple[int, int]:
    """(number of logs, column of the ``mode`` log or -1) of a controller."""
    names = tuple(controller.log_names)
    return len(names), (names.index("mode") if "mode" in names else -1)


def simulate_compiled(
    model: RigModel,
    controller: AbstractController,
    *,
    x0: Any,
    reference: Any,
    duration: float,
    timing: Timing,
    disturbance: Disturbance,
    seed: Any,
    info: dict[str, Any] | None = None,
) -> SimResult:
    """One rollout on the compiled engine, returned as the same :class:`SimResult`.

    Called by ``simulate(..., engine="compiled")``; see that function for the arguments.
    """
    kernel = kernel_of(controller)
    dt, n_sub = timing.dt, timing.n_sub
    n = sample_count(duration, dt)
    x_mech = check_initial_state(x0, model.rig.seesaw.half_stroke)
    time = np.arange(n + 1) * dt
    ref_times, ref_rows = reference_schedule(reference, model, time)
    dist_times, dist_values = disturbance.schedule()
    noise = noise_table(seed, n) if uses_noise(model.ps) else np.zeros((1, 2))
    use_pressure = model.is_pneumatic and model.rig.sensors.pressure_sensors
    log_names = tuple(controller.log_names)
    trace = unfilled_trace(model, log_names, n + 1)  # the rollout writes every cell it keeps
    out = np.zeros(N_METRICS)
    rollout(
        kernel.family,
        kernel.params,
        kernel.initial_state().reshape(1, -1),
        model.initial_state(x_mech),
        (model.pp, model.pa, model.ps, actuation_vector(model, timing)),
        (ref_times, ref_rows, dist_times, dist_values),
        noise,
        pressure_noise_table(seed, n, use_pressure),
        (dt, n_sub, n),
        mode_period(model.rig.seesaw),
        log_layout(controller),
        1,
        trace,
        out,
    )
    code = int(out[0])
    nan_after_stop(trace, code, out[1], dt, model.nx)
    if code == STATUS_NONFINITE:
        raise ParameterError(
            f"controller '{controller.name}' returned a non-finite force "
            f"command at t = {out[1]:g} s"
        )
    return result_from_trace(
        trace,
        model=model,
        log_names=log_names,
        time=time,
        reference=ref_rows if ref_times is time else held_rows(ref_times, ref_rows, time),
        disturbance=held_rows(dist_times, dist_values, time),
        status=status_text(code, out[1]),
        info={
            **run_info(model, controller, None, timing, seed),
            "engine": "compiled",
            **(info or {}),
        },
    )
