"""The time windows the metrics and the verdict score: the steady window and the last step."""

from __future__ import annotations

import math

import numpy as np

from ..metric_rules import STEADY_WINDOW
from ..plant import mode_period
from ..sim.result import SimResult


def seesaw_period(result: SimResult) -> float:
    """Period [s] of the undamped seesaw mode at the origin (about 0.62 s on Table I)."""
    return mode_period(result.params.seesaw)


def steady_span(duration: float, period: float) -> float:
    """Length [s] of the steady window: whole seesaw periods within the last 2 s (or all)."""
    window = min(STEADY_WINDOW, duration)
    n_periods = math.floor(window / period)
    return n_periods * period if n_periods >= 1 else window


def steady_mask(time: np.ndarray, ref: np.ndarray, period: float) -> np.ndarray:
    """The samples of the steady window after the reference's last change (finite rows only)."""
    i0 = last_change(ref)
    mask = np.zeros(time.size, dtype=bool)
    if i0 >= time.size - 1:
        return mask
    span = steady_span(float(time[-1] - time[i0]), period)
    mask[i0:] = time[i0:] >= time[-1] - span
    return mask


def last_change(ref: np.ndarray) -> int:
    """Index of the reference's last change (0 when it is constant)."""
    changes = np.flatnonzero(np.abs(np.diff(ref)) > 0)
    return int(changes[-1] + 1) if changes.size else 0
