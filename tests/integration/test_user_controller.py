"""Controllers written by users in plain Python: ``--controller PATH.py:ClassName``."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.io.runfolder import read_trace

ROOT = Path(__file__).parents[2]
EXAMPLE = ROOT / "examples" / "custom_controller.py"
REF = f"{EXAMPLE}:SaturatedStateFeedback"
MAX_FORCE = 2.0
"""The example's saturation [N] (MAX_FORCE in examples/custom_controller.py)."""

BAD = """
import math


class NoStep:
    def initial_state(self):
        return None


class InitRaises:
    def __init__(self):
        raise RuntimeError("no gains given")

    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        return 0.0, state


class StepRaises:
    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        if t >= 0.25:
            raise ZeroDivisionError("gain / 0")
        return 0.0, state


class ReturnsNaN:
    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        return math.nan, state


class ReturnsForceOnly:
    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        return 0.0


class TwoArguments:
    def __init__(self, rig, gains):
        pass

    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        return 0.0, state
"""


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_example_prints_the_usual_summary(capsys):
    code, out, err = run_cli(
        capsys, "simulate", "--controller", REF, "--x0", "0.05,0,0,0", "--duration", "5"
    )
    assert code == 0, err
    assert out.startswith(f"controller {REF} on rig 'paper', 5 s at dt = 1 ms: ok")
    for line in ("final r", "final theta", "steady-state error r", "settling time (2 %) r"):
        assert line in out
    # 50 mm off, the unsaturated feedback asks 50.16 N/m * 0.05 m = 2.5 N: the example clips it
    assert f"peak force {MAX_FORCE:.3f} N" in out


def test_example_writes_the_usual_run_folder_and_reruns_from_it(tmp_path, capsys):
    out_dir = tmp_path / "mine"
    argv = ["simulate", "--controller", REF, "--x0", "0.05,0,0,0", "--duration", "5"]
    code, _, err = run_cli(capsys, *argv, "--out", str(out_dir))
    assert code == 0, err
    assert {p.name for p in out_dir.iterdir()} == {
        "trace.csv",
        "metrics.json",
        "scenario.toml",
        "meta.json",
    }
    trace = read_trace(out_dir / "trace.csv")
    assert np.abs(trace["force"]).max() == MAX_FORCE  # clipped exactly, written exactly
    saturated = np.abs(trace["unsaturated_force"]) > MAX_FORCE
    assert saturated.any() and not saturated.all()
    assert trace["time_saturated"][-1] > 0.0
    assert json.loads((out_dir / "metrics.json").read_text())["status"] == "ok"
    # scenario.toml names the file, so the run folder reruns the same trace, bit for bit
    again = tmp_path / "again"
    code, _, err = run_cli(capsys, "simulate", str(out_dir / "scenario.toml"), "--out", str(again))
    assert code == 0, err
    second = read_trace(again / "trace.csv")
    for name in trace:
        np.testing.assert_array_equal(second[name], trace[name])


def test_example_as_a_subprocess(tmp_path):
    out_dir = tmp_path / "sub"
    done = subprocess.run(
        [sys.executable, "-m", "cartseesaw", "simulate", "--controller", REF]
        + ["--x0", "0.05,0,0,0", "--duration", "5", "--out", str(out_dir)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"controller {REF} on rig 'paper'")
    assert (out_dir / "trace.csv").is_file()


def test_example_joins_an_experiment(capsys):
    code, out, err = run_cli(
        capsys, "experiment", "run", "fig9", "--controller", "lqr-ff", "--controller", REF, "--json"
    )
    assert code == 0, err
    metrics = json.loads(out)["metrics"]
    assert list(metrics) == ["lqr-ff", "SaturatedStateFeedback"]
    assert metrics["SaturatedStateFeedback"]["status"] == "ok"


@pytest.mark.parametrize(
    ("cls", "expected"),
    [
        ("NoStep", "a class with methods initial_state() and step("),
        ("Missing", "a class named 'Missing' in bad.py"),
        ("InitRaises", "InitRaises() to build a controller (RuntimeError: no gains given)"),
        ("StepRaises", "at t = 0.25 s: ZeroDivisionError: gain / 0"),
        ("ReturnsNaN", "a finite force [N] (at t = 0 s it returned force nan)"),
        ("ReturnsForceOnly", "a pair (force, state)"),
        ("TwoArguments", "a class whose constructor takes no argument or one (the rig)"),
    ],
)
def test_bad_user_controllers_are_one_line(tmp_path, capsys, cls, expected):
    bad = tmp_path / "bad.py"
    bad.write_text(BAD)
    ref = f"{bad}:{cls}"
    code, out, err = run_cli(capsys, "simulate", "--controller", ref, "--duration", "0.5")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"cartseesaw: error: controller: got {ref!r}, expected ")
    assert expected in err


@pytest.mark.parametrize(
    ("ref", "expected"),
    [
        ("nothere.py:Mine", "PATH.py:ClassName naming an existing file"),
        (str(EXAMPLE), "PATH.py:ClassName: a Python file, a colon, then the class name"),
        ("controller:Mine", "PATH.py:ClassName: the file must end in .py"),
    ],
)
def test_bad_references_are_one_line(capsys, ref, expected):
    code, out, err = run_cli(capsys, "simulate", "--controller", ref)
    assert code == 2 and out == ""
    assert err.startswith(f"cartseesaw: error: controller: got {ref!r}, expected {expected}")
    assert err.count("\n") == 1


def test_file_that_does_not_import_is_one_line(tmp_path, capsys):
    broken = tmp_path / "broken.py"
    broken.write_text("gains = (1, 2,\n")
    code, _, err = run_cli(capsys, "simulate", "--controller", f"{broken}:Mine")
    assert code == 2 and err.count("\n") == 1
    assert "expected a Python file that imports cleanly (SyntaxError: " in err


def test_compiled_engine_is_refused_for_a_file_controller(capsys):
    code, out, err = run_cli(capsys, "simulate", "--controller", REF, "--engine", "compiled")
    assert code == 2 and out == ""
    assert err == (
        "cartseesaw: error: --engine: got 'compiled', expected interpreted for a controller "
        "from a file (PATH.py:ClassName)\n"
    )


@pytest.mark.slow  # compiles the lqr-ff kernel when the numba cache is cold
def test_builtin_controllers_keep_the_engine_asked_for(capsys):
    argv = ["simulate", "--controller", "lqr-ff", "--setpoint-mm", "40", "--duration", "1"]
    outs = {}
    for engine in ("interpreted", "compiled"):
        code, out, err = run_cli(capsys, *argv, "--engine", engine, "--json")
        assert code == 0, err
        outs[engine] = json.loads(out)
    assert outs["compiled"] == outs["interpreted"]


def test_settings_are_refused_for_a_file_controller(capsys):
    code, _, err = run_cli(capsys, "simulate", "--controller", REF, "--set", "gain=1")
    assert code == 2
    assert err == "cartseesaw: error: controller.gain: got 1, expected no keys (it takes none)\n"


def test_example_runs_live_on_the_virtual_rig(capsys):
    code, out, err = run_cli(
        capsys, "run", "--rig", "virtual", "--lockstep", "--controller", REF,
        "--x0", "0.05,0,0,0", "--duration", "0.5", "--no-record", "--json",
    )  # fmt: skip
    assert code == 0, err
    report = json.loads(out)
    assert report["status"] == "ok" and report["rows"] == 501


def test_info_names_the_file_form(capsys):
    code, out, _ = run_cli(capsys, "info")
    assert code == 0
    assert "  PATH.py:ClassName" in out
