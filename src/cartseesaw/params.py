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
from .param_fields import declare_param as _p
from .param_fields import validate_fields as validate_fields
from .units import ATMOSPHERE, DEG, misplaced_unit, split_suffix


@dataclass(frozen=True, slots=True, kw_only=True)
class SeesawParams:
    """The rigid cart-seesaw of Eq. (3), with the optional terms of docs/model.md §2.

    Symbols: M = ``cart_mass``, J = ``seesaw_inertia``, k = ``spring_stiffness``,
    g = ``gravity``, l = ``pivot_offset``, W = ``seesaw_mass`` · g.
    """

    cart_mass: float = _p(0.368, "kg", "Table I, moving parts included", lo=0.0, lo_open=True)
    """M [kg]: cart mass."""
    seesaw_inertia: float = _p(
        0.0904, "kg*m^2", "Table I (unit corrected, docs/model.md §3)", lo=0.0, lo_open=True
    )
    """J [kg·m²]: seesaw inertia about the pivot."""
    spring_stiffness: float = _p(
        0.1568 / DEG, "N*m/rad", "Table I: 0.1568 N·m/deg (docs/model.md §3)", lo=0.0
    )
    """k [N·m/rad]: torsion-spring stiffness."""
    gravity: float = _p(9.81, "m/s^2", "standard; not given in the paper", lo=0.0)
    """g [m/s²]."""
    half_stroke: float = _p(0.12, "m", "240 mm rodless cylinder (Sec. 2.1)", lo=0.0, lo_open=True)
    """Stroke limit [m]: the cart lives in [-half_stroke, half_stroke]."""
    pivot_offset: float = _p(
        0.0, "m", "docs/model.md §2; counterweight balances it to 0", lo=-0.2, hi=0.2
    )
    """l [m]: distance of the seesaw's centre of gravity below the pivot (above if negative)."""
    seesaw_mass: float = _p(
        3.38, "kg", "566 x 126 x 18 mm aluminium plate (docs/model.md §2)", lo=0.0
    )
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


OFFSET_BOUND_POSITION = 0.01
"""Largest position-sensor offset (truth and zero correction) [m]: 10 mm, 85 ADC counts."""
OFFSET_BOUND_ANGLE = 1.0 * DEG
"""Largest angle-sensor offset (truth and zero correction) [rad]: 1°, 102 ADC counts."""


