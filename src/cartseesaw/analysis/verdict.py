"""The honest status of a run: whether it ended where a controller should leave it.

``SimResult.status`` only says whether the simulation completed. A completed run can still end
pinned on an end stop, with the force at its limit, still ringing or still drifting; its
overshoot and steady-state error are then not the numbers of a settled step. :func:`judge`
names each such condition, over the steady window of :mod:`cartseesaw.analysis.metrics` (whole
seesaw periods within the last 2 s after the reference's last change):

- ``end stop``: the cart touches an end stop (|r| within :data:`END_STOP_MARGIN` of the
  half-stroke) in the steady window;
- ``saturated``: the force sits at the actuator's limit for more than
  :data:`SATURATED_FRACTION` of the steady window;
- ``oscillating``: r or θ still swings by more than its settling band (half the peak-to-peak
  variation), crossing its mean at least :data:`MIN_CROSSINGS` times;
- ``not settled``: r or θ still varies by more than its settling band, without ringing
  (a drift, a slow convergence);
- the simulation's own stop (``diverged``, ``seesaw fell over ...``) when it did not complete.

A constant offset is *settled*: it is a steady-state error, reported as such. The batch engine
streams only summary metrics, so :func:`judge_metrics` makes the coarser call from those
(see its docstring). ``docs/experiments.md`` describes the rule for users.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..metric_rules import MIN_BAND, SETTLING_BAND
from .windows import last_change, seesaw_period, steady_mask

OK = "ok"
END_STOP = "end stop"
SATURATED = "saturated"
OSCILLATING = "oscillating"
NOT_SETTLED = "not settled"
CONDITIONS = (END_STOP, SATURATED, OSCILLATING, NOT_SETTLED)
"""Every condition :func:`judge` can name, most severe first."""

END_STOP_MARGIN = 0.5e-3
"""[m] The cart is on a stop when |r| >= half_stroke - this (the penalty stop yields ~mm)."""
SATURATED_FRACTION = 0.5
"""The force is saturated when at its limit over more than this fraction of the steady window."""
SATURATION_TOLERANCE = 1e-6
"""Relative: |force| >= (1 - this) * force_limit counts as at the limit."""
MIN_CROSSINGS = 3
"""Mean crossings in the steady window that make a variation a ringing, not a drift."""

SETTLED_COLUMN = "settled"
"""Name of the batch engine's "settled within the steady window" metric column (0/1).

The batch engine's column is being renamed ``settled``; this constant is the one place that
reads it, so the rename is a one-line change here. Users only ever see the word "settled"."""

STEP_METRICS = ("overshoot", "settling_time", "steady_state_error")
"""Metrics that describe a settled step; :meth:`Verdict.blocks` withholds them otherwise."""


@dataclass(frozen=True)
class Verdict:
    """What :func:`judge` found: the conditions and, for each, one line of evidence."""

    conditions: tuple[str, ...] = ()
    details: tuple[str, ...] = ()
    unsettled: tuple[str, ...] = ()
    """The signals (``r``, ``theta``) found oscillating or not settled."""

    @property
    def ok(self) -> bool:
        """Whether the run ended settled, off the stops and unsaturated."""
        return not self.conditions

    @property
    def text(self) -> str:
        """``ok``, or the conditions joined by ``; ``, e.g. ``end stop; saturated``."""
        return "; ".join(self.conditions) if self.conditions else OK

    @property
    def explanation(self) -> str:
        """``ok``, or each condition with its evidence."""
        return "; ".join(self.details) if self.details else OK

    def blocks(self, metric: str) -> str | None:
        """Why ``metric`` (e.g. ``steady_state_error_theta``) is not meaningful, or None."""
        return withheld({"verdict": self.text, "unsettled": list(self.unsettled)}, metric)


def withheld(metrics: dict[str, Any], metric: str) -> str | None:
    """Why ``metric`` of a run's ``metrics`` (from ``compute_metrics``) is withheld, or None.

    Overshoot, settling time and steady-state error describe a settled step. For a run that ends
    on a stop, saturated or stopped, every one is withheld; for a run where r or θ still rings or
    drifts, those of that signal are: they would be averages over motion (the paper gains' θ
    rings with ζ ≈ 0.003). Reports show the condition instead of the number.
    """
    verdict = metrics.get("verdict", OK)
    if verdict == OK or not any(metric.startswith(m) for m in STEP_METRICS):
        return None
    unsettled = metrics.get("unsettled") or []
    if any(c in verdict for c in (OSCILLATING, NOT_SETTLED)) and not (
        END_STOP in verdict or SATURATED in verdict
    ):
        kind = metric.removesuffix("_worst").rsplit("_", 1)[-1]
        if kind not in unsettled:
            return None
        return OSCILLATING if OSCILLATING in verdict else NOT_SETTLED
    return verdict


def settled_flags(metrics: dict[str, Any]) -> Any:
    """The batch engine's settled (1) / not settled (0) column of a metrics table."""
    return metrics[SETTLED_COLUMN]


