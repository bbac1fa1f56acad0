"""The experiments moved to the pneumatic rig, and the estimator replay (issue 4)."""

import dataclasses

import numpy as np

from cartseesaw.analysis.pneumatic_report import estimator_finding
from cartseesaw.experiments import load_experiment, run_experiment
from cartseesaw.experiments.pneumatic import PNEUMATIC_RETUNED, on_rig, replay_estimators


def test_on_rig_moves_the_scenario_and_adds_the_retuned_controllers():
    ideal = load_experiment("fig9")
    spec = on_rig("fig9")
    assert spec.scenario.preset == "pneumatic" and spec.scenario.estimator == "kalman"
    assert spec.scenario.reference == ideal.scenario.reference
    assert spec.labels()[: len(ideal.labels())] == ideal.labels()
    assert spec.labels()[len(ideal.labels())] == PNEUMATIC_RETUNED[0].label
    assert spec.labels()[-1] == "mpc"  # PNEUMATIC_ADDED: every experiment on the rig runs mpc
    assert spec.source.startswith("# Run on the 'pneumatic' rig")
    assert ideal.scenario.preset == "paper"  # the shipped spec is untouched


def test_replay_compares_estimators_on_the_same_run():
    spec = on_rig("fig9")
    spec = dataclasses.replace(spec, scenario=spec.scenario.replace(duration=6.0))
    result = run_experiment(spec, ["paper-lqr"]).runs[0].result
    errors = replay_estimators(result)
    assert set(errors) == {"differentiator", "kalman"}
    # The in-loop estimator was the Kalman filter: the replay reproduces its estimates exactly.
    kalman_rms = np.sqrt(np.mean((result.estimates - result.states) ** 2, axis=0))
    assert errors["kalman"]["r_dot"] == kalman_rms[1]
    finding = estimator_finding(errors, "fig9 (6 s)")
    assert finding.passed, finding.text
    assert "mm/s" in finding.text
