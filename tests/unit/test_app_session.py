import io

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from cartseesaw.app.protocol import ProtocolError
from cartseesaw.app.recording import recording_csv, recording_result
from cartseesaw.app.session import (
    LabConfig,
    LabSession,
    rig_params,
)
from cartseesaw.controllers.registry import make_controller
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.io.runfolder import trace_table
from cartseesaw.params import preset
from cartseesaw.sim import Timing, simulate
from cartseesaw.trajectories import SetPoint
from tests.tolerances import LAB_DISTURBANCE_ONSET_RTOL


@pytest.fixture
def session():
    s = LabSession("test", LabConfig(), seed=1)
    s.set_controller("state-feedback", {"feedforward": True})
    return s


@pytest.mark.parametrize("rig_name", ["ideal", "pneumatic"])
def test_session_loop_equals_simulate_bit_for_bit(rig_name):
    """The lab composes the package's physics; it must reproduce simulate() exactly."""
    session = LabSession("test", LabConfig(), seed=1)
    session.set_rig(rig_name, noise=False)
    session.set_controller("lqr-ff", {})
    session.set_setpoint(0.05)
    session.start_recording()
    session.advance(1500)
    session.stop_recording()
    rec = recording_result(session.recordings[0], session)
    rig = rig_params(rig_name, noise=False)
    ref = simulate(
        rig,
        make_controller("lqr-ff", rig, {}),
        reference=SetPoint(0.05),
        duration=1.499,
        timing=Timing(n_sub=session.config.n_sub),
    )
    assert_array_equal(rec.time, ref.time)
    assert_array_equal(rec.states, ref.states)
    assert_array_equal(rec.actuator_states, ref.actuator_states)
    assert_array_equal(rec.force, ref.force)
    assert_array_equal(rec.inputs, ref.inputs)
    assert_array_equal(rec.reference, ref.reference)
    assert_array_equal(rec.measurements, ref.measurements)
    assert list(rec.columns()) == list(ref.columns())
    for name, values in ref.controller_log.items():
        assert_array_equal(rec.controller_log[name], values)


def test_recording_csv_has_the_trace_csv_columns_with_units_and_t_from_zero(session):
    session.advance(30)
    session.start_recording()
    session.advance(50)
    session.stop_recording()
    text = recording_csv(session.recordings[0], session)
    header = text.splitlines()[0].split(",")
    rig = preset("paper")
    ref = simulate(rig, make_controller("state-feedback", rig), duration=0.01)
    names = [h.split(" [")[0] for h in header]
    assert names == [("force_ref" if n == "tau_ref" else n) for n in trace_table(ref)[0]]
    assert header[:3] == ["t [s]", "r [m]", "r_dot [m/s]"]
    assert "force_ref [N]" in header and "theta [rad]" in header
    table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert table.shape == (50, len(header))
    assert table[0, 0] == 0.0 and table[-1, 0] == pytest.approx(0.049)


def test_telemetry_is_decimated_and_in_si(session):
    batch = session.advance(20)
    assert batch["t"] == pytest.approx([0.0, 0.005, 0.01, 0.015])
    assert batch["state"]["t"] == pytest.approx(0.02)


def _offline_with(pulse, n):
    """The lab's first ``n`` samples of the ideal rig as simulate() gives them with ``pulse``."""
    rig = rig_params("ideal", noise=False)
    return simulate(
        rig,
        make_controller("state-feedback", rig, {"feedforward": True}),
        duration=(n - 1) * 1e-3,
        timing=Timing(n_sub=LabConfig().n_sub),
        disturbance=Disturbance((pulse,)),
    )


def _quiet_session():
    s = LabSession("test", LabConfig(), seed=1)
    s.set_rig("ideal", noise=False)
    s.set_controller("state-feedback", {"feedforward": True})
    s.start_recording()
    return s


