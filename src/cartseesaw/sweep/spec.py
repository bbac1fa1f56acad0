"""Parsing and validating what a Monte-Carlo run varies and what a sweep grids over.

``--vary NAME=SPREAD``: ``10%`` (uniform ±10 % of the nominal value), ``uniform:10%`` (the same),
``normal:5%`` (Gaussian, σ = 5 % of nominal). ``--grid NAME=LO:HI:log:N``, ``LO:HI:lin:N`` or
``V1,V2,...``; NAME is a rig parameter or a setting of the controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError, field_error
from ..params import RigParams, with_overrides
from ..variation import DISTRIBUTIONS as DISTRIBUTIONS
from ..variation import Variation as Variation
from ..variation import draw_values as draw_values
from ..variation import numeric_parameters
from ..variation import parse_variation as parse_variation


@dataclass(frozen=True)
class GridAxis:
    """One grid axis: a rig parameter or a controller setting, and its values."""

    name: str
    values: tuple[float, ...]
    kind: str
    """``param`` (rig parameter) or ``setting`` (controller setting)."""
    scale: str = "list"
    """``log``, ``lin`` or ``list``: how a random search draws along this axis."""

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` random values: log-uniform or uniform over [LO, HI], or picks from the list."""
        lo, hi = min(self.values), max(self.values)
        if self.scale == "log":
            return np.exp(rng.uniform(np.log(lo), np.log(hi), n))
        if self.scale == "lin":
            return rng.uniform(lo, hi, n)
        return rng.choice(np.array(self.values), n)


def parse_grid(text: str, rig: RigParams, settings: dict[str, Any]) -> GridAxis:
    """Parse ``NAME=LO:HI:log:N``, ``NAME=LO:HI:lin:N`` or ``NAME=V1,V2,...``."""
    if "=" not in text:
        raise field_error("--grid", text, "NAME=LO:HI:log:N, NAME=LO:HI:lin:N or NAME=V1,V2,...")
    name, spec = (s.strip() for s in text.split("=", 1))
    numeric = numeric_parameters(rig)
    if name in numeric:
        kind = "param"
    elif name in settings and _is_number(settings[name]) or _indexed(name, settings):
        kind = "setting"
    else:
        valid = sorted(set(numeric) | set(grid_settings(settings)))
        raise field_error(
            "--grid", name, f"a rig parameter or controller setting; valid: {', '.join(valid)}"
        )
    parts = spec.split(":")
    expected = "LO:HI:log:N, LO:HI:lin:N or V1,V2,... (numbers)"
    if len(parts) == 4:
        try:
            lo, hi, scale, count = float(parts[0]), float(parts[1]), parts[2], int(parts[3])
        except ValueError:
            raise field_error(f"--grid {name}", spec, expected) from None
        if scale not in ("log", "lin"):
            raise field_error(f"--grid {name}", scale, "log or lin")
        if count < 1:
            raise field_error(f"--grid {name}", spec, "a grid with at least one point (N >= 1)")
        if scale == "log":
            if lo <= 0 or hi <= 0:
                raise field_error(f"--grid {name}", spec, "LO and HI > 0 for a log grid")
            values = np.geomspace(lo, hi, count)
        else:
            values = np.linspace(lo, hi, count)
    elif len(parts) == 1:
        try:
            values = np.array([float(v) for v in spec.split(",") if v.strip()])
        except ValueError:
            raise field_error(f"--grid {name}", spec, expected) from None
    else:
        raise field_error(f"--grid {name}", spec, expected)
    if values.size == 0:
        raise field_error(f"--grid {name}", spec, "a grid with at least one point")
    if not np.all(np.isfinite(values)):
        raise field_error(f"--grid {name}", spec, "finite values")
    return GridAxis(
        name, tuple(float(v) for v in values), kind, scale if len(parts) == 4 else "list"
    )


STATE_SUFFIXES = ("r", "r_dot", "theta", "theta_dot")
"""A 4-list setting ``q`` is gridded entry by entry as ``q_r``, ``q_r_dot``, ``q_theta``, ..."""


def _indexed(name: str, settings: dict[str, Any]) -> tuple[str, int] | None:
    for i, suffix in sorted(enumerate(STATE_SUFFIXES), key=lambda p: -len(p[1])):
        base = name[: -len(suffix) - 1]
        if name.endswith("_" + suffix) and base in settings:
            value = settings[base]
            if isinstance(value, (list, tuple)) and len(value) == 4:
                if all(_is_number(v) for v in value):
                    return base, i
    return None


def grid_settings(settings: dict[str, Any]) -> list[str]:
    """Controller settings a grid axis may name: numbers, and entries of 4-lists."""
    names = [k for k, v in settings.items() if _is_number(v)]
    for k, v in settings.items():
        if isinstance(v, (list, tuple)) and len(v) == 4 and all(_is_number(x) for x in v):
            names += [f"{k}_{s}" for s in STATE_SUFFIXES]
    return names


def apply_setting(settings: dict[str, Any], name: str, value: float) -> dict[str, Any]:
    """``settings`` with ``name`` set to ``value`` (``q_theta`` sets entry 2 of ``q``)."""
    out = dict(settings)
    if name in out:
        out[name] = value
        return out
    found = _indexed(name, out)
    if found is None:
        raise field_error("--grid", name, f"a controller setting; valid: {grid_settings(out)}")
    base, i = found
    entries = [float(v) for v in out[base]]
    entries[i] = value
    out[base] = entries
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_axes(axes: tuple[GridAxis, ...], scenario: Any) -> None:
    """Build the rig and the controller at each axis' extremes, so bad values fail up front."""
    from ..controllers.registry import make_controller

    rig = scenario.rig()
    for axis in axes:
        for value in (min(axis.values), max(axis.values)):
            try:
                if axis.kind == "param":
                    point_rig = with_overrides(rig, {axis.name: value})
                    make_controller(scenario.controller, point_rig, scenario.controller_settings)
                else:
                    settings = apply_setting(_full_settings(scenario), axis.name, value)
                    make_controller(scenario.controller, rig, settings)
            except ParameterError as exc:
                raise ParameterError(f"--grid {axis.name}={value:g}: {exc}") from None


def _full_settings(scenario: Any) -> dict[str, Any]:
    from ..controllers.registry import controller_spec

    return {**controller_spec(scenario.controller).settings, **scenario.controller_settings}
