"""``cartseesaw simulate --rig pneumatic`` with every registered controller (issue 4)."""

import json

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.controllers.registry import controller_names
from cartseesaw.io.runfolder import read_trace
from cartseesaw.params import PNEUMATIC


@pytest.mark.parametrize("controller", controller_names())
def test_simulate_pneumatic_with_every_controller(controller, tmp_path, capsys):
    out = tmp_path / controller
    code = main(
        [
            "simulate",
            "--rig",
            "pneumatic",
            "--controller",
            controller,
            "--setpoint-mm",
            "30",
            "--estimator",
            "kalman",
            "--duration",
            "1.5",
            "--out",
            str(out),
            "--json",
        ]
    )
    stdout, err = capsys.readouterr()
    assert code == 0, err
    metrics = json.loads(stdout)
    assert "peak_force" in metrics
    trace = read_trace(out / "trace.csv")
    for name in ("p_a", "p_b", "valve_a_volts", "valve_b_volts", "r_hat", "r_dot_hat", "r_dot"):
        assert name in trace
    p_atm = PNEUMATIC.pneumatic.atmospheric_pressure
    assert np.nanmin(trace["p_a"]) > 0.5 * p_atm  # absolute pascals, not gauge or bar
    volts = np.concatenate([trace["valve_a_volts"], trace["valve_b_volts"]])
    assert np.nanmin(volts) >= 0.0 and np.nanmax(volts) <= 10.0


def test_bad_pneumatic_parameter_is_one_line(capsys):
    code = main(["simulate", "--rig", "pneumatic", "--param", "cylinder_bore=0", "--duration", "1"])
    _, err = capsys.readouterr()
    assert code == 2
    assert err.count("\n") == 1 and "cylinder_bore: got 0" in err


@pytest.mark.slow
def test_reproduce_on_the_pneumatic_rig(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["reproduce", "--rig", "pneumatic", "--only", "fig9", "--out", str(out), "--json"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads(stdout)
    assert set(summary) >= {"ideal", "pneumatic", "findings", "estimators", "homing"}
    # homed first: the zeros are the preset's offsets within one ADC count, and fig9 used them
    s = PNEUMATIC.sensors
    home = json.loads((out / "pneumatic" / "homing" / "homing.json").read_text())
    assert abs(home["position_zero"] - s.position_offset_error) < s.position_quantum
    assert abs(home["angle_zero"] - s.angle_offset_error) < s.angle_quantum
    scen = (out / "pneumatic" / "fig9" / "mpc" / "scenario.toml").read_text()
    assert f"position_zero = {home['position_zero']!r}" in scen
    assert "supervisory-smooth-retuned" in summary["pneumatic"]["fig9"]
    keys = {f["key"]: f["passed"] for f in summary["findings"]}
    assert keys["pneumatic_integral_action"] and keys["pneumatic_estimator"]
    for rel in (
        "ideal/fig9/figure.png",
        "pneumatic/fig9/figure.png",
        "pneumatic/fig9/pressures.png",
    ):
        assert (out / rel).stat().st_size > 10_000
    report = (out / "report.html").read_text()
    assert "pneumatic rig" in report and "p_A [bar abs]" in report
    trace = read_trace(out / "pneumatic" / "fig9" / "paper-lqr" / "trace.csv")
    assert "p_a" in trace and "valve_a_volts" in trace


@pytest.mark.slow
def test_experiment_run_on_the_pneumatic_rig(tmp_path, capsys):
    out = tmp_path / "f9"
    code = main(
        [
            "experiment",
            "run",
            "fig9",
            "--rig",
            "pneumatic",
            "--controller",
            "paper-lqr",
            "--controller",
            "supervisory-smooth-retuned",
            "--out",
            str(out),
            "--json",
        ]
    )
    stdout, err = capsys.readouterr()
    assert code == 0, err
    metrics = json.loads(stdout)["metrics"]
    assert set(metrics) == {"paper-lqr", "supervisory-smooth-retuned"}
    assert (out / "pressures.png").stat().st_size > 10_000
    assert 'preset = "pneumatic"' in (out / "paper-lqr" / "scenario.toml").read_text()
