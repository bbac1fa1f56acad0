import math

import numpy as np
import pytest

from cartseesaw.errors import ParameterError
from cartseesaw.rig import RigError
from cartseesaw.rig.config import rig_config_from_dict
from cartseesaw.rig.nidaq import NidaqIO, NidaqRig
from cartseesaw.units import BAR

CHANNELS = {
    "r": {"physical": "Dev1/ai0", "calibration": {"gain_mm": 24.0, "offset_mm": -120.0}},
    "theta": {"physical": "Dev1/ai1", "calibration": {"gain_deg": 2.0, "offset_deg": -10.0}},
    "valve": {
        "physical": "Dev1/ao0",
        "min_volts": 0.0,
        "max_volts": 10.0,
        "safe_volts": 5.0,
        "calibration": {"gain": 2.0, "offset": -10.0},
    },
    "transducer": {
        "physical": "Dev1/ao1",
        "min_volts": 0.0,
        "max_volts": 10.0,
        "safe_volts": 0.0,
        "setpoint_bar": 6.0,
        "calibration": {"gain_bar": 1.0},
    },
}


def config(**extra_channels):
    channels = {**CHANNELS, **extra_channels}
    return rig_config_from_dict({"nidaq": {"device": "Dev1", "channels": channels}}).nidaq


class LoopbackIO:
    """The driver boundary, recorded: what NidaqRig asked of it."""

    def __init__(self, cfg, volts=(5.0, 5.0), hardware_timed=True):
        self.cfg = cfg
        self.hardware_timed = hardware_timed
        self.volts = list(volts)
        self.writes = []
        self.kicks = 0
        self.started_with = None
        self.closed = False

    def start(self, safe):
        self.started_with = list(safe)

    def read(self):
        return list(self.volts)

    def write(self, volts):
        self.writes.append(list(volts))

    def kick(self):
        self.kicks += 1

    def close(self):
        self.closed = True


def make_rig(cfg=None, **io_kw):
    holder = {}

    def factory(c):
        holder["io"] = LoopbackIO(c, **io_kw)
        return holder["io"]

    rig = NidaqRig(cfg or config(), io_factory=factory)
    return rig, holder["io"]


def test_reads_are_calibrated_to_si():
    rig, io = make_rig(volts=(7.5, 6.0))
    reading = rig.read()
    np.testing.assert_allclose(reading.raw, [7.5, 6.0])
    np.testing.assert_allclose(reading.y, [0.06, math.radians(2.0)], rtol=1e-12)
    assert math.isnan(reading.supply_pressure)
    assert rig.paces_loop and not rig.has_truth and rig.channels_flicker


def test_supply_pressure_channel_is_read_when_mapped():
    cfg = config(
        supply_pressure={"physical": "Dev1/ai2", "calibration": {"gain_bar": 1.0}},
    )
    rig, io = make_rig(cfg, volts=(5.0, 5.0, 6.0))
    assert rig.has_supply_pressure
    assert rig.read().supply_pressure == pytest.approx(6 * BAR)


def test_write_maps_force_to_volts_clips_and_kicks_the_watchdog():
    rig, io = make_rig()
    rig.start(0.0)
    assert io.started_with == [5.0, 0.0]  # the tasks start at the safe voltages
    rig.write(1.0)
    rig.write(100.0)
    assert io.writes == [[5.5, 6.0], [10.0, 6.0]]  # (F + 10) / 2 V; clipped at 10 V
    assert io.kicks == 2
    assert rig.force_limit == pytest.approx(10.0)


def test_cart_force_disturbance_adds_and_load_torque_is_refused():
    rig, io = make_rig()
    rig.set_disturbance(0.0, 2.0)
    rig.write(0.0)
    assert io.writes[-1][0] == pytest.approx(6.0)
    with pytest.raises(RigError, match="by hand"):
        rig.set_disturbance(0.1, 0.0)


def test_safe_state_writes_safe_volts_latches_and_close_releases():
    rig, io = make_rig()
    rig.safe_state()
    rig.write(3.0)  # ignored: latched
    assert io.writes == [[5.0, 0.0]]
    rig.close()
    rig.close()
    assert io.closed


def test_exception_in_with_block_drives_safe_state_then_closes():
    rig, io = make_rig()
    with pytest.raises(ZeroDivisionError), rig:
        rig.write(1.0)
        _ = 1 / 0
    assert io.writes[-1] == [5.0, 0.0]
    assert io.closed


def test_wrong_number_of_inputs_is_a_rig_error():
    rig, io = make_rig(volts=(1.0,))
    with pytest.raises(RigError, match="expected 2"):
        rig.read()


def test_without_the_ni_driver_the_error_says_what_is_missing():
    pytest.importorskip("nidaqmx")
    with pytest.raises(RigError, match="NI-DAQmx driver not found"):
        NidaqIO(config())


