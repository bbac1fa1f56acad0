"""n_sub per rig preset: the convergence rule picks each preset's value, and runs follow it."""

from __future__ import annotations

import pytest

from cartseesaw.errors import ParameterError
from cartseesaw.experiments.pneumatic import on_rig
from cartseesaw.params import PAPER, PNEUMATIC
from cartseesaw.scenario import Scenario, scenario_from_dict
from cartseesaw.sim.substeps import converged_n_sub, error_table
from cartseesaw.timing import N_SUB_RIGID, N_SUB_STIFF, Timing, default_n_sub


@pytest.mark.parametrize(("rig", "expected"), [(PAPER, N_SUB_RIGID), (PNEUMATIC, N_SUB_STIFF)])
def test_the_convergence_rule_picks_the_presets_n_sub(rig, expected):
    # The candidate just below the pick and those above it decide the rule; the rest is the
    # benchmark's table (benchmarks/bench_pneumatic.py).
    candidates = (expected - 1, expected, expected + 1, 8, 16, 32) if expected > 1 else (1, 2, 8)
    rows = error_table(rig, sorted(set(candidates)))
    assert converged_n_sub(rows) == expected, rows
    assert default_n_sub(rig) == expected


def test_rows_below_the_pick_fail_the_rule():
    rows = [
        {"n_sub": 2, "within": False},
        {"n_sub": 4, "within": True},
        {"n_sub": 6, "within": False},
        {"n_sub": 8, "within": True},
    ]
    # 4 converges but 6 does not: the rule takes 8, the smallest from which on all converge.
    assert converged_n_sub(rows) == 8


def test_timing_follows_the_rig_unless_n_sub_is_given():
    assert Timing().for_rig(PAPER).n_sub == N_SUB_RIGID
    assert Timing(dt=2e-3).for_rig(PNEUMATIC).n_sub == N_SUB_STIFF
    assert Timing(n_sub=7).for_rig(PNEUMATIC).n_sub == 7
    assert Timing().for_rig(PNEUMATIC).for_rig(PAPER).n_sub == N_SUB_RIGID
    with pytest.raises(ParameterError, match="n_sub"):
        Timing(n_sub=0)


def test_scenarios_take_their_rigs_n_sub():
    assert Scenario().timing.n_sub == N_SUB_RIGID
    assert Scenario(preset="pneumatic").timing.n_sub == N_SUB_STIFF
    assert scenario_from_dict({"preset": "pneumatic"}).timing.n_sub == N_SUB_STIFF
    given = scenario_from_dict({"preset": "pneumatic", "sim": {"n_sub": 12}})
    assert given.timing.n_sub == 12
    assert given.replace(preset="paper").timing.n_sub == 12
    # An experiment moved to the pneumatic rig (cartseesaw reproduce --rig) gets its n_sub.
    assert on_rig("fig9").scenario.timing.n_sub == N_SUB_STIFF
    # What a run folder records reproduces the run: the resolved n_sub is written out.
    assert scenario_from_dict(Scenario(preset="pneumatic").to_dict()).timing.n_sub == N_SUB_STIFF
