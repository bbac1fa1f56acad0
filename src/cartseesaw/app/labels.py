"""How the panel shows a controller's settings: label, display unit and SI factor of each one.

The controllers take SI settings (``band`` in m, ``dt`` in s). The panel shows mm, ms and degrees
with symbols and units, and converts at the edge: a value shown is ``SI × scale``. This table is
sent with ``/api/info``, so the browser has no unit table of its own. It also holds the lab's own
check of a controller's settings (:func:`check_lab_settings`): a discrete design must be computed
for the lab's loop period.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from ..units import MM
from .protocol import ProtocolError

GAIN_PARTS = (
    ("k_r", "N/m"),
    ("k_ṙ", "N·s/m"),
    ("k_θ", "N/rad"),
    ("k_θ̇", "N·s/rad"),
)
"""The four state-feedback gains of u = −K (x − x*), in the state order [r, ṙ, θ, θ̇]."""
Q_PARTS = (("q_r", "1/m²"), ("q_ṙ", "s²/m²"), ("q_θ", "1/rad²"), ("q_θ̇", "s²/rad²"))
"""The diagonal of the LQR state weight Q (cost x_δᵀ Q x_δ + R u_δ², in N² units overall)."""


@dataclass(frozen=True, slots=True)
class SettingLabel:
    """How one setting is shown: ``label``, display ``unit``, ``scale`` (display = SI × scale).

    ``parts`` name the entries of a vector setting (label, unit) and ``element`` names the entries
    of a list of pairs (poles: re, im). ``slider`` is a (lo, hi) display range for a slider beside
    the number, or None.
    """

    label: str
    unit: str = ""
    scale: float = 1.0
    parts: tuple[tuple[str, str], ...] = ()
    element: str = ""
    help: str = ""
    slider: tuple[float, float] | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON form sent to the browser."""
        out = asdict(self)
        out["parts"] = [list(p) for p in self.parts]
        out["slider"] = list(self.slider) if self.slider else None
        return out


SETTING_LABELS: dict[str, SettingLabel] = {
    "gains": SettingLabel(
        "K", parts=GAIN_PARTS, help="state feedback u = −K (x − x*), the same law as the designer"
    ),
    "q": SettingLabel("Q = diag", parts=Q_PARTS, help="LQR state weight"),
    "r": SettingLabel("R", "1/N²", help="LQR input weight", slider=(0.01, 100.0)),
    "at": SettingLabel("r* of design", "mm", 1 / MM, help="operating point of the linearisation"),
    "discrete": SettingLabel("discrete", help="design on the ZOH model at the loop period (DARE)"),
    "dt": SettingLabel("dt", "ms", 1e3, help="sample period of a discrete design: the loop's 1 ms"),
    "force_limit": SettingLabel(
        "F limit", "N", help="saturation of the controller's force; empty: unlimited"
    ),
    "force": SettingLabel("F", "N", slider=(-5.0, 5.0)),
    "feedforward": SettingLabel("τ* feed-forward", help="add the holding force τ*(r*)"),
    "k_i": SettingLabel("k_I", "N/(m·s)", help="integral gain", slider=(0.0, 50.0)),
    "band": SettingLabel(
        "M_x", "mm", 1 / MM, help="the integral acts while |r − r*| ≥ M_x", slider=(0.0, 50.0)
    ),
    "band_in": SettingLabel(
        "band in", "mm", 1 / MM, help="full integration inside", slider=(0.0, 50.0)
    ),
    "band_out": SettingLabel(
        "band out", "mm", 1 / MM, help="no integration beyond", slider=(0.0, 100.0)
    ),
    "tracking_time": SettingLabel("T_t", "s", help="back-calculation anti-windup time"),
    "hold_time": SettingLabel("hold", "s", help="time inside the band before integrating"),
    "blend_time": SettingLabel("blend", "s", help="fade-in time of the integral"),
    "integrate": SettingLabel("integrate", help="r or theta: which error is integrated"),
    "kp": SettingLabel("k_P", "N/m", help="proportional gain on r − r*", slider=(0.0, 100.0)),
    "ki": SettingLabel("k_I", "N/(m·s)", help="integral gain on r − r*", slider=(0.0, 100.0)),
    "kd": SettingLabel("k_D", "N·s/m", help="derivative gain on ṙ", slider=(0.0, 30.0)),
    "poles": SettingLabel(
        "poles",
        "1/s",
        element="pole",
        help="closed-loop poles p = re + im·j [1/s]; complex ones in conjugate pairs",
    ),
    "gamma": SettingLabel(
        "γ₁…γ₄", help="Eq. (11): λ⁴ + γ₄λ³ + γ₃λ² + γ₂λ + γ₁ (empty: use the poles)"
    ),
}
"""Setting name -> how the panel shows it. Settings not listed are shown by name, in SI."""


def settings_labels() -> dict[str, dict[str, Any]]:
    """:data:`SETTING_LABELS` as JSON."""
    return {k: v.to_json() for k, v in SETTING_LABELS.items()}


def check_lab_settings(name: str, settings: dict[str, Any], loop_dt: float) -> dict[str, Any]:
    """The lab's own check of a controller's settings before the factory sees them.

    A discrete design (``discrete = true``) is computed for the sample period it runs at; the
    lab's loop runs at ``loop_dt``, so a missing ``dt`` becomes ``loop_dt`` and any other is
    refused (the factory alone would accept dt = 0.5 s, and the cart would settle far from its
    set point).
    """
    if settings.get("discrete") is True and "dt" not in settings:
        return {**settings, "dt": loop_dt}
    if settings.get("discrete") is True:
        dt = settings["dt"]
        if not (isinstance(dt, (int, float)) and math.isclose(dt, loop_dt, rel_tol=1e-9)):
            raise ProtocolError(
                f"controller.dt: got {dt!r} s, expected the lab's loop period {loop_dt:g} s "
                f"({loop_dt * 1e3:g} ms) for a discrete design",
                "dt",
            )
    return settings
