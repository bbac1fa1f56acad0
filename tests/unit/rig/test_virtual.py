import math

import numpy as np
import pytest

from cartseesaw.errors import ParameterError
from cartseesaw.rig import Fault, RigDisconnected, VirtualRig
from cartseesaw.rig.virtual import NOMINAL_SUPPLY_GAUGE, parse_fault
from cartseesaw.scenario import run_scenario, scenario_from_dict

NOISY = {"position_noise_std": 1e-4, "angle_noise_std": 1e-4}


def scenario(**sim):
    return scenario_from_dict(
        {
            "initial": {"r_mm": 30.0},
            "controller": {"name": "constant", "force": 0.05},
            "params": NOISY,
            "sim": {"duration": 0.5, "seed": 7, **sim},
        }
    )


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_lockstep_reads_equal_the_offline_simulation():
    sc = scenario()
    offline = run_scenario(sc)
    rig = VirtualRig.from_scenario(sc, lockstep=True)
    ys, xs = [], []
    for _ in range(offline.time.size):
        reading = rig.read()
        ys.append(reading.y)
        xs.append(reading.truth[:4])
        rig.write(0.05)
    np.testing.assert_array_equal(np.array(ys), offline.measurements)
    np.testing.assert_array_equal(np.array(xs), offline.states)


def test_wall_clock_mode_advances_with_the_clock_and_holds_the_input():
    sc = scenario()
    clock = FakeClock()
    rig = VirtualRig.from_scenario(sc)
    rig.clock = clock
    rig.start(clock.now)
    assert rig.read().step == 0
    rig.write(0.05)
    clock.now += 0.0105  # a stalled loop: the plant moves on 10 samples with the input held
    reading = rig.read()
    assert reading.step == 10
    offline = run_scenario(sc)
    np.testing.assert_allclose(reading.truth[:4], offline.states[10], rtol=1e-12, atol=1e-15)


def fault_rig(fault, **kw):
    rig = VirtualRig.from_scenario(scenario(), faults=[fault], lockstep=True, **kw)
    readings = []
    for _ in range(20):
        readings.append(rig.read())
        rig.write(0.05)
    return rig, readings


def test_sensor_nan_and_stuck():
    _, rs = fault_rig(Fault(kind="sensor_nan", at=0.005, channel="theta"))
    assert all(np.isfinite(r.y[1]) for r in rs[:5]) and all(math.isnan(r.y[1]) for r in rs[5:])
    _, rs = fault_rig(Fault(kind="sensor_stuck", at=0.005, channel="r"))
    assert len({r.y[0] for r in rs[5:]}) == 1 and len({r.y[0] for r in rs[:5]}) == 5


def test_valve_stuck_ignores_commands_and_supply_lost_removes_force():
    _, rs = fault_rig(Fault(kind="valve_stuck", at=0.005, value=1.5))
    assert rs[10].force == 1.5
    _, rs = fault_rig(Fault(kind="supply_lost", at=0.005))
    assert rs[3].supply_pressure == NOMINAL_SUPPLY_GAUGE and rs[3].force == 0.05
    assert rs[10].supply_pressure == 0.0 and rs[10].force == 0.0


def test_safe_state_latches_and_overrides_a_stuck_valve():
    rig, _ = fault_rig(Fault(kind="valve_stuck", at=0.0, value=1.0))
    rig.safe_state()
    rig.write(2.0)
    assert rig.read().force == 0.0
    assert rig.status()["safe"]


def test_rig_died_in_process_reads_as_disconnected():
    rig = VirtualRig.from_scenario(
        scenario(), faults=[Fault(kind="rig_died", at=0.002)], lockstep=True
    )
    rig.read()
    rig.read()
    with pytest.raises(RigDisconnected):
        rig.read()


def test_operator_disturbance_replaces_the_schedule_from_now():
    rig = VirtualRig.from_scenario(scenario(), lockstep=True)
    for _ in range(5):
        rig.read()
    rig.set_disturbance(0.02, 0.0)
    rig.read()
    assert list(rig.read().disturbance) == [0.02, 0.0]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("sensor_nan@1.5:theta", Fault(kind="sensor_nan", at=1.5, channel="theta")),
        ("valve_stuck@1=2.0", Fault(kind="valve_stuck", at=1.0, value=2.0)),
        ("supply_lost", Fault(kind="supply_lost")),
    ],
)
def test_parse_fault(text, expected):
    assert parse_fault(text) == expected


@pytest.mark.parametrize("text", ["melted@1", "latency@1", "sensor_nan@x", "sensor_nan:z"])
def test_bad_fault_names_the_field(text):
    with pytest.raises(ParameterError, match="fault"):
        parse_fault(text)


def test_a_frozen_reading_is_a_fault_only_where_the_noise_moves_the_count():
    from cartseesaw.params import PAPER, PNEUMATIC, with_overrides
    from cartseesaw.sensors import FLICKER_NOISE_COUNTS, readings_flicker

    s = PNEUMATIC.sensors  # 0.02 mm of noise against a 0.12 mm count: a count can hold for long
    assert s.position_noise_std < FLICKER_NOISE_COUNTS * s.position_quantum
    assert not readings_flicker(s)
    assert not readings_flicker(PAPER.sensors)  # no noise at all
    assert readings_flicker(with_overrides(PAPER, NOISY).sensors)  # no ADC: any noise moves it
    loud = {"position_noise_std": s.position_quantum, "angle_noise_std": s.angle_quantum}
    assert readings_flicker(with_overrides(PNEUMATIC, loud).sensors)


def test_the_virtual_pneumatic_rig_drives_its_valves_and_a_stuck_valve_holds_them():
    from cartseesaw.pneumatics import PNEUMATIC_STATE_NAMES
    from cartseesaw.sim.model import I_PA

    i_reg = I_PA + PNEUMATIC_STATE_NAMES.index("p_reg")
    sc = scenario_from_dict({"preset": "pneumatic", "sim": {"duration": 0.5}})
    rig = VirtualRig.from_scenario(sc, lockstep=True)
    p_reg0 = rig.read().truth[i_reg]
    for _ in range(50):
        rig.read()
        rig.write(5.0)
    pushed = rig.read()
    assert pushed.truth[i_reg] > 0.99 * p_reg0 > 5e5  # the regulator holds the supply
    assert pushed.force > 1.0  # the adapter turned +5 N into a chamber pressure difference
    rig.inject(Fault(kind="valve_stuck"))
    held = rig._effective_input().copy()
    rig.write(-5.0)
    assert np.array_equal(rig._effective_input(), held)
    rig.safe_state()
    assert not np.any(rig._effective_input())
