"""The lab's alarms and its real-time meter: observers of the telemetry, outside the loop.

Three alarms light a lamp on the panel and show in the state badge:

- ``end_stop``: the cart is at an end of the stroke (within :data:`END_STOP_MARGIN`);
- ``saturation``: the force command is at the controller's or the actuator's limit, or (on the
  pneumatic rig) the cylinder's force falls short of the command by more than
  :data:`SHORTFALL_FRACTION` of it;
- ``realtime``: the real-time factor (simulated seconds per wall second, over the last
  :data:`RTF_WINDOW` s) is below :data:`RTF_ALARM`.

An alarm stays lit for :data:`ALARM_HOLD` s after its cause ends, so a short hit is seen.
"""

from __future__ import annotations

import collections
import math
from typing import Any

END_STOP_MARGIN = 1e-3
"""The end-stop lamp lights within this distance [m] of an end of the stroke."""
SHORTFALL_FRACTION = 0.25
"""Pneumatic saturation: the force falls short of the command by this fraction of it..."""
SHORTFALL_MIN = 0.5
"""...and by at least this much [N]."""
RTF_ALARM = 0.95
"""Real-time factor below which the lamp lights."""
RTF_WINDOW = 2.0
"""Window of the real-time factor [s of wall time]."""
ALARM_HOLD = 1.0
"""An alarm stays lit this long [s of simulated time] after its cause ends."""
ALARMS = ("end_stop", "saturation", "realtime")
"""Alarm names, in the order the badge shows them."""


class RealTimeMeter:
    """Simulated seconds per wall second over the last :data:`RTF_WINDOW` s of ticks."""

    def __init__(self) -> None:
        self.ticks: collections.deque[tuple[float, float]] = collections.deque()
        self.value: float | None = None

    def tick(self, wall: float, sim_seconds: float, running: bool) -> float | None:
        """Record one tick (``sim_seconds`` simulated in it); None while paused or warming up."""
        if not running:
            self.ticks.clear()
            self.value = None
            return None
        self.ticks.append((wall, sim_seconds))
        while self.ticks and self.ticks[0][0] < wall - RTF_WINDOW:
            self.ticks.popleft()
        span = wall - self.ticks[0][0]
        if len(self.ticks) < 2 or span < 0.5 * RTF_WINDOW:
            self.value = None
        else:
            simulated = sum(s for _, s in list(self.ticks)[1:])
            self.value = simulated / span
        return self.value


class Alarms:
    """The alarm lamps of one session, updated from each telemetry batch."""

    def __init__(self) -> None:
        self.until = dict.fromkeys(ALARMS, -math.inf)
        self.counts = dict.fromkeys(ALARMS, 0)
        self.active = dict.fromkeys(ALARMS, False)
        self.last_t = -math.inf

    def _raise(self, name: str, t: float) -> None:
        if t > self.until[name]:  # a new alarm, not the continuation of a lit one
            self.counts[name] += 1
        self.until[name] = t + ALARM_HOLD

    def update(
        self,
        batch: dict[str, Any],
        half_stroke: float,
        force_limit: float,
        pneumatic: bool,
        rtf: float | None,
    ) -> dict[str, Any]:
        """Update the lamps from ``batch`` (a telemetry message); return their state."""
        ts = batch["t"]
        if ts and ts[0] < self.last_t:  # the session was reset: time starts again at 0
            self.until = dict.fromkeys(ALARMS, -math.inf)
        if ts:
            self.last_t = ts[-1]
        for i, t in enumerate(ts):
            if abs(batch["r"][i]) >= half_stroke - END_STOP_MARGIN:
                self._raise("end_stop", t)
            cmd, force = batch["force_cmd"][i], batch["force"][i]
            clipped = math.isfinite(force_limit) and abs(cmd) >= force_limit * (1 - 1e-9)
            short = (
                pneumatic
                and abs(cmd - force) > max(SHORTFALL_MIN, SHORTFALL_FRACTION * abs(cmd))
                and abs(force) < abs(cmd)
            )
            if clipped or short:
                self._raise("saturation", t)
        now = ts[-1] if ts else batch["state"]["t"]
        if rtf is not None and rtf < RTF_ALARM:
            self._raise("realtime", now)
        for name in ALARMS:
            self.active[name] = now <= self.until[name]
        return {
            "active": [n for n in ALARMS if self.active[n]],
            "counts": dict(self.counts),
            "rtf": rtf,
        }
