"""Sampling: the period, the sub-steps and the delay, the sample count, and the run's limits.

A leaf module (errors only), so the engine, the real-time runner and the lab share one
definition of a sample grid and of when a run must stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import field_error

MAX_TRACE_BYTES = 4 * 2**30
"""Largest trace the simulator will allocate (4 GiB); longer runs must be split."""
BYTES_PER_SAMPLE_ESTIMATE = 8 * 40
"""Rough bytes per sample of a trace (about 40 float64 columns)."""
MAX_ABS_ANGLE = math.pi / 2
"""|θ| at which the seesaw has fallen over: the run stops there."""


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
