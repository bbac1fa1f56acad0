r"""Sensor offsets from a homing run, in closed form (docs/identification.md, "Homing").

In each read window of the plan (:class:`~cartseesaw.controllers.excitation.HomingPlan`) the
cart is pressed against an end stop and everything is at rest. There

- the cart's true position is ±half_stroke, plus the stop's deflection d under the press
  force; the two presses are mirror images, so d cancels in the mean of the two stops;
- the seesaw's equilibrium angle solves k θ + M g r cos θ = 0, so the two stops' equilibria
  are symmetric about the true zero.

Hence, with ȳ₊ and ȳ₋ the readings at the two stops and z the zero correction the run was
recorded with (its ``position_zero``, ``angle_zero``),

    offset = (ȳ₊ + ȳ₋) / 2 + z,

and the stops' half distance (ȳ₊ − ȳ₋) / 2 − half_stroke is the deflection, a check on the
sensor gain.

**Position:** ȳ is the mean reading while the cart rests against the stop. Its standard error
combines the scatter, σ̂ / √n, with what averaging cannot remove: an ADC of step q read through
Gaussian noise σ has a mean error of up to (q/π)·exp(−2π²σ²/q²) (the first harmonic of the
rounding error), taken as the amplitude of a random phase at each stop.

**Angle:** the seesaw does not come to rest at its equilibrium. The pivot's stiction holds it
anywhere within ±τ_s/k of it (±4 ADC counts on the ``pneumatic`` preset), wherever its swing
dies, so the resting angle is not used. The cart's arrival at the stop sets the seesaw
swinging, and while it slides, Coulomb friction shifts each half swing's centre by ±τ_c/k in
turn. Three successive turning points a₀, a₁, a₂ then give the equilibrium exactly:
(a₀ + 2a₁ + a₂)/4. ȳ is the mean over every such triple of the swing (half swings above
:data:`SWING_COUNTS`), from turning points of the reading smoothed over :data:`SMOOTH_PERIODS`
of the seesaw period. Its standard error counts the noise (averaged by the smoothing) and, in
full, each turning point's rounding: the reading dwells within about a count around a turning
point, so the ADC's rounding does not average out there. Without a swing (a rig without pivot
friction settles at its equilibrium), the resting mean is used, as for the position.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.excitation import HomingController, homing_plan
from ..errors import field_error
from ..params import OFFSET_BOUND_POSITION

AT_STOP_FRACTION = 0.5
"""A read window counts as at the stop when its mean reading lies beyond half_stroke − this
fraction of the plan's margin, less the largest sensor offset. This only catches a gross
failure; the proof of the stop is that the cart rests while an open-loop force presses it
(:data:`STILL_COUNTS`): a free cart on this unstable rig would run away."""
STILL_COUNTS = 8.0
"""Largest peak-to-peak of the position reading over a read window [ADC counts, plus 8 σ of
noise]: more means the cart was not at rest against the stop."""
STILL_IDEAL = 1e-4
"""The same for an ideal sensor (no noise, no ADC) [m]."""
SWING_COUNTS = 8.0
"""Smallest half swing [ADC counts of the angle] of a turning-point triple: below it the seesaw
sticks at the turning points and the Coulomb centre rule no longer holds."""
SMOOTH_PERIODS = 1.0 / 30.0
"""Moving average of the angle reading before the turning points are found [seesaw periods]."""
GAP_PERIODS = 0.1
"""A turning point is the extremum of the smoothed reading over ± this [seesaw periods]."""
CONTACT_TOLERANCE = 0.5e-3
"""The cart is at the stop once its reading is within this of the resting reading [m]."""
CHANNELS = (
    ("position", 0, "position_zero", "position_quantum", "position_noise_std"),
    ("angle", 1, "angle_zero", "angle_quantum", "angle_noise_std"),
)


@dataclass(frozen=True)
class HomingEstimate:
    """What one homing run (or several, combined) measured."""

    position_offset: float
    """Position-sensor offset [m]: the zero correction to use."""
    position_se: float
    angle_offset: float
    """Angle-sensor offset [rad]."""
    angle_se: float
    deflection: float
    """Mean stop deflection [m], (ȳ₊ − ȳ₋)/2 − half_stroke (module docstring)."""
    stops: tuple[dict[str, float], ...]
    """Per stop: ``side``, mean ``r`` and ``theta`` readings, their ``std`` and sample count."""
    runs: tuple[str, ...]

    def zeros(self) -> dict[str, float]:
        """The calibration fields of :class:`~cartseesaw.params.SensorParams` [m, rad]."""
        return {"position_zero": self.position_offset, "angle_zero": self.angle_offset}

    def counts(self, sensors: Any) -> tuple[float, float]:
        """The offsets in ADC counts of ``sensors`` (nan without quantisation)."""
        qr, qa = sensors.position_quantum, sensors.angle_quantum
        return (
            self.position_offset / qr if qr else math.nan,
            self.angle_offset / qa if qa else math.nan,
        )

    def line(self) -> str:
        """One line with the measured zeros (what ``reproduce --rig pneumatic`` prints)."""
        return (
            f"position zero {self.position_offset * 1e3:+.4f} ± {self.position_se * 1e3:.4f} mm,"
            f" angle zero {math.degrees(self.angle_offset):+.5f} ±"
            f" {math.degrees(self.angle_se):.5f} deg"
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain data for ``homing.json`` and reports."""
        return {
            "position_zero": self.position_offset,
            "position_zero_se": self.position_se,
            "angle_zero": self.angle_offset,
            "angle_zero_se": self.angle_se,
            "deflection": self.deflection,
            "stops": [dict(s) for s in self.stops],
            "runs": list(self.runs),
        }


