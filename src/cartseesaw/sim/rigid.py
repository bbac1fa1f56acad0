"""RK4 over one sample for the rigid plant with the ideal actuator, in scalars.

The same stages, in the same order, around the same physics as
:func:`cartseesaw.sim.model.advance_into` (:func:`cartseesaw.plant.accelerations` is what
``derivative`` calls for this rig), so the result is the same double; only the work arrays are
gone. numba cannot prune the reference counting of the arrays ``derivative`` takes, and on the
4-state plant that costs more than the arithmetic of the whole step.
"""

from __future__ import annotations

from numba import njit

from .model import disturbance_at


@njit(cache=True, inline="always")
def _load(t, dist_times, dist_values, has_dist):
    if not has_dist:
        return 0.0, 0.0
    return disturbance_at(t, dist_times, dist_values)


@njit(cache=True, inline="always")
def rk4_rigid(r, rd, th, thd, h, f1, tau1, f2, tau2, f4, tau4, acc, p):
    """One RK4 step of length ``h`` [s] of the rigid plant: the new (r, ṙ, θ, θ̇).

    ``acc(r, ṙ, θ, θ̇, force, τ_d, p)`` gives (r̈, θ̈) (:func:`cartseesaw.plant.accelerations`
    or the lane-batched kernel's vectorisable twin of it, which differ only in FMA contraction);
    ``f1, tau1`` are the force on the cart [N] and the load torque [N·m] at the step's start,
    ``f2, tau2`` at its middle and ``f4, tau4`` at its end.
    """
    a1, b1 = acc(r, rd, th, thd, f1, tau1, p)
    r2 = r + 0.5 * h * rd
    rd2 = rd + 0.5 * h * a1
    th2 = th + 0.5 * h * thd
    thd2 = thd + 0.5 * h * b1
    a2, b2 = acc(r2, rd2, th2, thd2, f2, tau2, p)
    r3 = r + 0.5 * h * rd2
    rd3 = rd + 0.5 * h * a2
    th3 = th + 0.5 * h * thd2
    thd3 = thd + 0.5 * h * b2
    a3, b3 = acc(r3, rd3, th3, thd3, f2, tau2, p)
    r4 = r + h * rd3
    rd4 = rd + h * a3
    th4 = th + h * thd3
    thd4 = thd + h * b3
    a4, b4 = acc(r4, rd4, th4, thd4, f4, tau4, p)
    r = r + h / 6.0 * (rd + 2.0 * rd2 + 2.0 * rd3 + rd4)
    rd = rd + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    th = th + h / 6.0 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4)
    thd = thd + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return r, rd, th, thd


@njit(cache=True, inline="always")
def advance_rigid(x, force, t0, dt, n_sub, pp, dist_times, dist_values, has_dist, acc):
    """Advance ``x`` (4,) in place over [t0, t0 + dt) with the actuator force held [N].

    ``acc`` is :func:`cartseesaw.plant.accelerations` (inlined: the compiled rollout) or
    :func:`cartseesaw.plant.accelerations_called` (called: the interpreted sample, which then
    compiles in a fraction of the time); the two give the same doubles.
    """
    h = dt / n_sub
    r, rd, th, thd = x[0], x[1], x[2], x[3]
    for s in range(n_sub):
        t = t0 + s * h
        tau1, push1 = _load(t, dist_times, dist_values, has_dist)
        tau2, push2 = _load(t + 0.5 * h, dist_times, dist_values, has_dist)
        tau4, push4 = _load(t + h, dist_times, dist_values, has_dist)
        r, rd, th, thd = rk4_rigid(
            r, rd, th, thd, h, force + push1, tau1, force + push2, tau2, force + push4, tau4,
            acc, pp,
        )  # fmt: skip
    x[0] = r
    x[1] = rd
    x[2] = th
    x[3] = thd
