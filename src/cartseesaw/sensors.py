"""Sensors: the cart-position and seesaw-angle measurements, and optional chamber pressures.

Chain for each potentiometer channel (docs/model.md §6, NI PCI-MIO-16E-4)::

    volts  = gain · (x + offset_error + drift · t) + std · n        (n a standard normal)
    counts = round((volts + range) / (2 range) · (2^bits − 1)), clipped to [0, 2^bits − 1]
    y      = (counts / (2^bits − 1) · 2 range − range) / gain − zero (nominal calibration)

With ``adc_bits = 0`` the ADC is ideal and ``y = x + offset_error + drift·t + std·n − zero``;
the ``paper`` preset has every term zero, so ``y = x`` bit for bit. ``zero``
(``position_zero``, ``angle_zero``) is the software's zero correction, which a homing run
measures (docs/identification.md, "Homing"); the offset errors are the physical truth it
estimates. The noise standard deviations are
in SI units (m, rad), referred to the measured quantity. The offset error is what the nominal
calibration does not remove; only the angle offset drifts (the paper's remark that the "sensor
system must adapt their sensing value").

Noise comes from a pre-drawn table of standard normal numbers, one row per sample, so the
interpreted and compiled paths see the same numbers for the same seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .layout import declare, pack
from .params import SensorParams

SENSORS = declare(
    "SensorVector",
    "position_noise_std",
    "angle_noise_std",
    "adc_levels",
    "adc_range",
    "position_sensor_gain",
    "angle_sensor_gain",
    "position_offset_error",
    "angle_offset_error",
    "angle_offset_drift",
    "pressure_noise_std",
    "position_zero",
    "angle_zero",
)
"""Layout of the sensor vector (:func:`sensor_vector`); ``adc_levels`` is 2^bits − 1, or 0 for an
ideal ADC."""
N_SENSOR_PARAMS = SENSORS.size
IMPERFECTIONS = [
    SENSORS.position_noise_std,
    SENSORS.angle_noise_std,
    SENSORS.adc_levels,
    SENSORS.position_offset_error,
    SENSORS.angle_offset_error,
    SENSORS.angle_offset_drift,
    SENSORS.position_zero,
    SENSORS.angle_zero,
]
"""Entries of the sensor vector that make a reading differ from the state: with all of them 0 the
sensors are ideal (:func:`measure` returns r and θ), and a kernel may skip the measurement."""
N_MEAS = 2
"""Measured outputs: r [m] and θ [rad]."""
N_NOISE = 2
"""Standard normal numbers drawn per sample (pressure noise has its own stream)."""


def imperfect(ps: np.ndarray) -> bool:
    """Whether a sensor vector (a row of ``ps``, or a table of rows) reads other than the state."""
    return bool(np.any(np.asarray(ps)[..., IMPERFECTIONS] != 0.0))


def sensor_vector(params: SensorParams) -> np.ndarray:
    """Pack :class:`SensorParams` for the compiled code."""
    values = {name: getattr(params, name, 0.0) for name in SENSORS.names}
    values["adc_levels"] = float(2**params.adc_bits - 1) if params.adc_bits else 0.0
    return pack(SENSORS, values)


FLICKER_NOISE_COUNTS = 0.5
"""Noise (one standard deviation) of at least this many ADC counts moves a reading every few
samples: from the middle of a count it stays put with probability 0.68 per sample, so 200 equal
readings in a row (``RunnerSettings.stuck_samples``) happen about once in 1e34."""


def readings_flicker(params: SensorParams) -> bool:
    """Whether both channels' noise keeps their readings moving, so a frozen one is a fault.

    Noise well under one ADC count (the ``pneumatic`` preset: 0.02 mm against a 0.12 mm count)
    can hold a reading on one count for seconds; such channels do not flicker.
    """
    channels = (
        (params.position_noise_std, params.position_quantum),
        (params.angle_noise_std, params.angle_quantum),
    )
    return all(std > 0.0 and std >= FLICKER_NOISE_COUNTS * q for std, q in channels)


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
    y[0] = x[0] + ps[SENSORS.position_noise_std] * noise[0]
    y[1] = x[2] + ps[SENSORS.angle_noise_std] * noise[1]
    if ps[SENSORS.position_offset_error] != 0.0:
        y[0] += ps[SENSORS.position_offset_error]
    if ps[SENSORS.angle_offset_error] != 0.0 or ps[SENSORS.angle_offset_drift] != 0.0:
        y[1] += ps[SENSORS.angle_offset_error] + ps[SENSORS.angle_offset_drift] * t
    levels = ps[SENSORS.adc_levels]
    if levels > 0.0:
        y[0] = quantise(y[0], ps[SENSORS.position_sensor_gain], levels, ps[SENSORS.adc_range])
        y[1] = quantise(y[1], ps[SENSORS.angle_sensor_gain], levels, ps[SENSORS.adc_range])
    if ps[SENSORS.position_zero] != 0.0:
        y[0] -= ps[SENSORS.position_zero]
    if ps[SENSORS.angle_zero] != 0.0:
        y[1] -= ps[SENSORS.angle_zero]


@njit(cache=True, inline="always")
def measure_pressures(p_a, p_b, noise, ps):
    """Measured chamber pressures (p_A, p_B) [Pa abs] for one row of two standard normals."""
    return (
        p_a + ps[SENSORS.pressure_noise_std] * noise[0],
        p_b + ps[SENSORS.pressure_noise_std] * noise[1],
    )
