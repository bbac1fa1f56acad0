"""Unit conversions for the edges.

Inside the package every quantity is SI. Degrees, millimetres, bar and milliseconds appear only at
the edges (CLI flags, config keys, plots, UI), always with a suffix that says so. This module is the
one table of those suffixes.
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0
"""One degree in radians."""
MM = 1e-3
"""One millimetre in metres."""
BAR = 1e5
"""One bar in pascals."""
MS = 1e-3
"""One millisecond in seconds."""
ATMOSPHERE = 101_325.0
"""Standard atmospheric pressure [Pa]."""

# Suffix -> factor that turns the suffixed value into SI. Longest suffixes are matched first.
SUFFIX_TO_SI: dict[str, float] = {
    "_per_deg": 1.0 / DEG,
    "_deg": DEG,
    "_mm": MM,
    "_bar": BAR,
    "_kpa": 1e3,
    "_ms": MS,
}


def split_suffix(key: str) -> tuple[str, float]:
    """Split a config key into its SI name and the factor to SI.

    Examples
    --------
    >>> split_suffix("theta_deg")[0]
    'theta'
    >>> split_suffix("r_mm")
    ('r', 0.001)
    >>> split_suffix("cart_mass")
    ('cart_mass', 1.0)
    """
    for suffix in sorted(SUFFIX_TO_SI, key=len, reverse=True):
        if key.endswith(suffix) and len(key) > len(suffix):
            return key[: -len(suffix)], SUFFIX_TO_SI[suffix]
    return key, 1.0


def rad2deg(value: float) -> float:
    """Radians to degrees."""
    return value / DEG


def deg2rad(value: float) -> float:
    """Degrees to radians."""
    return value * DEG


def misplaced_unit(key: str, name: str, value: object) -> str:
    """A hint when ``value`` carries its unit in the wrong place (``"120mm"``), else ``""``.

    Examples
    --------
    >>> misplaced_unit("half_stroke", "half_stroke", "120mm")
    'the unit goes in the name: half_stroke_mm=120'
    >>> misplaced_unit("cart_mass", "cart_mass", "0.5 kg")
    'values are SI numbers without a unit, e.g. cart_mass=0.5, or use a name suffix'
    >>> misplaced_unit("cart_mass", "cart_mass", 0.5)
    ''
    """
    import re

    if not isinstance(value, str):
        return ""
    found = re.fullmatch(r"\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*([A-Za-z_/]+)\s*", value)
    if found is None:
        return ""
    number, unit = found.groups()
    if f"_{unit}" in SUFFIX_TO_SI:
        return f"the unit goes in the name: {name}_{unit}={number}"
    return f"values are SI numbers without a unit, e.g. {key}={number}, or use a name suffix"
