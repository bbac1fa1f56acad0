"""Sampling: the period, the sub-steps and the delay, the sample count, and the run's limits.

A leaf module (errors only), so the engine, the real-time runner and the lab share one
definition of a sample grid and of when a run must stop.

RK4 sub-steps per sample follow the rig unless a user sets them: :func:`default_n_sub` gives
each rig the value the convergence rule of docs/pneumatic.md ("Sub-steps per rig") picks for its
preset, and :meth:`Timing.for_rig` applies it to a timing whose ``n_sub`` was left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .errors import field_error

if TYPE_CHECKING:
    import numpy as np

MAX_TRACE_BYTES = 4 * 2**30
"""Largest trace the simulator will allocate (4 GiB); longer runs must be split."""
BYTES_PER_SAMPLE_ESTIMATE = 8 * 40
"""Rough bytes per sample of a trace (about 40 float64 columns)."""
MAX_ABS_ANGLE = math.pi / 2
"""|θ| at which the seesaw has fallen over: the run stops there."""


N_SUB_RIGID = 1
"""RK4 sub-steps per 1 ms sample of a rig with the ideal actuator and no friction (the ``paper``
preset): the convergence rule's value (docs/pneumatic.md, "Sub-steps per rig")."""
N_SUB_STIFF = 4
"""RK4 sub-steps per 1 ms sample of a rig with the pneumatic actuator or LuGre friction (the
``pneumatic`` preset): the convergence rule's value, also the smallest stable one (the LuGre
bristle rate is capped for n_sub >= 4; docs/pneumatic.md)."""
N_SUB_UNKNOWN_RIG = 10
"""``Timing().n_sub`` where no rig resolved it (:meth:`Timing.for_rig`): what ``simulate`` and
``simulate_batch`` run when called with no timing, the same for both so that their traces stay
equal; converged on both presets. Scenarios (and so the CLI, experiments, the lab's runs and
montecarlo) resolve it to the rig's."""


def default_n_sub(rig: Any) -> int:
    """RK4 sub-steps per sample for ``rig`` (a :class:`~cartseesaw.params.RigParams`).

    The preset's value by the convergence rule: :data:`N_SUB_STIFF` where the pneumatic actuator
    or any friction makes the rig stiff, :data:`N_SUB_RIGID` otherwise.
    """
    stiff = rig.actuator.kind != "ideal" or rig.friction.enabled
    return N_SUB_STIFF if stiff else N_SUB_RIGID


@dataclass(frozen=True, slots=True, kw_only=True)
class Timing:
    """Sampling settings: period ``dt`` [s], RK4 sub-steps ``n_sub``, ``delay_steps`` (0 or 1).

    Leaving ``n_sub`` out (or ``None``) lets it follow the rig: :meth:`for_rig` sets it to
    :func:`default_n_sub`; until then it reads :data:`N_SUB_UNKNOWN_RIG`.
    """

    dt: float = 1e-3
    n_sub: int = None  # type: ignore[assignment]  # None: the rig's (see for_rig)
    delay_steps: int = 0
    follows_rig: bool = field(default=False, init=False, compare=False, repr=False)
    """Whether ``n_sub`` was left to the rig (not given)."""

    def __post_init__(self) -> None:
        if self.n_sub is None:
            object.__setattr__(self, "n_sub", N_SUB_UNKNOWN_RIG)
            object.__setattr__(self, "follows_rig", True)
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

    def for_rig(self, rig: Any) -> Timing:
        """The timing for ``rig``: ``n_sub`` the rig's (:func:`default_n_sub`) unless given.

        The result still follows the rig, so moving it to another rig works too.
        """
        if not self.follows_rig:
            return self
        out = Timing(dt=self.dt, delay_steps=self.delay_steps)
        object.__setattr__(out, "n_sub", default_n_sub(rig))
        return out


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
    import numpy as np  # here, so that the CLI can read this module's constants at start-up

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
