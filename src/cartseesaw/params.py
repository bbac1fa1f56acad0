"""Frozen, validated parameter sets in SI units.

One dataclass per subsystem; :class:`RigParams` groups them. Every float field carries its unit,
its limits and its source in ``metadata``, and a docstring line. Field names are unique across the
subsystems, so a flat name such as ``cart_mass`` identifies one parameter everywhere (scenario
overrides, ``--vary`` in Monte-Carlo, the web lab).

Vary parameters with :func:`with_overrides` or :func:`dataclasses.replace`; never mutate them.

Examples
--------
>>> rig = preset("paper")
>>> round(rig.seesaw.spring_stiffness, 5)
8.98398
>>> heavier = with_overrides(rig, {"cart_mass": 0.4})
>>> heavier.seesaw.cart_mass
0.4
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import field_error
from .units import DEG, split_suffix


def _p(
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
        expected = _describe_range(meta)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise field_error(f.name, value, expected)
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not meta.get("allow_inf")):
            raise field_error(f.name, value, expected)
        lo, hi = meta.get("min"), meta.get("max")
        if lo is not None and (v < lo or (meta.get("min_exclusive") and v <= lo)):
            raise field_error(f.name, value, expected)
        if hi is not None and v > hi:
            raise field_error(f.name, value, expected)
        object.__setattr__(obj, f.name, v)


@dataclass(frozen=True, slots=True, kw_only=True)
class SeesawParams:
    """The rigid cart-seesaw of Eq. (3), with the optional terms of MODEL.md §2.

    Symbols: M = ``cart_mass``, J = ``seesaw_inertia``, k = ``spring_stiffness``,
    g = ``gravity``, l = ``pivot_offset``, W = ``seesaw_mass`` · g.
    """

    cart_mass: float = _p(0.368, "kg", "Table I, moving parts included", lo=0.0, lo_open=True)
    """M [kg]: cart mass."""
    seesaw_inertia: float = _p(
        0.0904, "kg*m^2", "Table I (unit corrected, MODEL.md §3)", lo=0.0, lo_open=True
    )
    """J [kg·m²]: seesaw inertia about the pivot."""
    spring_stiffness: float = _p(
        0.1568 / DEG, "N*m/rad", "Table I: 0.1568 N·m/deg (MODEL.md §3)", lo=0.0
    )
    """k [N·m/rad]: torsion-spring stiffness."""
    gravity: float = _p(9.81, "m/s^2", "standard; not given in the paper", lo=0.0)
    """g [m/s²]."""
    half_stroke: float = _p(0.12, "m", "240 mm rodless cylinder (Sec. 2.1)", lo=0.0, lo_open=True)
    """Stroke limit [m]: the cart lives in [-half_stroke, half_stroke]."""
    pivot_offset: float = _p(
        0.0, "m", "MODEL.md §2; counterweight balances it to 0", lo=-0.2, hi=0.2
    )
    """l [m]: distance of the seesaw's centre of gravity below the pivot (above if negative)."""
    seesaw_mass: float = _p(3.38, "kg", "566 x 126 x 18 mm aluminium plate (MODEL.md §2)", lo=0.0)
    """Seesaw mass [kg]; with ``pivot_offset`` it gives the pendulum torque W·l·sinθ."""
    pivot_damping: float = _p(0.0, "N*m*s/rad", "off in the paper's model", lo=0.0)
    """Viscous pivot damping [N·m·s/rad]."""
    end_stops: bool = True
    """Hard end stops at ±half_stroke. Switch off only for analysis."""
    end_stop_stiffness: float = _p(
        1e5, "N/m", "assumed: stiff steel stop, 2 mm at 1 m/s", lo=0.0, lo_open=True, assumed=True
    )
    """Contact stiffness of the end stops [N/m]."""
    end_stop_damping: float = _p(
        60.0, "N*s/m", "assumed: restitution about 0.7", lo=0.0, assumed=True
    )
    """Contact damping of the end stops [N·s/m]; it only resists penetration."""

    def __post_init__(self) -> None:
        validate_fields(self)
        if not isinstance(self.end_stops, bool):
            raise field_error("end_stops", self.end_stops, "true or false")

    @property
    def seesaw_weight(self) -> float:
        """W [N]: the seesaw's weight."""
        return self.seesaw_mass * self.gravity


