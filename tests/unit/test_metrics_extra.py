import math

import numpy as np
import pytest

from cartseesaw.analysis.metrics import (
    compute_metrics,
    step_segments,
    worst_step_metrics,
)
from cartseesaw.controllers import make_controller
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.params import PAPER
from cartseesaw.sim import simulate
from cartseesaw.trajectories import SetPoint, SetPointSequence


def test_step_segments():
    assert step_segments(np.array([0, 0, 1, 1, 1, 2, 2.0])) == [(0, 2), (2, 5), (5, 7)]
    assert step_segments(np.zeros(5)) == [(0, 5)]
    # a ramp (smooth transfer) is one segment starting where it starts moving
    assert step_segments(np.array([0, 0, 0.1, 0.2, 0.3, 0.3, 0.3])) == [(0, 2), (2, 7)]


def test_worst_step_metrics_takes_the_worst_segment():
    t = np.arange(0, 6, 0.01)
    ref = np.where(t < 3, 1.0, 0.0)
    y = ref.copy()
    y[(t > 3.005) & (t < 3.5)] = -0.5  # 50 % overshoot on the second step only
    y[np.argmin(np.abs(t - 3.0))] = 1.0  # the step starts from the held value
    y[t < 0.2] = 0.0
    m = worst_step_metrics(t, y, ref, "r", period=0.62)
    assert m["segments_r"] == 2
    assert m["overshoot_r_worst"] == pytest.approx(50.0)
    assert m["settling_time_r_worst"] == pytest.approx(0.5)


def test_chatter_switches_and_disturbance_metrics_on_the_literal_supervisor():
    dist = Disturbance((Pulse(channel="load_torque", start=5.0, value=0.02),))
    res = simulate(
        PAPER,
        make_controller("paper-supervisory", PAPER),
        reference=SetPoint(0.06),
        duration=20.0,
        disturbance=dist,
    )
    m = compute_metrics(res)
    assert m["switch_count"] > 50
    assert m["force_rate_rms"] > 1.0  # N/s: chattering
    assert m["disturbance_onset"] == pytest.approx(5.0)
    assert m["disturbance_peak_r"] > 0
    assert math.isinf(m["recovery_time_r"])  # band-limited: never back within 1.2 mm
    smooth = compute_metrics(
        simulate(PAPER, make_controller("lqr-ff", PAPER), reference=SetPoint(0.06), duration=5.0)
    )
    assert smooth["force_rate_rms"] < 1e-3  # still settling after 5 s, but no chatter
    assert "switch_count" not in smooth


def test_sequence_metrics_worst_over_steps():
    res = simulate(
        PAPER,
        make_controller("paper-lqr", PAPER),
        reference=SetPointSequence(((0.0, 0.04), (6.0, 0.0))),
        duration=12.0,
    )
    m = compute_metrics(res)
    # the gravity offset shows in the first segment only (tau* = 0 at the centre)
    assert abs(m["steady_state_error_r"]) < 1e-4
    assert m["steady_state_error_r_worst"] > 5e-3
