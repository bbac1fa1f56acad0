"""``cartseesaw envs``: list, check, evaluate, and one-line errors (issue 14)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("gymnasium", reason="the gym extra is not installed")

from cartseesaw.cli import main  # noqa: E402


def test_list_and_check(capsys):
    assert main(["envs", "list"]) == 0
    out = capsys.readouterr().out
    assert "cartseesaw/CartSeesaw-v0" in out and "cartseesaw/CartSeesawPneumatic-v0" in out
    assert main(["envs", "check", "cartseesaw/CartSeesaw-v0"]) == 0
    assert "no warnings" in capsys.readouterr().out


def test_evaluate_lqr_beats_zero(capsys):
    args = ["envs", "evaluate", "cartseesaw/CartSeesaw-v0", "--episodes", "4", "--json",
            "--set", "duration=2"]  # fmt: skip
    assert main([*args, "--policy", "lqr"]) == 0
    lqr = json.loads(capsys.readouterr().out)
    assert main([*args, "--policy", "zero"]) == 0
    zero = json.loads(capsys.readouterr().out)
    assert lqr["terminated_percent"] == 0.0 and lqr["mean_steps"] == 2000
    assert zero["terminated_percent"] > 0.0
    assert lqr["mean_return"] > zero["mean_return"]


@pytest.mark.parametrize(
    "argv",
    [
        ["envs", "evaluate", "nope"],
        ["envs", "evaluate", "cartseesaw/CartSeesaw-v0", "--set", "foo=1"],
        ["envs", "evaluate", "cartseesaw/CartSeesaw-v0", "--policy", "nope"],
        ["envs", "evaluate", "cartseesaw/CartSeesaw-v0", "--episodes", "0"],
        ["envs", "evaluate", "cartseesaw/CartSeesaw-v0", "--set", "setpoint=abc"],
    ],
)
def test_bad_input_exits_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("cartseesaw: error: ") and err.count("\n") == 1


def test_as_a_subprocess():
    done = subprocess.run(
        [sys.executable, "-m", "cartseesaw", "envs", "evaluate", "cartseesaw/CartSeesaw-v0",
         "--set", "task=1"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert (
        done.stderr.strip()
        == "cartseesaw: error: task: got 1, expected one of stabilise, track, load"
    )
