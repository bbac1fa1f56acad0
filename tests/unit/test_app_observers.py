"""The lab's observers of its telemetry: live step metrics, alarms, the real-time meter."""

import math

import pytest

from cartseesaw.analysis.metrics import mode_period, rise_time, step_metrics
from cartseesaw.app.alarms import ALARM_HOLD, Alarms, RealTimeMeter
from cartseesaw.app.session import LabConfig, LabSession
from cartseesaw.app.stepmetrics import StepTracker
from cartseesaw.controllers.registry import make_controller
from cartseesaw.params import preset
from cartseesaw.sim.sampled_data import Timing, simulate
from cartseesaw.trajectories import SetPoint
from tests.tolerances import LAB_STEP_OVERSHOOT_ATOL, LAB_STEP_SSE_ATOL, LAB_STEP_TIME_ATOL

STEP = 0.04
"""The set-point step of these tests [m]."""


def test_live_step_metrics_match_the_full_rate_run_of_the_same_step():
    session = LabSession("s", LabConfig(), seed=1)
    tracker = StepTracker(session.rig.seesaw)
    for _ in range(5):
        assert tracker.observe(session.advance(20)) is None  # no step yet
    session.set_setpoint(STEP)
    last = None
    for _ in range(300):  # 6 s
        last = tracker.observe(session.advance(20)) or last
    assert last is not None and last["to"] == pytest.approx(STEP) and last["from"] == 0.0
    rig = preset("paper")
    ref = simulate(
        rig,
        make_controller("lqr-ff", rig),
        reference=SetPoint(STEP),
        duration=last["elapsed"],
        timing=Timing(n_sub=4),
    )
    period = mode_period(rig.seesaw)
    for kind, col in (("r", 0), ("theta", 2)):
        y, r = ref.states[:, col], ref.reference[:, col]
        full = step_metrics(ref.time, y, r, kind, period, start_index=0)
        live = last[kind]
        assert live["settling_time"] == pytest.approx(
            full[f"settling_time_{kind}"], abs=LAB_STEP_TIME_ATOL
        )
        assert live["rise_time"] == pytest.approx(
            rise_time(ref.time, y, float(r[-1]), kind), abs=LAB_STEP_TIME_ATOL
        )
        if kind == "r":
            assert live["overshoot"] == pytest.approx(
                full["overshoot_r"], abs=LAB_STEP_OVERSHOOT_ATOL
            )
            assert live["steady_state_error"] == pytest.approx(
                full["steady_state_error_r"], abs=LAB_STEP_SSE_ATOL
            )
    assert 0.3 < last["r"]["rise_time"] < 2.0  # a real response, not a degenerate one


def test_a_step_not_yet_settled_says_so_and_a_reset_forgets_it():
    session = LabSession("s", LabConfig(), seed=1)
    tracker = StepTracker(session.rig.seesaw)
    tracker.observe(session.advance(20))
    session.set_setpoint(STEP)
    msg = None
    for _ in range(10):
        msg = tracker.observe(session.advance(20)) or msg
    assert msg["r"]["settling_time"] == "inf" and msg["r"]["rise_time"] == "inf"
    session.reset()
    assert tracker.observe(session.advance(20)) is None
    assert tracker.step is None


def test_rise_time_is_10_to_90_percent():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    import numpy as np

    y = np.array([0.0, 0.1, 0.5, 0.9, 1.0]) * STEP
    assert rise_time(np.array(t), y, STEP, "r") == 2.0
    assert math.isnan(rise_time(np.array(t), y * 1e-3, STEP * 1e-3, "r"))  # below MIN_STEP


def batch(t0, r=0.0, cmd=0.0, force=None):
    ts = [t0 + 0.005 * i for i in range(4)]
    return {
        "t": ts,
        "r": [r] * 4,
        "force_cmd": [cmd] * 4,
        "force": [cmd if force is None else force] * 4,
        "state": {"t": ts[-1] + 0.005},
    }


def test_alarms_light_hold_and_clear():
    alarms = Alarms()
    quiet = alarms.update(batch(0.0), 0.12, 5.0, False, 1.0)
    assert quiet["active"] == []
    hit = alarms.update(batch(0.02, r=-0.1195, cmd=5.0), 0.12, 5.0, False, 0.9)
    assert hit["active"] == ["end_stop", "saturation", "realtime"]
    still = alarms.update(batch(0.02 + ALARM_HOLD / 2), 0.12, 5.0, False, 1.0)
    assert still["active"] == ["end_stop", "saturation", "realtime"]
    later = alarms.update(batch(0.1 + ALARM_HOLD), 0.12, 5.0, False, 1.0)
    assert later["active"] == [] and later["counts"]["end_stop"] == 1
    short = alarms.update(batch(3.0, cmd=4.0, force=1.0), 0.12, math.inf, True, None)
    assert short["active"] == ["saturation"]  # the pneumatic cylinder falls short


def test_the_issues_torque_pulse_lights_the_end_stop_lamp():
    session = LabSession("s", LabConfig(), seed=1)
    alarms = Alarms()
    session.disturb("torque_pulse", 0.5, 0.5)
    lit = set()
    for _ in range(100):
        lit |= set(
            alarms.update(session.advance(20), session.half_stroke, math.inf, False, 1)["active"]
        )
    assert "end_stop" in lit


def test_the_real_time_meter():
    meter = RealTimeMeter()
    for k in range(200):
        value = meter.tick(0.02 * k, 0.02 * 0.9, True)
    assert value == pytest.approx(0.9)
    assert meter.tick(4.0, 0.0, False) is None


def test_the_lab_can_limit_every_loaded_openblas_to_one_thread():
    from cartseesaw.app.blas import limit_blas_threads, loaded_openblas

    done = limit_blas_threads(1)
    assert done == (len(loaded_openblas()) if loaded_openblas() else 0)
