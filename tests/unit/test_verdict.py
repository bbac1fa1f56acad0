"""The honest status of a run: end stop, saturated, oscillating, not settled, or ok."""

import dataclasses
import re
import shlex

import numpy as np
import pytest

from cartseesaw.analysis.metrics import compute_metrics
from cartseesaw.analysis.verdict import (
    END_STOP,
    NOT_SETTLED,
    OSCILLATING,
    SATURATED,
    judge,
    judge_metrics,
    withheld,
)
from cartseesaw.cli import main
from cartseesaw.scenario import run_scenario, scenario_from_dict

PAPER_GAINS = {
    "controller": {"name": "state-feedback"},
    "initial": {"r": 0.08},
    "reference": {"setpoint": 0.0},
    "sim": {"duration": 10.0},
}
DESTABILISING = {
    "controller": {"name": "state-feedback", "gains": [-6.73, 2.23, -0.38, -0.16]},
    "initial": {"r": 0.02},
    "sim": {"duration": 4.0},
}


def run(data):
    return run_scenario(scenario_from_dict(data))


@pytest.fixture(scope="module")
def lqr_result():
    return run({"controller": {"name": "lqr"}, "initial": {"r": 0.08}, "sim": {"duration": 6.0}})


def test_paper_gains_ring_and_their_theta_error_is_withheld():
    metrics = compute_metrics(run(PAPER_GAINS))
    assert metrics["status"] == "ok"  # the simulation completed ...
    assert metrics["verdict"] == OSCILLATING  # ... but θ still rings (ζ ≈ 0.003)
    assert "theta" in metrics["unsettled"]
    assert re.search(r"θ oscillating ±[0-9.]+ deg at 1\.\d Hz", metrics["verdict_detail"])
    assert withheld(metrics, "steady_state_error_theta") == OSCILLATING
    assert withheld(metrics, "steady_state_error_theta_worst") == OSCILLATING
    assert withheld(metrics, "iae_theta") is None  # integrals stay meaningful
    assert withheld(metrics, "peak_force") is None


def test_destabilising_gains_pinned_on_the_stop_are_not_ok():
    metrics = compute_metrics(run(DESTABILISING))
    assert metrics["status"] == "ok"
    assert metrics["verdict"] == END_STOP
    assert "+120 mm" in metrics["verdict_detail"]
    assert withheld(metrics, "overshoot_r") == END_STOP
    assert withheld(metrics, "steady_state_error_theta") == END_STOP


def test_force_at_its_limit_is_saturated():
    data = {**DESTABILISING, "params": {"force_limit": 0.15}}
    verdict = judge(run(data))
    assert verdict.conditions == (END_STOP, SATURATED)
    assert "0.15 N limit" in verdict.explanation


def test_a_settled_lqr_step_is_ok(lqr_result):
    verdict = judge(lqr_result)
    assert verdict.ok and verdict.text == "ok" and verdict.blocks("overshoot_r") is None


def test_constant_offset_is_settled_but_drift_and_ringing_are_not(lqr_result):
    res = lqr_result
    t = res.time
    offset = res.states.copy()
    offset[:, 0] += 0.005  # a steady-state error, not motion
    assert judge(dataclasses.replace(res, states=offset)).ok
    drift = res.states.copy()
    drift[:, 0] += 0.002 * t  # 2 mm/s creep: moves 4 mm over the window, band 1.6 mm
    verdict = judge(dataclasses.replace(res, states=drift))
    assert verdict.conditions == (NOT_SETTLED,) and verdict.unsettled == ("r",)
    ring = res.states.copy()
    ring[:, 2] += np.radians(0.1) * np.sin(2 * np.pi * 1.6 * t)
    verdict = judge(dataclasses.replace(res, states=ring))
    assert verdict.conditions == (OSCILLATING,) and verdict.unsettled == ("theta",)


def test_batch_rows_get_the_coarser_verdict():
    from cartseesaw.analysis.verdict import SETTLED_COLUMN

    rows = {
        "status": np.array([0, 0, 0, 2]),
        "t_stop": np.array([np.nan, np.nan, np.nan, 1.5]),
        "within_stroke": np.array([1, 0, 1, 1]),
        "max_abs_r": np.array([0.05, 0.121, 0.05, 0.05]),
        SETTLED_COLUMN: np.array([1, 0, 0, 0]),
    }
    texts = [judge_metrics(rows, i).text for i in range(4)]
    assert texts[0] == "ok"
    assert texts[1] == f"{END_STOP}; {NOT_SETTLED}"
    assert texts[2] == NOT_SETTLED
    assert texts[3].startswith("seesaw fell over")
    assert "t = 1.5 s" in judge_metrics(rows, 3).explanation


def test_simulate_summary_names_the_condition(capsys):
    code = main(["simulate", "--controller", "state-feedback", "--x0", "0.02,0,0,0",
                 "--set", "gains=[-6.73,2.23,-0.38,-0.16]", "--duration", "4"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    first = out.splitlines()[0]
    assert first.endswith(": end stop") and ": ok" not in out
    assert "overshoot r n/a (end stop)" in out and "0.0 %" not in out


def _examples():
    from cartseesaw.cli import montecarlo, run, simulate

    text = simulate.EXAMPLES + montecarlo.MC_EXAMPLES + montecarlo.SWEEP_EXAMPLES + run.EXAMPLES
    return [shlex.split(line) for line in text.replace("\\\n", " ").splitlines() if line.strip()]


@pytest.mark.parametrize("argv", _examples(), ids=lambda a: " ".join(a[1:4]))
def test_help_examples_do_not_run_controller_none_at_rest(argv):
    # Without --controller and without a scenario file the default is 'none' at rest: all zeros.
    assert "--controller" in argv or any(a.endswith(".toml") and "=" not in a for a in argv)


@pytest.mark.slow
def test_live_run_summary_names_the_condition(capsys):
    # The runner's limits stop a cart before the end stop; the paper gains' ringing shows here.
    code = main(["run", "--rig", "virtual", "--lockstep", "--no-record", "--controller",
                 "state-feedback", "--x0", "0.08,0,0,0", "--duration", "4"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert out.splitlines()[0].endswith(": oscillating") and "θ oscillating" in out