def is_homing(scenario: Any) -> bool:
    """Whether ``scenario`` is a homing run."""
    return scenario.controller == HomingController.name


def quantisation_bias(quantum: float, noise_std: float) -> float:
    """Largest mean error of a rounding ADC of step ``quantum`` read through Gaussian noise."""
    if quantum <= 0.0:
        return 0.0
    return quantum / math.pi * math.exp(-2.0 * math.pi**2 * (noise_std / quantum) ** 2)


def homing_estimate(
    time: np.ndarray, measurements: np.ndarray, scenario: Any, path: str = "run"
) -> HomingEstimate:
    """The sensor offsets of one homing run (module docstring).

    Raises
    ------
    ParameterError
        Not a homing run, a read window missing from the record, or a stop the cart did not
        reach or did not rest at.
    """
    if not is_homing(scenario):
        raise field_error(
            "RUN", path, f"a homing run (controller '{HomingController.name}'), not "
            f"'{scenario.controller}': record one with 'cartseesaw excite homing'"
        )  # fmt: skip
    rig = scenario.rig()
    s = rig.sensors
    plan = homing_plan(rig, dict(scenario.controller_settings))
    stops = []
    for side, t0, t1 in plan.read_windows():
        sel = (time >= t0) & (time < t1)
        if sel.sum() < 2:
            raise field_error(
                "RUN", path, f"a record through the read window {t0:g}..{t1:g} s of homing"
            )
        y = measurements[sel]
        stop = {"side": side, "n": int(sel.sum())}
        for name, j, _, _, _ in CHANNELS:
            stop[name] = float(np.mean(y[:, j]))
            stop[f"{name}_std"] = float(np.std(y[:, j], ddof=1))
        reach = plan.half_stroke - AT_STOP_FRACTION * plan.margin - OFFSET_BOUND_POSITION
        if side * stop["position"] < reach:
            raise field_error(
                f"{path}: homing",
                f"r {stop['position'] * 1e3:+.2f} mm at the {'+' if side > 0 else '-'} stop",
                f"the cart pressed against the stop, beyond {side * reach * 1e3:+.1f} mm "
                "(raise press_force or press)",
            )
        still = STILL_COUNTS * (s.position_quantum + s.position_noise_std) or STILL_IDEAL
        spread = float(np.ptp(y[:, 0]))
        if spread > still:
            raise field_error(
                f"{path}: homing",
                f"r moving by {spread * 1e3:.3f} mm at the {'+' if side > 0 else '-'} stop",
                f"the cart at rest while read (at most {still * 1e3:.3f} mm; lengthen press)",
            )
        bias = quantisation_bias(s.position_quantum, s.position_noise_std)
        stop["position_var"] = stop["position_std"] ** 2 / stop["n"] + bias**2 / 2.0
        press = next(w for w in plan.press_windows() if w[0] == side)
        stop |= swing_centre(time, measurements, press, stop["position"], rig)
        if not stop["swings"]:  # no swing: the resting mean, as for the position
            bias = quantisation_bias(s.angle_quantum, s.angle_noise_std)
            stop["angle_var"] = stop["angle_std"] ** 2 / stop["n"] + bias**2 / 2.0
        else:
            stop["angle_rest"], stop["angle"] = stop["angle"], stop["angle_swing"]
        stops.append(stop)
    out: dict[str, float] = {}
    for name, _, zero, _, _ in CHANNELS:
        out[name] = 0.5 * (stops[0][name] + stops[1][name]) + float(getattr(s, zero))
        out[f"{name}_se"] = 0.5 * math.sqrt(stops[0][f"{name}_var"] + stops[1][f"{name}_var"])
    deflection = 0.5 * (stops[0]["position"] - stops[1]["position"]) - plan.half_stroke
    return HomingEstimate(
        position_offset=out["position"],
        position_se=out["position_se"],
        angle_offset=out["angle"],
        angle_se=out["angle_se"],
        deflection=float(deflection),
        stops=tuple(stops),
        runs=(path,),
    )


