"""The definitions behind the step metrics, shared by the engine and :mod:`cartseesaw.analysis`.

The compiled engine computes metrics while it runs (streaming, no trace kept) and
:mod:`cartseesaw.analysis.metrics` computes them from a trace; both read these rules, so the two
agree by construction. A leaf module: numbers only.
"""

from __future__ import annotations

import math

SETTLING_BAND = 0.02
"""Settling band: 2 % of the step size."""
MIN_BAND = {"r": 0.5e-3, "theta": 0.02 * math.pi / 180}
"""Smallest settling band [SI], so a tiny step is not judged against sensor-noise-sized bands."""
MIN_STEP = {"r": 1e-3, "theta": 0.05 * math.pi / 180}
"""Steps smaller than this have no overshoot in percent (reported as NaN)."""
STEADY_WINDOW = 2.0
"""Steady-state window [s]: the error is averaged over whole seesaw periods within the last 2 s."""
SETTLED_STEP_FRACTION = 0.1
"""A settled run's r varies over the steady window by at most this fraction of its step (or its
settling band, whichever is larger)."""
