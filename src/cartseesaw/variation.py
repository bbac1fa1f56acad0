"""What a Monte-Carlo run or a randomised environment varies: ``NAME=[DIST:]P%``, and the draws.

``--vary NAME=SPREAD``: ``10%`` (uniform ±10 % of the nominal value), ``uniform:10%`` (the same),
``normal:5%`` (Gaussian, σ = 5 % of nominal). NAME is a numeric rig parameter. The one parser of
this syntax: ``cartseesaw montecarlo --vary`` (:mod:`cartseesaw.sweep`) and the Gymnasium
environments' domain randomisation (:mod:`cartseesaw.envs`) both call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError, field_error
from .params import RigParams, parameter_names, parameter_table, with_overrides

DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class Variation:
    """One varied rig parameter: ``name``, its ``distribution`` and ``spread`` (fraction)."""

    name: str
    distribution: str
    spread: float

    def text(self) -> str:
        """The flag value that gives this variation."""
        return f"{self.name}={self.distribution}:{self.spread * 100:g}%"


def numeric_parameters(rig: RigParams) -> dict[str, float]:
    """The rig's float parameters by flat name (SI), the ones a variation may name."""
    return {
        row["name"]: row["value"]
        for row in parameter_table(rig)
        if isinstance(row["value"], float) and not isinstance(row["value"], bool)
    }


def parse_variation(text: str, rig: RigParams) -> Variation:
    """Parse ``NAME=[DIST:]P%`` and check NAME is a numeric rig parameter."""
    if "=" not in text:
        raise field_error("--vary", text, "NAME=SPREAD, e.g. cart_mass=10% or cart_mass=normal:5%")
    name, spec = (s.strip() for s in text.split("=", 1))
    numeric = numeric_parameters(rig)
    if name not in numeric:
        valid = ", ".join(n for n in parameter_names(rig) if n in numeric)
        raise field_error("--vary", name, f"a rig parameter; valid names: {valid}")
    dist = "uniform"
    if ":" in spec:
        dist, spec = (s.strip() for s in spec.split(":", 1))
        if dist not in DISTRIBUTIONS:
            raise field_error(f"--vary {name}", dist, f"a distribution: {', '.join(DISTRIBUTIONS)}")
    if not spec.endswith("%"):
        raise field_error(f"--vary {name}", spec, "a percentage such as 10%")
    try:
        pct = float(spec[:-1])
    except ValueError:
        raise field_error(f"--vary {name}", spec, "a percentage such as 10%") from None
    if not math.isfinite(pct) or pct < 0:
        raise field_error(f"--vary {name}", spec, "a finite percentage >= 0")
    if numeric[name] == 0.0:
        raise field_error(
            f"--vary {name}", spec, "a parameter whose nominal value is not 0 (a % of 0 is 0)"
        )
    return Variation(name, dist, pct / 100.0)


def draw_values(
    variations: list[Variation], rig: RigParams, n: int, seed: int
) -> dict[str, np.ndarray]:
    """Draw ``n`` values of each varied parameter (SI), reproducibly from ``seed``.

    Raises
    ------
    ParameterError
        If a drawn value is not physical (for example a negative mass), naming the parameter,
        the value and the accepted range.
    """
    nominal = numeric_parameters(rig)
    rng = np.random.default_rng([seed, 0x5EE5A])
    out: dict[str, np.ndarray] = {}
    for v in variations:
        base = nominal[v.name]
        if v.distribution == "uniform":
            z = rng.uniform(-1.0, 1.0, n)
        else:
            z = rng.standard_normal(n)
        values = base * (1.0 + v.spread * z)
        for extreme in (values.min(), values.max()):
            try:
                with_overrides(rig, {v.name: float(extreme)})
            except ParameterError as exc:
                raise ParameterError(
                    f"--vary {v.text()}: a drawn value makes the rig non-physical: {exc}"
                ) from None
        out[v.name] = values
    return out
