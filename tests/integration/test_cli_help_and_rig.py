"""Issue #12 §8: --help shows real defaults and examples, --rig means the preset everywhere, and
the docs' commands work as written."""

import shlex
import socket
from pathlib import Path

import pytest

from cartseesaw.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
SUBCOMMANDS = [
    ["simulate"],
    ["run"],
    ["montecarlo"],
    ["sweep"],
    ["reproduce"],
    ["experiment", "run"],
    ["design", "lqr"],
    ["design", "place"],
    ["design", "check"],
    ["lab"],
    ["info"],
    ["equilibrium"],
    ["linearize"],
    ["recordings", "verify"],
]


def help_text(capsys, argv):
    assert main([*argv, "--help"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("argv", SUBCOMMANDS, ids=" ".join)
def test_help_shows_no_empty_default(capsys, argv):
    text = help_text(capsys, argv)
    for empty in ("(default: None)", "(default: False)", "(default: [])"):
        assert empty not in text


def test_workers_shows_one_default(capsys):
    text = " ".join(help_text(capsys, ["montecarlo"]).split())
    workers = text.split("--workers N", 2)[2].split("--dask-local")[0]
    assert workers.count("default") == 1 and "all cores" in workers


def test_the_scenario_defaults_help_shows_are_the_scenarios():
    from cartseesaw.cli._common import SCENARIO_DEFAULTS
    from cartseesaw.scenario import Scenario

    s = Scenario()
    actual = {
        "controller": s.controller,
        "setpoint": s.reference.r,
        "preset": s.preset,
        "plant": s.plant,
        "estimator": s.estimator,
        "duration": s.duration,
        "dt": s.timing.dt,
        "n_sub": s.timing.n_sub,
        "delay": s.timing.delay_steps,
        "seed": s.seed,
    }
    assert SCENARIO_DEFAULTS == actual


def test_design_lqr_help_has_examples_that_run(capsys):
    text = help_text(capsys, ["design", "lqr"])
    examples = [ln.split("#")[0].split() for ln in text.split("examples:\n")[1].splitlines()]
    designs = [ex[1:] for ex in examples if ex[:3] == ["cartseesaw", "design", "lqr"]]
    assert len(designs) >= 3
    for argv in designs:
        assert main(argv) == 0, argv
    capsys.readouterr()


def _session(argv):
    from cartseesaw.cli.run import make_session

    args = build_parser().parse_args(["run", *argv, "--no-record"])
    return make_session(args)


def test_rig_is_the_preset_in_run_as_in_simulate(capsys):
    session = _session(["--rig", "pneumatic", "--backend", "virtual", "--estimator", "kalman"])
    assert session.scenario.preset == "pneumatic" and session.rig_kind == "virtual"
    assert capsys.readouterr().err == ""


def test_the_old_run_rig_kind_spelling_prints_one_note(capsys):
    session = _session(["--rig", "virtual-process"])
    assert session.rig_kind == "virtual-process" and session.scenario.preset == "paper"
    err = capsys.readouterr().err.strip()
    assert "'run --rig virtual-process' is now 'run --backend virtual-process'" in err
    assert "\n" not in err


def test_lab_rig_is_the_preset_and_the_old_spelling_is_a_note(capsys):
    pytest.importorskip("fastapi")
    assert main(["lab", "--rig", "paperr"]) == 2
    assert "--rig: got 'paperr', expected a preset the lab offers: paper, pneumatic" in (
        capsys.readouterr().err
    )
    with socket.socket() as taken:  # stops the command right after the rig is chosen
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        assert main(["lab", "--rig", "virtual", "--port", str(taken.getsockname()[1])]) == 2
    note, error = capsys.readouterr().err.strip().splitlines()
    assert "'lab --rig virtual' is now 'lab --rig paper'" in note and "is in use" in error


def test_the_docs_nidaq_command_gets_as_far_as_the_driver(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    text = (ROOT / "docs" / "realtime.md").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("cartseesaw run --backend nidaq"))
    assert "examples/rigs/nidaq.toml" in line and "--estimator kalman" in line
    assert main(shlex.split(line)[1:]) == 2
    err = capsys.readouterr().err
    # Everything before the hardware is valid: what stops it is the missing driver or extra.
    assert "NI-DAQmx driver not found" in err or "nidaqmx is not installed" in err, err
