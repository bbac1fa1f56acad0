"""One sample of the sampled-data loop, written once.

measure → estimate → control → saturate → force adapter → delay line → record → advance.

Every caller runs these functions: the interpreted engine (:func:`cartseesaw.sim.simulate`), the
compiled rollout and the batch engines (:mod:`cartseesaw.sim.rollout`,
:mod:`cartseesaw.sim.fast`), the real-time runner and the web lab (through
:class:`cartseesaw.sim.loop.SamplePath`). What differs between them is what surrounds a sample:
pacing, faults, I/O, lanes.

The command path (:func:`actuate`) reads its settings from the *actuation vector* ``pw``
(:data:`WIRE`, made by :func:`actuation_vector`) and keeps its memory in the *actuation state*
``act`` (:data:`ACT`): the force-to-valve adapter's model, the tube delay line of valve voltages
(a ring buffer of whole samples, :func:`cartseesaw.pneumatics.delay_samples`) and the input
computed last sample, for the one-sample computation delay.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from ..controllers.force_adapter import ADAPTER, N_ADAPTER_PARAMS, ForceAdapter, adapter_step
from ..layout import declare
from ..plant import accelerations_called
from ..pneumatics import delay_samples
from ..sensors import N_MEAS, N_NOISE, SENSORS, measure_pressures
from ..timing import Timing
from ..trajectories import SetPoint, SetPointSequence
from .model import ACTUATOR, ACTUATOR_IDEAL, I_PA, PLANT, RigModel, advance_into
from .rigid import advance_rigid

WIRE = declare(
    "ActuationVector",
    "pneumatic",
    "force_limit",
    "delay_steps",
    "dt",
    "tube",
    "use_pressure",
    "v_reg",
    "v_neutral",
    ("adapter", N_ADAPTER_PARAMS),
)
"""Layout of ``pw``: pneumatic (1.0) or ideal, the force limit [N], the computation delay
(0 or 1 samples), the sample period [s], the tube delay [samples], pressure sensors on (1.0),
the regulator and neutral valve voltages [V], then the adapter's parameter vector."""

N_INPUTS_MAX = 3
"""The longest actuator input: the valve and transducer voltages of the pneumatic rig."""
ACT = declare(
    "ActuationState",
    "slot",
    "p_a",
    "p_b",
    "spool_a",
    "spool_b",
    "p_a_used",
    "p_b_used",
    "force_model",
    ("pending", N_INPUTS_MAX),
    "line",
)
"""Layout of ``act``: the delay line's slot, the adapter's model (p̂_A, p̂_B [Pa abs], spools),
its logs (the pressures it acted on and their force A(p̂_A − p̂_B) [N]), the input computed
last sample, then the delay line, ``tube`` rows of :data:`N_INPUTS_MAX` voltages."""
ADAPTER_LOGS = 3
"""Adapter log columns in a trace: ``ForceAdapter.log_names``."""
FRICTION_LOG = "friction"


def actuation_vector(
    model: RigModel | None, timing: Timing, force_limit: float | None = None
) -> Any:
    """The ``pw`` vector of a rig (:data:`WIRE`); ``force_limit`` overrides the rig's [N].

    ``model`` None is a rig that takes a force command (the ideal actuator's path).
    """
    pw = np.zeros(WIRE.size)
    if force_limit is None:
        force_limit = model.pa[ACTUATOR.force_limit] if model is not None else math.inf
    pw[WIRE.force_limit] = force_limit
    pw[WIRE.delay_steps] = timing.delay_steps
    pw[WIRE.dt] = timing.dt
    if model is not None and model.is_pneumatic:
        adapter = ForceAdapter(model.rig)
        pw[WIRE.pneumatic] = 1.0
        pw[WIRE.tube] = delay_samples(model.rig.pneumatic, timing.dt)
        pw[WIRE.use_pressure] = 1.0 if model.rig.sensors.pressure_sensors else 0.0
        pw[WIRE.v_reg] = adapter.regulator_volts
        pw[WIRE.v_neutral] = 0.5 * model.rig.pneumatic.valve_voltage_max
        pw[WIRE.adapter :] = adapter.q
    return pw


