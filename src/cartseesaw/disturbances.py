"""Disturbance schedules: load torque on the seesaw and external force on the cart.

Both are piecewise constant in time, so a step, a pulse or any sequence of them is exact, and the
compiled integrator evaluates them at every sub-step with a binary search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import field_error

CHANNELS = ("load_torque", "cart_force")
"""Disturbance channels: ``load_torque`` [N·m] on the seesaw, ``cart_force`` [N] on the cart."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Pulse:
    """A constant ``value`` on ``channel`` from ``start`` for ``duration`` s (inf: a step)."""

    channel: str
    start: float
    value: float
    duration: float = math.inf

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise field_error("disturbance.channel", self.channel, f"one of {', '.join(CHANNELS)}")
        for name in ("start", "value"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise field_error(f"disturbance.{name}", v, "a finite number")
        if self.start < 0:
            raise field_error("disturbance.start", self.start, "a time >= 0 [s]")
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or math.isnan(d) or d <= 0:
            raise field_error("disturbance.duration", d, "a duration > 0 [s] (inf for a step)")


def held_rows(times: np.ndarray, rows: np.ndarray, time: Any) -> np.ndarray:
    """A piecewise-constant schedule on ``time``: ``rows[i]`` holds from ``times[i]`` on.

    Row 0 also stands before ``times[0]``. One breakpoint is repeated without a search. The one
    lookup of :meth:`Disturbance.at`, ``SetPointSequence.evaluate`` and the compiled engine's
    result.
    """
    time = np.asarray(time, dtype=float)
    if times.size == 1:
        return np.repeat(rows, time.size, axis=0)
    idx = np.searchsorted(times, time, side="right") - 1
    return rows[np.clip(idx, 0, None)]


@dataclass(frozen=True, slots=True)
class Disturbance:
    """A set of :class:`Pulse` events; overlapping events add up."""

    events: tuple[Pulse, ...] = field(default=())

    def schedule(self) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints ``times`` (k,) and the values (k, 2) that hold from each breakpoint on.

        Column 0 is the load torque [N·m], column 1 the cart force [N]. Before ``times[0]`` both
        are zero; ``times[0]`` is always 0.
        """
        points = {0.0}
        for e in self.events:
            points.add(float(e.start))
            if math.isfinite(e.start + e.duration):
                points.add(float(e.start + e.duration))
        times = np.array(sorted(points))
        values = np.zeros((times.size, 2))
        for e in self.events:
            col = CHANNELS.index(e.channel)
            active = (times >= e.start) & (times < e.start + e.duration)
            values[active, col] += e.value
        return times, values

    def at(self, time: np.ndarray) -> np.ndarray:
        """Values (n, 2) at the given times."""
        return held_rows(*self.schedule(), time)
