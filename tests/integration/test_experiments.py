import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from cartseesaw.analysis.findings import HEADLINE, compute_findings
from cartseesaw.analysis.plots import figure_data, plot_experiment
from cartseesaw.errors import ParameterError, ScenarioError
from cartseesaw.experiments import (
    experiment_from_dict,
    experiment_names,
    load_experiment,
    run_experiment,
)
from cartseesaw.params import PAPER
from cartseesaw.signals import display
from cartseesaw.units import DEG, MM
from tests.tolerances import OFFSET_REMOVED


def test_shipped_specs_load_and_document_their_choices():
    assert experiment_names()[:3] == ["fig9", "fig10", "fig11"]
    for name in experiment_names():
        spec = load_experiment(name)
        assert spec.name == name
        assert spec.source.lstrip().startswith("#")  # choices documented in comments
        if name == "constrained":  # mpc against the improved loops (docs/mpc.md)
            assert {"mpc", "lqr-ff", "supervisory-smooth"} == set(spec.labels())
        else:
            assert {"paper-lqr", "paper-supervisory"} <= set(spec.labels())
        assert spec.scenario.preset == "paper"
    fig10 = load_experiment("fig10")
    assert fig10.scenario.disturbance.events[0].channel == "load_torque"
    assert fig10.entry("supervisory-smooth-theta").settings["integrate"] == "theta"


def test_unknown_experiment_and_controller_are_one_line_errors():
    with pytest.raises(ParameterError, match="did you mean 'fig9'"):
        load_experiment("fig99")
    with pytest.raises(ParameterError, match="a controller of fig9"):
        load_experiment("fig9").entry("lqrff")


@pytest.mark.parametrize(
    "data,match",
    [
        (
            {"name": "x", "title": "t", "controllers": ["nope"], "scenario": {}},
            "controller: got 'nope'",
        ),
        (
            {"name": "x", "title": "t", "controllers": ["lqr", "lqr"], "scenario": {}},
            "unique labels",
        ),
        ({"name": "x", "title": "t", "controllers": [], "scenario": {}}, "non-empty list"),
        (
            {"name": "x", "title": "t", "controllers": ["lqr"], "scenario": {}, "extra": 1},
            "experiment key",
        ),
        (
            {
                "name": "x",
                "title": "t",
                "controllers": [{"name": "lqr", "settings": {"k": 1}}],
                "scenario": {},
            },
            "a setting of 'lqr'",
        ),
    ],
)
def test_bad_specs(data, match):
    with pytest.raises((ParameterError, ScenarioError), match=match):
        experiment_from_dict(data)


def test_figure_draws_exactly_the_runs_data():
    res = run_experiment("fig9", ["paper-lqr", "lqr-ff"])
    data = figure_data(res)
    run = res.run("paper-lqr")
    to_mm, unit_r = display("r")
    to_deg, unit_th = display("theta")
    assert (unit_r, unit_th) == ("mm", "deg")
    assert to_mm == pytest.approx(1 / MM) and to_deg == pytest.approx(1 / DEG)
    assert_array_equal(data["series"]["paper-lqr"]["r"], run.result.states[:, 0] * to_mm)
    assert_array_equal(
        data["series"]["lqr-ff"]["theta"], res.run("lqr-ff").result.states[:, 2] * to_deg
    )
    assert data["reference"]["r"][-1] == pytest.approx(60.0)
    assert data["series"]["paper-lqr"]["paper"] and not data["series"]["lqr-ff"]["paper"]
    # the gravity offset is visible in the figure's own data: 16 mm off the 60 mm reference
    assert data["series"]["paper-lqr"]["r"][-1] - 60.0 > 10.0
    assert abs(data["series"]["lqr-ff"]["r"][-1] - 60.0) < 1e-3
    fig = plot_experiment(res)
    axes = fig.get_axes()
    assert [a.get_ylabel() for a in axes] == [
        "cart position r [mm]",
        "r − r* [mm] (zoom)",
        "seesaw angle θ [deg]",
        "force τ [N]",
    ]
    lines = {ln.get_label(): ln for ln in axes[0].get_lines()}
    assert set(lines) == {"paper-lqr", "lqr-ff", "reference"}
    assert_array_equal(lines["paper-lqr"].get_ydata(), data["series"]["paper-lqr"]["r"])
    assert_array_equal(lines["paper-lqr"].get_xdata(), data["time"])
    th = {ln.get_label(): ln for ln in axes[2].get_lines()}
    assert_array_equal(th["reference"].get_ydata(), data["reference"]["theta"])