@njit(cache=True)
def initial_actuation(pw):
    """The actuation state at t = 0: neutral valves in the line, the adapter at rest."""
    tube = int(pw[WIRE.tube])
    act = np.zeros(ACT.line + max(tube, 1) * N_INPUTS_MAX)
    if pw[WIRE.pneumatic] != 0.0:
        p_mid = pw[WIRE.adapter + ADAPTER.mean_pressure]
        act[ACT.p_a] = p_mid
        act[ACT.p_b] = p_mid
        for j in range(max(tube, 1) + 1):
            base = ACT.pending if j == 0 else ACT.line + (j - 1) * N_INPUTS_MAX
            act[base] = pw[WIRE.v_neutral]
            act[base + 1] = pw[WIRE.v_neutral]
            act[base + 2] = pw[WIRE.v_reg]
        act[ACT.p_a_used] = math.nan
        act[ACT.p_b_used] = math.nan
        act[ACT.force_model] = math.nan
    return act


@njit(cache=True, inline="always")
def estimate_ideal(y, x, x_hat):
    """The ``ideal`` estimator: measured positions, true velocities."""
    x_hat[0] = y[0]
    x_hat[1] = x[1]
    x_hat[2] = y[1]
    x_hat[3] = x[3]


@njit(cache=True, inline="always")
def hold_force(cmd, limit, delay, pending):
    """The ideal actuator's command path: (force applied [N], force to hold for next sample).

    The command saturates at ±``limit``; with a computation ``delay`` the force applied over this
    sample is the one computed last sample (``pending``).
    """
    u_force = min(max(cmd, -limit), limit)
    return (pending if delay else u_force), u_force


@njit(cache=True, inline="always")
def actuate_ideal(cmd, pw, act, u):
    """:func:`actuate` on the ideal actuator: ``u = [F]``, the held force; returns the command."""
    pend = ACT.pending
    delay = pw[WIRE.delay_steps] != 0.0
    u[0], act[pend] = hold_force(cmd, pw[WIRE.force_limit], delay, act[pend])
    return act[pend]


def actuate_sample(cmd, r_hat, r_dot_hat, x, p_noise, ps, pw, q, act, u, work):
    """:func:`actuate` for a caller in Python (:class:`~cartseesaw.sim.loop.SamplePath`).

    The same arithmetic; the ideal actuator's branch is its own compiled function, so a run on
    the ideal rig never compiles the pneumatic adapter (a first run starts seconds sooner).
    """
    if pw[WIRE.pneumatic] == 0.0:
        return actuate_ideal(cmd, pw, act, u)
    return actuate(cmd, r_hat, r_dot_hat, x, p_noise, ps, pw, q, act, u, work)


@njit(cache=True, inline="always")
def actuate(cmd, r_hat, r_dot_hat, x, p_noise, ps, pw, q, act, u, work):
    """The command path of one sample: saturate ``cmd`` [N], then the actuator input into ``u``.

    Ideal rig: ``u = [F]``. Pneumatic rig: the adapter turns the force into valve voltages
    (with the estimate ``r_hat``, ``r_dot_hat`` and, with pressure sensors, the true pressures
    of ``x`` measured with the noise row ``p_noise``), which pass the tube delay line. With a
    computation delay the input applied is the one computed last sample. ``q`` is the adapter
    vector (``pw[WIRE.adapter:]``) and ``work`` a scratch array of 8. Returns the saturated
    force command [N].
    """
    if pw[WIRE.pneumatic] == 0.0:
        return actuate_ideal(cmd, pw, act, u)
    limit = pw[WIRE.force_limit]
    u_force = min(max(cmd, -limit), limit)
    use_p = pw[WIRE.use_pressure] != 0.0
    pm_a = 0.0
    pm_b = 0.0
    if use_p:
        pm_a, pm_b = measure_pressures(x[I_PA], x[I_PA + 1], p_noise, ps)
    adapter_step(
        u_force,
        r_hat,
        r_dot_hat,
        act[ACT.p_a],
        act[ACT.p_b],
        act[ACT.spool_a],
        act[ACT.spool_b],
        pm_a,
        pm_b,
        use_p,
        pw[WIRE.dt],
        q,
        work,
    )
    act[ACT.p_a_used] = work[4]
    act[ACT.p_b_used] = work[5]
    act[ACT.force_model] = q[ADAPTER.piston_area] * (work[4] - work[5])
    act[ACT.p_a] = work[2]
    act[ACT.p_b] = work[3]
    act[ACT.spool_a] = work[6]
    act[ACT.spool_b] = work[7]
    pass_valves(work[0], work[1], pw[WIRE.v_reg], pw, act, u)
    return u_force