@dataclass(frozen=True, slots=True, kw_only=True)
class ActuatorParams:
    """The force actuator. ``ideal`` applies the commanded force, saturated at ``force_limit``."""

    kind: str = "ideal"
    """``ideal`` (the paper's assumption) or ``pneumatic``."""
    force_limit: float = _p(
        math.inf, "N", "ideal actuator: unlimited unless set", lo=0.0, lo_open=True, allow_inf=True
    )
    """Saturation of the force command [N]."""

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.kind not in ACTUATOR_KINDS:
            raise field_error("actuator", self.kind, f"one of {', '.join(ACTUATOR_KINDS)}")


ACTUATOR_KINDS = ("ideal", "pneumatic")


@dataclass(frozen=True, slots=True, kw_only=True)
class SensorParams:
    """The position and angle sensors: additive Gaussian noise on r and θ."""

    position_noise_std: float = _p(0.0, "m", "ideal in the paper preset", lo=0.0)
    """Standard deviation of the cart-position noise [m]."""
    angle_noise_std: float = _p(0.0, "rad", "ideal in the paper preset", lo=0.0)
    """Standard deviation of the seesaw-angle noise [rad]."""

    def __post_init__(self) -> None:
        validate_fields(self)


@dataclass(frozen=True, slots=True, kw_only=True)
class RigParams:
    """A whole rig configuration: the seesaw, its actuator and its sensors."""

    name: str = "custom"
    seesaw: SeesawParams = field(default_factory=SeesawParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    sensors: SensorParams = field(default_factory=SensorParams)

    def groups(self) -> dict[str, Any]:
        """The subsystem parameter objects by attribute name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "name"}


def parameter_table(rig: RigParams) -> list[dict[str, Any]]:
    """List every parameter with its group, value, unit, source and whether it is assumed."""
    rows = []
    for group_name, group in rig.groups().items():
        for f in dataclasses.fields(group):
            rows.append(
                {
                    "group": group_name,
                    "name": f.name,
                    "value": getattr(group, f.name),
                    "unit": f.metadata.get("unit", ""),
                    "source": f.metadata.get("source", ""),
                    "assumed": bool(f.metadata.get("assumed", False)),
                }
            )
    return rows


def parameter_names(rig: RigParams | None = None) -> list[str]:
    """All flat parameter names of a rig (the keys accepted by :func:`with_overrides`)."""
    return [row["name"] for row in parameter_table(rig or RigParams())]


def with_overrides(rig: RigParams, overrides: Mapping[str, Any]) -> RigParams:
    """Return a copy of ``rig`` with flat-named parameters replaced.

    Keys may carry a unit suffix (``_deg``, ``_mm``, ``_bar``, ``_ms``, ``_per_deg``); the value is
    then converted to SI. ``actuator`` sets the actuator kind.

    Raises
    ------
    ParameterError
        For an unknown name (listing the valid ones) or an invalid value.
    """
    by_group: dict[str, dict[str, Any]] = {}
    groups = rig.groups()
    lookup = {}
    for gname, group in groups.items():
        for f in dataclasses.fields(group):
            lookup[f.name] = gname
    lookup_kind = {"actuator": ("actuator", "kind")}
    for key, value in overrides.items():
        if key in lookup_kind:
            gname, fname = lookup_kind[key]
            by_group.setdefault(gname, {})[fname] = value
            continue
        name, factor = split_suffix(key)
        if key in lookup:
            name, factor = key, 1.0
        if name not in lookup:
            valid = ", ".join(sorted(lookup))
            raise field_error(key, value, f"a known parameter name; valid names: {valid}")
        if factor != 1.0:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise field_error(key, value, "a number")
            value = float(value) * factor
        by_group.setdefault(lookup[name], {})[name] = value
    changes = {g: dataclasses.replace(groups[g], **v) for g, v in by_group.items()}
    return dataclasses.replace(rig, **changes)


_PRESETS: dict[str, RigParams] = {}


def register_preset(rig: RigParams) -> RigParams:
    """Register a named rig configuration so scenarios and the CLI can name it."""
    _PRESETS[rig.name] = rig
    return rig


def preset(name: str) -> RigParams:
    """Return a registered rig preset by name (``paper``, ...)."""
    try:
        return _PRESETS[name]
    except KeyError:
        raise field_error("preset", name, f"one of {', '.join(sorted(_PRESETS))}") from None


def preset_names() -> list[str]:
    """Names of the registered presets."""
    return sorted(_PRESETS)


PAPER = register_preset(RigParams(name="paper"))
"""Table I with k = 0.1568 N·m/deg, stroke ±0.12 m, an ideal force actuator and ideal sensors."""