def test_disturbance_marked_in_figure_data():
    res = run_experiment("fig10", ["paper-supervisory"])
    data = figure_data(res)
    assert data["disturbance_onset"] == pytest.approx(15.0)
    assert data["band_mm"] == pytest.approx(2.0)


@pytest.fixture(scope="module")
def results():
    return {n: run_experiment(n) for n in ("fig9", "fig10", "fig11")}


@pytest.mark.slow
def test_acceptance_claims_from_computed_metrics(results):
    m = {n: r.metrics_table() for n, r in results.items()}
    fig9 = m["fig9"]
    # every run completes inside the stroke
    for table in m.values():
        for row in table.values():
            assert row["status"] == "ok" and row["within_stroke"]
    # gravity offset of paper-lqr, removed by lqr-ff
    assert fig9["paper-lqr"]["steady_state_error_r"] > 10 * MM
    assert abs(fig9["lqr-ff"]["steady_state_error_r"]) < OFFSET_REMOVED
    # literal supervisor: chattering and band-limited error; smooth: neither
    band = 2 * MM
    assert fig9["paper-supervisory"]["switch_count"] > 100
    assert abs(fig9["paper-supervisory"]["steady_state_error_r"] - band) < 0.1 * band
    assert fig9["supervisory-smooth"]["switch_count"] <= 2
    assert abs(fig9["supervisory-smooth"]["steady_state_error_r"]) < OFFSET_REMOVED
    assert (
        fig9["supervisory-smooth"]["force_rate_rms"]
        < 1e-3 * fig9["paper-supervisory"]["force_rate_rms"]
    )
    # load torque: an r integral zeroes r, leaves theta at tau_d/k; a theta integral the reverse
    f10 = m["fig10"]
    p = PAPER.seesaw
    assert abs(f10["supervisory-smooth"]["steady_state_error_r"]) < OFFSET_REMOVED
    assert f10["supervisory-smooth"]["steady_state_error_theta"] == pytest.approx(
        0.02 / p.spring_stiffness, rel=0.02
    )
    assert abs(f10["supervisory-smooth-theta"]["steady_state_error_theta"]) < 1e-5
    assert f10["supervisory-smooth-theta"]["steady_state_error_r"] == pytest.approx(
        0.02 / (p.cart_mass * p.gravity), rel=0.02
    )
    # the best improved controller beats both paper controllers on all three headline metrics
    for exp in ("fig9", "fig10", "fig11"):
        best = m[exp]["supervisory-smooth"]
        for paper in ("paper-lqr", "paper-supervisory"):
            theirs = m[exp][paper]
            assert best["overshoot_r_worst"] < theirs["overshoot_r_worst"]
            assert best["settling_time_r_worst"] < theirs["settling_time_r_worst"]
            assert math.isfinite(best["settling_time_r_worst"])
            assert abs(best["steady_state_error_r_worst"]) < abs(
                theirs["steady_state_error_r_worst"]
            )


@pytest.mark.slow
def test_findings_all_hold_and_carry_their_numbers(results):
    findings = {f.key: f for f in compute_findings(results, PAPER)}
    assert set(findings) == {
        "paper_gains_stable",
        "gravity_offset",
        "literal_supervisor",
        "paper_claims",
        "load_torque",
        "best_improved",
    }
    assert all(f.passed for f in findings.values())
    assert findings["paper_gains_stable"].numbers["stable"]
    assert not findings["paper_gains_stable"].numbers["misread_stable"]
    g = findings["gravity_offset"].numbers
    assert g["paper_lqr_offset_r"] == pytest.approx(g["predicted_offset_r"], rel=0.02)
    assert findings["best_improved"].numbers["best"] == "supervisory-smooth"
    assert "16.0" in findings["gravity_offset"].text
    assert np.isfinite(findings["literal_supervisor"].numbers["force_rate_rms"])