def _signal_condition(
    t: np.ndarray, y: np.ndarray, band: float, name: str, unit: tuple[str, float]
) -> tuple[str, str] | None:
    """(condition, evidence) if ``y`` still varies over the window by more than ``band``."""
    if y.size < 2:
        return None
    swing = 0.5 * float(np.max(y) - np.min(y))
    if swing <= band:
        return None
    centred = y - np.mean(y)
    crossings = int(np.count_nonzero(np.diff(np.signbit(centred))))
    label, factor = unit
    if crossings >= MIN_CROSSINGS:
        span = float(t[-1] - t[0])
        freq = 0.5 * crossings / span if span > 0 else math.nan
        return OSCILLATING, (
            f"{name} oscillating ±{swing * factor:.3g} {label} at {freq:.2g} Hz "
            f"(band ±{band * factor:.2g} {label})"
        )
    return NOT_SETTLED, (
        f"{name} not settled: still moving {2 * swing * factor:.3g} {label} over the last "
        f"{t[-1] - t[0]:.2g} s (band ±{band * factor:.2g} {label})"
    )


def judge(result: Any) -> Verdict:
    """The conditions a :class:`~cartseesaw.sim.SimResult` ends in (see the module docstring)."""
    if result.status != OK:
        return Verdict((str(result.status),), (f"stopped: {result.status}",))
    conditions: list[str] = []
    details: list[str] = []
    time = result.time
    period = seesaw_period(result)
    tail = steady_mask(time, result.reference[:, 0], period) & steady_mask(
        time, result.reference[:, 2], period
    )
    seesaw = result.params.seesaw
    r_tail = result.states[tail, 0]
    if seesaw.end_stops and r_tail.size:
        on_stop = np.abs(r_tail) >= seesaw.half_stroke - END_STOP_MARGIN
        if on_stop.any():
            conditions.append(END_STOP)
            side = "+" if r_tail[on_stop][-1] > 0 else "-"
            details.append(
                f"end stop: cart at {side}{seesaw.half_stroke * 1e3:.0f} mm in "
                f"{np.mean(on_stop) * 100:.0f} % of the last {time[tail][-1] - time[tail][0]:.2g} s"
            )
    limit = result.params.actuator.force_limit
    f_tail = result.force[tail]
    if math.isfinite(limit) and f_tail.size:
        at_limit = np.abs(f_tail) >= (1 - SATURATION_TOLERANCE) * limit
        if np.mean(at_limit) > SATURATED_FRACTION:
            conditions.append(SATURATED)
            details.append(
                f"saturated: force at its ±{limit:g} N limit in {np.mean(at_limit) * 100:.0f} % "
                "of the steady window"
            )
    if END_STOP not in conditions:
        found: dict[str, list[str]] = {}
        unsettled = []
        for kind, col, unit in (("r", 0, ("mm", 1e3)), ("theta", 2, ("deg", 180 / math.pi))):
            ref = result.reference[:, col]
            y = result.states[:, col]
            i0 = last_change(ref)
            band = max(SETTLING_BAND * abs(ref[-1] - y[i0]), MIN_BAND[kind])
            name = "θ" if kind == "theta" else kind
            got = _signal_condition(time[tail], y[tail], band, name, unit)
            if got:
                found.setdefault(got[0], []).append(got[1])
                unsettled.append(kind)
        for cond in (OSCILLATING, NOT_SETTLED):
            if cond in found:
                conditions.append(cond)
                details.extend(found[cond])
        return Verdict(tuple(conditions), tuple(details), tuple(unsettled))
    return Verdict(tuple(conditions), tuple(details))


def judge_metrics(metrics: dict[str, Any], i: int | None = None) -> Verdict:
    """The coarser verdict of one batch rollout (row ``i`` of a metrics table, or a scalar row).

    The batch engine streams summary metrics only, so this names: the simulation's stop; ``end
    stop`` when the cart went past the stroke at any time (``within_stroke`` = 0); ``not
    settled`` when r varied over the steady window by more than its settling band or a tenth of
    its step (the engine's settled column = 0). Ringing and drift are both "not settled" here.
    """
    from ..sim.compiled import STATUS_OK, STATUS_TEXT

    def get(name: str) -> float:
        v = metrics[name]
        return float(v if i is None else v[i])

    status = int(get("status"))
    if status != STATUS_OK:
        text = STATUS_TEXT[status]
        return Verdict((text,), (f"stopped: {text} at t = {get('t_stop'):.6g} s",))
    conditions, details = [], []
    if get("within_stroke") == 0:
        conditions.append(END_STOP)
        details.append(f"end stop: |r| reached {get('max_abs_r') * 1e3:.1f} mm")
    if get(SETTLED_COLUMN) == 0:
        conditions.append(NOT_SETTLED)
        details.append("not settled: r still varies over the steady window")
    return Verdict(tuple(conditions), tuple(details))
