"""References: set points, set-point sequences and equilibrium-to-equilibrium transfers.

A reference is evaluated on the sample grid into rows ``[r*, ṙ*, θ*, θ̇*, τ*]``: the nominal
state of Eq. (6) and the force that produces it. Controllers choose whether to feed τ* forward.

- :class:`SetPoint` and :class:`SetPointSequence` are equilibria (steps between them).
- :class:`Transfer` is the paper's equilibrium-to-equilibrium transfer over [t_i, t_f]
  (Sec. 4.1): a septic r*(t) with zero velocity, acceleration and jerk at both ends, the nominal
  θ*(t) that solves Eq. (6) for it, and the nominal force τ*(t) from the cart row of Eq. (3).
  :class:`TransferSequence` chains such transfers (a smooth set-point sequence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .disturbances import held_rows
from .errors import field_error
from .plant import CartSeesawPlant, accelerations

N_REF = 5
"""Columns of an evaluated reference: r*, r_dot*, theta*, theta_dot*, tau*."""


MM_MISTAKE = 1.0
"""A cart position of 1 m or more (8x the stroke) was almost surely meant in mm."""


def _check_position(name: str, r: float, half_stroke: float) -> float:
    if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r):
        raise field_error(name, r, "a finite cart position [m]")
    if abs(r) >= half_stroke:
        from .errors import ParameterError

        # Both units: the value may have been given in mm (setpoint_mm, --setpoint-mm).
        message = (
            f"{name}: got {r:g} m = {r * 1e3:g} mm, expected a position inside the stroke, "
            f"|r| < {half_stroke:g} m = {half_stroke * 1e3:g} mm"
        )
        if abs(r) >= MM_MISTAKE:
            message += " (a value in mm goes in a key ending _mm, or --setpoint-mm)"
        raise ParameterError(message)
    return float(r)


@dataclass(frozen=True, slots=True)
class SetPoint:
    """Hold the cart at ``r`` [m]."""

    r: float = 0.0

    def evaluate(self, time: np.ndarray, plant: CartSeesawPlant) -> np.ndarray:
        """Reference rows (n, 5) on ``time``."""
        r = _check_position("reference.setpoint", self.r, plant.params.half_stroke)
        eq = plant.equilibrium(r)
        out = np.zeros((np.size(time), N_REF))
        out[:, 0], out[:, 2], out[:, 4] = eq.r, eq.theta, eq.tau
        return out

    def describe(self) -> dict[str, object]:
        """The reference as scenario data."""
        return {"setpoint": self.r}


@dataclass(frozen=True, slots=True)
class SetPointSequence:
    """Step through set points: ``points[i] = (t_i, r_i)``, r_i held from t_i (t_0 = 0)."""

    points: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if not self.points:
            raise field_error("reference.sequence", [], "at least one [t, r] pair")
        last = -math.inf
        for i, pt in enumerate(self.points):
            if len(pt) != 2:
                raise field_error(f"reference.sequence[{i}]", pt, "a pair [t, r]")
            t, _ = pt
            if not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0 or t <= last:
                raise field_error(f"reference.sequence[{i}].t", t, "increasing times >= 0 [s]")
            last = t

    def evaluate(self, time: np.ndarray, plant: CartSeesawPlant) -> np.ndarray:
        """Reference rows (n, 5) on ``time``."""
        times = np.array([p[0] for p in self.points])
        half = plant.params.half_stroke
        rows = np.zeros((len(self.points), N_REF))
        for i, (_, r) in enumerate(self.points):
            eq = plant.equilibrium(_check_position(f"reference.sequence[{i}].r", r, half))
            rows[i, [0, 2, 4]] = eq.r, eq.theta, eq.tau
        return held_rows(times, rows, time)

    def describe(self) -> dict[str, object]:
        """The reference as scenario data."""
        return {"sequence": [list(p) for p in self.points]}


TRANSFER_SHOOTING_XTOL = 1e-12
"""Relative tolerance of the shooting solve for the transfer's two free coefficients."""
TRANSFER_RTOL = 1e-10
"""Relative tolerance of the Eq. (6) integration."""
TRANSFER_ATOL = 1e-13
"""Absolute tolerance [rad, rad/s] of the Eq. (6) integration."""


_SEPTIC = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
"""s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷: 0 → 1 on [0, 1] with zero 1st–3rd derivatives at both ends."""
_BUMP = np.polynomial.Polynomial([0, 0, 0, 0, 1]) * np.polynomial.Polynomial([1, -1]) ** 4 * 256
"""256 τ⁴ (1 − τ)⁴: a bump of height 1 whose 1st–3rd derivatives vanish at both ends."""
_BUMPS = (_BUMP, _BUMP * np.polynomial.Polynomial([-1, 2]))
"""The two shape corrections that steer θ* onto the final equilibrium."""


