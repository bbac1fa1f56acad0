r"""The pneumatic actuator of docs/model.md §6, written once as numba-compilable scalar math.

Circuit: a supply (6 bar gauge) feeds an electro-pneumatic pressure transducer (E/P, output
pressure proportional to its voltage, first-order lag). Its output feeds two 3/2-way proportional
valves, one per chamber of the rodless cylinder; each valve connects its chamber to the regulated
supply (spool > 0) or to exhaust (spool < 0).

Valve flow, ISO 6358, with sonic conductance C and critical pressure ratio b::

    q_m = C p_up ρ₀ √(T₀/T)                                  p_down/p_up <= b   (choked)
    q_m = C p_up ρ₀ √(T₀/T) √(1 − ((p_down/p_up − b)/(1 − b))²)                 (subsonic)

Both branches give the choked value at the ratio b, so the flow is continuous there. The subsonic
formula has an infinite slope at ratio 1, which would make the chamber equations infinitely stiff
near equilibrium; above ``valve_laminar_ratio`` (0.999) the flow goes linearly to zero instead,
a common regularisation (a short laminar region). Flow reverses when the pressures do.

Valve opening: the command voltage v ∈ [0, v_max] maps to a spool command c = (v − v_max/2) /
(v_max/2) ∈ [−1, 1] (saturated); the spool follows with a first-order lag (a state), and the
opening is the spool position beyond the dead band d, rescaled: o = sign(s)·max(0, |s| − d)/(1 − d).
Each path also leaks a fraction ε of C when closed: C_supply = C (ε + max(o, 0)),
C_exhaust = C (ε + max(−o, 0)).

Chambers: an open control volume of ideal gas with a temperature state, after the energy
equation from which Richer & Hurmuzlu (2000) derive their polytropic form (and the thermal model
of Carneiro & de Almeida (2007)). Mass and energy balances, with U = c_v m T = p V/(γ − 1)::

    ṁ = ṁ_in − ṁ_out
    ṗ = (γ R / V)(T_in ṁ_in − T ṁ_out) + (γ − 1) Q̇ / V − γ (p / V) V̇
    Ṫ = T (ṗ / p + V̇ / V − R T ṁ / (p V))        (from p V = m R T)
    Q̇ = h A_w (T_w − T)
    V_A = V_0A + A (L/2 + r),  V_B = V_0B + A (L/2 − r)

Inflow arrives at the supply (or ambient) temperature T_in, outflow leaves at the chamber's T.
A_w is the wetted wall: the two end faces, the barrel up to the piston and the tube. With h = 0
the chamber is adiabatic (γ for both charging and compression), with h → ∞ isothermal: the
α_in ≈ 1.4 and α_out ≈ 1.0 of Richer & Hurmuzlu are these two limits, fitted to pure charging and
pure discharging. Using both at once, as a fixed-temperature chamber does, makes a chamber with
through-flow lose 40 % more air than it receives; this model conserves mass and energy in any
mixture (tests/unit/test_pneumatics.py). V_0 is the port dead volume plus the tube volume.
Cylinder force ``A (p_A − p_B)``. The force adapter keeps the polytropic form as its own
fixed-temperature approximation (:func:`chamber_pressure_rate`).

Tube transport delay: the valves sit a tube length L_t away from the cylinder, and a change at the
valve reaches the chamber after L_t / c (2.9 ms per metre). It is modelled as a pure delay of the
valve command held in a ring buffer at sample level (:func:`delay_samples`), rounded to whole
samples: at 1 ms sampling the rounding error is at most 0.5 ms, small next to the spool lag and
the pressure time constants (tens of ms). A Padé state was rejected: its non-minimum-phase
response would briefly open the wrong path of the valve.

Parameter vector: :func:`pneumatic_vector` packs :class:`~cartseesaw.params.PneumaticParams`
into a block of the actuator vector ``pa``, at an offset ``o`` chosen by ``sim/model.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .params import PneumaticParams

RHO0 = 1.185
"""ISO 6358 reference density [kg/m³] at T₀."""
T0 = 293.15
"""ISO 6358 reference temperature [K]."""

# Layout of the pneumatic block (relative to its offset in ``pa``).
PN_AREA = 0
PN_V0A = 1
PN_V0B = 2
PN_HALF_LENGTH = 3
PN_P_ATM = 4
PN_P_SUPPLY = 5
PN_C = 6
PN_B = 7
PN_LAMINAR = 8
PN_TEMPERATURE = 9
PN_GAS_R = 10
PN_TAU_SPOOL = 11
PN_DEAD_BAND = 12
PN_LEAK = 13
PN_V_MAX = 14
PN_TAU_REG = 15
PN_REG_GAIN = 16
PN_GAMMA = 17
PN_HEAT = 18
PN_WALL_AREA0 = 19
PN_WALL_PER_M = 20
# Derived slots: constants of the equations computed once per rig (in Python, the same IEEE
# double the compiled code would compute), so the state-step divides by no parameter.
PN_SQRT_T_IN = 21
"""√(T₀/T) of the supply and ambient air, the temperature factor of every inflow."""
PN_INV_1MB = 22
"""1 / (1 − b)."""
PN_LAM_SLOPE = 23
"""√(1 − s_l²) / (1 − laminar_ratio), s_l = (laminar_ratio − b)/(1 − b): the laminar branch."""
PN_INV_1MDB = 24
"""1 / (1 − dead band)."""
PN_INV_TAU_SPOOL = 25
PN_INV_TAU_REG = 26
N_PNEUMATIC_PARAMS = 27

N_PNEUMATIC_STATES = 7
"""States appended after the mechanical ones: p_a, p_b [Pa abs], spool_a, spool_b [1], p_reg [Pa
abs], temp_a, temp_b [K]."""
PNEUMATIC_STATE_NAMES = ("p_a", "p_b", "spool_a", "spool_b", "p_reg", "temp_a", "temp_b")
PNEUMATIC_INPUT_NAMES = ("valve_a_volts", "valve_b_volts", "regulator_volts")
"""Inputs held over a sample: the two valve voltages and the E/P transducer voltage [V]."""

MIN_VOLUME_FRACTION = 1e-3
"""A chamber volume never goes below this fraction of its dead volume (end-stop penetration)."""


def pneumatic_vector(params: PneumaticParams, half_stroke: float) -> np.ndarray:
    """Pack :class:`PneumaticParams` (and the stroke) for the compiled code."""
    q = np.zeros(N_PNEUMATIC_PARAMS)
    q[PN_AREA] = params.piston_area
    q[PN_V0A] = params.dead_volume_a + params.tube_volume
    q[PN_V0B] = params.dead_volume_b + params.tube_volume
    q[PN_HALF_LENGTH] = half_stroke
    q[PN_P_ATM] = params.atmospheric_pressure
    q[PN_P_SUPPLY] = params.supply_pressure_abs
    q[PN_C] = params.valve_sonic_conductance
    q[PN_B] = params.valve_critical_ratio
    q[PN_LAMINAR] = params.valve_laminar_ratio
    q[PN_TEMPERATURE] = params.air_temperature
    q[PN_GAS_R] = params.gas_constant
    q[PN_TAU_SPOOL] = params.valve_time_constant
    q[PN_DEAD_BAND] = params.valve_dead_band
    q[PN_LEAK] = params.valve_leakage
    q[PN_V_MAX] = params.valve_voltage_max
    q[PN_TAU_REG] = params.regulator_time_constant
    q[PN_REG_GAIN] = params.regulator_gain
    q[PN_GAMMA] = params.heat_capacity_ratio
    q[PN_HEAT] = params.wall_heat_transfer
    # Wetted wall of a chamber: piston face and end cap, the tube, then the barrel up to the piston.
    tube_wall = math.pi * params.tube_inner_diameter * params.tube_length
    q[PN_WALL_AREA0] = 2.0 * params.piston_area + tube_wall
    q[PN_WALL_PER_M] = math.pi * params.cylinder_bore
    b = q[PN_B]
    # the compiled code's own arithmetic, run by Python: the same IEEE doubles
    q[PN_SQRT_T_IN], q[PN_INV_1MB], q[PN_LAM_SLOPE] = flow_constants.py_func(
        b, q[PN_LAMINAR], q[PN_TEMPERATURE]
    )
    q[PN_INV_1MDB] = 1.0 / (1.0 - q[PN_DEAD_BAND])
    q[PN_INV_TAU_SPOOL] = 1.0 / q[PN_TAU_SPOOL]
    q[PN_INV_TAU_REG] = 1.0 / q[PN_TAU_REG]
    return q


def delay_samples(params: PneumaticParams, dt: float) -> int:
    """The tube transport delay in whole samples of period ``dt`` (rounded to nearest)."""
    return int(round(params.tube_delay / dt))


# -- valve -----------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def flow_constants(b, laminar_ratio, temperature):
    """(√(T₀/T), 1/(1 − b), the laminar slope) of :func:`iso6358_core` for these parameters."""
    inv_1mb = 1.0 / (1.0 - b)
    s = (laminar_ratio - b) * inv_1mb
    return math.sqrt(T0 / temperature), inv_1mb, math.sqrt(1.0 - s * s) / (1.0 - laminar_ratio)


@njit(cache=True, inline="always")
def iso6358_core(p_up, p_down, conductance, b, inv_1mb, laminar_ratio, lam_slope, sqrt_t):
    """:func:`iso6358_flow` with its constants given (:func:`flow_constants`).

    ``sqrt_t`` is √(T₀/T) of the upstream air; ``inv_1mb`` and ``lam_slope`` depend on the valve
    only, so the state-step reads them from the parameter vector instead of dividing.
    """
    if p_up <= p_down or p_up <= 0.0 or conductance <= 0.0:
        return 0.0
    choked = conductance * p_up * RHO0 * sqrt_t
    ratio = p_down / p_up
    if ratio <= b:
        return choked
    if ratio > laminar_ratio:
        return choked * lam_slope * (1.0 - ratio)
    s = (ratio - b) * inv_1mb
    return choked * math.sqrt(1.0 - s * s)


@njit(cache=True, inline="always")
def iso6358_flow(p_up, p_down, conductance, b, laminar_ratio, temperature):
    """ISO 6358 mass flow [kg/s] from ``p_up`` to ``p_down`` (>= 0; 0 unless p_up > p_down).

    Choked below the critical ratio ``b``, subsonic above it, and linear to zero above
    ``laminar_ratio``. ``conductance`` is the sonic conductance C [m³/(s·Pa)] of the path.
    """
    sqrt_t, inv_1mb, lam_slope = flow_constants(b, laminar_ratio, temperature)
    return iso6358_core(p_up, p_down, conductance, b, inv_1mb, laminar_ratio, lam_slope, sqrt_t)


@njit(cache=True, inline="always")
def signed_flow(p1, p2, conductance, b, laminar_ratio, temperature):
    """Mass flow [kg/s] from port 1 to port 2, negative when it runs the other way."""
    if p1 >= p2:
        return iso6358_flow(p1, p2, conductance, b, laminar_ratio, temperature)
    return -iso6358_flow(p2, p1, conductance, b, laminar_ratio, temperature)


@njit(cache=True, inline="always")
def spool_command(volts, v_max):
    """Normalised spool command c ∈ [−1, 1] for a valve voltage (saturated at the range)."""
    half = 0.5 * v_max
    c = (volts - half) / half
    if c > 1.0:
        return 1.0
    if c < -1.0:
        return -1.0
    return c


@njit(cache=True, inline="always")
def opening_core(spool, dead_band, inv_1mdb):
    """:func:`valve_opening` with 1 / (1 − dead band) given."""
    a = abs(spool)
    if a <= dead_band:
        return 0.0
    o = (a - dead_band) * inv_1mdb
    if o > 1.0:
        o = 1.0
    return o if spool > 0.0 else -o


@njit(cache=True, inline="always")
def valve_opening(spool, dead_band):
    """Effective opening o ∈ [−1, 1] of a spool position, after the dead band."""
    return opening_core(spool, dead_band, 1.0 / (1.0 - dead_band))


@njit(cache=True, inline="always")
def lag_rate(value, target, inv_tau):
    """d(value)/dt of a first-order lag towards ``target``, 1/τ given."""
    return (target - value) * inv_tau


@njit(cache=True, inline="always")
def spool_rate(spool, command, tau):
    """ds/dt of the first-order spool lag towards the (saturated) command."""
    return lag_rate(spool, command, 1.0 / tau)


@njit(cache=True, inline="always")
def flows_core(p, p_supply, p_atm, opening, conductance, leak, b, flow_k, sqrt_t_in, sqrt_t_out):
    """:func:`valve_flows` with its constants given.

    ``flow_k`` is (1/(1 − b), laminar_ratio, laminar slope) of :func:`flow_constants`;
    ``sqrt_t_in`` and ``sqrt_t_out`` the factors √(T₀/T) of the air flowing in and out.
    """
    inv_1mb, lam, lam_slope = flow_k
    c_sup = conductance * (leak + (opening if opening > 0.0 else 0.0))
    c_exh = conductance * (leak + (-opening if opening < 0.0 else 0.0))
    m_in = 0.0
    m_out = 0.0
    if p_supply >= p:
        m_in += iso6358_core(p_supply, p, c_sup, b, inv_1mb, lam, lam_slope, sqrt_t_in)
    else:
        m_out += iso6358_core(p, p_supply, c_sup, b, inv_1mb, lam, lam_slope, sqrt_t_out)
    if p >= p_atm:
        m_out += iso6358_core(p, p_atm, c_exh, b, inv_1mb, lam, lam_slope, sqrt_t_out)
    else:
        m_in += iso6358_core(p_atm, p, c_exh, b, inv_1mb, lam, lam_slope, sqrt_t_in)
    return m_in, m_out


@njit(cache=True, inline="always")
def valve_flows(
    p, p_supply, p_atm, opening, conductance, leak, b, laminar_ratio, temp_in, temp_chamber
):
    """(ṁ_in, ṁ_out) [kg/s] of a chamber at pressure ``p`` through its 3/2 valve.

    The supply path has conductance C (ε + max(o, 0)), the exhaust path C (ε + max(−o, 0)). Each
    path's flow may reverse (a chamber above supply pushes air back), and the reversed part
    counts as outflow or inflow, so both returned values are >= 0. Air flowing in comes at
    ``temp_in`` (supply and ambient), air flowing out at ``temp_chamber`` [K]; ISO 6358 takes the
    upstream temperature.
    """
    sqrt_t_in, inv_1mb, lam_slope = flow_constants(b, laminar_ratio, temp_in)
    return flows_core(
        p, p_supply, p_atm, opening, conductance, leak, b, (inv_1mb, laminar_ratio, lam_slope),
        sqrt_t_in, math.sqrt(T0 / temp_chamber),
    )  # fmt: skip


# -- chambers and cylinder -------------------------------------------------------------------
@njit(cache=True, inline="always")
def chamber_pressure_rate(p, volume, volume_rate, m_in, m_out, gas_r, temperature, a_in, a_out, a):
    """ṗ [Pa/s] of a fixed-temperature chamber, the polytropic form of Richer & Hurmuzlu (2000).

    ṗ = (R T / V)(α_in ṁ_in − α_out ṁ_out) − α (p / V) V̇. The force adapter's own model uses
    it to invert the valve; the simulated rig uses :func:`chamber_rates`, which conserves mass
    and energy when air flows in and out at once.
    """
    return (
        gas_r * temperature / volume * (a_in * m_in - a_out * m_out) - a * p / volume * volume_rate
    )


@njit(cache=True, inline="always")
def chamber_rates(p, temp, volume, volume_rate, m_in, m_out, temp_in, heat_in, gas_r, gamma):
    """(ṗ [Pa/s], Ṫ [K/s]) of a chamber: its mass and energy balance (module docstring).

    ``heat_in`` is the heat flow from the wall into the air [W].
    """
    inv_v = 1.0 / volume
    dp = (
        gamma * gas_r * (temp_in * m_in - temp * m_out)
        + (gamma - 1.0) * heat_in
        - gamma * p * volume_rate
    ) * inv_v
    dtemp = temp * ((dp - gas_r * temp * (m_in - m_out) * inv_v) / p + volume_rate * inv_v)
    return dp, dtemp


@njit(cache=True, inline="always")
def wall_heat_flow(temp, wall_temp, h, wall_area):
    """Heat flow [W] from the wall at ``wall_temp`` into air at ``temp``: h A_w (T_w − T)."""
    return h * wall_area * (wall_temp - temp)


@njit(cache=True, inline="always")
def chamber_volumes(r, area, v0a, v0b, half_length):
    """(V_A, V_B) [m³] at cart position ``r``; V_A grows as the cart moves right."""
    va = v0a + area * (half_length + r)
    vb = v0b + area * (half_length - r)
    va_min = MIN_VOLUME_FRACTION * v0a
    vb_min = MIN_VOLUME_FRACTION * v0b
    return (va if va > va_min else va_min), (vb if vb > vb_min else vb_min)


@njit(cache=True, inline="always")
def cylinder_force(p_a, p_b, area):
    """Cylinder force on the cart [N], positive to the right: A (p_A − p_B)."""
    return area * (p_a - p_b)


@njit(cache=True, inline="always")
def chamber_mass(p, volume, gas_r, temperature):
    """Air mass [kg] of a chamber at pressure ``p`` and temperature ``temperature``."""
    return p * volume / (gas_r * temperature)


@njit(cache=True, inline="always")
def regulator_target(volts, gain, p_atm, p_supply):
    """Steady output [Pa abs] of the E/P transducer for a command, within [p_atm, p_supply]."""
    p = p_atm + gain * volts
    if p > p_supply:
        return p_supply
    if p < p_atm:
        return p_atm
    return p


@njit(cache=True, inline="always")
def pneumatic_inputs(v_a, v_b, v_reg, q, o):
    """(spool command A, spool command B, transducer target [Pa abs]) of the held voltages.

    They depend on the input only, so an integrator computes them once per sample and hands
    them to every stage of :func:`pneumatic_state_rates`.
    """
    v_max = q[o + PN_V_MAX]
    target = regulator_target(v_reg, q[o + PN_REG_GAIN], q[o + PN_P_ATM], q[o + PN_P_SUPPLY])
    return spool_command(v_a, v_max), spool_command(v_b, v_max), target


@njit(cache=True, inline="always")
def pneumatic_state_rates(
    r, r_dot, p_a, p_b, s_a, s_b, p_reg, t_a, t_b, cmd_a, cmd_b, target, q, o
):
    """:func:`pneumatic_rates` for the inputs of :func:`pneumatic_inputs`."""
    area = q[o + PN_AREA]
    half = q[o + PN_HALF_LENGTH]
    va, vb = chamber_volumes(r, area, q[o + PN_V0A], q[o + PN_V0B], half)
    p_atm = q[o + PN_P_ATM]
    c = q[o + PN_C]
    b = q[o + PN_B]
    flow_k = (q[o + PN_INV_1MB], q[o + PN_LAMINAR], q[o + PN_LAM_SLOPE])
    sqrt_in = q[o + PN_SQRT_T_IN]
    temp = q[o + PN_TEMPERATURE]
    leak = q[o + PN_LEAK]
    db = q[o + PN_DEAD_BAND]
    inv_1mdb = q[o + PN_INV_1MDB]
    gas_r = q[o + PN_GAS_R]
    gamma = q[o + PN_GAMMA]
    h = q[o + PN_HEAT]
    wall0 = q[o + PN_WALL_AREA0]
    per_m = q[o + PN_WALL_PER_M]
    supply = p_reg
    if supply < p_atm:
        supply = p_atm
    barrel_a = half + r if half + r > 0.0 else 0.0
    barrel_b = half - r if half - r > 0.0 else 0.0
    m_in, m_out = flows_core(
        p_a, supply, p_atm, opening_core(s_a, db, inv_1mdb), c, leak, b, flow_k, sqrt_in,
        math.sqrt(T0 / t_a),
    )  # fmt: skip
    heat = wall_heat_flow(t_a, temp, h, wall0 + per_m * barrel_a)
    dp_a, dt_a = chamber_rates(p_a, t_a, va, area * r_dot, m_in, m_out, temp, heat, gas_r, gamma)
    m_in, m_out = flows_core(
        p_b, supply, p_atm, opening_core(s_b, db, inv_1mdb), c, leak, b, flow_k, sqrt_in,
        math.sqrt(T0 / t_b),
    )  # fmt: skip
    heat = wall_heat_flow(t_b, temp, h, wall0 + per_m * barrel_b)
    dp_b, dt_b = chamber_rates(p_b, t_b, vb, -area * r_dot, m_in, m_out, temp, heat, gas_r, gamma)
    inv_tau_s = q[o + PN_INV_TAU_SPOOL]
    ds_a = lag_rate(s_a, cmd_a, inv_tau_s)
    ds_b = lag_rate(s_b, cmd_b, inv_tau_s)
    dp_reg = lag_rate(p_reg, target, q[o + PN_INV_TAU_REG])
    return dp_a, dp_b, ds_a, ds_b, dp_reg, dt_a, dt_b


@njit(cache=True, inline="always")
def pneumatic_rates(r, r_dot, p_a, p_b, s_a, s_b, p_reg, t_a, t_b, v_a, v_b, v_reg, q, o):
    """Time derivatives of (p_a, p_b, spool_a, spool_b, p_reg, temp_a, temp_b) for ``q`` at ``o``.

    ``v_a``, ``v_b`` are the valve voltages and ``v_reg`` the transducer voltage (after the tube
    delay), held over the sample.
    """
    cmd_a, cmd_b, target = pneumatic_inputs(v_a, v_b, v_reg, q, o)
    return pneumatic_state_rates(
        r, r_dot, p_a, p_b, s_a, s_b, p_reg, t_a, t_b, cmd_a, cmd_b, target, q, o
    )


def balance_pressure(params: PneumaticParams, supply: float) -> float:
    """Pressure [Pa abs] at which a still chamber with its valve centred stays put.

    The closed valve's leakage in and out balance as masses, ṁ_in = ṁ_out, with the chamber at
    the supply temperature (then the energy balance holds too: the enthalpy in equals the
    enthalpy out and the wall exchanges no heat). With zero leakage any pressure holds and the
    midpoint of supply and atmosphere is returned.
    """
    from scipy.optimize import brentq

    p_atm = params.atmospheric_pressure
    if params.valve_leakage == 0.0:
        return 0.5 * (supply + p_atm)
    temp = params.air_temperature

    def net(p: float) -> float:
        m_in, m_out = valve_flows(
            p,
            supply,
            p_atm,
            0.0,
            params.valve_sonic_conductance,
            params.valve_leakage,
            params.valve_critical_ratio,
            params.valve_laminar_ratio,
            temp,
            temp,
        )
        return m_in - m_out

    return float(brentq(net, p_atm, supply, xtol=1e-6))