def seesaw_period(rig: Any) -> float:
    """Period of the seesaw's swing with the cart at a stop [s] (spring and inertia)."""
    ss = rig.seesaw
    inertia = ss.seesaw_inertia + ss.cart_mass * ss.half_stroke**2
    return 2.0 * math.pi * math.sqrt(inertia / ss.spring_stiffness)


def swing_centre(
    time: np.ndarray,
    measurements: np.ndarray,
    press: tuple[float, float, float],
    rest: float,
    rig: Any,
) -> dict[str, float]:
    """The seesaw's equilibrium reading at one stop from its swing (module docstring).

    Returns ``angle_swing`` (the mean triple centre), ``angle_var`` (its variance), ``swings``
    (the number of triples; 0 when the seesaw did not swing, and then nothing else) and the
    turning points used, ``turning_t`` [s] and ``turning_angle`` [rad] (for the figure).
    """
    s = rig.sensors
    side, t0, t1 = press
    sel = (time >= t0) & (time < t1)
    r, th = measurements[sel, 0], measurements[sel, 1]
    touching = np.flatnonzero(side * (r - rest) > -CONTACT_TOLERANCE)
    if touching.size == 0:
        return {"swings": 0}
    th = th[touching[0] :]
    t_th = time[sel][touching[0] :]
    dt = float(time[1] - time[0])
    period = seesaw_period(rig)
    w = max(int(round(SMOOTH_PERIODS * period / dt)), 1)
    gap = max(int(round(GAP_PERIODS * period / dt)), 2)
    if th.size < w + 2 * gap + 1:
        return {"swings": 0}
    sm = np.convolve(th, np.ones(w) / w, mode="valid")
    from numpy.lib.stride_tricks import sliding_window_view

    windows = sliding_window_view(sm, 2 * gap + 1)
    mid = sm[gap:-gap]
    is_ext = (mid >= windows.max(axis=1)) | (mid <= windows.min(axis=1))
    idx: list[int] = []
    for i in np.flatnonzero(is_ext) + gap:
        if not idx or i - idx[-1] > 2 * gap:
            idx.append(int(i))
    a = sm[idx]
    swing = s.angle_quantum * SWING_COUNTS or 1e-6
    used = [
        i
        for i in range(len(a) - 2)
        if min(abs(a[i + 1] - a[i]), abs(a[i + 2] - a[i + 1])) > swing
        and np.sign(a[i + 1] - a[i]) != np.sign(a[i + 2] - a[i + 1])
    ]
    centres = [0.25 * (a[i] + 2.0 * a[i + 1] + a[i + 2]) for i in used]
    if not centres:
        return {"swings": 0}
    points = sorted({j for i in used for j in (i, i + 1, i + 2)})
    half_w = (w - 1) // 2  # the 'valid' average of w samples is centred on sample i + (w-1)/2
    c = np.array(centres)
    # A turning point's reading: the noise averages over the w samples, its rounding does not
    # (the reading dwells within about one count around a turning point, and noise of 0.12
    # counts does not dither it). A triple's weights (1, 2, 1)/4 give 6/16 of a point's variance.
    point_var = 0.375 * (s.angle_noise_std**2 / w + s.angle_quantum**2 / 12.0)
    spread = float(np.var(c, ddof=1)) if c.size > 1 else 0.0
    return {
        "swings": int(c.size),
        "angle_swing": float(c.mean()),
        "angle_var": (spread + point_var) / c.size,
        "turning_t": [float(t_th[idx[j] + half_w]) for j in points],
        "turning_angle": [float(a[j]) for j in points],
    }


def combine(estimates: Sequence[HomingEstimate]) -> HomingEstimate:
    """Several homing runs' estimates, weighted by their inverse variances."""
    if len(estimates) == 1:
        return estimates[0]
    out = {}
    for name in ("position", "angle"):
        w = np.array([1.0 / max(getattr(e, f"{name}_se"), 1e-30) ** 2 for e in estimates])
        v = np.array([getattr(e, f"{name}_offset") for e in estimates])
        out[name] = float(np.sum(w * v) / np.sum(w))
        out[f"{name}_se"] = float(1.0 / math.sqrt(np.sum(w)))
    return HomingEstimate(
        position_offset=out["position"],
        position_se=out["position_se"],
        angle_offset=out["angle"],
        angle_se=out["angle_se"],
        deflection=float(np.mean([e.deflection for e in estimates])),
        stops=tuple(st for e in estimates for st in e.stops),
        runs=tuple(r for e in estimates for r in e.runs),
    )


def homing_of_run(run: Any) -> HomingEstimate:
    """:func:`homing_estimate` of a recorded run (:class:`~.data.RunData`)."""
    return homing_estimate(run.time, run.measurements, run.scenario, run.path)
