import math
from pathlib import Path

import pytest

from cartseesaw.errors import ParameterError
from cartseesaw.rig.config import load_rig_config, rig_config_from_dict
from cartseesaw.units import BAR, DEG

GOOD = """
[runner]
period_ms = 1.0
max_lateness_ms = 10

[limits]
stroke_mm = 100
angle_deg = 6

[nidaq]
device = "Dev1"
timing = "hardware"
watchdog_timeout_ms = 50

[nidaq.channels.r]
physical = "Dev1/ai0"
terminal = "rse"
calibration = { gain_mm = 24.0, offset_mm = -120.0 }

[nidaq.channels.theta]
physical = "Dev1/ai1"
calibration = { points = [[0.0, -0.1], [10.0, 0.1]] }

[nidaq.channels.valve]
physical = "Dev1/ao0"
min_volts = 0.0
max_volts = 10.0
safe_volts = 5.0
calibration = { gain = 2.0, offset = -10.0 }

[nidaq.channels.transducer]
physical = "Dev1/ao1"
min_volts = 0.0
max_volts = 10.0
safe_volts = 0.0
setpoint_bar = 6.0
calibration = { gain_bar = 0.9 }
"""


def write(tmp_path, text):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return path


def test_good_config_reads_in_si(tmp_path):
    cfg = load_rig_config(write(tmp_path, GOOD))
    assert cfg.runner.dt == pytest.approx(1e-3)
    assert cfg.runner.max_lateness == pytest.approx(0.01)
    assert cfg.limits.stroke == pytest.approx(0.1)
    assert cfg.limits.angle == pytest.approx(6 * DEG)
    ni = cfg.nidaq
    assert ni.watchdog_timeout == pytest.approx(0.05)
    r = ni.channels["r"].calibration
    assert r.to_si(5.0) == pytest.approx(0.0)  # 24 mm/V * 5 V - 120 mm
    assert r.to_si(10.0) == pytest.approx(0.12)
    theta = ni.channels["theta"].calibration
    assert theta.to_si(5.0) == pytest.approx(0.0)
    valve = ni.channels["valve"]
    assert valve.calibration.to_volts(0.0) == pytest.approx(5.0)
    assert ni.channels["transducer"].setpoint == pytest.approx(6 * BAR)
    assert [c.role for c in ni.inputs] == ["r", "theta"]
    assert [c.role for c in ni.outputs] == ["valve", "transducer"]


def test_empty_config_gives_defaults():
    cfg = rig_config_from_dict({})
    assert cfg.nidaq is None
    assert cfg.runner.dt == 1e-3
    assert not cfg.period_given


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda t: t.replace("[nidaq.channels.theta]", "[x]"), "x: got"),
        (lambda t: t.split("[nidaq.channels.theta]")[0], "nidaq.channels.theta"),
        (lambda t: t.replace('"Dev1/ai1"', '"Dev1/ai0"'), "nidaq.channels.theta.physical"),
        (lambda t: t.replace('"Dev1/ao1"', '"dev1/AO0"'), "nidaq.channels.transducer.physical"),
        (lambda t: t.replace("gain = 2.0", "gain = 0.0"), "nidaq.channels.valve.calibration.gain"),
        (
            lambda t: t.replace("gain = 2.0", 'gain = "x"'),
            "nidaq.channels.valve.calibration.gain",
        ),
        (
            lambda t: t.replace("[[0.0, -0.1], [10.0, 0.1]]", "[[1.0, -0.1], [1.0, 0.1]]"),
            "nidaq.channels.theta.calibration.points",
        ),
        (
            lambda t: t.replace("calibration = { gain_mm = 24.0, offset_mm = -120.0 }\n", ""),
            "nidaq.channels.r.calibration",
        ),
        (lambda t: t.replace("safe_volts = 5.0", "safe_volts = 12.0"), "safe_volts"),
        (lambda t: t.replace('physical = "Dev1/ai0"', 'physical = "Dev1/ao3"'), ".r.physical"),
        (lambda t: t.replace("period_ms = 1.0", "period_ms = 0.05"), "period"),
        (lambda t: t.replace('timing = "hardware"', 'timing = "fast"'), "nidaq.timing"),
        (lambda t: t.replace("stroke_mm = 100", "stroke_mn = 100"), "limits.stroke_mn"),
        (lambda t: t.replace('terminal = "rse"', 'terminal = "rse2"'), "terminal"),
    ],
)
def test_bad_config_names_the_field(tmp_path, edit, field):
    text = edit(GOOD)
    with pytest.raises(ParameterError) as info:
        load_rig_config(write(tmp_path, text))
    message = str(info.value)
    assert field in message
    assert "\n" not in message


def test_duplicate_channel_table_is_a_clear_error(tmp_path):
    text = GOOD + '\n[nidaq.channels.r]\nphysical = "Dev1/ai5"\n'
    with pytest.raises(ParameterError, match="duplicate"):
        load_rig_config(write(tmp_path, text))


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ParameterError, match="--rig-config"):
        load_rig_config(tmp_path / "nope.toml")


def test_period_below_a_tenth_of_a_millisecond_is_rejected():
    with pytest.raises(ParameterError, match=r"period: got '0.05 ms', expected a period >= 0.1"):
        rig_config_from_dict({"runner": {"period_ms": 0.05}})
    assert math.isclose(rig_config_from_dict({"runner": {"period_ms": 0.1}}).runner.dt, 1e-4)


def test_the_example_rig_config_in_the_docs_is_valid():
    root = Path(__file__).resolve().parents[3]
    cfg = load_rig_config(root / "examples" / "rigs" / "nidaq.toml")
    assert cfg.period_given and cfg.nidaq.device == "Dev1"
    assert cfg.nidaq.channels["theta"].calibration.to_si(5.0) == pytest.approx(0.0)
    docs = (root / "docs" / "realtime.md").read_text()
    assert (root / "examples" / "rigs" / "nidaq.toml").read_text().split("\n", 1)[1] in docs
