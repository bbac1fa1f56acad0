"""The one table of signal names, units and display units.

Results, trace files, the CLI, plots and the web lab all name signals from here. Display units are
for people only; files and JSON stay SI.
"""

from __future__ import annotations

from dataclasses import dataclass

from .units import DEG, MM


@dataclass(frozen=True, slots=True)
class Signal:
    """A named signal: its SI unit, its display unit and the factor from SI to display."""

    name: str
    unit: str
    label: str
    display_unit: str
    to_display: float


_TABLE = [
    Signal("t", "s", "time", "s", 1.0),
    Signal("r", "m", "cart position", "mm", 1 / MM),
    Signal("r_dot", "m/s", "cart velocity", "mm/s", 1 / MM),
    Signal("theta", "rad", "seesaw angle", "deg", 1 / DEG),
    Signal("theta_dot", "rad/s", "seesaw angular velocity", "deg/s", 1 / DEG),
    Signal("force", "N", "force on the cart", "N", 1.0),
    Signal("force_cmd", "N", "force command", "N", 1.0),
    Signal("tau_d", "N*m", "load torque on the seesaw", "N*m", 1.0),
    Signal("cart_push", "N", "external force on the cart", "N", 1.0),
    Signal("r_ref", "m", "cart position reference", "mm", 1 / MM),
    Signal("r_dot_ref", "m/s", "cart velocity reference", "mm/s", 1 / MM),
    Signal("theta_ref", "rad", "seesaw angle reference", "deg", 1 / DEG),
    Signal("theta_dot_ref", "rad/s", "seesaw rate reference", "deg/s", 1 / DEG),
    Signal("tau_ref", "N", "feed-forward holding force", "N", 1.0),
    Signal("r_meas", "m", "measured cart position", "mm", 1 / MM),
    Signal("theta_meas", "rad", "measured seesaw angle", "deg", 1 / DEG),
    Signal("r_hat", "m", "estimated cart position", "mm", 1 / MM),
    Signal("r_dot_hat", "m/s", "estimated cart velocity", "mm/s", 1 / MM),
    Signal("theta_hat", "rad", "estimated seesaw angle", "deg", 1 / DEG),
    Signal("theta_dot_hat", "rad/s", "estimated seesaw rate", "deg/s", 1 / DEG),
    Signal("p_a", "Pa", "chamber A pressure (absolute)", "bar", 1e-5),
    Signal("p_b", "Pa", "chamber B pressure (absolute)", "bar", 1e-5),
    Signal("spool_a", "1", "valve A spool position", "1", 1.0),
    Signal("spool_b", "1", "valve B spool position", "1", 1.0),
    Signal("p_reg", "Pa", "E/P transducer output (absolute)", "bar", 1e-5),
    Signal("temp_a", "K", "chamber A air temperature", "K", 1.0),
    Signal("temp_b", "K", "chamber B air temperature", "K", 1.0),
    Signal("z_seal", "m", "seal friction bristle deflection", "mm", 1 / MM),
    Signal("z_pivot", "rad", "pivot friction bristle deflection", "deg", 1 / DEG),
    Signal("valve_a_volts", "V", "valve A command", "V", 1.0),
    Signal("valve_b_volts", "V", "valve B command", "V", 1.0),
    Signal("regulator_volts", "V", "E/P transducer command", "V", 1.0),
    Signal("p_a_model", "Pa", "adapter's chamber A pressure", "bar", 1e-5),
    Signal("p_b_model", "Pa", "adapter's chamber B pressure", "bar", 1e-5),
    Signal("force_model", "N", "adapter's cylinder force", "N", 1.0),
    Signal("friction", "N", "seal friction on the cart (opposing motion)", "N", 1.0),
]

SIGNALS: dict[str, Signal] = {s.name: s for s in _TABLE}
STATE_NAMES = ("r", "r_dot", "theta", "theta_dot")
REFERENCE_NAMES = ("r_ref", "r_dot_ref", "theta_ref", "theta_dot_ref", "tau_ref")
MEASUREMENT_NAMES = ("r_meas", "theta_meas")
ESTIMATE_NAMES = ("r_hat", "r_dot_hat", "theta_hat", "theta_dot_hat")


def register_signal(signal: Signal) -> Signal:
    """Add a signal (an actuator state or a controller log) to the table."""
    SIGNALS.setdefault(signal.name, signal)
    return SIGNALS[signal.name]


def unit_of(name: str) -> str:
    """SI unit of a signal, '' if it is dimensionless or unknown."""
    s = SIGNALS.get(name)
    return s.unit if s else ""


def display(name: str) -> tuple[float, str]:
    """(factor, unit) that turns the SI value of ``name`` into its display unit."""
    s = SIGNALS.get(name)
    return (s.to_display, s.display_unit) if s else (1.0, unit_of(name))
