"""Plain Python data from values that hold numpy arrays and scalars: for JSON, TOML and the web.

The one converter of the package (layer 1: it imports only numpy). Results, metrics, settings
and telemetry all pass through :func:`plain` before they are written or sent.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def plain(value: Any, *, finite_only: bool = True) -> Any:
    """``value`` with arrays as lists, numpy scalars as Python numbers, tuples as lists.

    Parameters
    ----------
    value : Any
        Nested dicts, lists and tuples of numbers, strings, arrays, ...; never modified.
    finite_only : bool
        Replace infinite and NaN floats by None, as JSON has neither (the default). TOML has
        both, so a scenario keeps them with ``finite_only=False``.

    Examples
    --------
    >>> plain({"k": np.array([1.0, np.inf]), "n": np.int64(3), "t": (0.5, float("nan"))})
    {'k': [1.0, None], 'n': 3, 't': [0.5, None]}
    >>> plain([np.inf], finite_only=False)
    [inf]
    """
    if isinstance(value, np.ndarray):
        return [plain(v, finite_only=finite_only) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) or not finite_only else None
    if isinstance(value, dict):
        return {k: plain(v, finite_only=finite_only) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, finite_only=finite_only) for v in value]
    return value
