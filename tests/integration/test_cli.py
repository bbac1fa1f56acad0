import json
import math
import subprocess
import sys

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.io.runfolder import read_trace

SCENARIO = """
description = "paper gains from 80 mm to 50 mm"
preset = "paper"

[initial]
r_mm = 80.0

[controller]
name = "state-feedback"
gains = [6.73, 2.23, -0.38, -0.16]

[reference]
setpoint_mm = 50.0

[[disturbance]]
channel = "load_torque"
start = 1.0
value = 0.02

[sim]
duration = 2.0
seed = 4
"""


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_equilibrium_json(capsys):
    code, out, _ = run_cli(capsys, "equilibrium", "--r", "0.1", "--json")
    assert code == 0
    data = json.loads(out)
    assert set(data) == {"r", "theta", "tau"}
    assert data["theta"] == pytest.approx(-0.0401511487, rel=1e-9)


def test_linearize_json(capsys):
    code, out, _ = run_cli(capsys, "linearize", "--r", "0", "--json")
    assert code == 0
    data = json.loads(out)
    assert np.array(data["A"]).shape == (4, 4)
    assert len(data["B"]) == 4
    re = sorted(e[0] for e in data["eigenvalues"])
    assert re[-1] == pytest.approx(1.9486, abs=1e-4)


def test_info_lists_units_and_sources(capsys):
    code, out, _ = run_cli(capsys, "info")
    assert code == 0
    assert "spring_stiffness" in out and "N*m/rad" in out and "Table I" in out
    assert "(assumed)" in out


def test_simulate_writes_a_reproducible_run_folder(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    out = tmp_path / "run"
    code, text, _ = run_cli(capsys, "simulate", str(scen), "--out", str(out))
    assert code == 0, text
    assert {p.name for p in out.iterdir()} == {
        "trace.csv",
        "metrics.json",
        "scenario.toml",
        "meta.json",
    }
    trace = read_trace(out / "trace.csv")
    assert list(trace)[:6] == ["t", "r", "r_dot", "theta", "theta_dot", "force"]
    assert trace["t"].size == 2001
    assert trace["r"][0] == pytest.approx(0.08)
    assert trace["tau_d"][999] == 0.0 and trace["tau_d"][1000] == 0.02
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == 4 and "numpy" in meta and "scipy" in meta
    # The resolved scenario alone reproduces the run, bit for bit.
    again = tmp_path / "again"
    code, _, _ = run_cli(capsys, "simulate", str(out / "scenario.toml"), "--out", str(again))
    assert code == 0
    assert (again / "trace.csv").read_bytes() == (out / "trace.csv").read_bytes()


def test_flags_override_the_file(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    code, out, _ = run_cli(
        capsys,
        "simulate",
        str(scen),
        "--setpoint",
        "0.0",
        "--duration",
        "0.5",
        "--x0",
        "0.01,0,0,0",
        "--json",
    )
    assert code == 0
    metrics = json.loads(out)
    assert metrics["status"] == "ok"
    assert metrics["max_abs_r"] == pytest.approx(0.01, rel=0.2)


def test_existing_folder_is_never_overwritten_silently(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.csv").write_text("data")
    code, _, err = run_cli(capsys, "simulate", "--duration", "0.1", "--out", str(out))
    assert code == 2 and "a new or empty directory" in err
    code, _, err = run_cli(
        capsys, "simulate", "--duration", "0.1", "--out", str(out), "--overwrite"
    )
    assert code == 2 and "meta.json" in err
    assert (out / "precious.csv").read_text() == "data"


BAD_SCENARIOS = [
    ("colour = 1\n", "colour: got 1, expected a scenario key"),
    ("[sim]\nduration = 'long'\n", "sim.duration: got 'long', expected a number"),
    ("[sim]\nduration = nan\n", "sim.duration: got nan"),
    ("[sim]\nduration = inf\n", "sim.duration: got inf"),
    ("[sim]\ndt = 0.0\n", "dt: got 0.0"),
    ("[sim]\nn_sub = 0\n", "n_sub: got 0"),
    ("[sim]\nduration = 1e9\n", "fits in memory"),
    ("[params]\ncart_mass = -1.0\n", "cart_mass: got -1.0"),
    ("[params]\ncart_mas = 1.0\n", "cart_mas: got 1.0, expected a known parameter name"),
    ("[reference]\nsetpoint = 0.5\n", "setpoint: got 0.5"),
    ("[initial]\ntheta_deg = 90.0\n", "x0.theta"),
    ("[initial]\nspeed = 1.0\n", "initial.speed"),
    ("[controller]\nname = 'lqrr'\n", "controller: got 'lqrr'"),
    ("[controller]\nname = 'constant'\nforce = inf\n", "controller.force"),
    ("[controller]\nname = 'constant'\nfroce = 1.0\n", "controller.froce"),
    ("[[disturbance]]\nchannel = 'wind'\nstart = 1.0\nvalue = 1.0\n", "disturbance.channel"),
    ("this is = = not toml\n", "is not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_SCENARIOS)
def test_bad_scenarios_get_one_clear_line(tmp_path, capsys, text, message):
    scen = tmp_path / "bad.toml"
    scen.write_text(text)
    out = tmp_path / "never"
    code, _, err = run_cli(capsys, "simulate", str(scen), "--out", str(out))
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert not out.exists()
    assert not list(tmp_path.glob(".never*"))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "missing.toml"], "expected an existing TOML file"),
        (["simulate", "--x0", "1,2"], "--x0: got '1,2'"),
        (["simulate", "--x0", "0,0,nan,0"], "--x0"),
        (["simulate", "--setpoint", "0.2"], "setpoint: got 0.2"),
        (["simulate", "--controller", "nope"], "one of none, constant, state-feedback"),
        (["equilibrium", "--r", "0.5"], "--r: got 0.5"),
        (["simulate", "--duration", "-1"], "duration: got -1"),
    ],
)
def test_bad_flags(capsys, argv, message):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2
    assert message in err
    assert "Traceback" not in err


def test_every_command_has_help_with_examples(capsys):
    from cartseesaw.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    for name in commands:
        code, out, _ = run_cli(capsys, name, "--help")
        assert code == 0
        assert "examples:" in out and f"cartseesaw {name}" in out


def test_subprocess_entry_points(tmp_path):
    for cmd in (["cartseesaw"], [sys.executable, "-m", "cartseesaw"]):
        done = subprocess.run(
            [*cmd, "equilibrium", "--r", "0.05", "--json"],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        assert math.isclose(json.loads(done.stdout)["r"], 0.05)
    bad = subprocess.run(
        [sys.executable, "-m", "cartseesaw", "simulate", "--setpoint", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stderr.startswith("cartseesaw: error: reference.setpoint: got 1 m = 1000 mm")