def test_torque_step_moves_the_seesaw_as_a_load_torque_does_offline():
    s = _quiet_session()
    s.advance(100)
    s.disturb("torque_step", 0.3, None)
    s.advance(300)
    s.stop_recording()
    rec = recording_result(s.recordings[0], s)
    ref = _offline_with(Pulse(channel="load_torque", start=0.1, value=0.3), 400)
    assert_array_equal(rec.disturbance[:, 0], ref.disturbance[:, 0])  # 0 until 0.1 s, then 0.3
    assert_array_equal(rec.states[:100], ref.states[:100])  # nothing before the step
    peak = np.abs(ref.states[:, 2]).max()
    assert peak > 0.05  # the seesaw swings by about 3.8 deg
    np.testing.assert_allclose(
        rec.states[:, 2], ref.states[:, 2], rtol=0, atol=LAB_DISTURBANCE_ONSET_RTOL * peak
    )


def test_push_is_a_pulse_on_the_cart_as_a_cart_force_is_offline():
    s = _quiet_session()
    s.disturb("push", 2.0, 0.05)
    batch = s.advance(100)
    s.stop_recording()
    assert batch["cart_push"][0] == 2.0
    assert batch["cart_push"][-1] == 0.0
    rec = recording_result(s.recordings[0], s)
    ref = _offline_with(Pulse(channel="cart_force", start=0.0, value=2.0, duration=0.05), 100)
    assert_array_equal(rec.disturbance[:, 1], ref.disturbance[:, 1])  # 2 N for 50 samples
    peak = np.abs(ref.states[:, 0]).max()
    assert peak > 0.01  # 2 N for 50 ms pushes the cart about 16 mm
    np.testing.assert_allclose(
        rec.states[:, 0], ref.states[:, 0], rtol=0, atol=LAB_DISTURBANCE_ONSET_RTOL * peak
    )


def test_estop_zeroes_the_force_and_latches(session):
    session.set_setpoint(0.05)
    session.advance(200)
    session.run_action("estop")
    batch = session.advance(200)
    assert all(f == 0.0 for f in batch["force"])
    assert all(f == 0.0 for f in batch["force_cmd"])
    with pytest.raises(ProtocolError, match="reset"):
        session.run_action("resume")
    session.run_action("reset")
    assert not session.estop and session.t == 0.0


def test_pause_freezes_simulated_time(session):
    session.advance(10)
    session.run_action("pause")
    batch = session.advance(50)
    assert batch["t"] == [] and session.t == pytest.approx(0.01)


def test_a_bad_controller_setting_keeps_the_old_controller(session):
    with pytest.raises(ValueError, match="gains"):
        session.set_controller("state-feedback", {"gains": [1.0, 2.0]})
    assert session.controller_name == "state-feedback"
    session.advance(10)


def test_fig11_sequence_steps_the_set_point(session):
    session.start_sequence(((0.0, 0.0), (0.05, 0.03)))
    session.advance(100)
    assert session.setpoint == pytest.approx(0.03)


def test_recording_stops_itself_at_the_limit():
    s = LabSession("x", LabConfig(max_record_s=0.05))
    s.start_recording()
    s.advance(100)
    assert s.recording is None and s.recordings[0].count == 50


def test_pneumatic_telemetry_streams_chamber_pressures():
    s = LabSession("p", LabConfig(), seed=0)
    s.set_rig("pneumatic", noise=False)
    batch = s.advance(20)
    assert batch["p_a"][0] == s.model.initial_state([0, 0, 0, 0])[4]
    assert 1e5 < batch["p_a"][-1] < 8e5 and 1e5 < batch["p_b"][-1] < 8e5


def test_the_fig11_button_runs_the_fig11_experiments_set_points(session):
    from cartseesaw.experiments import load_experiment

    session.start_sequence()
    points = load_experiment("fig11").scenario.reference.points
    assert [row[1][0] for row in session.sequence] == [r for _, r in points]