@njit(cache=True, inline="always")
def pass_valves(v_a, v_b, v_reg, pw, act, u):
    """Valve and transducer voltages to the rig: the tube delay line, then the computation delay.

    The voltages enter the tube delay line (a ring in ``act``); with a computation delay the
    input applied, written to ``u``, is the one computed last sample. The tail of
    :func:`actuate`'s pneumatic branch, and the whole path of the vector env's valve action,
    which skips the force adapter.
    """
    pend = ACT.pending
    tube = int(pw[WIRE.tube])
    if tube:
        slot = int(act[ACT.slot])
        row = ACT.line + slot * N_INPUTS_MAX
        now_a = act[row]
        now_b = act[row + 1]
        now_reg = act[row + 2]
        act[row] = v_a
        act[row + 1] = v_b
        act[row + 2] = v_reg
        act[ACT.slot] = (slot + 1) % tube
    else:
        now_a = v_a
        now_b = v_b
        now_reg = v_reg
    if pw[WIRE.delay_steps] != 0.0:
        u[0] = act[pend]
        u[1] = act[pend + 1]
        u[2] = act[pend + 2]
    else:
        u[0] = now_a
        u[1] = now_b
        u[2] = now_reg
    act[pend] = now_a
    act[pend + 1] = now_b
    act[pend + 2] = now_reg


@njit(cache=True, inline="always")
def has_disturbance(dist_times, dist_values):
    """Whether a disturbance schedule is anything but zero throughout."""
    return dist_times.size > 1 or dist_values[0, 0] != 0.0 or dist_values[0, 1] != 0.0


@njit(cache=True, inline="always")
def rigid_ideal(x, pp, pa):
    """Whether the rig is the rigid nonlinear plant with the ideal actuator (4 states)."""
    return x.size == 4 and pp[PLANT.linear] == 0.0 and pa[ACTUATOR.kind] == ACTUATOR_IDEAL


@njit(cache=True)
def _advance_rigid_sample(x, force, t, dt, n_sub, pp, dist_times, dist_values):
    advance_rigid(
        x, force, t, dt, n_sub, pp, dist_times, dist_values,
        has_disturbance(dist_times, dist_values), accelerations_called,
    )  # fmt: skip


@njit(cache=True)
def _advance_model_sample(x, u, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs):
    advance_into(x, u, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs, x)


@njit(cache=True, inline="always")
def advance_sample_compiled(
    x, u, force, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs
):
    """Advance the rig in place over [t, t + dt) with the input held (RK4, ``n_sub`` steps).

    The rigid rig with the ideal actuator takes :func:`cartseesaw.sim.rigid.advance_rigid` (the
    same stages in scalars, the same double); every other rig
    :func:`cartseesaw.sim.model.advance_into`. ``force`` is the held actuator force [N]. Each
    branch is its own compiled function. Compiled callers (the vector env) call this;
    :func:`advance_sample` is the same function run by Python, so a run from Python compiles only
    the branch its rig needs. (The compiled rollout makes the same choice once per rollout.)
    """
    if rigid_ideal(x, pp, pa):
        _advance_rigid_sample(x, force, t, dt, n_sub, pp, dist_times, dist_values)
    else:
        _advance_model_sample(
            x, u, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs
        )


advance_sample = advance_sample_compiled.py_func
"""The same source as :func:`advance_sample_compiled`, run by Python (for SamplePath callers)."""


