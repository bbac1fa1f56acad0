"""Sensors: the cart-position and seesaw-angle measurements.

The measurement is ``y = [r, θ]`` plus Gaussian noise of the configured standard deviation. Noise
comes from a pre-drawn table of standard normal numbers, one row per sample, so the interpreted and
compiled paths see the same numbers for the same seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .params import SensorParams

S_R_NOISE = 0
S_TH_NOISE = 1
N_SENSOR_PARAMS = 2
N_MEAS = 2
"""Measured outputs: r [m] and θ [rad]."""
N_NOISE = 2
"""Standard normal numbers drawn per sample."""


def sensor_vector(params: SensorParams) -> np.ndarray:
    """Pack :class:`SensorParams` for the compiled code."""
    return np.array([params.position_noise_std, params.angle_noise_std])


@njit(cache=True, inline="always")
def measure(x, noise, ps, y):
    """Write the measurement of state ``x`` into ``y`` given one row of standard normals."""
    y[0] = x[0] + ps[S_R_NOISE] * noise[0]
    y[1] = x[2] + ps[S_TH_NOISE] * noise[1]
