"""Physics of the pneumatic actuator (issue 4): flows, chambers, force, sub-step convergence."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.params import PNEUMATIC, PneumaticParams, with_overrides
from cartseesaw.pneumatics import (
    balance_pressure,
    iso6358_flow,
    pneumatic_rates,
    signed_flow,
    valve_opening,
)
from cartseesaw.sim import build_model
from cartseesaw.sim.model import ACTUATOR, advance
from cartseesaw.timing import default_n_sub
from tests.tolerances import (
    CLOSED_CHAMBER_RTOL,
    FLOW_CONTINUITY_RTOL,
    FORCE_HOLD_RTOL,
    MASS_BALANCE_RTOL,
    PRESSURE_BOUND_PA,
    SUBSTEP_ACCURACY_PA,
    SUBSTEP_CONVERGENCE_ORDER_MIN,
)

PN = PneumaticParams()
C, B, LAM, T = PN.valve_sonic_conductance, PN.valve_critical_ratio, PN.valve_laminar_ratio, 293.15
OPEN_A = (10.0, 0.0)  # valve A to supply, valve B to exhaust [V]
CLOSED = (5.0, 5.0)


def run_open_loop(model, volts, x0, duration, n_sub=10, dt=1e-3, disturbance=None):
    """Advance the rig sample by sample with scripted valve voltages volts(t) -> (v_a, v_b)."""
    x = model.initial_state(np.asarray(x0, dtype=float))
    times, values = (disturbance or Disturbance()).schedule()
    n = int(round(duration / dt))
    xs = np.empty((n + 1, x.size))
    xs[0] = x
    for k in range(n):
        v_a, v_b = volts(k * dt)
        u = np.array([v_a, v_b, model.rig.pneumatic.regulator_voltage])
        x = advance(x, u, k * dt, dt, n_sub, model.pp, model.pa, times, values)
        xs[k + 1] = x
    return xs


def test_choked_and_subsonic_branches_meet_at_the_critical_ratio():
    p_up = 6e5
    below = iso6358_flow(p_up, p_up * B * (1 - 1e-9), C, B, LAM, T)
    above = iso6358_flow(p_up, p_up * B * (1 + 1e-9), C, B, LAM, T)
    assert_allclose(above, below, rtol=FLOW_CONTINUITY_RTOL)
    lam_lo = iso6358_flow(p_up, p_up * LAM * (1 - 1e-12), C, B, LAM, T)
    lam_hi = iso6358_flow(p_up, p_up * LAM * (1 + 1e-12), C, B, LAM, T)
    assert_allclose(lam_hi, lam_lo, rtol=FLOW_CONTINUITY_RTOL)
    # Choked flow is C p ρ0: independent of the downstream pressure.
    assert iso6358_flow(p_up, 1e5, C, B, LAM, T) == pytest.approx(C * p_up * 1.185)


def test_flow_vanishes_at_equal_pressures_and_reverses():
    assert iso6358_flow(5e5, 5e5, C, B, LAM, T) == 0.0
    assert signed_flow(4e5, 5e5, C, B, LAM, T) == -signed_flow(5e5, 4e5, C, B, LAM, T) < 0
    ratios = np.linspace(0.0, 1.0, 2001)
    q = np.array([iso6358_flow(1e5, 1e5 * r, C, B, LAM, T) for r in ratios])
    assert np.all(np.diff(q) <= 1e-18)  # never increases as the pressure difference shrinks


def test_dead_band_and_saturation_of_the_opening():
    assert valve_opening(0.079, 0.08) == 0.0
    assert valve_opening(-0.079, 0.08) == 0.0
    assert valve_opening(1.0, 0.08) == 1.0
    assert valve_opening(-1.0, 0.08) == -1.0
    assert valve_opening(0.54, 0.08) == pytest.approx(0.5)


def test_pressures_stay_between_atmosphere_and_supply():
    # Bang-bang: fill A, empty B, then the reverse, so both chambers reach both limits. A heavy
    # cart without gravity keeps the motion slow: a chamber that expands faster than air can flow
    # in does dip below atmosphere, physically (see the next test).
    model = build_model(with_overrides(PNEUMATIC, {"cart_mass": 1e4, "gravity": 0.0}))
    xs = run_open_loop(
        model,
        lambda t: OPEN_A if (t % 0.4) < 0.2 else (0.0, 10.0),
        [0.0, 0, 0, 0],
        1.2,
    )
    p = xs[:, 4:6]
    p_atm = PNEUMATIC.pneumatic.atmospheric_pressure
    p_sup = PNEUMATIC.pneumatic.regulated_pressure_abs
    assert p.min() >= p_atm - PRESSURE_BOUND_PA
    assert p.max() <= p_sup + PRESSURE_BOUND_PA
    assert p.max() > p_sup - 0.05e5 and p.min() < p_atm + 0.05e5  # the limits were reached


def test_violent_motion_recovers_through_reverse_flow():
    # The same bang-bang on the real cart throws it across the stroke at metres per second. The
    # expanding chamber dips below atmosphere and the valve then draws air back in from the
    # exhaust (and pushes it back to supply on the other side); the pressures return to the
    # bounds and nothing diverges.
    model = build_model(PNEUMATIC)
    xs = run_open_loop(
        model, lambda t: OPEN_A if (t % 0.4) < 0.2 else (0.0, 10.0), [0.0, 0, 0, 0], 1.2
    )
    assert np.all(np.isfinite(xs))
    assert np.abs(xs[:, 1]).max() > 1.0
    p_atm = PNEUMATIC.pneumatic.atmospheric_pressure
    assert xs[:, 4:6].min() < p_atm  # the dip is real ...
    assert xs[-1, 4:6].min() > p_atm - PRESSURE_BOUND_PA  # ... and recovers


def closed_rig(h=PN.wall_heat_transfer):
    return with_overrides(
        PNEUMATIC,
        {
            "valve_leakage": 0.0,
            "wall_heat_transfer": h,
            "seal_coulomb_friction": 0.0,
            "seal_static_friction": 0.0,
            "seal_viscous_friction": 0.0,
            "pivot_coulomb_friction": 0.0,
            "pivot_static_friction": 0.0,
        },
    )


def chamber_volumes_of(model, xs):
    pn = model.rig.pneumatic
    area, half = pn.piston_area, model.rig.seesaw.half_stroke
    va = pn.dead_volume_a + pn.tube_volume + area * (half + xs[:, 0])
    vb = pn.dead_volume_b + pn.tube_volume + area * (half - xs[:, 0])
    return va, vb


@pytest.mark.parametrize("h", [0.0, 30.0])
def test_closed_chamber_conserves_mass(h):
    # Valves closed, no leakage, the cart pushed back and forth: the air mass p V / (R T) of each
    # chamber stays put; without heat exchange (h = 0) the chamber is adiabatic, p V^γ = const.
    model = build_model(closed_rig(h))
    push = Disturbance(
        tuple(Pulse(channel="cart_force", start=0.1 * i, value=(-1) ** i * 2.0) for i in range(10))
    )
    xs = run_open_loop(model, lambda t: CLOSED, [0.0, 0, 0, 0], 1.0, disturbance=push)
    pn = model.rig.pneumatic
    va, vb = chamber_volumes_of(model, xs)
    assert np.ptp(xs[:, 0]) > 1e-3  # the cart really moved
    for p, v, temp in ((xs[:, 4], va, xs[:, 9]), (xs[:, 5], vb, xs[:, 10])):
        assert np.ptp(temp) > 0.1  # compression heats the air
        mass = p * v / (pn.gas_constant * temp)
        assert_allclose(mass, mass[0], rtol=CLOSED_CHAMBER_RTOL)
        if h == 0.0:
            invariant = p * v**pn.heat_capacity_ratio
            assert_allclose(invariant, invariant[0], rtol=CLOSED_CHAMBER_RTOL)


def test_closed_valves_give_zero_pressure_rate_at_rest():
    model = build_model(closed_rig())
    rates = pneumatic_rates(
        0.03, 0.0, 5e5, 3e5, 0.0, 0.0, 5.5e5, T, T, 5.0, 5.0, 5.0, model.pa, ACTUATOR.pneumatic
    )
    assert rates[0] == 0.0 and rates[1] == 0.0
    assert rates[5] == 0.0 and rates[6] == 0.0


def step_response(rig, x0_r=0.12, hold=None):
    """Open A / exhaust B from rest with the cart at the stop, optionally closing at ``hold``."""
    model = build_model(rig)

    def volts(t):
        return CLOSED if hold is not None and t >= hold else OPEN_A

    xs = run_open_loop(model, volts, [x0_r, 0, 0, 0], 0.6)
    force = rig.pneumatic.piston_area * (xs[:, 4] - xs[:, 5])
    return xs, force


def test_force_holds_with_valves_closed():
    rig = with_overrides(closed_rig(0.0), {"spring_stiffness": 50.0})
    xs, force = step_response(rig, hold=0.03)
    settled = force[100:]  # from 0.1 s, after the cart has come to rest against the stop
    assert abs(force[30]) > 5.0
    assert_allclose(settled, settled[0], rtol=FORCE_HOLD_RTOL)


def test_valve_step_gives_force_rise_time_of_tens_of_ms():
    rig = with_overrides(PNEUMATIC, {"spring_stiffness": 50.0})
    _, force = step_response(rig)
    final = force[-1]
    t10 = np.argmax(force >= 0.1 * final) * 1e-3
    t90 = np.argmax(force >= 0.9 * final) * 1e-3
    rise = t90 - t10
    assert final > 50.0  # most of A (p_reg - p_atm) = 90 N
    assert 0.01 <= rise <= 0.1, rise


def test_balance_pressure_is_an_equilibrium():
    model = build_model(PNEUMATIC)
    x = model.initial_state(np.zeros(4))
    rates = pneumatic_rates(
        0.0, 0.0, *x[4:11], 5.0, 5.0, PN.regulator_voltage, model.pa, ACTUATOR.pneumatic
    )
    assert_allclose(rates, 0.0, atol=1e-6)
    assert PN.atmospheric_pressure < balance_pressure(PN, PN.regulated_pressure_abs) < 5.6e5


def leak_flows(pn, p, supply, opening, temp_chamber):
    from cartseesaw.pneumatics import valve_flows

    return valve_flows(
        p,
        supply,
        pn.atmospheric_pressure,
        opening,
        pn.valve_sonic_conductance,
        pn.valve_leakage,
        pn.valve_critical_ratio,
        pn.valve_laminar_ratio,
        pn.air_temperature,
        temp_chamber,
    )


def test_resting_chamber_balances_mass_and_energy():
    # At rest with the valve centred air leaks in from supply and out to exhaust at once. Where
    # the chamber rests, the two mass flows are equal (not α_in ṁ_in = α_out ṁ_out, which
    # loses 40 % more air than it receives) and the enthalpy in equals the enthalpy out.
    supply = PN.regulated_pressure_abs
    p0 = balance_pressure(PN, supply)
    m_in, m_out = leak_flows(PN, p0, supply, 0.0, T)
    assert m_in > 0.0
    assert_allclose(m_in, m_out, rtol=MASS_BALANCE_RTOL)
    cp = PN.gas_constant * PN.heat_capacity_ratio / (PN.heat_capacity_ratio - 1.0)
    assert_allclose(cp * T * m_in, cp * T * m_out, rtol=MASS_BALANCE_RTOL)
    # p0 is a stable rest: a still chamber at the wall temperature above it loses pressure,
    # below it gains; the old α-weighted balance (about 13 % higher) is no rest.
    model = build_model(PNEUMATIC)
    x = model.initial_state(np.zeros(4))
    for dp, sign in ((0.3e5, -1.0), (-0.3e5, 1.0)):
        rates = pneumatic_rates(
            0.0,
            0.0,
            p0 + dp,
            p0,
            0.0,
            0.0,
            supply,
            T,
            T,
            5.0,
            5.0,
            PN.regulator_voltage,
            model.pa,
            ACTUATOR.pneumatic,
        )
        assert sign * rates[0] > 0.0 and rates[1] == pytest.approx(0.0, abs=1e-6)
    assert x[4] == p0


def test_substep_convergence():
    """The pneumatic rig converges in n_sub, and its default n_sub is accurate to 10 Pa."""
    model = build_model(PNEUMATIC)

    def volts(t):  # spools sweep through the dead band both ways; the cart reaches ~1 m/s
        s = math.sin(2 * math.pi * 2 * t)
        return (5.0 + s, 5.0 - s)

    ref = run_open_loop(model, volts, [0.0, 0, 0, 0], 0.5, n_sub=320)
    steps = [4, 8, 10, 20, 40]
    errs = []
    for n_sub in steps:
        xs = run_open_loop(model, volts, [0.0, 0, 0, 0], 0.5, n_sub=n_sub)
        errs.append(np.max(np.abs(xs[:, 4:6] - ref[:, 4:6])))
    order = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert np.abs(ref[:, 1]).max() > 0.5
    assert order > SUBSTEP_CONVERGENCE_ORDER_MIN, (errs, order)
    assert errs[steps.index(default_n_sub(PNEUMATIC))] < SUBSTEP_ACCURACY_PA, errs


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"supply_pressure_abs": 0.5e5}, "supply_pressure_abs: got 50000.0, expected a supply"),
        ({"cylinder_bore": 0.0}, r"cylinder_bore: got 0.0, expected a finite number > 0"),
        ({"valve_critical_ratio": 1.2}, "valve_critical_ratio: got 1.2"),
        ({"valve_critical_ratio": 0.0}, "valve_critical_ratio: got 0.0"),
        ({"seal_coulomb_friction": -1.0}, "seal_coulomb_friction: got -1.0"),
        ({"pivot_static_friction": -0.1}, "pivot_static_friction: got -0.1"),
        ({"seal_static_friction": 0.05}, "seal_static_friction: got 0.05, expected a breakaway"),
        ({"position_noise_std": math.nan}, "position_noise_std: got nan"),
        ({"pressure_noise_std": math.inf}, "pressure_noise_std: got inf"),
        ({"adc_bits": 12.5}, "adc_bits: got 12.5"),
    ],
)
def test_bad_physical_parameters_are_rejected(overrides, match):
    with pytest.raises(ValueError, match=match):
        with_overrides(PNEUMATIC, overrides)


def test_supply_in_bar_via_suffix():
    rig = with_overrides(PNEUMATIC, {"supply_pressure_abs_bar": 8.0})
    assert rig.pneumatic.supply_pressure_abs == 8e5


def test_chamber_balances_mass_and_energy_in_through_flow():
    # Leaky valves (air flows in and out at once), a moving piston and wall heat exchange: the
    # air mass p V / (R T) changes by the integral of the net valve flow, and the internal energy
    # p V / (γ − 1) by the enthalpy flows, the wall heat and the piston work.
    rig = with_overrides(closed_rig(), {"valve_leakage": 0.01, "gravity": 0.0})
    model = build_model(rig)
    pn = rig.pneumatic
    gamma, gas_r = pn.heat_capacity_ratio, pn.gas_constant
    cp = gas_r * gamma / (gamma - 1.0)

    def volts(t):
        return (
            5.0 + 2.0 * math.sin(2 * math.pi * 4 * t),
            5.0 - 1.5 * math.sin(2 * math.pi * 3 * t),
        )

    dt = 1e-4
    xs = run_open_loop(model, volts, [0.0, 0, 0, 0], 0.3, n_sub=1, dt=dt)
    area, half = pn.piston_area, rig.seesaw.half_stroke
    assert np.ptp(xs[:, 0]) > 1e-3  # the piston moved
    wall0 = 2 * area + math.pi * pn.tube_inner_diameter * pn.tube_length
    for i_p, sign, v0 in ((4, 1.0, pn.dead_volume_a), (5, -1.0, pn.dead_volume_b)):
        volume = v0 + pn.tube_volume + area * (half + sign * xs[:, 0])
        temp = xs[:, i_p + 5]
        mass = xs[:, i_p] * volume / (gas_r * temp)
        energy = xs[:, i_p] * volume / (gamma - 1.0)
        net = np.empty(len(xs))
        power = np.empty(len(xs))
        for k, x in enumerate(xs):
            m_in, m_out = leak_flows(
                pn, x[i_p], x[8], valve_opening(x[i_p + 2], pn.valve_dead_band), x[i_p + 5]
            )
            wall = wall0 + math.pi * pn.cylinder_bore * (half + sign * x[0])
            heat = pn.wall_heat_transfer * wall * (T - x[i_p + 5])
            work = x[i_p] * sign * area * x[1]
            net[k] = m_in - m_out
            power[k] = cp * (T * m_in - x[i_p + 5] * m_out) + heat - work
        for stock, rate in ((mass, net), (energy, power)):
            delivered = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
            change = stock - stock[0]
            assert np.abs(change).max() > 0.0  # air and energy really flowed
            assert_allclose(change, delivered, atol=MASS_BALANCE_RTOL * np.abs(change).max())


OTHER_VALVE = with_overrides(
    PNEUMATIC,
    {"valve_critical_ratio": 0.45, "valve_laminar_ratio": 0.99, "air_temperature": 310.0,
     "valve_dead_band": 0.15, "valve_time_constant": 0.007, "regulator_time_constant": 0.03},
)  # fmt: skip


@pytest.mark.parametrize("rig", [PNEUMATIC, OTHER_VALVE], ids=["preset", "other valve"])
def test_state_step_reads_constants_that_give_the_public_functions_doubles(rig):
    # The state-step reads 1/(1-b), the laminar slope, sqrt(T0/T), 1/(1-d), 1/tau from derived
    # slots of pa (computed once per rig); the public functions compute them per call. Both must
    # give the same doubles, over both flow directions, both branches and the laminar end.
    from cartseesaw.pneumatics import (
        PN_INV_1MB,
        PN_INV_1MDB,
        PN_INV_TAU_REG,
        PN_INV_TAU_SPOOL,
        PN_LAM_SLOPE,
        PN_SQRT_T_IN,
        T0,
        flows_core,
        opening_core,
        spool_rate,
        valve_flows,
    )

    pn = rig.pneumatic
    q = build_model(rig).pa[ACTUATOR.pneumatic :]
    assert q[PN_INV_TAU_SPOOL] == 1.0 / pn.valve_time_constant
    assert q[PN_INV_TAU_REG] == 1.0 / pn.regulator_time_constant
    flow_k = (q[PN_INV_1MB], pn.valve_laminar_ratio, q[PN_LAM_SLOPE])
    p_sup, p_atm = pn.supply_pressure_abs, pn.atmospheric_pressure
    ratios = np.concatenate([np.linspace(0.05, 1.0, 400), 1.0 - np.geomspace(1e-6, 2e-2, 50)])
    for p in np.concatenate([p_sup * ratios, p_atm / ratios, [p_sup, p_atm]]):
        for opening in (-1.0, -0.3, 0.0, 0.2, 1.0):
            for t_chamber in (250.0, pn.air_temperature, 340.0):
                valve = (p, p_sup, p_atm, opening, pn.valve_sonic_conductance, pn.valve_leakage,
                         pn.valve_critical_ratio)  # fmt: skip
                want = valve_flows(*valve, pn.valve_laminar_ratio, pn.air_temperature, t_chamber)
                got = flows_core(*valve, flow_k, q[PN_SQRT_T_IN], math.sqrt(T0 / t_chamber))
                assert got == want, (p, opening, t_chamber)
    for spool in np.linspace(-1.2, 1.2, 241):
        assert opening_core(spool, pn.valve_dead_band, q[PN_INV_1MDB]) == valve_opening(
            spool, pn.valve_dead_band
        )
        assert spool_rate(spool, 0.3, pn.valve_time_constant) == (0.3 - spool) * (
            1.0 / pn.valve_time_constant
        )
