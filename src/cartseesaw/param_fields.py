"""Parameter fields with their unit, limits and source, and their validation.

:func:`declare_param` declares a float field of a frozen parameter dataclass
(:mod:`cartseesaw.params`); :func:`validate_fields` checks every such field against its metadata.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import field
from typing import Any

from .errors import field_error


def declare_param(
    default: float,
    unit: str,
    source: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
    assumed: bool = False,
) -> Any:
    """Declare a float parameter with its unit, limits and source."""
    return field(
        default=default,
        metadata={
            "unit": unit,
            "source": source,
            "min": lo,
            "max": hi,
            "min_exclusive": lo_open,
            "allow_inf": allow_inf,
            "assumed": assumed,
        },
    )


def _describe_range(meta: Mapping[str, Any]) -> str:
    lo, hi = meta.get("min"), meta.get("max")
    parts = []
    if lo is not None:
        parts.append(f"{'>' if meta.get('min_exclusive') else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"<= {hi:g}")
    text = "a finite number" if not meta.get("allow_inf") else "a number"
    if parts:
        text += " " + " and ".join(parts)
    return f"{text} [{meta['unit']}]"


def validate_fields(obj: Any) -> None:
    """Check every float field of a parameter dataclass against its metadata.

    Raises
    ------
    ParameterError
        Naming the field, the value received and the accepted range.
    """
    for f in dataclasses.fields(obj):
        meta = f.metadata
        value = getattr(obj, f.name)
        if "unit" not in meta:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise field_error(f.name, value, _describe_range(meta))
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not meta.get("allow_inf")):
            raise field_error(f.name, value, _describe_range(meta))
        lo, hi = meta.get("min"), meta.get("max")
        if lo is not None and (v < lo or (meta.get("min_exclusive") and v <= lo)):
            raise field_error(f.name, value, _describe_range(meta))
        if hi is not None and v > hi:
            raise field_error(f.name, value, _describe_range(meta))
        object.__setattr__(obj, f.name, v)
