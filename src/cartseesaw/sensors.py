"""Sensors: the cart-position and seesaw-angle measurements, and optional chamber pressures.

Chain for each potentiometer channel (docs/model.md §6, NI PCI-MIO-16E-4)::

    volts  = gain · (x + offset_error + drift · t) + std · n        (n a standard normal)
    counts = round((volts + range) / (2 range) · (2^bits − 1)), clipped to [0, 2^bits − 1]
    y      = (counts / (2^bits − 1) · 2 range − range) / gain        (nominal calibration)

With ``adc_bits = 0`` the ADC is ideal and ``y = x + offset_error + drift·t + std·n``; the
``paper`` preset has every term zero, so ``y = x`` bit for bit. The noise standard deviations are
in SI units (m, rad), referred to the measured quantity. The offset error is what the nominal
calibration does not remove; only the angle offset drifts (the paper's remark that the "sensor
system must adapt their sensing value").

Noise comes from a pre-drawn table of standard normal numbers, one row per sample, so the
interpreted and compiled paths see the same numbers for the same seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .params import SensorParams

S_R_NOISE = 0
S_TH_NOISE = 1
S_LEVELS = 2
"""2^bits − 1, or 0 for an ideal ADC."""
S_RANGE = 3
S_R_GAIN = 4
S_TH_GAIN = 5
S_R_OFFSET = 6
S_TH_OFFSET = 7
S_TH_DRIFT = 8
S_P_NOISE = 9
N_SENSOR_PARAMS = 10
N_MEAS = 2
"""Measured outputs: r [m] and θ [rad]."""
N_NOISE = 2
"""Standard normal numbers drawn per sample (pressure noise has its own stream)."""


def sensor_vector(params: SensorParams) -> np.ndarray:
    """Pack :class:`SensorParams` for the compiled code."""
    ps = np.zeros(N_SENSOR_PARAMS)
    ps[S_R_NOISE] = params.position_noise_std
    ps[S_TH_NOISE] = params.angle_noise_std
    ps[S_LEVELS] = float(2**params.adc_bits - 1) if params.adc_bits else 0.0
    ps[S_RANGE] = params.adc_range
    ps[S_R_GAIN] = params.position_sensor_gain
    ps[S_TH_GAIN] = params.angle_sensor_gain
    ps[S_R_OFFSET] = params.position_offset_error
    ps[S_TH_OFFSET] = params.angle_offset_error
    ps[S_TH_DRIFT] = params.angle_offset_drift
    ps[S_P_NOISE] = params.pressure_noise_std
    return ps


@njit(cache=True, inline="always")
def adc_counts(volts, levels, half_range):
    """ADC reading [counts] of a voltage on a bipolar range of ±``half_range``."""
    c = np.floor((volts + half_range) / (2.0 * half_range) * levels + 0.5)
    if c < 0.0:
        return 0.0
    if c > levels:
        return levels
    return c


@njit(cache=True, inline="always")
def quantise(value, gain, levels, half_range):
    """A calibrated SI value after the ADC: value → volts → counts → SI (nominal gain)."""
    counts = adc_counts(gain * value, levels, half_range)
    return (counts / levels * 2.0 * half_range - half_range) / gain


@njit(cache=True, inline="always")
def measure(x, noise, ps, y, t=0.0):
    """Write the measurement [r, θ] of state ``x`` at time ``t`` into ``y``.

    ``noise`` is one row of standard normals (length :data:`N_NOISE`).
    """
    y[0] = x[0] + ps[S_R_NOISE] * noise[0]
    y[1] = x[2] + ps[S_TH_NOISE] * noise[1]
    if ps[S_R_OFFSET] != 0.0:
        y[0] += ps[S_R_OFFSET]
    if ps[S_TH_OFFSET] != 0.0 or ps[S_TH_DRIFT] != 0.0:
        y[1] += ps[S_TH_OFFSET] + ps[S_TH_DRIFT] * t
    levels = ps[S_LEVELS]
    if levels > 0.0:
        y[0] = quantise(y[0], ps[S_R_GAIN], levels, ps[S_RANGE])
        y[1] = quantise(y[1], ps[S_TH_GAIN], levels, ps[S_RANGE])


@njit(cache=True)
def measure_pressures(p_a, p_b, noise, ps, out):
    """Write measured chamber pressures [Pa abs] into ``out`` (two standard normals)."""
    out[0] = p_a + ps[S_P_NOISE] * noise[0]
    out[1] = p_b + ps[S_P_NOISE] * noise[1]