def test_nidaq_io_closes_every_task_it_opened_when_a_later_one_fails(monkeypatch):
    nidaqmx = pytest.importorskip("nidaqmx")
    opened, closed = [], []

    class FakeChannels:
        def add_ai_voltage_chan(self, *a, **k):
            pass

        add_ao_voltage_chan = add_ai_voltage_chan

    class FakeTiming:
        def cfg_samp_clk_timing(self, *a, **k):
            pass

    class FakeTask:
        def __init__(self, name=""):
            if name == "cartseesaw-ao":
                raise nidaqmx.errors.DaqError("no such device", -200220)
            opened.append(name)
            self.ai_channels = self.ao_channels = FakeChannels()
            self.timing = FakeTiming()
            self.name = name

        def close(self):
            closed.append(self.name)

    monkeypatch.setattr(nidaqmx, "Task", FakeTask)
    with pytest.raises(RigError, match="refused the rig configuration"):
        NidaqIO(config())
    assert opened == ["cartseesaw-ai"] and closed == opened


def test_a_config_without_a_channel_never_reaches_the_driver():
    channels = {k: v for k, v in CHANNELS.items() if k != "valve"}
    with pytest.raises(ParameterError, match="nidaq.channels.valve"):
        rig_config_from_dict({"nidaq": {"device": "Dev1", "channels": channels}})


class TickingIO(LoopbackIO):
    """A hardware-timed boundary: each read returns at the next tick of a 1 ms clock."""

    def __init__(self, cfg):
        super().__init__(cfg, hardware_timed=True)
        self.next_tick = None

    def read(self):
        import time

        now = time.monotonic()
        if self.next_tick is None:
            self.next_tick = now
        while time.monotonic() < self.next_tick:
            pass
        self.next_tick += 1e-3
        return list(self.volts)


class MeasuredPositions:
    name = "measured"

    def initial_state(self, x0):
        return None

    def step(self, state, y, u_prev, t):
        return np.array([y[0], 0.0, y[1], 0.0]), state


def test_runner_on_a_hardware_paced_nidaq_rig():
    from cartseesaw.controllers.registry import make_controller
    from cartseesaw.params import preset
    from cartseesaw.rig import Runner, RunnerSettings

    holder = {}

    def factory(c):
        holder["io"] = TickingIO(c)
        return holder["io"]

    rig_params = preset("paper")
    with NidaqRig(config(), io_factory=factory) as rig:
        with pytest.raises(ParameterError, match="estimator: got 'ideal'"):
            Runner(rig, make_controller("none", rig_params), rig_params=rig_params)
        runner = Runner(
            rig,
            make_controller("constant", rig_params, {"force": 1.0}),
            rig_params=rig_params,
            duration=0.1,
            estimator=MeasuredPositions(),
            settings=RunnerSettings(max_lateness=1.0, max_late_periods=10**6),
        )
        outcome = runner.run()
    io = holder["io"]
    assert outcome.ok, outcome.status
    assert outcome.result.time.size == 101
    assert np.all(outcome.result.info["rig_step"] == -1)
    assert io.kicks == 101 and io.writes[0] == [5.5, 6.0]
    assert io.writes[-1] == [5.0, 0.0] and io.closed  # the run ends safe
    np.testing.assert_allclose(outcome.result.states[:, 0], 0.0, atol=1e-15)


def test_the_zero_correction_is_subtracted_from_the_calibrated_readings():
    """A homing run's zeros (position_zero, angle_zero) apply to the real rig as to the simulated
    ones (sensors.measure); the raw volts stay as read."""
    zeros = (0.3e-3, math.radians(0.05))
    holder = {}

    def factory(c):
        holder["io"] = LoopbackIO(c, volts=(7.5, 6.0))
        return holder["io"]

    rig = NidaqRig(config(), io_factory=factory, zeros=zeros)
    reading = rig.read()
    np.testing.assert_allclose(reading.raw, [7.5, 6.0])
    np.testing.assert_allclose(
        reading.y, [0.06 - zeros[0], math.radians(2.0) - zeros[1]], rtol=1e-12
    )


def test_open_rig_passes_the_scenarios_zeros_to_the_nidaq_rig(monkeypatch):
    from cartseesaw import rig as rig_module
    from cartseesaw.rig import nidaq
    from cartseesaw.scenario import Scenario

    seen = {}

    class Spy:
        def __init__(self, cfg, zeros=(0.0, 0.0)):
            seen["zeros"] = zeros

    monkeypatch.setattr(nidaq, "NidaqRig", Spy)
    scenario = Scenario(preset="pneumatic", params={"position_zero": 2e-4, "angle_zero": 1e-3})
    cfg = type("Config", (), {"nidaq": config()})()
    rig_module.open_rig("nidaq", scenario, config=cfg)
    assert seen["zeros"] == (2e-4, 1e-3)
