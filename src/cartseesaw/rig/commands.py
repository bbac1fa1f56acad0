"""Operator commands of a live run: what the runner accepts, checked before it is queued."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..controllers.registry import make_controller
from ..disturbances import CHANNELS
from ..errors import field_error
from ..params import RigParams
from ..plant import CartSeesawPlant
from ..trajectories import SetPoint

COMMAND_TYPES = ("setpoint", "gains", "mode", "disturbance", "estop", "stop", "fault")
"""Operator commands :meth:`Runner.post_command` accepts."""


def validate_command(
    cmd: Mapping[str, Any],
    *,
    stroke: float,
    plant: CartSeesawPlant,
    rig: Any,
    rig_params: RigParams,
    controller_name: str,
    controller_settings: Mapping[str, Any],
) -> dict[str, Any]:
    """Check an operator command; return it with what applying it needs (keys with ``_``).

    Raises a one-line :class:`~cartseesaw.errors.ParameterError` naming the field on bad input.
    """
    kind = cmd.get("type")
    if kind not in COMMAND_TYPES:
        raise field_error("command.type", kind, f"one of {', '.join(COMMAND_TYPES)}")
    if kind == "setpoint":
        r = cmd.get("r")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r):
            raise field_error("command.r", r, "a finite cart position [m]")
        if abs(r) >= stroke:
            raise field_error("command.r", r, f"|r| < {stroke:g} m (soft limit)")
        row = SetPoint(float(r)).evaluate(np.zeros(1), plant)[0]
        return {"type": kind, "r": float(r), "_row": row}
    if kind in ("gains", "mode"):
        name = cmd.get("controller", controller_name) if kind == "mode" else None
        name = name or controller_name
        settings = cmd.get("settings", {})
        if not isinstance(settings, Mapping):
            raise field_error("command.settings", settings, "a table of controller settings")
        merged = {**controller_settings, **settings} if kind == "gains" else settings
        controller = make_controller(name, rig_params, merged)
        out = {"type": kind, "controller": name, "settings": dict(merged)}
        return {**out, "_controller": controller}
    if kind == "disturbance":
        channel, value = cmd.get("channel"), cmd.get("value")
        if channel not in CHANNELS:
            raise field_error("command.channel", channel, f"one of {', '.join(CHANNELS)}")
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise field_error("command.value", value, "a finite number [N*m or N]")
        return {"type": kind, "channel": channel, "value": float(value)}
    if kind == "fault":
        from .virtual import Fault

        if not hasattr(rig, "inject"):
            raise field_error("command.type", kind, f"a command the {rig.name} rig takes")
        fault = Fault(kind=cmd.get("kind"), channel=cmd.get("channel", "r"), value=cmd.get("value"))
        return {"type": kind, **fault.to_dict(), "_fault": fault}
    return {"type": kind, "reason": str(cmd.get("reason", "operator"))}
