r"""The force-to-valve adapter: a controller's force command becomes valve voltages.

The paper's controllers command a force; the rig's actuator takes two valve voltages (and the E/P
transducer voltage, held constant). The 3/2 proportional valves meter *flow*, so force is the
integral of what they do: no static map from voltage to force exists. The adapter therefore
inverts the model (docs/model.md §6) each sample:

1. Target pressures: Δp* = F*/A around the common-mode pressure p_m at which the closed valves'
   leakage balances, p_A* = p_m + Δp*/2, p_B* = p_m − Δp*/2, shifted (keeping Δp*) to stay within
   [p_atm, p_reg]. Δp* is limited to 95 % of the feasible span.
2. Desired rates ṗ* = (p* − p̂)/τ_f, τ_f = ``adapter_time_constant``, and the chamber equation
   of Richer & Hurmuzlu solved for the mass flow that gives them, with V and V̇ from the estimated
   r and ṙ.
3. The ISO 6358 flow of a fully open path inverted for the opening o ∈ [−1, 1] (flow scales
   with opening).
4. Dead-band compensation: the spool command jumps the dead band d (``adapter_dead_band``),
   s = sign(o)(d + (1 − d)|o|), then volts = v_max/2 · (1 + s), limited to [0, v_max]. Below
   an opening of ``adapter_smoothing`` the jump is replaced by a straight line through zero, so
   noise around zero force does not chatter the spools across the dead band
   (:func:`dead_band_inverse`).

p̂ is the adapter's own open-loop model of the chamber pressures, integrated with the same
physics functions (:mod:`cartseesaw.pneumatics`) and the openings it commanded. With
``pressure_sensors`` on, the measured pressures replace the model (weight
``adapter_pressure_gain``), which closes an inner pressure-difference loop; the paper's rig had no
pressure sensors, so that is off by default. The model's force ``A (p̂_A − p̂_B)`` is the best
knowledge of the applied force without pressure sensors; the simulator gives it to the estimator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..layout import declare
from ..params import RigParams
from ..pneumatics import (
    balance_pressure,
    chamber_pressure_rate,
    chamber_volumes,
    iso6358_flow,
    spool_rate,
    valve_flows,
    valve_opening,
)

FEASIBLE_FRACTION = 0.95
"""Fraction of the pressure span the adapter may ask as a pressure difference."""
MODEL_SUBSTEPS = 10
"""Explicit Euler sub-steps of the adapter's pressure model per sample (0.1 ms at 1 ms: the
laminar end region relaxes at up to ~1e4 1/s)."""

ADAPTER = declare(
    "AdapterVector",
    "piston_area",
    "dead_volume_a",
    "dead_volume_b",
    "half_stroke",
    "atmospheric_pressure",
    "regulated_pressure",
    "mean_pressure",
    "sonic_conductance",
    "critical_ratio",
    "laminar_ratio",
    "air_temperature",
    "gas_constant",
    "heat_ratio_in",
    "heat_ratio_out",
    "heat_ratio_chamber",
    "leakage",
    "time_constant",
    "dead_band",
    "valve_voltage_max",
    "pressure_gain",
    "spool_time_constant",
    "smoothing",
)
"""Layout of the adapter's parameter vector (SI; dead volumes include the tube volume)."""
N_ADAPTER_PARAMS = ADAPTER.size


@njit(cache=True)
def _opening_for(p, p_target, volume, volume_rate, q):
    """Opening o ∈ [−1, 1] that drives a chamber at ``p`` towards ``p_target`` in τ_f."""
    rt = q[ADAPTER.gas_constant] * q[ADAPTER.air_temperature]
    rate = (p_target - p) / q[ADAPTER.time_constant] + q[
        ADAPTER.heat_ratio_chamber
    ] * p / volume * volume_rate
    full = q[ADAPTER.sonic_conductance]
    if rate >= 0.0:
        need = rate * volume / (rt * q[ADAPTER.heat_ratio_in])
        cap = iso6358_flow(
            q[ADAPTER.regulated_pressure],
            p,
            full,
            q[ADAPTER.critical_ratio],
            q[ADAPTER.laminar_ratio],
            q[ADAPTER.air_temperature],
        )
    else:
        need = -rate * volume / (rt * q[ADAPTER.heat_ratio_out])
        cap = iso6358_flow(
            p,
            q[ADAPTER.atmospheric_pressure],
            full,
            q[ADAPTER.critical_ratio],
            q[ADAPTER.laminar_ratio],
            q[ADAPTER.air_temperature],
        )
    if cap <= 0.0:
        o = 1.0 if need > 0.0 else 0.0
    else:
        o = need / cap
    if o > 1.0:
        o = 1.0
    return o if rate >= 0.0 else -o


