"""Index layouts of the flat float64 vectors the compiled code reads, each declared once.

A layout names the slots of a vector in order; every index is derived from that declaration,
never typed by hand. :func:`declare` returns a frozen named tuple of ints, which numba reads as
compile-time constants, so ``p[P.cart_mass]`` in a jitted function costs what ``p[0]`` costs::

    >>> L = declare("Example", "a", ("block", 3), "b")
    >>> L.a, L.block, L.b, L.size
    (0, 1, 4, 5)
    >>> L.names
    ('a', 'block', 'b')

A field given as ``(name, n)`` reserves ``n`` slots starting at ``L.name``. ``L.size`` is the
length of the whole vector and ``L.names`` the field names in order.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any


def declare(kind: str, *fields: str | tuple[str, int]) -> Any:
    """The layout ``kind`` with ``fields`` in order (see the module docstring)."""
    names: list[str] = []
    widths: list[int] = []
    starts: list[int] = []
    offset = 0
    for item in fields:
        name, width = (item, 1) if isinstance(item, str) else item
        if name in ("size", "names") or name in names:
            raise ValueError(f"layout {kind}: field name {name!r} is reserved or repeated")
        if width < 0:
            raise ValueError(f"layout {kind}: field {name!r} has a negative width {width}")
        names.append(name)
        widths.append(width)
        starts.append(offset)
        offset += width
    make: Any = namedtuple  # the field names are data, so the class is built at run time
    cls: Any = make(kind, (*names, "size"))
    cls.names = tuple(names)
    cls.widths = tuple(widths)
    return cls(*starts, offset)


def pack(layout: Any, values: dict[str, Any]) -> Any:
    """The float64 vector of ``layout`` from ``values`` keyed by field (a sequence for a block)."""
    import numpy as np

    missing = [name for name in layout.names if name not in values]
    extra = [name for name in values if name not in layout.names]
    if missing or extra:
        raise ValueError(f"pack {type(layout).__name__}: missing {missing}, unknown {extra}")
    out = np.zeros(layout.size)
    for name, width in zip(layout.names, layout.widths, strict=True):
        start = getattr(layout, name)
        out[start : start + width] = values[name]
    return out
