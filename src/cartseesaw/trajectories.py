"""References: set points and set-point sequences.

A reference is evaluated on the sample grid into rows ``[r*, ṙ*, θ*, θ̇*, τ*]``: the nominal
state of Eq. (6) and the force that holds it. Controllers choose whether to feed τ* forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import field_error
from .plant import CartSeesawPlant

N_REF = 5
"""Columns of an evaluated reference: r*, r_dot*, theta*, theta_dot*, tau*."""


def _check_position(name: str, r: float, half_stroke: float) -> float:
    if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r):
        raise field_error(name, r, "a finite cart position [m]")
    if abs(r) >= half_stroke:
        raise field_error(
            name,
            r,
            f"a position inside the stroke, |r| < {half_stroke:g} m",
            hint="values in mm go in keys ending _mm",
        )
    return float(r)


@dataclass(frozen=True, slots=True)
class SetPoint:
    """Hold the cart at ``r`` [m]."""

    r: float = 0.0

    def evaluate(self, time: np.ndarray, plant: CartSeesawPlant) -> np.ndarray:
        """Reference rows (n, 5) on ``time``."""
        r = _check_position("setpoint", self.r, plant.params.half_stroke)
        eq = plant.equilibrium(r)
        out = np.zeros((np.size(time), N_REF))
        out[:, 0], out[:, 2], out[:, 4] = eq.r, eq.theta, eq.tau
        return out

    def describe(self) -> dict[str, object]:
        """The reference as scenario data."""
        return {"setpoint": self.r}


@dataclass(frozen=True, slots=True)
class SetPointSequence:
    """Step through set points: ``points[i] = (t_i, r_i)``, r_i held from t_i (t_0 = 0)."""

    points: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if not self.points:
            raise field_error("reference.sequence", [], "at least one [t, r] pair")
        last = -math.inf
        for i, pt in enumerate(self.points):
            if len(pt) != 2:
                raise field_error(f"reference.sequence[{i}]", pt, "a pair [t, r]")
            t, _ = pt
            if not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0 or t <= last:
                raise field_error(f"reference.sequence[{i}].t", t, "increasing times >= 0 [s]")
            last = t

    def evaluate(self, time: np.ndarray, plant: CartSeesawPlant) -> np.ndarray:
        """Reference rows (n, 5) on ``time``."""
        times = np.array([p[0] for p in self.points])
        half = plant.params.half_stroke
        rows = np.zeros((len(self.points), N_REF))
        for i, (_, r) in enumerate(self.points):
            eq = plant.equilibrium(_check_position(f"reference.sequence[{i}].r", r, half))
            rows[i, [0, 2, 4]] = eq.r, eq.theta, eq.tau
        idx = np.clip(np.searchsorted(times, np.asarray(time), side="right") - 1, 0, None)
        return rows[idx]

    def describe(self) -> dict[str, object]:
        """The reference as scenario data."""
        return {"sequence": [list(p) for p in self.points]}