@njit(cache=True, inline="always")
def trace_offsets(nx, nu, n_log):
    """Columns of a trace row: (force, force_cmd, measurements, estimate, input, logs, extra).

    A row holds the full state (``nx``), the force [N], the force command [N], the two
    measurements, the estimate (4), the actuator input (``nu``), the controller logs (``n_log``),
    then on the pneumatic rig the adapter's logs and with friction the seal friction [N].
    """
    c_force = nx
    c_meas = nx + 2
    c_est = c_meas + N_MEAS
    c_u = c_est + 4
    c_log = c_u + nu
    return c_force, c_force + 1, c_meas, c_est, c_u, c_log, c_log + n_log


@njit(cache=True, inline="always")
def record(trace, row, x, force, cmd, y, x_hat, u, logs, n_log, act, pneumatic, friction):
    """Write one sample into row ``row`` of ``trace`` (columns of :func:`trace_offsets`).

    ``friction`` is the seal friction [N] (NaN when the rig has none).
    """
    nx = x.size
    nu = u.size
    c_force, c_cmd, c_meas, c_est, c_u, c_log, c_extra = trace_offsets(nx, nu, n_log)
    for j in range(nx):
        trace[row, j] = x[j]
    trace[row, c_force] = force
    trace[row, c_cmd] = cmd
    trace[row, c_meas] = y[0]
    trace[row, c_meas + 1] = y[1]
    for j in range(4):
        trace[row, c_est + j] = x_hat[j]
    for j in range(nu):
        trace[row, c_u + j] = u[j]
    for j in range(n_log):
        trace[row, c_log + j] = logs[j]
    c = c_extra
    if pneumatic:
        trace[row, c] = act[ACT.p_a_used]
        trace[row, c + 1] = act[ACT.p_b_used]
        trace[row, c + 2] = act[ACT.force_model]
        c += ADAPTER_LOGS
    if not math.isnan(friction):
        trace[row, c] = friction


def extra_log_names(model: RigModel) -> tuple[str, ...]:
    """Logs the simulator adds to the controller's: the adapter's, then the friction."""
    names: tuple[str, ...] = ForceAdapter.log_names if model.is_pneumatic else ()
    if model.rig.friction.enabled:
        names = (*names, FRICTION_LOG)
    return names


def trace_width(model: RigModel, log_names: tuple[str, ...]) -> int:
    """Number of trace columns for ``model`` and a controller's ``log_names``."""
    return model.nx + 2 + N_MEAS + 4 + model.nu + len(log_names) + len(extra_log_names(model))


def noise_table(seed: Any, n: int) -> np.ndarray:
    """The measurement noise of samples 0 … n: standard normals, shape (n + 1, 2)."""
    return np.random.default_rng(seed).standard_normal((n + 1, N_NOISE))


def pressure_noise_table(seed: Any, n: int, on: bool) -> np.ndarray:
    """The pressure-sensor noise, from its own stream ``[seed, 1]``: shape (n + 1, 2) or (1, 2)."""
    if not on:
        return np.zeros((1, 2))
    return np.random.default_rng(None if seed is None else [seed, 1]).standard_normal((n + 1, 2))


def uses_noise(ps: np.ndarray) -> bool:
    """Whether any sensor vector (one or a stack) has measurement noise."""
    ps = np.atleast_2d(ps)
    cols = [SENSORS.position_noise_std, SENSORS.angle_noise_std]
    return bool(np.any(ps[:, cols] != 0.0))


def is_piecewise(reference: Any) -> bool:
    """Whether ``reference`` is piecewise constant (set points): a few rows describe it."""
    return isinstance(reference, (SetPoint, SetPointSequence))


def reference_schedule(
    reference: Any, model: RigModel, time: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (R,) and reference rows (R, 5) a loop steps through.

    Set points need one row per breakpoint; any other reference (a transfer) is evaluated on the
    sample grid ``time``, one row per sample.
    """
    if isinstance(reference, SetPoint):
        times = np.zeros(1)
    elif isinstance(reference, SetPointSequence):
        times = np.array([float(p[0]) for p in reference.points])
    else:
        times = np.asarray(time, dtype=float)
    return times, np.ascontiguousarray(reference.evaluate(times, model.plant), dtype=float)