@njit(cache=True, inline="always")
def dead_band_inverse(o, dead_band, width):
    """Spool command for a wanted opening ``o``: jump the dead band, smoothly.

    Beyond ``width`` the command is ``sign(o)(d + (1 − d)|o|)``, the exact inverse of the dead
    band; within ±width it is the straight line through zero that meets it, so a command that
    dithers around zero (sensor noise through the controller) stays inside the dead band instead
    of slamming the spool across it every sample.
    """
    a = abs(o)
    if a >= width:
        s = dead_band + (1.0 - dead_band) * a
    else:
        s = (dead_band + (1.0 - dead_band) * width) * a / width
    return s if o >= 0.0 else -s


@njit(cache=True)
def adapter_step(force_cmd, r, r_dot, p_a, p_b, s_a, s_b, p_meas_a, p_meas_b, use_meas, dt, q, out):
    """One sample of the adapter.

    ``p_a, p_b, s_a, s_b`` are the model's chamber pressures and spool positions. Writes
    ``[v_a, v_b, p̂_a_next, p̂_b_next, p̂_a, p̂_b, ŝ_a_next, ŝ_b_next]`` into ``out``: the valve
    voltages, the model state at the next sample and the pressures the adapter acted on.
    """
    w = q[ADAPTER.pressure_gain] if use_meas else 0.0
    pa = (1.0 - w) * p_a + w * p_meas_a
    pb = (1.0 - w) * p_b + w * p_meas_b
    p_atm = q[ADAPTER.atmospheric_pressure]
    p_reg = q[ADAPTER.regulated_pressure]
    area = q[ADAPTER.piston_area]
    span = FEASIBLE_FRACTION * (p_reg - p_atm)
    dp = force_cmd / area
    if dp > span:
        dp = span
    elif dp < -span:
        dp = -span
    ta = q[ADAPTER.mean_pressure] + 0.5 * dp
    tb = q[ADAPTER.mean_pressure] - 0.5 * dp
    hi = max(ta, tb)
    lo = min(ta, tb)
    if hi > p_reg:
        ta -= hi - p_reg
        tb -= hi - p_reg
    elif lo < p_atm:
        ta += p_atm - lo
        tb += p_atm - lo
    va, vb = chamber_volumes(
        r, area, q[ADAPTER.dead_volume_a], q[ADAPTER.dead_volume_b], q[ADAPTER.half_stroke]
    )
    o_a = _opening_for(pa, ta, va, area * r_dot, q)
    o_b = _opening_for(pb, tb, vb, -area * r_dot, q)
    db = q[ADAPTER.dead_band]
    half = 0.5 * q[ADAPTER.valve_voltage_max]
    cmd_a = 0.0
    cmd_b = 0.0
    for i in range(2):
        o = o_a if i == 0 else o_b
        s = dead_band_inverse(o, db, q[ADAPTER.smoothing])
        v = half * (1.0 + s)
        if v < 0.0:
            v = 0.0
        elif v > q[ADAPTER.valve_voltage_max]:
            v = q[ADAPTER.valve_voltage_max]
        out[i] = v
        if i == 0:
            cmd_a = (v - half) / half
        else:
            cmd_b = (v - half) / half
    out[4] = pa
    out[5] = pb
    # Advance the model (spools, then pressures) over the sample with the commands just given,
    # so the model sees the same spool lag and dead band as the valves.
    h = dt / MODEL_SUBSTEPS
    for _ in range(MODEL_SUBSTEPS):
        s_a += h * spool_rate(s_a, cmd_a, q[ADAPTER.spool_time_constant])
        s_b += h * spool_rate(s_b, cmd_b, q[ADAPTER.spool_time_constant])
        o_a = valve_opening(s_a, db)
        o_b = valve_opening(s_b, db)
        m_in, m_out = valve_flows(
            pa,
            p_reg,
            p_atm,
            o_a,
            q[ADAPTER.sonic_conductance],
            q[ADAPTER.leakage],
            q[ADAPTER.critical_ratio],
            q[ADAPTER.laminar_ratio],
            q[ADAPTER.air_temperature],
            q[ADAPTER.air_temperature],
        )
        dpa = chamber_pressure_rate(
            pa,
            va,
            area * r_dot,
            m_in,
            m_out,
            q[ADAPTER.gas_constant],
            q[ADAPTER.air_temperature],
            q[ADAPTER.heat_ratio_in],
            q[ADAPTER.heat_ratio_out],
            q[ADAPTER.heat_ratio_chamber],
        )
        m_in, m_out = valve_flows(
            pb,
            p_reg,
            p_atm,
            o_b,
            q[ADAPTER.sonic_conductance],
            q[ADAPTER.leakage],
            q[ADAPTER.critical_ratio],
            q[ADAPTER.laminar_ratio],
            q[ADAPTER.air_temperature],
            q[ADAPTER.air_temperature],
        )
        dpb = chamber_pressure_rate(
            pb,
            vb,
            -area * r_dot,
            m_in,
            m_out,
            q[ADAPTER.gas_constant],
            q[ADAPTER.air_temperature],
            q[ADAPTER.heat_ratio_in],
            q[ADAPTER.heat_ratio_out],
            q[ADAPTER.heat_ratio_chamber],
        )
        pa = min(max(pa + h * dpa, p_atm), p_reg)
        pb = min(max(pb + h * dpb, p_atm), p_reg)
    out[2] = pa
    out[3] = pb
    out[6] = s_a
    out[7] = s_b


