"""Settings, outcome and telemetry of the real-time runner, and the OS tuning of its thread."""

from __future__ import annotations

import collections
import math
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ParameterError, check_number, field_error
from ..estimators import estimator_names
from ..sim.result import SimResult
from ..units import BAR, DEG

MIN_PERIOD = 1e-4
"""Shortest period the runner accepts [s] (0.1 ms)."""
PERIOD_ROUNDING = 1e-15
"""Slack [s] when comparing a period with :data:`MIN_PERIOD`, for periods given in ms."""
LATENESS_BINS_US = (0, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, math.inf)
"""Edges of the lateness histogram [µs]."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Soft limits: crossing one puts the rig in its safe state.

    Attributes
    ----------
    stroke : float
        Largest measured |r| [m]; inside the 0.12 m hard stops.
    angle : float
        Largest measured |θ| [rad]; the seesaw tilts 2.76° at full stroke.
    min_supply_pressure, max_supply_pressure : float
        Allowed supply pressure, gauge [Pa], checked where the rig measures it.
    """

    stroke: float = 0.11
    angle: float = 8.0 * DEG
    min_supply_pressure: float = 4.0 * BAR
    max_supply_pressure: float = 7.0 * BAR

    def __post_init__(self) -> None:
        check_number("limits.stroke", self.stroke, "m")
        check_number("limits.angle", self.angle, "rad")
        check_number("limits.min_supply_pressure", self.min_supply_pressure, "Pa", inclusive=True)
        check_number("limits.max_supply_pressure", self.max_supply_pressure, "Pa")
        if self.max_supply_pressure <= self.min_supply_pressure:
            raise field_error(
                "limits.max_supply_pressure",
                self.max_supply_pressure,
                f"more than limits.min_supply_pressure ({self.min_supply_pressure:g} Pa)",
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class RunnerSettings:
    """Timing, watchdog and telemetry settings of the runner.

    Attributes
    ----------
    dt : float
        The period [s], at least :data:`MIN_PERIOD`.
    spin : float
        How long before each deadline the loop stops sleeping and spins [s].
    late_fraction : float
        A sample is late when its lateness exceeds this fraction of ``dt``.
    max_late_periods : int
        The watchdog trips after more late samples in a row than this.
    max_lateness : float
        The watchdog trips on one sample later than this [s].
    stuck_samples : int
        A channel that reads the same value this many samples in a row is frozen (checked only
        where the rig's sensors have noise; 0 turns the check off).
    telemetry_hz : float
        Batches per second sent to subscribers.
    telemetry_decimation : int
        Every n-th sample goes into the telemetry.
    start_delay : float
        Time from start to the first deadline [s].
    realtime_priority : int
        If > 0, run the loop thread under ``SCHED_FIFO`` at this priority (Linux; needs the
        privilege; refused quietly otherwise, and the metadata says so). 0 leaves it as it is.
    timer_slack : float
        The loop thread's timer slack while it runs [s] (Linux ``PR_SET_TIMERSLACK``; the
        default 50 µs of the kernel makes every sleep overshoot that much).
    """

    dt: float = 1e-3
    spin: float = 3e-4
    late_fraction: float = 0.5
    max_late_periods: int = 50
    max_lateness: float = 0.02
    stuck_samples: int = 200
    telemetry_hz: float = 50.0
    telemetry_decimation: int = 5
    start_delay: float = 0.02
    realtime_priority: int = 0
    timer_slack: float = 1e-6

    def __post_init__(self) -> None:
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt):
            raise field_error("period", dt, f"a period >= {MIN_PERIOD * 1e3:g} ms")
        if dt < MIN_PERIOD - PERIOD_ROUNDING:
            raise field_error(
                "period",
                f"{dt * 1e3:g} ms",
                f"a period >= {MIN_PERIOD * 1e3:g} ms",
                hint="the runner cannot keep shorter periods",
            )
        check_number("runner.spin", self.spin, "s", inclusive=True)
        check_number("runner.late_fraction", self.late_fraction, "1")
        check_number("runner.max_lateness", self.max_lateness, "s")
        check_number("runner.telemetry_hz", self.telemetry_hz, "Hz")
        check_number("runner.start_delay", self.start_delay, "s", inclusive=True)
        check_number("runner.timer_slack", self.timer_slack, "s", inclusive=True)
        for name in (
            "max_late_periods",
            "stuck_samples",
            "telemetry_decimation",
            "realtime_priority",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise field_error(f"runner.{name}", v, "an integer >= 0")
        if self.telemetry_decimation < 1:
            raise field_error("runner.telemetry_decimation", self.telemetry_decimation, ">= 1")


@dataclass(frozen=True)
class TelemetryBatch:
    """Samples for observers: ``rows`` (m, c) named by ``names``, and the runner's status."""

    names: tuple[str, ...]
    rows: np.ndarray
    status: dict[str, Any]


class TelemetryQueue:
    """A subscriber that keeps the newest ``maxsize`` batches for a consumer in another thread.

    ``runner.subscribe(q)`` (or ``session.subscribe(q)``), then ``q.get(timeout)`` from the
    consumer. When the consumer falls behind, the oldest batch is dropped, never the loop's time,
    and :attr:`dropped` counts them.
    """

    def __init__(self, maxsize: int = 100) -> None:
        self._items: collections.deque[TelemetryBatch] = collections.deque(maxlen=maxsize)
        self._ready = threading.Condition()
        self.dropped = 0

    def __call__(self, batch: TelemetryBatch) -> None:
        """Accept a batch (called from the telemetry thread)."""
        with self._ready:
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(batch)
            self._ready.notify()

    def get(self, timeout: float | None = None) -> TelemetryBatch | None:
        """The oldest kept batch, waiting up to ``timeout`` s; None if none came."""
        with self._ready:
            if not self._items:
                self._ready.wait(timeout)
            return self._items.popleft() if self._items else None


@dataclass
class RunOutcome:
    """How a live run went."""

    status: str
    result: SimResult
    timing: dict[str, Any]
    events: list[dict[str, Any]]
    commands: list[dict[str, Any]]
    fault: dict[str, Any] | None = None
    rig_status: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run completed its duration."""
        return self.status == "ok"


def share_priority(priority: int) -> None:
    """Give a helper thread of the loop ``SCHED_FIFO`` just below the loop's ``priority``.

    A helper thread that holds the GIL must not be preempted by other processes while the loop
    waits for it (priority inversion), so it runs real-time too, one level lower.
    """
    import os

    if priority > 0 and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(max(1, priority - 1)))
        except OSError:
            pass


PR_SET_TIMERSLACK = 29
PR_GET_TIMERSLACK = 30


def tune_thread(settings: RunnerSettings) -> dict[str, Any]:
    """Best-effort OS tuning of the calling thread; returns what was applied and an undo."""
    import os

    applied: dict[str, Any] = {"timer_slack_s": None, "realtime_priority": 0}
    undo: list[Callable[[], None]] = []
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            old = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
            ns = max(1, int(settings.timer_slack * 1e9))
            if old >= 0 and libc.prctl(PR_SET_TIMERSLACK, ns, 0, 0, 0) == 0:
                applied["timer_slack_s"] = ns * 1e-9
                undo.append(lambda: libc.prctl(PR_SET_TIMERSLACK, old, 0, 0, 0))
        except (OSError, AttributeError):
            pass
        if settings.realtime_priority > 0:
            try:
                old_policy = os.sched_getscheduler(0)
                old_param = os.sched_getparam(0)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(settings.realtime_priority))
                applied["realtime_priority"] = settings.realtime_priority
                undo.append(lambda: os.sched_setscheduler(0, old_policy, old_param))
            except (OSError, AttributeError) as exc:
                applied["realtime_priority_refused"] = str(exc)

    def restore() -> None:
        for fn in reversed(undo):
            try:
                fn()
            except OSError:
                pass

    return {"applied": applied, "restore": restore}


def timing_statistics(
    lateness: np.ndarray, exec_time: np.ndarray, dt: float, settings: RunnerSettings
) -> dict[str, Any]:
    """Lateness percentiles, the histogram and the execution time of a run [s]."""
    lat = lateness[np.isfinite(lateness)]
    ex = exec_time[np.isfinite(exec_time)]
    edges = np.array(LATENESS_BINS_US) * 1e-6
    counts, _ = np.histogram(lat, bins=edges) if lat.size else (np.zeros(edges.size - 1), None)
    below = int(np.count_nonzero(lat < 0))

    def pct(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q)) if a.size else math.nan

    return {
        "period_s": dt,
        "samples": int(lat.size),
        "lateness_p50_s": pct(lat, 50),
        "lateness_p90_s": pct(lat, 90),
        "lateness_p99_s": pct(lat, 99),
        "lateness_p999_s": pct(lat, 99.9),
        "lateness_max_s": float(lat.max()) if lat.size else math.nan,
        "lateness_mean_s": float(lat.mean()) if lat.size else math.nan,
        "late_periods": int(np.count_nonzero(lat > settings.late_fraction * dt)),
        "late_threshold_s": settings.late_fraction * dt,
        "exec_p50_s": pct(ex, 50),
        "exec_p99_s": pct(ex, 99),
        "exec_max_s": float(ex.max()) if ex.size else math.nan,
        "histogram_us": {
            "edges": [e if math.isfinite(e) else "inf" for e in LATENESS_BINS_US],
            "counts": [int(c) for c in counts],
            "below_zero": below,
        },
    }


def check_estimator(name: str) -> None:
    """Reject an unknown estimator name early."""
    if name not in estimator_names():
        raise ParameterError(f"estimator: got {name!r}, expected one of {estimator_names()}")
