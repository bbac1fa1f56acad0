"""The sampled-data engine: a discrete controller over the continuous rig.

At each t_k = k·dt: sample the sensors, update the estimator, step the controller, and hold the
actuator input over [t_k, t_k+1) while RK4 advances the continuous rig in ``n_sub`` sub-steps. With
``delay_steps = 1`` the input applied over [t_k, t_k+1) is the one computed at t_{k-1}: a
one-sample computation delay.

On the pneumatic rig (``model.is_pneumatic``) the force command first goes through the
force-to-valve adapter (:class:`~cartseesaw.controllers.force_adapter.ForceAdapter`), and the
valve voltages then pass the tube transport delay, a ring buffer of whole samples
(:func:`cartseesaw.pneumatics.delay_samples`). The ideal path is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..controllers.force_adapter import ForceAdapter
from ..disturbances import Disturbance
from ..errors import ParameterError, field_error
from ..estimators import AbstractEstimator
from ..params import RigParams
from ..pneumatics import delay_samples
from ..sensors import N_MEAS, N_NOISE, measure, measure_pressures
from ..trajectories import SetPoint
from .model import A_FORCE_LIMIT, RigModel, advance, build_model
from .result import SimResult

MAX_TRACE_BYTES = 4 * 2**30
"""Largest trace the simulator will allocate (4 GiB); longer runs must be split."""
BYTES_PER_SAMPLE_ESTIMATE = 8 * 40
"""Rough bytes per sample of a trace (about 40 float64 columns)."""
MAX_ABS_ANGLE = math.pi / 2
"""|θ| at which the seesaw has fallen over: the run stops there."""
ENGINES = ("interpreted", "compiled")
"""The two ways to run :func:`simulate`."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Timing:
    """Sampling settings: period ``dt`` [s], RK4 sub-steps ``n_sub``, ``delay_steps`` (0 or 1)."""

    dt: float = 1e-3
    n_sub: int = 10
    delay_steps: int = 0

    def __post_init__(self) -> None:
        dt = self.dt
        if (
            isinstance(dt, bool)
            or not isinstance(dt, (int, float))
            or not math.isfinite(dt)
            or dt <= 0
        ):
            raise field_error("dt", dt, "a finite sample period > 0 [s]")
        if isinstance(self.n_sub, bool) or not isinstance(self.n_sub, int) or self.n_sub < 1:
            raise field_error("n_sub", self.n_sub, "an integer >= 1")
        if self.delay_steps not in (0, 1) or isinstance(self.delay_steps, bool):
            raise field_error("delay_steps", self.delay_steps, "0 or 1")


def sample_count(duration: float, dt: float) -> int:
    """Number of sample intervals in ``duration``, checking that the trace fits in memory."""
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not math.isfinite(duration)
    ):
        raise field_error("duration", duration, "a finite duration > 0 [s]")
    if duration <= 0:
        raise field_error("duration", duration, "a finite duration > 0 [s]")
    n = int(round(duration / dt))
    if n < 1:
        raise field_error("duration", duration, f"at least one sample period ({dt:g} s)")
    if (n + 1) * BYTES_PER_SAMPLE_ESTIMATE > MAX_TRACE_BYTES:
        limit = MAX_TRACE_BYTES / BYTES_PER_SAMPLE_ESTIMATE * dt
        raise field_error(
            "duration",
            duration,
            f"at most {limit:.0f} s at dt = {dt:g} s so the trace fits in memory",
            hint="split the run or use montecarlo",
        )
    return n