@dataclass(frozen=True)
class AdapterState:
    """The adapter's model at the coming sample: p̂_A, p̂_B [Pa abs] and spools ŝ_A, ŝ_B [1]."""

    p_a: float
    p_b: float
    spool_a: float = 0.0
    spool_b: float = 0.0


class ForceAdapter:
    """Force command [N] → valve voltages [V] for the pneumatic rig (see the module docstring).

    Parameters
    ----------
    rig : RigParams
        The rig; its ``pneumatic`` group gives the adapter's nominal model, and
        ``sensors.pressure_sensors`` switches the inner pressure loop on.
    """

    name = "force-adapter"
    log_names = ("p_a_model", "p_b_model", "force_model")

    def __init__(self, rig: RigParams) -> None:
        pn = rig.pneumatic
        p_reg = pn.regulated_pressure_abs
        q = np.zeros(N_ADAPTER_PARAMS)
        q[ADAPTER.piston_area] = pn.piston_area
        q[ADAPTER.dead_volume_a] = pn.dead_volume_a + pn.tube_volume
        q[ADAPTER.dead_volume_b] = pn.dead_volume_b + pn.tube_volume
        q[ADAPTER.half_stroke] = rig.seesaw.half_stroke
        q[ADAPTER.atmospheric_pressure] = pn.atmospheric_pressure
        q[ADAPTER.regulated_pressure] = p_reg
        q[ADAPTER.mean_pressure] = balance_pressure(pn, p_reg)
        q[ADAPTER.sonic_conductance] = pn.valve_sonic_conductance
        q[ADAPTER.critical_ratio] = pn.valve_critical_ratio
        q[ADAPTER.laminar_ratio] = pn.valve_laminar_ratio
        q[ADAPTER.air_temperature] = pn.air_temperature
        q[ADAPTER.gas_constant] = pn.gas_constant
        # One polytropic exponent for charging, discharging and volume change: with different
        # ones the model would not conserve mass and drift from the rig (docs/pneumatic.md).
        q[ADAPTER.heat_ratio_in] = pn.heat_ratio_chamber
        q[ADAPTER.heat_ratio_out] = pn.heat_ratio_chamber
        q[ADAPTER.heat_ratio_chamber] = pn.heat_ratio_chamber
        q[ADAPTER.leakage] = pn.valve_leakage
        q[ADAPTER.time_constant] = pn.adapter_time_constant
        q[ADAPTER.dead_band] = pn.adapter_dead_band
        q[ADAPTER.valve_voltage_max] = pn.valve_voltage_max
        q[ADAPTER.pressure_gain] = pn.adapter_pressure_gain
        q[ADAPTER.spool_time_constant] = pn.valve_time_constant
        q[ADAPTER.smoothing] = pn.adapter_smoothing
        self.q = q
        self.use_pressure = bool(rig.sensors.pressure_sensors)
        self.regulator_volts = float(pn.regulator_voltage)
        self._out = np.zeros(8)  # scratch buffer, carries nothing between calls

    @property
    def mean_pressure(self) -> float:
        """Common-mode chamber pressure p_m [Pa abs]."""
        return float(self.q[ADAPTER.mean_pressure])

    def initial_state(self) -> AdapterState:
        """Both model chambers at the common-mode pressure (the simulated rig starts so)."""
        return AdapterState(self.mean_pressure, self.mean_pressure)

    def step(
        self,
        state: AdapterState,
        force_cmd: float,
        x_hat: np.ndarray,
        p_meas: np.ndarray | None,
        dt: float,
    ) -> tuple[np.ndarray, tuple[float, float, float], AdapterState]:
        """Voltages ``[v_a, v_b, v_reg]`` [V], the log values and the next state.

        The log values (named by :attr:`log_names`) are the pressures the adapter acted on and
        their force ``A (p̂_A − p̂_B)`` [N], its best knowledge of the applied force.
        """
        out = self._out
        use = self.use_pressure and p_meas is not None
        pm_a, pm_b = 0.0, 0.0
        if use and p_meas is not None:
            pm_a, pm_b = float(p_meas[0]), float(p_meas[1])
        adapter_step(
            float(force_cmd),
            float(x_hat[0]),
            float(x_hat[1]),
            state.p_a,
            state.p_b,
            state.spool_a,
            state.spool_b,
            pm_a,
            pm_b,
            use,
            float(dt),
            self.q,
            out,
        )
        volts = np.array([out[0], out[1], self.regulator_volts])
        pa, pb = float(out[4]), float(out[5])
        logs = (pa, pb, float(self.q[ADAPTER.piston_area] * (pa - pb)))
        nxt = AdapterState(float(out[2]), float(out[3]), float(out[6]), float(out[7]))
        return volts, logs, nxt
