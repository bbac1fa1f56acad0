"""The sampled-data engine: a discrete controller over the continuous rig.

At each t_k = k·dt: sample the sensors, update the estimator, step the controller, and hold the
actuator input over [t_k, t_k+1) while RK4 advances the continuous rig in ``n_sub`` sub-steps. With
``delay_steps = 1`` the input applied over [t_k, t_k+1) is the one computed at t_{k-1}: a
one-sample computation delay.

On the pneumatic rig (``model.is_pneumatic``) the force command first goes through the
force-to-valve adapter (:class:`~cartseesaw.controllers.force_adapter.ForceAdapter`), and the
valve voltages then pass the tube transport delay, a ring buffer of whole samples
(:func:`cartseesaw.pneumatics.delay_samples`).

This is the interpreted engine: a Python loop over the sample functions of
:mod:`cartseesaw.sim.sample`, so it runs any controller object and any estimator. The compiled
engine (:mod:`cartseesaw.sim.compiled`) runs the same functions in one numba loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..disturbances import Disturbance
from ..errors import field_error
from ..estimators import AbstractEstimator
from ..params import RigParams
from ..sensors import measure
from ..timing import MAX_ABS_ANGLE, Timing, check_initial_state, sample_count
from ..trajectories import SetPoint
from .compiled import simulate_compiled
from .loop import SamplePath, check_command
from .model import ACTUATOR, RigModel, build_model, cart_force, friction_forces
from .result import SimResult
from .sample import advance_sample, noise_table, pressure_noise_table, record
from .trace import new_trace, result_from_trace, run_info

ENGINES = ("interpreted", "compiled")
"""The two ways to run :func:`simulate`."""

_MODELS: dict[int, tuple[RigParams, RigModel]] = {}
_MODELS_KEPT = 8


def _model_of(rig: RigParams) -> RigModel:
    """``build_model(rig)``, kept for the few rigs simulated last (a repeated run skips ~0.1 ms).

    Keyed by identity: a :class:`RigParams` is frozen all the way down, so the same object
    always composes the same model; the entry holds the rig, so its id is not reused.
    """
    hit = _MODELS.get(id(rig))
    if hit is not None and hit[0] is rig:
        return hit[1]
    model = build_model(rig)
    if len(_MODELS) >= _MODELS_KEPT:
        _MODELS.clear()
    _MODELS[id(rig)] = (rig, model)
    return model


def as_reference(reference: Any) -> Any:
    """``reference`` as a reference object: a number [m] is a :class:`SetPoint`, None is r* = 0."""
    if reference is None:
        return SetPoint(0.0)
    if isinstance(reference, (int, float, np.number)) and not isinstance(reference, bool):
        return SetPoint(float(reference))
    if not callable(getattr(reference, "evaluate", None)):
        raise field_error(
            "reference",
            reference,
            "a set point in m, SetPoint, SetPointSequence or TransferSequence",
        )
    return reference


def simulate(
    rig: RigParams | RigModel,
    controller: AbstractController,
    *,
    x0: Any = (0.0, 0.0, 0.0, 0.0),
    reference: Any = None,
    duration: float = 10.0,
    timing: Timing | None = None,
    disturbance: Disturbance | None = None,
    estimator: AbstractEstimator | None = None,
    seed: int | None = 0,
    info: dict[str, Any] | None = None,
    engine: str = "interpreted",
) -> SimResult:
    """Simulate ``controller`` on the rig for ``duration`` seconds.

    Parameters
    ----------
    rig : RigParams or RigModel
        The rig, or an already composed model (e.g. the linear plant of :func:`build_model`).
    controller : AbstractController
        Any object with the controller contract.
    x0 : array_like, shape (4,)
        Initial mechanical state [r, r_dot, theta, theta_dot] (SI).
    reference : SetPoint, SetPointSequence, TransferSequence, float or None
        The reference; a number r [m] holds r* = r, None holds r* = 0.
    duration : float
        Simulated time [s].
    timing : Timing
        dt, n_sub and the computation delay.
    disturbance : Disturbance
        Load-torque and cart-force schedule.
    estimator : AbstractEstimator or None
        None is the ``ideal`` estimator: measured positions and true velocities.
    seed : int or None
        Seed of the measurement noise. The same seed gives the same trace, bit for bit.
    info : dict
        Extra description stored in the result.
    engine : {"interpreted", "compiled"}
        ``interpreted`` runs any controller object in Python. ``compiled`` runs the fused numba
        loop of :mod:`cartseesaw.sim.compiled` (controllers with a kernel, the ideal
        estimator, set-point references); it gives the same trace.

    Returns
    -------
    SimResult
    """
    model = rig if isinstance(rig, RigModel) else _model_of(rig)
    timing = timing or Timing()
    reference = as_reference(reference)
    disturbance = disturbance or Disturbance()
    if engine not in ENGINES:
        raise field_error("engine", engine, f"one of {', '.join(ENGINES)}")
    if engine == "compiled":
        if estimator is not None:
            raise field_error(
                "estimator",
                getattr(estimator, "name", type(estimator).__name__),
                "the ideal estimator (None) for engine='compiled'",
                hint="use engine='interpreted' with an estimator",
            )
        return simulate_compiled(
            model,
            controller,
            x0=x0,
            reference=reference,
            duration=duration,
            timing=timing,
            disturbance=disturbance,
            seed=seed,
            info=info,
        )
    dt, n_sub = timing.dt, timing.n_sub
    n = sample_count(duration, dt)
    x_mech = check_initial_state(x0, model.rig.seesaw.half_stroke)

    time = np.arange(n + 1) * dt
    refs = reference.evaluate(time, model.plant)
    dist_times, dist_values = disturbance.schedule()
    noise = noise_table(seed, n)
    use_pressure = model.is_pneumatic and model.rig.sensors.pressure_sensors
    p_noise = pressure_noise_table(seed, n, use_pressure)
    log_names = tuple(controller.log_names)
    n_log = len(log_names)
    trace = new_trace(model, log_names, n + 1)

    path = SamplePath(controller, timing, model=model, estimator=estimator)
    x = model.initial_state(x_mech)
    path.reset(x_mech)
    y, x_hat, u = path.y, path.x_hat, path.u
    k1, k2, k3, k4, xs = (np.empty(model.nx) for _ in range(5))
    lg = np.zeros(max(n_log, 1))
    pp, pa, ps = model.pp, model.pa, model.ps
    pneumatic = model.is_pneumatic
    friction_on = bool(pa[ACTUATOR.friction_on])
    status = "ok"
    for k in range(n + 1):
        t = k * dt
        measure(x, noise[k], ps, y, t)
        x_hat = path.estimate(x, t)
        cmd = path.control(refs[k], t)
        check_command(cmd, controller.name, t)
        path.actuate(cmd, x, p_noise[k] if use_pressure else None)
        force = cart_force(x, u, pa)
        path.note_force(force)
        if n_log:
            lg[:n_log] = path.logs()
        seal = friction_forces(x, pa)[0] if friction_on else math.nan
        record(trace, k, x, force, cmd, y, x_hat, u, lg, n_log, path.act, pneumatic, seal)
        if k == n:
            break
        advance_sample(
            x, u, force, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs
        )
        if not np.all(np.isfinite(x)):
            status = f"diverged at t = {t + dt:.6g} s"
            break
        if abs(x[2]) >= MAX_ABS_ANGLE:
            trace[k + 1, : model.nx] = x
            status = f"seesaw fell over (|theta| >= 90 deg) at t = {t + dt:.6g} s"
            break
    return result_from_trace(
        trace,
        model=model,
        log_names=log_names,
        time=time,
        reference=refs,
        disturbance=disturbance.at(time),
        status=status,
        info={**run_info(model, controller, estimator, timing, seed), **(info or {})},
    )
