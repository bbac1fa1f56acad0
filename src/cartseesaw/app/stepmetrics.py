"""Live step metrics: after each set-point change, how the rig answers it.

An observer of the telemetry a session streams (it never touches the loop): when r* changes, a
new step starts; from then on the streamed samples (every 5th 1 ms sample) are kept, and every
few ticks the step is scored with the project's own definitions,
:func:`cartseesaw.analysis.metrics.step_metrics` (overshoot, 2 % settling time, steady-state
error) and :func:`~cartseesaw.analysis.metrics.rise_time`, for r and for θ. The metrics are
exactly those of ``cartseesaw experiment``'s ``metrics.json``, on the streamed samples.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..analysis.metrics import mode_period, rise_time, step_metrics

STEP_WINDOW = 30.0
"""A step is scored over at most this long [s] after it; then its metrics are final."""
SCORE_EVERY = 10
"""Score the running step every this many telemetry ticks (0.2 s at 50 ticks/s)."""
REF_TOLERANCE = 1e-12
"""A change of r* larger than this [m] starts a new step."""


def _num(v: float) -> float | str | None:
    """JSON-safe: finite floats as they are, inf as the string 'inf', NaN as None."""
    if math.isnan(v):
        return None
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


class StepTracker:
    """Scores the latest set-point step of one session from its telemetry batches."""

    def __init__(self, seesaw_params: Any) -> None:
        self.period = mode_period(seesaw_params)
        self.ref: float | None = None
        self.step: dict[str, Any] | None = None
        self.cols: dict[str, list[float]] = {}
        self.ticks = 0
        self.final = False

    def _start(self, i: int, batch: dict[str, Any], previous: float | None) -> None:
        self.cols = {k: [] for k in ("t", "r", "theta", "r_ref", "theta_ref")}
        self.step = {"t0": batch["t"][i], "from": previous, "to": batch["r_ref"][i]}
        self.final = False

    def observe(self, batch: dict[str, Any]) -> dict[str, Any] | None:
        """Take one telemetry batch; return a ``metrics`` message when one is due, else None."""
        ts = batch["t"]
        if not ts:
            return None
        if self.cols.get("t") and ts[0] < self.cols["t"][-1]:  # the session was reset
            self.ref, self.step, self.cols = None, None, {}
        refs = batch["r_ref"]
        for i, ref in enumerate(refs):
            if self.ref is None:
                self.ref = ref
            elif abs(ref - self.ref) > REF_TOLERANCE:
                self._start(i, batch, self.ref)
                self.ref = ref
            if self.step is not None and not self.final:
                for k, col in self.cols.items():
                    col.append(batch[k][i])
        if self.step is None or self.final:
            return None
        self.ticks += 1
        elapsed = self.cols["t"][-1] - self.step["t0"]
        if elapsed >= STEP_WINDOW:
            self.final = True
        elif self.ticks % SCORE_EVERY:
            return None
        return self.score()

    def score(self) -> dict[str, Any] | None:
        """The metrics message of the current step (None before the first step)."""
        if self.step is None or len(self.cols["t"]) < 2:
            return None
        t = np.asarray(self.cols["t"])
        out: dict[str, Any] = {
            "type": "metrics",
            "t0": self.step["t0"],
            "from": self.step["from"],
            "to": self.step["to"],
            "elapsed": float(t[-1] - t[0]),
            "final": self.final,
        }
        for kind in ("r", "theta"):
            y = np.asarray(self.cols[kind])
            ref = np.asarray(self.cols[f"{kind}_ref"])
            m = step_metrics(t, y, ref, kind, self.period, start_index=0)
            out[kind] = {
                "overshoot": _num(m[f"overshoot_{kind}"]),
                "rise_time": _num(rise_time(t, y, float(ref[-1]), kind)),
                "settling_time": _num(m[f"settling_time_{kind}"]),
                "steady_state_error": _num(m[f"steady_state_error_{kind}"]),
            }
        return out
