"""ADC sensors, the filtered differentiator, the Kalman filter and the force adapter (issue 4)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from cartseesaw.controllers import StateFeedback
from cartseesaw.controllers.force_adapter import ForceAdapter
from cartseesaw.estimators import (
    FilteredDifferentiator,
    SteadyStateKalman,
    estimator_names,
    make_estimator,
)
from cartseesaw.params import PAPER, PNEUMATIC, SensorParams, with_overrides
from cartseesaw.sensors import measure, sensor_vector
from cartseesaw.sim import build_model, simulate
from cartseesaw.trajectories import SetPointSequence
from tests.tolerances import HELD_FORCE_NOISY_RTOL, HELD_FORCE_RTOL

PAPER_GAINS = [6.73, 2.23, -0.38, -0.16]


def test_ideal_sensors_measure_exactly():
    ps = sensor_vector(SensorParams())
    y = np.zeros(2)
    x = np.array([0.0123456789, 0.5, -0.0321, 2.0])
    measure(x, np.array([0.7, -1.3]), ps, y, 3.0)
    assert_array_equal(y, [x[0], x[2]])


def test_adc_quantises_to_whole_counts_and_calibrates():
    params = PNEUMATIC.sensors
    ps = sensor_vector(with_overrides(PNEUMATIC, {"position_noise_std": 0.0}).sensors)
    ps_clean = ps.copy()
    ps_clean[[0, 1, 6, 7]] = 0.0  # no noise, no offset errors
    y = np.zeros(2)
    quantum = params.position_quantum
    rs = np.linspace(-0.1, 0.1, 997)
    got = []
    for r in rs:
        measure(np.array([r, 0, 0.01, 0]), np.zeros(2), ps_clean, y)
        got.append(y[0])
    got = np.array(got)
    assert np.abs(got - rs).max() <= 0.5 * quantum + 1e-12
    levels = (got * params.position_sensor_gain + params.adc_range) / (2 * params.adc_range)
    assert_allclose(levels * 4095, np.round(levels * 4095), atol=1e-6)
    assert quantum == pytest.approx(20.0 / 4095 / params.position_sensor_gain)


def test_offset_error_and_drift():
    rig = with_overrides(
        PAPER,
        {"angle_offset_error": 0.001, "angle_offset_drift": 1e-4, "position_offset_error": 2e-4},
    )
    ps = sensor_vector(rig.sensors)
    y = np.zeros(2)
    measure(np.zeros(4), np.zeros(2), ps, y, 10.0)
    assert_allclose(y, [2e-4, 0.001 + 1e-3], rtol=1e-12)


def test_estimators_are_registered():
    assert {"ideal", "differentiator", "kalman"} <= set(estimator_names())
    model = build_model(PNEUMATIC)
    assert isinstance(make_estimator("kalman", model, 1e-3), SteadyStateKalman)
    assert isinstance(make_estimator("differentiator", model, 1e-3), FilteredDifferentiator)


def test_differentiator_is_exact_on_a_ramp_in_steady_state():
    est = FilteredDifferentiator(1e-3, 20.0)
    state = est.initial_state(np.array([0.0, 0.2, 0.0, -0.1]))
    for k in range(1, 200):
        x_hat, state = est.step(state, np.array([0.2 * k * 1e-3, -0.1 * k * 1e-3]), 0.0, k * 1e-3)
    assert_allclose(x_hat[[1, 3]], [0.2, -0.1], rtol=1e-12)


def test_kalman_gain_is_stable_and_tracks_the_linear_plant():
    model = build_model(PAPER, plant="linear")
    kf = SteadyStateKalman(model, 1e-3)
    a_err = kf.ad - kf.gain @ kf.c @ kf.ad
    assert np.abs(np.linalg.eigvals(a_err)).max() < 1.0
    # On the noise-free linear plant with the true input the estimate converges to the state.
    res = simulate(
        model,
        StateFeedback(PAPER_GAINS),
        x0=[0.05, 0, 0.01, 0],
        duration=3.0,
        estimator=kf,
    )
    assert_allclose(res.estimates[-1], res.states[-1], atol=1e-6)


def test_kalman_beats_the_differentiator_on_the_pneumatic_rig():
    """The issue's report: Kalman velocity error against the differentiator, same run."""
    model = build_model(PNEUMATIC)
    ref = SetPointSequence(((0.0, 0.0), (3.0, 0.06), (6.0, -0.04)))
    rms = {}
    for name in ("differentiator", "kalman"):
        res = simulate(
            model,
            StateFeedback(PAPER_GAINS, feedforward=True),
            x0=[0.05, 0, 0, 0],
            reference=ref,
            duration=9.0,
            estimator=make_estimator(name, model, 1e-3),
        )
        assert res.ok
        err = res.estimates - res.states
        rms[name] = np.sqrt(np.mean(err[:, [1, 3]] ** 2, axis=0))
    assert np.all(rms["kalman"] < rms["differentiator"]), rms