def check_initial_state(x0: Any, half_stroke: float) -> np.ndarray:
    """Validate a mechanical initial state [r, r_dot, theta, theta_dot]."""
    try:
        x = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise field_error("x0", x0, "four numbers [r, r_dot, theta, theta_dot]") from None
    if x.shape != (4,):
        raise field_error("x0", x0, "four numbers [r, r_dot, theta, theta_dot]")
    if not np.all(np.isfinite(x)):
        raise field_error("x0", x0, "finite values")
    if abs(x[2]) >= MAX_ABS_ANGLE:
        raise field_error("x0.theta", x[2], "|theta| < pi/2 rad (90 deg)")
    if abs(x[0]) > half_stroke:
        raise field_error("x0.r", x[0], f"|r| <= {half_stroke:g} m (the stroke)")
    return x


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
    reference : SetPoint, SetPointSequence or None
        The reference; None holds r* = 0.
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
        loop of :mod:`cartseesaw.sim.compiled` (controllers with a compiled twin, the ideal
        estimator, set-point references); it gives the same trace.

    Returns
    -------
    SimResult
    """
    model = rig if isinstance(rig, RigModel) else build_model(rig)
    timing = timing or Timing()
    reference = reference if reference is not None else SetPoint(0.0)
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
        from .compiled import simulate_compiled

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
    dist_rows = disturbance.at(time)
    noise = np.random.default_rng(seed).standard_normal((n + 1, N_NOISE))

    nx, nu = model.nx, model.nu
    states = np.full((n + 1, nx), np.nan)
    inputs = np.full((n + 1, nu), np.nan)
    force = np.full(n + 1, np.nan)
    force_cmd = np.full(n + 1, np.nan)
    meas = np.full((n + 1, N_MEAS), np.nan)
    est = np.full((n + 1, 4), np.nan)
    logs = {name: np.full(n + 1, np.nan) for name in controller.log_names}
    log_arrays = [logs[name] for name in controller.log_names]

    adapter = ForceAdapter(model.rig) if model.is_pneumatic else None
    if adapter is not None:
        a_state = adapter.initial_state()
        a_logs = [logs.setdefault(name, np.full(n + 1, np.nan)) for name in adapter.log_names]
        neutral = np.array([0.5 * model.rig.pneumatic.valve_voltage_max] * 2 + [0.0])
        neutral[2] = adapter.regulator_volts
        tube = delay_samples(model.rig.pneumatic, dt)
        delay_line = np.tile(neutral, (max(tube, 1), 1))
        slot = 0
        p_meas = np.zeros(2)
        use_pressure = model.rig.sensors.pressure_sensors
        p_noise = np.random.default_rng(None if seed is None else [seed, 1]).standard_normal(
            (n + 1, 2) if use_pressure else (0, 2)
        )
    friction_log = (
        logs.setdefault("friction", np.full(n + 1, np.nan))
        if (model.rig.friction.enabled)
        else None
    )

    x = model.initial_state(x_mech)
    y = np.zeros(N_MEAS)
    x_hat = np.zeros(4)
    c_state = controller.initial_state()
    e_state = estimator.initial_state(x_mech) if estimator is not None else None
    limit = model.pa[A_FORCE_LIMIT]
    pending = np.zeros(nu)  # the input computed last sample, for the computation delay
    if adapter is not None:
        pending = neutral.copy()
    u_applied_prev = 0.0
    status = "ok"
    pp, pa, ps = model.pp, model.pa, model.ps

    for k in range(n + 1):
        t = k * dt
        measure(x, noise[k], ps, y, t)
        if e_state is None and estimator is None:
            x_hat[0], x_hat[1], x_hat[2], x_hat[3] = y[0], x[1], y[1], x[3]
        else:
            x_hat, e_state = estimator.step(e_state, y, u_applied_prev, t)
        cmd, c_state = controller.step(c_state, x_hat, refs[k], t)
        cmd = float(cmd)
        if not math.isfinite(cmd):
            raise ParameterError(
                f"controller '{controller.name}' returned a non-finite force "
                f"command {cmd!r} at t = {t:g} s"
            )
        u_force = min(max(cmd, -limit), limit)
        if adapter is None:
            u_now = np.array([u_force])
        else:
            if use_pressure:
                measure_pressures(x[4], x[5], p_noise[k], ps, p_meas)
            volts, a_values, a_state = adapter.step(
                a_state, u_force, x_hat, p_meas if use_pressure else None, dt
            )
            for arr, value in zip(a_logs, a_values, strict=True):
                arr[k] = value
            if tube:
                u_now = delay_line[slot].copy()
                delay_line[slot] = volts
                slot = (slot + 1) % tube
            else:
                u_now = volts
        u = pending if timing.delay_steps else u_now
        pending = u_now

        states[k] = x
        inputs[k] = u
        force[k] = model.force_from(x, u)
        force_cmd[k] = cmd
        meas[k] = y
        est[k] = x_hat
        for arr, value in zip(log_arrays, controller.log_values(c_state), strict=True):
            arr[k] = value
        u_applied_prev = force[k] if adapter is None else a_values[2]
        if friction_log is not None:
            friction_log[k] = model.friction_from(x)[0]
        if k == n:
            break
        x = advance(x, u, t, dt, n_sub, pp, pa, dist_times, dist_values)
        if not np.all(np.isfinite(x)):
            status = f"diverged at t = {t + dt:.6g} s"
            break
        if abs(x[2]) >= MAX_ABS_ANGLE:
            states[k + 1] = x
            status = f"seesaw fell over (|theta| >= 90 deg) at t = {t + dt:.6g} s"
            break

    n_act = len(model.actuator_state_names)
    return SimResult(
        time=time,
        states=states[:, :4],
        actuator_states=states[:, 4 : 4 + n_act],
        force=force,
        force_cmd=force_cmd,
        inputs=inputs if model.input_names else np.zeros((n + 1, 0)),
        reference=refs,
        disturbance=dist_rows,
        measurements=meas,
        estimates=est,
        controller_log=logs,
        actuator_state_names=model.actuator_state_names,
        input_names=model.input_names,
        status=status,
        params=model.rig,
        info={
            "rig": model.rig.name,
            "plant": model.plant_kind,
            "controller": controller.describe(),
            "estimator": getattr(estimator, "name", "ideal"),
            "dt": dt,
            "n_sub": n_sub,
            "delay_steps": timing.delay_steps,
            "seed": seed,
            "half_stroke": model.rig.seesaw.half_stroke,
            **(info or {}),
        },
    )
