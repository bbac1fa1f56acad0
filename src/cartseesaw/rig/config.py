"""The rig configuration file (TOML): runner settings, soft limits and the NI-DAQmx channel map.

Every table is optional except ``[nidaq]`` for ``--backend nidaq``. Keys are SI or carry a unit
suffix (``period_ms``, ``stroke_mm``, ``angle_deg``, ``min_supply_pressure_bar``). Unknown keys,
missing or duplicate channels and invalid calibrations are errors naming the key; a config is
validated completely before any device, process or file is opened. See ``docs/realtime.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ParameterError, field_error
from ..io.config import read_toml
from ..units import BAR, split_suffix
from .settings import Limits, RunnerSettings

AI_ROLES = ("r", "theta")
"""Analog inputs every NI rig needs: the cart and seesaw potentiometers."""
AO_ROLES = ("valve", "transducer")
"""Analog outputs every NI rig needs: the proportional valve and the pressure transducer."""
OPTIONAL_AI_ROLES = ("supply_pressure",)
ROLE_UNITS = {
    "r": "m",
    "theta": "rad",
    "supply_pressure": "Pa",
    "valve": "N",
    "transducer": "Pa",
}
TERMINALS = ("default", "rse", "nrse", "diff", "pseudo_diff")
TIMING_MODES = ("hardware", "software")
RUNNER_KEYS = {
    "period": "dt",
    "spin": "spin",
    "late_fraction": "late_fraction",
    "max_late_periods": "max_late_periods",
    "max_lateness": "max_lateness",
    "stuck_samples": "stuck_samples",
    "telemetry_hz": "telemetry_hz",
    "telemetry_decimation": "telemetry_decimation",
    "start_delay": "start_delay",
    "realtime_priority": "realtime_priority",
    "timer_slack": "timer_slack",
}
LIMIT_KEYS = ("stroke", "angle", "min_supply_pressure", "max_supply_pressure")


class RigConfigError(ParameterError):
    """A rig configuration file is malformed."""


@dataclass(frozen=True, slots=True)
class Calibration:
    """Linear calibration ``value = gain · volts + offset`` (value in SI units)."""

    gain: float
    offset: float

    def to_si(self, volts: float) -> float:
        """SI value of a voltage."""
        return self.gain * volts + self.offset

    def to_volts(self, value: float) -> float:
        """Voltage of an SI value."""
        return (value - self.offset) / self.gain


@dataclass(frozen=True, slots=True)
class Channel:
    """One mapped channel: its role, physical channel, range and calibration."""

    role: str
    physical: str
    calibration: Calibration
    min_volts: float
    max_volts: float
    terminal: str = "default"
    safe_volts: float | None = None
    setpoint: float | None = None

    @property
    def is_output(self) -> bool:
        """Whether this is an analog output."""
        return self.role in AO_ROLES


@dataclass(frozen=True, slots=True)
class NidaqConfig:
    """The ``[nidaq]`` table: device, timing, watchdog and channels by role."""

    device: str
    channels: Mapping[str, Channel]
    period: float = 1e-3
    timing: str = "hardware"
    watchdog_timeout: float = 0.05
    read_timeout: float = 0.01

    @property
    def inputs(self) -> list[Channel]:
        """The analog inputs in read order: r, theta, then the optional ones present."""
        return [self.channels[r] for r in (*AI_ROLES, *OPTIONAL_AI_ROLES) if r in self.channels]

    @property
    def outputs(self) -> list[Channel]:
        """The analog outputs in write order: valve, transducer."""
        return [self.channels[r] for r in AO_ROLES]


@dataclass(frozen=True, slots=True)
class RigConfig:
    """A whole rig configuration file."""

    runner: RunnerSettings = field(default_factory=RunnerSettings)
    limits: Limits = field(default_factory=Limits)
    nidaq: NidaqConfig | None = None
    source: str = ""
    period_given: bool = False


def load_rig_config(path: str | Path) -> RigConfig:
    """Read and validate a rig configuration file."""
    path = Path(path)
    data = read_toml(
        path, "--rig-config", RigConfigError, hint="a channel given twice is a duplicate key"
    )
    try:
        return rig_config_from_dict(data, source=str(path))
    except ParameterError as exc:
        raise RigConfigError(f"{path}: {exc}") from None


def rig_config_from_dict(
    data: Mapping[str, Any], *, source: str = "", dt: float | None = None
) -> RigConfig:
    """Validate rig configuration data (the TOML form)."""
    data = _table(data, "rig config")
    _only(data, ("runner", "limits", "nidaq"), "")
    runner_kw = _si(_table(data.get("runner", {}), "runner"), "runner", tuple(RUNNER_KEYS))
    settings = {RUNNER_KEYS[k]: v for k, v in runner_kw.items()}
    if dt is not None and "dt" not in settings:
        settings["dt"] = dt
    runner = RunnerSettings(**settings)
    limits = Limits(**_si(_table(data.get("limits", {}), "limits"), "limits", LIMIT_KEYS))
    nidaq = None
    if "nidaq" in data:
        nidaq = _nidaq(_table(data["nidaq"], "nidaq"), runner.dt)
    return RigConfig(
        runner=runner, limits=limits, nidaq=nidaq, source=source, period_given="period" in runner_kw
    )


def _nidaq(data: dict[str, Any], period: float) -> NidaqConfig:
    _only(data, ("device", "timing", "watchdog_timeout", "read_timeout", "channels"), "nidaq", True)
    device = data.get("device")
    if not isinstance(device, str) or not device:
        raise field_error("nidaq.device", device, "a device name such as 'Dev1'")
    kw = _si(
        {k: v for k, v in data.items() if k not in ("device", "timing", "channels")},
        "nidaq",
        ("watchdog_timeout", "read_timeout"),
    )
    for key, value in kw.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
            raise field_error(f"nidaq.{key}", value, "a time > 0 [s] (or _ms)")
    timing = data.get("timing", "hardware")
    if timing not in TIMING_MODES:
        raise field_error("nidaq.timing", timing, f"one of {', '.join(TIMING_MODES)}")
    channels_data = _table(data.get("channels", {}), "nidaq.channels")
    valid = (*AI_ROLES, *OPTIONAL_AI_ROLES, *AO_ROLES)
    for role in channels_data:
        if role not in valid:
            raise field_error(
                f"nidaq.channels.{role}", channels_data[role], f"a role: {', '.join(valid)}"
            )
    for role in (*AI_ROLES, *AO_ROLES):
        if role not in channels_data:
            kind = "ao" if role in AO_ROLES else "ai"
            raise field_error(
                f"nidaq.channels.{role}",
                None,
                f"a [nidaq.channels.{role}] table with physical = '{device}/{kind}N' and a "
                "calibration",
                hint="every NI rig maps r, theta, valve and transducer",
            )
    channels = {
        role: _channel(role, _table(ch, f"nidaq.channels.{role}"), device)
        for role, ch in channels_data.items()
    }
    seen: dict[str, str] = {}
    for role, ch in channels.items():
        key = ch.physical.lower()
        if key in seen:
            raise field_error(
                f"nidaq.channels.{role}.physical",
                ch.physical,
                f"a channel not already used by '{seen[key]}'",
            )
        seen[key] = role
    return NidaqConfig(device=device, channels=channels, period=period, timing=timing, **kw)


def _channel(role: str, data: dict[str, Any], device: str) -> Channel:
    name = f"nidaq.channels.{role}"
    keys = (
        "physical",
        "calibration",
        "min_volts",
        "max_volts",
        "terminal",
        "safe_volts",
        "setpoint",
    )
    _only(data, keys, name, True)
    physical = data.get("physical")
    kind = "ao" if role in AO_ROLES else "ai"
    if not isinstance(physical, str) or f"/{kind}" not in physical.lower():
        raise field_error(
            f"{name}.physical",
            physical,
            f"an analog {'output' if kind == 'ao' else 'input'} such as '{device}/{kind}0'",
        )
    if "calibration" not in data:
        raise field_error(
            f"{name}.calibration",
            None,
            "a table {gain = ..., offset = ...} or {points = [[v0, x0], [v1, x1]]}",
        )
    calibration = _calibration(
        _table(data["calibration"], f"{name}.calibration"), f"{name}.calibration", role
    )
    lo = _number(f"{name}.min_volts", data.get("min_volts", -10.0 if kind == "ao" else 0.0))
    hi = _number(f"{name}.max_volts", data.get("max_volts", 10.0))
    if not -10.0 <= lo < hi <= 10.0:
        raise field_error(
            f"{name}.max_volts", hi, f"more than min_volts ({lo:g}), both within ±10 V"
        )
    terminal = data.get("terminal", "default")
    if terminal not in TERMINALS:
        raise field_error(f"{name}.terminal", terminal, f"one of {', '.join(TERMINALS)}")
    safe = None
    setpoint = None
    if kind == "ao":
        if "safe_volts" not in data:
            raise field_error(
                f"{name}.safe_volts", None, "the voltage the watchdog and the safe state apply"
            )
        safe = _number(f"{name}.safe_volts", data["safe_volts"])
        if not lo <= safe <= hi:
            raise field_error(f"{name}.safe_volts", safe, f"a voltage within [{lo:g}, {hi:g}] V")
    elif "safe_volts" in data:
        raise field_error(
            f"{name}.safe_volts", data["safe_volts"], "nothing: inputs have no safe state"
        )
    setpoint_items = {k: v for k, v in data.items() if split_suffix(k)[0] == "setpoint"}
    if setpoint_items and role != "transducer":
        raise field_error(
            f"{name}.setpoint", data.get("setpoint"), "nothing: only the transducer has a set point"
        )
    if role == "transducer":
        raw = data.get("setpoint", 6.0 * BAR)
        setpoint = _number(f"{name}.setpoint", raw)
    return Channel(
        role=role,
        physical=physical,
        calibration=calibration,
        min_volts=lo,
        max_volts=hi,
        terminal=terminal,
        safe_volts=safe,
        setpoint=setpoint,
    )


def _calibration(data: dict[str, Any], name: str, role: str) -> Calibration:
    unit = ROLE_UNITS[role]
    items: dict[str, Any] = {}
    for key, value in data.items():
        base, factor = split_suffix(key)
        if base not in ("gain", "offset", "points"):
            raise field_error(f"{name}.{key}", value, "gain and offset, or points")
        if base == "points":
            items["points"] = (value, factor)
        else:
            items[base] = _number(f"{name}.{key}", value) * factor
    if "points" in items:
        if "gain" in items or "offset" in items:
            raise field_error(name, dict(data), "either gain and offset, or points")
        pts, factor = items["points"]
        if (
            not isinstance(pts, list)
            or len(pts) != 2
            or not all(isinstance(p, list) and len(p) == 2 for p in pts)
        ):
            raise field_error(
                f"{name}.points", pts, f"two pairs [[volts, {unit}], [volts, {unit}]]"
            )
        (v0, x0), (v1, x1) = ([_number(f"{name}.points", a) for a in p] for p in pts)
        if v0 == v1 or x0 == x1:
            raise field_error(f"{name}.points", pts, "two points with different volts and values")
        gain = (x1 - x0) * factor / (v1 - v0)
        return Calibration(gain=gain, offset=x0 * factor - gain * v0)
    if "gain" not in items:
        raise field_error(f"{name}.gain", None, f"a gain in {unit} per volt (nonzero)")
    if items["gain"] == 0.0:
        raise field_error(f"{name}.gain", 0.0, f"a nonzero gain [{unit}/V]")
    return Calibration(gain=items["gain"], offset=items.get("offset", 0.0))


def _table(data: Any, name: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise field_error(name, data, "a table")
    return dict(data)


def _only(
    data: Mapping[str, Any], keys: tuple[str, ...], section: str, suffixes: bool = False
) -> None:
    for key in data:
        base = split_suffix(key)[0] if suffixes else key
        if key not in keys and base not in keys:
            where = f"{section}.{key}" if section else key
            raise field_error(where, data[key], f"one of the keys {', '.join(keys)}")


def _si(table: Mapping[str, Any], section: str, allowed: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        name, factor = (key, 1.0) if key in allowed else split_suffix(key)
        if name not in allowed:
            raise field_error(f"{section}.{key}", value, f"one of the keys {', '.join(allowed)}")
        if name in out:
            raise field_error(f"{section}.{key}", value, f"'{name}' given once")
        if factor != 1.0:
            value = _number(f"{section}.{key}", value) * factor
        out[name] = value
    return out


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise field_error(name, value, "a finite number")
    return float(value)