def test_adapter_voltages_stay_in_the_hardware_range():
    adapter = ForceAdapter(PNEUMATIC)
    state = adapter.initial_state()
    for force in (-1e3, -5.0, -0.01, 0.0, 0.01, 5.0, 1e3):
        volts, logs, _ = adapter.step(state, force, np.zeros(4), None, 1e-3)
        assert np.all((volts >= 0.0) & (volts <= 10.0))
        assert all(math.isfinite(v) for v in logs)


def test_adapter_jumps_the_dead_band():
    adapter = ForceAdapter(PNEUMATIC)
    volts, _, _ = adapter.step(adapter.initial_state(), 0.05, np.zeros(4), None, 1e-3)
    spool = (volts[:2] - 5.0) / 5.0
    db = PNEUMATIC.pneumatic.adapter_dead_band
    assert spool[0] > db and spool[1] < -db  # A fills, B empties, both past the dead band


@pytest.mark.parametrize("pressure_sensors", [False, True])
def test_adapter_delivers_the_commanded_force_on_a_held_cart(pressure_sensors):
    rig = with_overrides(
        PNEUMATIC,
        {
            "cart_mass": 1e4,
            "gravity": 0.0,
            "pressure_sensors": pressure_sensors,
        },
    )

    class Hold(StateFeedback.__base__):
        name = "hold"

        def initial_state(self):
            return None

        def step(self, state, measurement, reference, t):
            return 2.0, state

    res = simulate(rig, Hold(), duration=0.5)
    assert res.ok
    # Mean over the last 0.1 s: the measured pressures carry 500 Pa of noise (0.1 N of force).
    rtol = HELD_FORCE_NOISY_RTOL if pressure_sensors else HELD_FORCE_RTOL
    assert res.force[-100:].mean() == pytest.approx(2.0, rel=rtol)
    assert res.columns()["valve_a_volts"].max() <= 10.0


def test_dead_band_inverse_is_continuous_and_exact_beyond_its_width():
    from cartseesaw.controllers.force_adapter import dead_band_inverse

    d, w = 0.08, 3e-4
    assert dead_band_inverse(0.0, d, w) == 0.0
    assert dead_band_inverse(w * (1 - 1e-12), d, w) == pytest.approx(dead_band_inverse(w, d, w))
    assert dead_band_inverse(0.5, d, w) == pytest.approx(d + (1 - d) * 0.5)
    assert dead_band_inverse(-0.5, d, w) == pytest.approx(-(d + (1 - d) * 0.5))


def test_dithering_force_does_not_chatter_the_valves():
    adapter = ForceAdapter(PNEUMATIC)
    state = adapter.initial_state()
    rng = np.random.default_rng(1)
    volts = []
    for _ in range(500):
        v, _, state = adapter.step(state, 1e-3 * rng.standard_normal(), np.zeros(4), None, 1e-3)
        volts.append(v[:2])
    spool = (np.array(volts) - 5.0) / 5.0
    assert np.abs(spool).max() < PNEUMATIC.pneumatic.valve_dead_band