@dataclass(frozen=True, slots=True, kw_only=True)
class SensorParams:
    """The sensors: a linear and a rotary potentiometer read by a 12-bit ADC, optional pressures.

    The defaults are ideal (the ``paper`` preset): no noise, no quantisation (``adc_bits = 0``),
    no offset. The ``pneumatic`` preset sets the NI PCI-MIO-16E-4 values (docs/model.md §6). The
    chain is ``volts = offset + gain · (x + offset_error + drift·t) + noise``, then ``counts`` by
    rounding on the ADC range, then SI by the nominal calibration (gain and offset only, so an
    offset error survives calibration, as the paper's "sensor system must adapt" suggests).

    The ``*_offset_error`` fields are the physical truth, unknown to the software. The
    ``*_zero`` fields are the software's zero correction, subtracted after the ADC: a homing run
    (``cartseesaw excite homing``, docs/identification.md) measures the offsets and
    ``cartseesaw identify`` writes them here, so a calibrated rig reads ``y ≈ x``.
    """

    position_noise_std: float = _p(
        0.0, "m", "paper: 0; pneumatic preset: 0.02 mm (assumed: ~1 mV pot noise)", lo=0.0
    )
    """Standard deviation of the cart-position noise [m]."""
    angle_noise_std: float = _p(
        0.0, "rad", "paper: 0; pneumatic preset: 2e-5 rad (assumed: ~0.6 mV pot noise)", lo=0.0
    )
    """Standard deviation of the seesaw-angle noise [rad]."""
    adc_bits: int = 0
    """ADC resolution [bits]; 0 is no quantisation. The NI PCI-MIO-16E-4 has 12."""
    adc_range: float = _p(
        10.0, "V", "NI PCI-MIO-16E-4 bipolar input range +-10 V", lo=0.0, lo_open=True
    )
    """Half span of the bipolar ADC input range [V] (counts cover [-adc_range, adc_range])."""
    position_sensor_gain: float = _p(
        41.6667,
        "V/m",
        "assumed: 240 mm linear potentiometer over 10 V",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Linear potentiometer sensitivity [V/m]."""
    angle_sensor_gain: float = _p(
        28.6479,
        "V/rad",
        "assumed: rotary potentiometer amplified to +-10 V over +-20 deg",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Rotary potentiometer sensitivity, with its amplifier [V/rad]."""
    position_offset_error: float = _p(
        0.0,
        "m",
        "pneumatic preset: 0.3 mm (assumed: mounting; a pot more than 10 mm off is re-mounted)",
        lo=-OFFSET_BOUND_POSITION,
        hi=OFFSET_BOUND_POSITION,
        assumed=True,
    )
    """Zero error of the position sensor that the nominal calibration does not remove [m]."""
    angle_offset_error: float = _p(
        0.0,
        "rad",
        "pneumatic preset: 0.05 deg (assumed: levelling; more than 1 deg off is re-levelled)",
        lo=-OFFSET_BOUND_ANGLE,
        hi=OFFSET_BOUND_ANGLE,
        assumed=True,
    )
    """Zero error of the angle sensor that the nominal calibration does not remove [rad]."""
    position_zero: float = _p(
        0.0,
        "m",
        "calibration: the position offset a homing run measured (0: uncalibrated)",
        lo=-OFFSET_BOUND_POSITION,
        hi=OFFSET_BOUND_POSITION,
    )
    """Zero correction subtracted from the position reading after the ADC [m]."""
    angle_zero: float = _p(
        0.0,
        "rad",
        "calibration: the angle offset a homing run measured (0: uncalibrated)",
        lo=-OFFSET_BOUND_ANGLE,
        hi=OFFSET_BOUND_ANGLE,
    )
    """Zero correction subtracted from the angle reading after the ADC [rad]."""
    angle_offset_drift: float = _p(
        0.0, "rad/s", "optional drift the paper mentions; off by default", assumed=True
    )
    """Drift of the angle offset [rad/s] (off unless set)."""
    pressure_sensors: bool = False
    """Whether chamber pressure sensors exist (the paper's rig had none); enables the adapter's
    inner pressure-difference loop."""
    pressure_noise_std: float = _p(
        0.0, "Pa", "pneumatic preset: 500 Pa (assumed: 0.5 % of a 10 bar sensor)", lo=0.0
    )
    """Standard deviation of the chamber pressure sensor noise [Pa]."""

    def __post_init__(self) -> None:
        validate_fields(self)
        bits = self.adc_bits
        if isinstance(bits, bool) or not isinstance(bits, int) or not 0 <= bits <= 24:
            raise field_error("adc_bits", bits, "an integer 0 (ideal) .. 24 [bits]")
        if not isinstance(self.pressure_sensors, bool):
            raise field_error("pressure_sensors", self.pressure_sensors, "true or false")

    @property
    def position_quantum(self) -> float:
        """One ADC count on the position channel [m] (0 without quantisation)."""
        if not self.adc_bits:
            return 0.0
        return 2.0 * self.adc_range / (2**self.adc_bits - 1) / self.position_sensor_gain

    @property
    def angle_quantum(self) -> float:
        """One ADC count on the angle channel [rad] (0 without quantisation)."""
        if not self.adc_bits:
            return 0.0
        return 2.0 * self.adc_range / (2**self.adc_bits - 1) / self.angle_sensor_gain


@dataclass(frozen=True, slots=True, kw_only=True)
class PneumaticParams:
    """The pneumatic actuator of docs/model.md §6: supply, E/P transducer, two 3/2 valves, cylinder.

    Used only when the actuator ``kind`` is ``pneumatic``. Symbols: A = π·bore²/4, C =
    ``valve_sonic_conductance``, b = ``valve_critical_ratio``, V_0 = dead volumes (port + tube),
    γ the heat capacity ratio and h the wall heat transfer of the chamber energy balance; n the
    force adapter's polytropic exponent (Richer & Hurmuzlu 2000). The stroke
    is 2·``half_stroke`` of the seesaw group. Values not in the paper are marked assumed; see
    ``docs/pneumatic.md`` for the reasoning.
    """

    atmospheric_pressure: float = _p(ATMOSPHERE, "Pa", "standard atmosphere", lo=0.0, lo_open=True)
    """Ambient (exhaust) pressure [Pa, absolute]."""
    supply_pressure_abs: float = _p(
        ATMOSPHERE + 6e5,
        "Pa",
        "6 bar gauge supply (Sec. 2.1, docs/model.md §3)",
        lo=0.0,
        lo_open=True,
    )
    """Supply pressure before the E/P transducer [Pa, absolute]; must exceed atmospheric."""
    regulator_gain: float = _p(
        0.9e5,
        "Pa/V",
        "assumed: 0-10 V -> 0-0.9 MPa E/P transducer",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """E/P transducer output pressure per volt [Pa/V, gauge]."""
    regulator_voltage: float = _p(
        5.0,
        "V",
        "assumed: 4.5 bar gauge, headroom below the supply",
        lo=0.0,
        hi=10.0,
        assumed=True,
    )
    """E/P transducer command [V], held constant."""
    regulator_time_constant: float = _p(
        0.05, "s", "assumed: typical E/P transducer response", lo=0.0, lo_open=True, assumed=True
    )
    """First-order lag of the transducer's output pressure [s]."""
    cylinder_bore: float = _p(
        0.016,
        "m",
        "assumed: 16 mm bore, about 120 N at 6 bar (docs/model.md §6)",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Cylinder bore [m]."""
    dead_volume_a: float = _p(
        1.0e-6,
        "m^3",
        "assumed: 1 cm^3 port and end-cap volume",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Dead volume of chamber A at the cylinder, tube excluded [m³]."""
    dead_volume_b: float = _p(
        1.0e-6,
        "m^3",
        "assumed: 1 cm^3 port and end-cap volume",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Dead volume of chamber B at the cylinder, tube excluded [m³]."""
    tube_length: float = _p(
        1.0, "m", "assumed: 1 m from valve to cylinder port", lo=0.0, assumed=True
    )
    """Length of each valve-to-cylinder tube [m]."""
    tube_inner_diameter: float = _p(
        0.004, "m", "assumed: 6 mm OD / 4 mm ID polyurethane tube", lo=0.0, assumed=True
    )
    """Inner diameter of the tubes [m]; their volume adds to the dead volumes."""
    sound_speed: float = _p(343.0, "m/s", "air at 20 degC", lo=0.0, lo_open=True)
    """Speed of sound in the tubes [m/s]; the transport delay is tube_length / sound_speed."""
    air_temperature: float = _p(293.15, "K", "ISO 6358 reference, 20 degC", lo=0.0, lo_open=True)
    """Supply, ambient and wall temperature [K]; the chambers start at it."""
    gas_constant: float = _p(287.0, "J/(kg*K)", "dry air", lo=0.0, lo_open=True)
    """Specific gas constant R [J/(kg·K)]."""
    heat_capacity_ratio: float = _p(1.4, "1", "dry air, c_p / c_v", lo=1.0, lo_open=True)
    """γ of the chamber energy balance."""
    wall_heat_transfer: float = _p(30.0, "W/(m^2*K)", "assumed: convection", lo=0.0, assumed=True)
    """h: heat transfer coefficient from the chamber and tube walls to the air [W/(m²·K)]."""
    heat_ratio_chamber: float = _p(1.0, "1", "design: isothermal, the chamber at rest", lo=1.0)
    """Polytropic exponent n of the force adapter's fixed-temperature chamber model."""
    valve_sonic_conductance: float = _p(
        1.0e-8,
        "m^3/(s*Pa)",
        "assumed: SMC VEF3121 class, ~1 dm^3/(s*bar) (effective area ~5 mm^2)",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """ISO 6358 sonic conductance C of a fully open valve path [m³/(s·Pa)]."""
    valve_critical_ratio: float = _p(
        0.3,
        "1",
        "assumed: typical spool valve, b in 0.2-0.5 (docs/model.md §6)",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """ISO 6358 critical pressure ratio b, in (0, 1)."""
    valve_laminar_ratio: float = _p(
        0.999,
        "1",
        "numerical regularisation: linear (laminar) flow above this ratio",
        lo=0.0,
        lo_open=True,
    )
    """Pressure ratio above which the flow goes linearly to zero (avoids the infinite slope of
    the subsonic formula at ratio 1); in (b, 1)."""
    valve_time_constant: float = _p(
        0.003,
        "s",
        "assumed: spool lag of a few ms (docs/model.md §6)",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """First-order spool lag [s]."""
    valve_dead_band: float = _p(
        0.08, "1", "assumed: 8 % spool overlap", lo=0.0, hi=0.9, assumed=True
    )
    """Spool dead band as a fraction of the spool stroke."""
    valve_leakage: float = _p(
        0.002,
        "1",
        "assumed: 0.2 % of C leaks to supply and exhaust when closed",
        lo=0.0,
        hi=0.5,
        assumed=True,
    )
    """Leakage conductance of each path as a fraction of ``valve_sonic_conductance``."""
    valve_voltage_max: float = _p(
        10.0, "V", "0-10 V valve input, within the board's +-10 V output", lo=0.0, lo_open=True
    )
    """Valve command range is [0, valve_voltage_max]; half of it is the closed centre."""
    adapter_time_constant: float = _p(
        0.01,
        "s",
        "design choice: pressure loop an order faster than the seesaw mode",
        lo=0.0,
        lo_open=True,
    )
    """Time constant the force-to-valve adapter asks of the chamber pressures [s]."""
    adapter_dead_band: float = _p(
        0.08, "1", "adapter's belief of valve_dead_band (mismatch studies)", lo=0.0, hi=0.9
    )
    """Dead band the adapter compensates (fraction of the spool stroke)."""
    adapter_smoothing: float = _p(
        3e-4,
        "1",
        "design choice: tiny openings stay in the dead band (no chatter); docs/pneumatic.md",
        lo=0.0,
        lo_open=True,
        hi=1.0,
    )
    """Opening below which the dead-band compensation is a line through zero (fraction)."""
    adapter_pressure_gain: float = _p(
        1.0, "1", "design choice: weight of measured pressure in the inner loop", lo=0.0, hi=1.0
    )
    """With pressure sensors: 1 uses the measured pressures, 0 the adapter's own model."""

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.supply_pressure_abs <= self.atmospheric_pressure:
            raise field_error(
                "supply_pressure_abs",
                self.supply_pressure_abs,
                f"a supply above atmospheric ({self.atmospheric_pressure:g} Pa) [Pa, absolute]",
                hint="supply_pressure_abs is absolute; 6 bar gauge is 701325 Pa",
            )
        if not 0.0 < self.valve_critical_ratio < 1.0:
            raise field_error(
                "valve_critical_ratio", self.valve_critical_ratio, "a ratio b in (0, 1)"
            )
        if not self.valve_critical_ratio < self.valve_laminar_ratio < 1.0:
            raise field_error(
                "valve_laminar_ratio",
                self.valve_laminar_ratio,
                f"a ratio in (valve_critical_ratio = {self.valve_critical_ratio:g}, 1)",
            )

    @property
    def piston_area(self) -> float:
        """A [m²]: piston area of the rodless cylinder (equal on both sides)."""
        return math.pi * self.cylinder_bore**2 / 4.0

    @property
    def tube_volume(self) -> float:
        """Volume of one tube [m³]."""
        return math.pi * self.tube_inner_diameter**2 / 4.0 * self.tube_length

    @property
    def tube_delay(self) -> float:
        """Transport delay of a tube [s]: L / c (about 2.9 ms per metre)."""
        return self.tube_length / self.sound_speed

    @property
    def regulated_pressure_abs(self) -> float:
        """Steady output of the E/P transducer [Pa, absolute], limited by the supply."""
        p = self.atmospheric_pressure + self.regulator_gain * self.regulator_voltage
        return min(p, self.supply_pressure_abs)


@dataclass(frozen=True, slots=True, kw_only=True)
class FrictionParams:
    """Seal friction of the cylinder and Coulomb friction of the seesaw pivot (LuGre).

    Both use the LuGre model (Canudas de Wit et al., 1995): a bristle state z with
    ż = v − σ0 |v| z / g(v), g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²) and friction
    F = σ0 z + σ1 exp(−(v/v_s)²) ż + σ2 v. Below breakaway the bristle deflects and holds the cart
    still without chattering; above it the cart slides. Defaults are zero (the ideal ``paper``
    rig); the ``pneumatic`` preset sets the values given in each field's source.
    """

    seal_coulomb_friction: float = _p(
        0.0,
        "N",
        "pneumatic preset: 0.1 N (assumed: the paper's cart slides 'frictionlessly')",
        lo=0.0,
        assumed=True,
    )
    """F_c: Coulomb (sliding) friction of the cylinder seals [N]."""
    seal_static_friction: float = _p(
        0.0,
        "N",
        "pneumatic preset: 0.15 N breakaway (assumed; see docs/pneumatic.md)",
        lo=0.0,
        assumed=True,
    )
    """F_s: breakaway (static) friction of the seals [N]; >= the Coulomb level."""
    seal_stribeck_velocity: float = _p(
        0.01, "m/s", "assumed: typical for pneumatic seals", lo=0.0, lo_open=True, assumed=True
    )
    """v_s: Stribeck velocity of the seals [m/s]."""
    seal_viscous_friction: float = _p(
        0.0, "N*s/m", "pneumatic preset: 0.5 N*s/m (assumed)", lo=0.0, assumed=True
    )
    """σ2: viscous friction of the seals [N·s/m]."""
    seal_bristle_stiffness: float = _p(
        1500.0,
        "N/m",
        "assumed: 0.1 mm pre-sliding displacement at the 0.15 N breakaway",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """σ0: bristle stiffness of the seal model [N/m]."""
    seal_bristle_damping: float = _p(
        12.0, "N*s/m", "assumed: damping ratio ~0.25 of the stuck cart", lo=0.0, assumed=True
    )
    """σ1: bristle damping of the seal model [N·s/m]."""
    pivot_coulomb_friction: float = _p(
        0.0, "N*m", "pneumatic preset: 0.005 N*m (assumed: ball bearings)", lo=0.0, assumed=True
    )
    """Coulomb friction torque of the pivot [N·m] (viscous pivot damping is ``pivot_damping``)."""
    pivot_static_friction: float = _p(
        0.0, "N*m", "pneumatic preset: 0.006 N*m (assumed)", lo=0.0, assumed=True
    )
    """Breakaway torque of the pivot [N·m]; >= the Coulomb level."""
    pivot_stribeck_velocity: float = _p(
        0.01, "rad/s", "assumed", lo=0.0, lo_open=True, assumed=True
    )
    """Stribeck velocity of the pivot [rad/s]."""
    pivot_bristle_stiffness: float = _p(
        60.0,
        "N*m/rad",
        "assumed: 1e-4 rad pre-sliding angle",
        lo=0.0,
        lo_open=True,
        assumed=True,
    )
    """Bristle stiffness of the pivot model [N·m/rad]."""
    pivot_bristle_damping: float = _p(
        0.5, "N*m*s/rad", "assumed: light damping of the stuck seesaw", lo=0.0, assumed=True
    )
    """Bristle damping of the pivot model [N·m·s/rad]."""
    bristle_rate_limit: float = _p(
        1e4,
        "1/s",
        "numerical: caps the LuGre relaxation rate for fixed-step RK4 (docs/pneumatic.md)",
        lo=0.0,
        lo_open=True,
    )
    """Largest relaxation rate σ0|v|/g of the bristle states [1/s] (0.1 ms time constant)."""

    def __post_init__(self) -> None:
        validate_fields(self)
        for part, unit in (("seal", "N"), ("pivot", "N*m")):
            fc = getattr(self, f"{part}_coulomb_friction")
            fs = getattr(self, f"{part}_static_friction")
            if fs < fc:
                raise field_error(
                    f"{part}_static_friction",
                    fs,
                    f"a breakaway level >= {part}_coulomb_friction = {fc:g} [{unit}]",
                )

    @property
    def has_seal_friction(self) -> bool:
        """Whether the seal model needs its bristle state."""
        return self.seal_static_friction > 0.0

    @property
    def has_pivot_friction(self) -> bool:
        """Whether the pivot model needs its bristle state."""
        return self.pivot_static_friction > 0.0

    @property
    def enabled(self) -> bool:
        """Whether any friction term is on (the bristle states exist then)."""
        return self.has_seal_friction or self.has_pivot_friction or self.seal_viscous_friction > 0


@dataclass(frozen=True, slots=True, kw_only=True)
class RigParams:
    """A whole rig configuration: the seesaw, its actuator, sensors, pneumatics and friction."""

    name: str = "custom"
    seesaw: SeesawParams = field(default_factory=SeesawParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    pneumatic: PneumaticParams = field(default_factory=PneumaticParams)
    friction: FrictionParams = field(default_factory=FrictionParams)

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
        hint = misplaced_unit(key, name, value)
        if hint:
            raise field_error(key, value, "a number", hint=hint)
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

PNEUMATIC = register_preset(
    RigParams(
        name="pneumatic",
        actuator=ActuatorParams(kind="pneumatic"),
        sensors=SensorParams(
            position_noise_std=2e-5,
            angle_noise_std=2e-5,
            adc_bits=12,
            position_offset_error=0.3e-3,
            angle_offset_error=0.05 * DEG,
            pressure_noise_std=500.0,
        ),
        pneumatic=PneumaticParams(),
        friction=FrictionParams(
            seal_coulomb_friction=0.1,
            seal_static_friction=0.15,
            seal_viscous_friction=0.5,
            pivot_coulomb_friction=0.005,
            pivot_static_friction=0.006,
        ),
    )
)
"""The realistic rig (docs/model.md §6): pneumatic actuator, seal and pivot friction, end stops,
12-bit sensors with noise and offsets. Every value not in the paper is assumed and documented in
``docs/pneumatic.md``."""
