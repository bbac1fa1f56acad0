"""The lab's websocket message schema and its validator.

Every message from a browser is a JSON object with a ``type`` and the fields that type declares.
:func:`parse_message` checks it completely (size, JSON, schema, types, finite values, ranges)
before the session sees it, and raises :class:`ProtocolError` with one line naming the field, the
value received and what was expected. Unknown types and unknown fields are errors. Values carry
their display unit in their name (``r_mm``, ``duration_ms``); the session converts them to SI.

The schema is data (:data:`SCHEMA`), so ``docs/lab.md`` and the property-based fuzzer read the
same table the validator does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..controllers.lqr import Q_WEIGHT_MAX, R_WEIGHT_RANGE
from ..errors import ParameterError

MAX_MESSAGE_BYTES = 16_384
"""Largest accepted message; bigger ones are refused unread."""
MAX_SETTING_KEYS = 24
MAX_LIST_LENGTH = 16
MAX_NAME_LENGTH = 40


class ProtocolError(ParameterError):
    """A websocket message that does not fit the schema; the session keeps running."""

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True, slots=True)
class Field:
    """One field of a message: its kind, whether it is required and its accepted values.

    kind is ``number`` (finite, within [lo, hi]), ``bool``, ``enum`` (one of ``choices``),
    ``name`` (a short identifier checked later against a registry), ``numbers`` (a list of
    ``length`` finite numbers within [lo, hi]) or ``settings`` (controller settings: a table of
    numbers, booleans and lists of numbers, checked again by the controller's factory).
    """

    kind: str
    required: bool = True
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple[str, ...] = ()
    length: int = 0

    def describe(self) -> str:
        """What the field accepts, in words."""
        if self.kind == "number":
            return f"a finite number in [{self.lo:g}, {self.hi:g}]"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "enum":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "name":
            return f"a name of at most {MAX_NAME_LENGTH} characters"
        if self.kind == "numbers":
            return f"a list of {self.length} finite numbers in [{self.lo:g}, {self.hi:g}]"
        return (
            f"a table of at most {MAX_SETTING_KEYS} settings (numbers, true/false, short names, "
            f"or lists of at most {MAX_LIST_LENGTH} numbers or of such lists)"
        )


HALF_STROKE_MM = 120.0
SETPOINT_LIMIT_MM = 110.0
"""Set points stay 10 mm inside the 240 mm stroke, so a small overshoot does not hit the stops."""
TORQUE_LIMIT = 2.0
"""Largest load torque the lab injects [N·m]: about 13° of spring deflection."""
PUSH_LIMIT = 20.0
"""Largest push on the cart [N]."""

SCHEMA: dict[str, dict[str, Field]] = {
    "setpoint": {"r_mm": Field("number", lo=-SETPOINT_LIMIT_MM, hi=SETPOINT_LIMIT_MM)},
    "controller": {
        "name": Field("name"),
        "settings": Field("settings", required=False),
    },
    "design": {
        "name": Field("name"),
        "settings": Field("settings", required=False),
        "r_mm": Field("number", required=False, lo=-SETPOINT_LIMIT_MM, hi=SETPOINT_LIMIT_MM),
        "step_mm": Field("number", required=False, lo=-SETPOINT_LIMIT_MM, hi=SETPOINT_LIMIT_MM),
    },
    "lqr": {
        "q": Field("numbers", lo=0.0, hi=Q_WEIGHT_MAX, length=4),
        "r": Field("number", lo=R_WEIGHT_RANGE[0], hi=R_WEIGHT_RANGE[1]),
        "r_mm": Field("number", required=False, lo=-SETPOINT_LIMIT_MM, hi=SETPOINT_LIMIT_MM),
    },
    "disturb": {
        "kind": Field("enum", choices=("torque_step", "torque_pulse", "push", "clear")),
        "value": Field("number", required=False, lo=-PUSH_LIMIT, hi=PUSH_LIMIT),
        "duration_ms": Field("number", required=False, lo=1.0, hi=10_000.0),
    },
    "supervisor": {
        "enabled": Field("bool"),
        "variant": Field("enum", required=False, choices=("paper", "smooth")),
        "band_mm": Field("number", required=False, lo=0.0, hi=100.0),
        "k_i": Field("number", required=False, lo=0.0, hi=1000.0),
    },
    "rig": {
        "name": Field("name", required=False),
        "noise": Field("bool", required=False),
    },
    "run": {"action": Field("enum", choices=("pause", "resume", "reset", "estop"))},
    "sequence": {"name": Field("enum", choices=("fig11", "stop"))},
    "record": {"action": Field("enum", choices=("start", "stop"))},
    "experiments": {"action": Field("enum", choices=("run", "status"))},
    "ping": {},
}
"""Message type -> field name -> :class:`Field`."""


def parse_message(raw: str | bytes) -> dict[str, Any]:
    """Decode and validate one websocket message.

    Returns
    -------
    dict
        The message with every value checked; numbers as float.

    Raises
    ------
    ProtocolError
        The first problem found, as one line.
    """
    if len(raw) > MAX_MESSAGE_BYTES:
        raise ProtocolError(
            f"message: got {len(raw)} bytes, expected at most {MAX_MESSAGE_BYTES}", "message"
        )
    try:
        data = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, RecursionError):
        raise ProtocolError("message: got text that is not JSON, expected a JSON object") from None
    return validate_message(data)


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite constant {name}")


def validate_message(data: Any) -> dict[str, Any]:
    """Validate an already decoded message (see :func:`parse_message`)."""
    if not isinstance(data, Mapping):
        raise ProtocolError(f"message: got {_short(data)}, expected a JSON object", "message")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in SCHEMA:
        raise ProtocolError(
            f"type: got {_short(kind)}, expected one of {', '.join(SCHEMA)}", "type"
        )
    fields = SCHEMA[kind]
    out: dict[str, Any] = {"type": kind}
    for key, value in data.items():
        if key == "type":
            continue
        if not isinstance(key, str) or key not in fields:
            valid = ", ".join(fields) or "none"
            raise ProtocolError(
                f"{kind}: got the unknown field {_short(key, 40)}, expected only: {valid}", str(key)
            )
        out[key] = _check(f"{kind}.{key}", value, fields[key])
    for key, spec in fields.items():
        if spec.required and key not in out:
            raise ProtocolError(f"{kind}.{key}: missing, expected {spec.describe()}", key)
    return out


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_number(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # a JSON integer with hundreds of digits
        return False


def _fail(name: str, value: Any, spec: Field) -> ProtocolError:
    return ProtocolError(f"{name}: got {_short(value)}, expected {spec.describe()}", name)


def _check(name: str, value: Any, spec: Field) -> Any:
    if spec.kind == "number":
        if not _is_number(value) or not spec.lo <= float(value) <= spec.hi:
            raise _fail(name, value, spec)
        return float(value)
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise _fail(name, value, spec)
        return value
    if spec.kind == "enum":
        if not isinstance(value, str) or value not in spec.choices:
            raise _fail(name, value, spec)
        return value
    if spec.kind == "name":
        if (
            not isinstance(value, str)
            or not 0 < len(value) <= MAX_NAME_LENGTH
            or not all(c.isalnum() or c in "-_." for c in value)
        ):
            raise _fail(name, value, spec)
        return value
    if spec.kind == "numbers":
        if (
            not isinstance(value, list)
            or len(value) != spec.length
            or not all(_is_number(v) and spec.lo <= float(v) <= spec.hi for v in value)
        ):
            raise _fail(name, value, spec)
        return [float(v) for v in value]
    return _check_settings(name, value, spec)


def _check_settings(name: str, value: Any, spec: Field) -> dict[str, Any]:
    if not isinstance(value, Mapping) or len(value) > MAX_SETTING_KEYS:
        raise _fail(name, value, spec)
    out: dict[str, Any] = {}
    for key, item in value.items():
        if (
            not isinstance(key, str)
            or not 0 < len(key) <= MAX_NAME_LENGTH
            or not all(c.isalnum() or c == "_" for c in key)
        ):
            raise ProtocolError(
                f"{name}: got the key {_short(key, 40)}, expected a setting name "
                f"(letters, digits, _)",
                name,
            )
        out[key] = _setting_value(f"{name}.{key}", item, spec, depth=0)
    return out


def _setting_value(name: str, item: Any, spec: Field, depth: int) -> Any:
    if isinstance(item, bool):
        return item
    if _is_number(item):
        return float(item) if isinstance(item, float) else int(item)
    if (
        isinstance(item, str)
        and 0 < len(item) <= MAX_NAME_LENGTH
        and all(c.isalnum() or c in "-_." for c in item)
    ):
        return item
    if isinstance(item, list) and len(item) <= MAX_LIST_LENGTH and depth < 2:
        return [_setting_value(name, v, spec, depth + 1) for v in item]
    raise _fail(name, item, spec)