def test_experiments_and_findings_import_no_plotting():
    import subprocess
    import sys

    code = (
        "import sys, cartseesaw.experiments, cartseesaw.analysis.findings, "
        "cartseesaw.controllers, cartseesaw.cli; "
        "cartseesaw.experiments.load_experiment('fig9'); "
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="module")
def fig9_four():
    return run_experiment(
        "fig9", ["paper-lqr", "paper-supervisory", "lqr-ff", "supervisory-smooth"]
    )


def test_paper_view_shows_only_the_paper_controllers_r_and_theta(fig9_four):
    from cartseesaw.analysis.plots import plot_paper_view

    fig = plot_paper_view(fig9_four)
    axes = fig.get_axes()
    assert [a.get_ylabel() for a in axes] == ["cart position r [mm]", "seesaw angle θ [deg]"]
    for ax in axes:
        assert {ln.get_label() for ln in ax.get_lines()} == {
            "paper-lqr",
            "paper-supervisory",
            "reference",
        }
    assert "Fig. 9" in fig._suptitle.get_text()


def test_coincident_curves_are_told_apart(fig9_four):
    labels = ["lqr-ff", "supervisory-smooth"]
    data = figure_data(fig9_four, labels)
    assert data["coincide"] == {"lqr-ff": ["supervisory-smooth"], "supervisory-smooth": ["lqr-ff"]}
    fig = plot_experiment(fig9_four, labels)
    lines = [ln for ln in fig.get_axes()[0].get_lines() if ln.get_label() != "reference"]
    assert {ln.get_label() for ln in lines} == {
        "lqr-ff (on top of supervisory-smooth)",
        "supervisory-smooth (on top of lqr-ff)",
    }
    a, b = lines
    assert (a.get_linestyle(), a.get_marker()) != (b.get_linestyle(), b.get_marker())
    assert a.get_markevery()[0] != b.get_markevery()[0]  # their markers alternate
    assert "improved controllers" in fig._suptitle.get_text()


def test_clipped_axes_say_so(fig9_four):
    fig = plot_experiment(fig9_four, ["lqr-ff", "supervisory-smooth"])
    error_ax, force_ax = fig.get_axes()[1], fig.get_axes()[3]
    note = [t.get_text() for t in error_ax.texts if t.get_text().startswith("axis clipped")]
    assert len(note) == 1 and "lqr-ff to 60" in note[0]  # the 60 mm step leaves the zoom
    assert any(ln.get_label() == "_clipped" for ln in error_ax.get_lines())
    theta_ax = fig.get_axes()[2]
    assert not [t for t in theta_ax.texts if t.get_text().startswith("axis clipped")]
    assert force_ax.get_ylim()[1] < 0.612  # the first-sample kick is clipped, and said to be
    assert any(t.get_text().startswith("axis clipped") for t in force_ax.texts)


@pytest.mark.slow
def test_best_improved_finding_says_what_it_covers(results):
    f = {f.key: f for f in compute_findings(results, PAPER)}["best_improved"]
    assert "everywhere" not in f.title and "(not on every metric)" in f.title
    card = f.numbers["scorecard"]["fig10"]["disturbance_peak_r"]
    assert not card["beats_both"]
    assert card["value"] / MM == pytest.approx(16.07, abs=0.01)
    assert card["paper-supervisory"] / MM == pytest.approx(2.13, abs=0.01)
    assert (
        "fig10 peak |r − r*| after the load step 16.07 mm against paper-supervisory's 2.13 mm"
        in f.text
    )
    assert all(card["beats_both"] for e in ("fig9", "fig10", "fig11")
               for k, card in f.numbers["scorecard"][e].items() if k in HEADLINE)  # fmt: skip
