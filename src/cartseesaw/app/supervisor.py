"""The supervisor switch of the panel: the supervisory integral on or off, with M_x and k_I."""

from __future__ import annotations

from typing import Any

from ..controllers.registry import controller_names
from ..units import MM
from .protocol import ProtocolError
from .session import LabSession

SUPERVISORS = {"paper": "paper-supervisory", "smooth": "supervisory-smooth"}
"""Supervisor variant -> controller: Eq. (12) literally, or the improved smooth blend."""
LQR_FAMILY = ("lqr", "lqr-ff", "supervisory-smooth")
"""Controllers whose LQR weights (q, r, at) carry over into the smooth supervisor."""


def supervisor_command(session: LabSession, msg: dict[str, Any]) -> dict[str, Any]:
    """Toggle the supervisory integral, with M_x and k_I.

    On: the ``paper`` variant runs ``paper-supervisory`` (band M_x, k_I, the printed gains); the
    ``smooth`` variant runs ``supervisory-smooth`` with full integration inside M_x, fading out
    by 2.5 M_x, and the current LQR weights. Off: back to the controller that ran before.
    """
    from .session import default_controller

    current = session.controller_name
    if not msg["enabled"]:
        previous = getattr(session, "pre_supervisor", None) or default_controller()
        session.set_controller(*previous)
        session.pre_supervisor = None
        return session.describe()
    variant = msg.get("variant", "smooth")
    name = SUPERVISORS[variant]
    if name not in controller_names():
        raise ProtocolError(
            f"supervisor.variant: got {variant!r}, but '{name}' is not in this build", "variant"
        )
    base = dict(session.controller_settings)
    band = msg.get("band_mm", 2.0 if variant == "paper" else 20.0) * MM
    settings: dict[str, Any] = {}
    if variant == "paper":
        settings = {"band": band, "k_i": msg.get("k_i", 1.0)}
        if "gains" in base:
            settings["gains"] = base["gains"]
    else:
        settings = {
            "band_in": band,
            "band_out": max(2.5 * band, band + 1e-3),
            "k_i": msg.get("k_i", 10.0),
        }
        if current in LQR_FAMILY:
            settings.update({k: base[k] for k in ("q", "r", "at") if k in base})
    if current not in SUPERVISORS.values():
        session.pre_supervisor = (current, dict(session.controller_settings))
    session.set_controller(name, settings)
    return session.describe()