def septic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ on [0, 1] and its first two derivatives.

    Outside [0, 1] τ is clamped, so s is 0 before and 1 after.
    """
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return _SEPTIC(x), _SEPTIC.deriv(1)(x), _SEPTIC.deriv(2)(x)


def _nominal_segment(
    plant: CartSeesawPlant, r0: float, r1: float, t0: float, t1: float, time: np.ndarray
) -> np.ndarray:
    """Reference rows for one transfer from r0 at t0 to r1 at t1, on ``time`` inside [t0, t1].

    r*(t) = r0 + (r1 − r0) s(τ) + c1 b1(τ) + c2 b2(τ), τ = (t − t0)/(t1 − t0). θ*(t) solves
    Eq. (6) from the initial equilibrium, and (c1, c2) are found by shooting so that θ* also
    arrives at rest at the final equilibrium: a true equilibrium-to-equilibrium transfer.
    """
    from scipy.integrate import solve_ivp
    from scipy.optimize import root

    p = plant.p
    span = t1 - t0
    m = plant.params.cart_mass
    theta0 = plant.equilibrium(r0).theta
    theta1 = plant.equilibrium(r1).theta

    def shape(c: np.ndarray) -> np.polynomial.Polynomial:
        return (r1 - r0) * _SEPTIC + c[0] * _BUMPS[0] + c[1] * _BUMPS[1] + r0

    def solve(c: np.ndarray, dense: bool = False) -> Any:
        poly = shape(c)
        cr = [float(v) for v in poly.coef[::-1]]
        cv = [float(v) / span for v in poly.deriv(1).coef[::-1]]

        def rhs(t: float, y: np.ndarray) -> list[float]:
            tau = (t - t0) / span
            r = 0.0
            for a in cr:  # Horner
                r = r * tau + a
            r_dot = 0.0
            for a in cv:
                r_dot = r_dot * tau + a
            # Eq. (6) is the seesaw row of Eq. (3) with r = r*(t) prescribed: reuse the plant.
            _, theta_ddot = accelerations(r, r_dot, float(y[0]), float(y[1]), 0.0, 0.0, p)
            return [float(y[1]), float(theta_ddot)]

        return solve_ivp(
            rhs,
            (t0, t1),
            [theta0, 0.0],
            method="DOP853",
            rtol=TRANSFER_RTOL,
            atol=TRANSFER_ATOL,
            dense_output=dense,
        )

    def miss(c: np.ndarray) -> np.ndarray:
        y = solve(c).y[:, -1]
        return np.array([y[0] - theta1, y[1] * span])

    found = root(miss, np.zeros(2), method="hybr", options={"xtol": TRANSFER_SHOOTING_XTOL})
    c = found.x if found.success else np.zeros(2)
    sol = solve(c, dense=True)
    poly = shape(c)
    tau = (time - t0) / span
    r = poly(tau)
    r_dot = poly.deriv(1)(tau) / span
    r_ddot = poly.deriv(2)(tau) / span**2
    theta, theta_dot = sol.sol(time)
    out = np.zeros((time.size, N_REF))
    out[:, 0], out[:, 1], out[:, 2], out[:, 3] = r, r_dot, theta, theta_dot
    for i in range(time.size):
        # τ* from the cart row of Eq. (3): M r̈* = τ* − M g sinθ* + M r* θ̇*² (inside the stroke)
        r_ddot_free, _ = accelerations(r[i], r_dot[i], theta[i], theta_dot[i], 0.0, 0.0, p)
        out[i, 4] = m * (r_ddot[i] - r_ddot_free)
    return out


@dataclass(frozen=True, slots=True)
class TransferSequence:
    """A smooth set-point sequence: a chain of equilibrium-to-equilibrium transfers.

    At each ``points[i] = (t_i, r_i)`` (i >= 1) a transfer of ``duration`` seconds starts from
    the previous set point to r_i; ``points[0]`` is the starting set point (its time must be
    0). Transfers may not overlap.

    Between transfers the reference is the exact equilibrium. During a transfer it is the
    nominal trajectory of Eq. (6), shaped so that θ* leaves one equilibrium and arrives at rest
    at the next (see :func:`_nominal_segment`).
    """

    points: tuple[tuple[float, float], ...]
    duration: float

    def __post_init__(self) -> None:
        SetPointSequence(self.points)  # same validation of the (t, r) pairs
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 0:
            raise field_error("reference.transition", d, "a transfer duration > 0 [s]")
        if self.points[0][0] != 0:
            raise field_error("reference.sequence[0].t", self.points[0][0], "0 (the start)")
        for i in range(1, len(self.points) - 1):
            if self.points[i][0] + d > self.points[i + 1][0]:
                raise field_error(
                    f"reference.sequence[{i + 1}].t",
                    self.points[i + 1][0],
                    f"a time >= {self.points[i][0] + d:g} s (transfers of {d:g} s may not overlap)",
                )

    def evaluate(self, time: np.ndarray, plant: CartSeesawPlant) -> np.ndarray:
        """Reference rows (n, 5) on ``time``."""
        time = np.asarray(time, dtype=float)
        out = SetPointSequence(self.points).evaluate(time, plant)
        # before each transfer starts, hold the previous set point (the step table moves at t_i)
        for i in range(1, len(self.points)):
            t0, r1 = self.points[i]
            r0 = self.points[i - 1][1]
            t1 = t0 + self.duration
            inside = (time >= t0) & (time < t1)
            if np.any(inside):
                out[inside] = _nominal_segment(plant, r0, r1, t0, t1, time[inside])
        return out

    def describe(self) -> dict[str, object]:
        """The reference as scenario data."""
        return {"sequence": [list(p) for p in self.points], "transition": self.duration}


def Transfer(r_from: float, r_to: float, t_i: float, t_f: float) -> TransferSequence:  # noqa: N802
    """The equilibrium-to-equilibrium transfer from ``r_from`` to ``r_to`` [m] in [t_i, t_f] [s]."""
    for name, v in (("t_i", t_i), ("t_f", t_f)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise field_error(f"reference.transfer.{name}", v, "a finite time [s]")
    if t_i <= 0:
        raise field_error("reference.transfer.t_i", t_i, "a start time > 0 [s]")
    if t_f <= t_i:
        raise field_error("reference.transfer.t_f", t_f, f"an end time > t_i = {t_i:g} s")
    return TransferSequence(((0.0, r_from), (float(t_i), r_to)), float(t_f - t_i))
