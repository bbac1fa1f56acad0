"""The ``mpc`` controller: its QP against a second solver, offset-free tracking, constraints,
the LQR fallback and its settings (docs/mpc.md)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cartseesaw.controllers import make_controller
from cartseesaw.controllers.mpc_qp import make_solver, move_blocks
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.errors import ParameterError
from cartseesaw.params import preset, with_overrides
from cartseesaw.plant import CartSeesawPlant
from cartseesaw.sim import simulate
from cartseesaw.trajectories import SetPoint
from tests.tolerances import MPC_STEADY_STATE, QP_AGREEMENT

RIG = with_overrides(preset("paper"), {"force_limit": 5.0})
HALF = RIG.seesaw.half_stroke


def _at_rest(r: float) -> tuple[float, float, float, float]:
    eq = CartSeesawPlant(RIG.seesaw).equilibrium(r)
    return (r, 0.0, eq.theta, 0.0)


@pytest.fixture(scope="module")
def mpc():
    return make_controller("mpc", RIG)


def test_move_blocks_cover_the_horizon():
    for n, m in [(50, 12), (50, 1), (20, 20), (7, 3), (400, 30)]:
        b = move_blocks(n, m)
        assert sum(b) == n and len(b) == min(m, n) and min(b) >= 1
        assert list(b) == sorted(b)


def test_qp_matches_a_second_solver_on_random_states(mpc):
    """DAQP against PIQP on the same QP, at random states (some with the stroke limit active)."""
    rng = np.random.default_rng(7)
    reference = make_solver("piqp", mpc.qp, 1e-12)
    active = 0
    for _ in range(40):
        z0 = rng.normal(size=4) * [0.03, 0.2, 0.02, 0.3]
        r_off = rng.uniform(-0.1, 0.1)
        u_base = rng.uniform(-0.2, 0.2)
        vectors = mpc.qp.vectors(z0, r_off, 0.0, -5.0 - u_base, 5.0 - u_base, 0.0)
        a = mpc.solver.solve(vectors, None, None)
        b = reference.solve(vectors, None, None)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.w, b.w, rtol=0, atol=QP_AGREEMENT)
        rows = mpc.qp.G @ a.w
        active += bool(np.any(np.abs(rows - vectors[4]) < 1e-9))
    assert active > 0  # some draws really exercise the stroke constraint


@pytest.mark.parametrize("r_star", [0.06, 0.09])
def test_offset_free_under_a_persistent_load_torque(mpc, r_star):
    dist = Disturbance((Pulse(channel="load_torque", start=0.5, value=0.1, duration=math.inf),))
    res = simulate(
        RIG, mpc, x0=_at_rest(r_star), reference=SetPoint(r_star), duration=6.0, disturbance=dist
    )
    tail = res.states[-1000:, 0] - r_star
    assert np.max(np.abs(tail)) < MPC_STEADY_STATE
    # the observer found the torque (the linearisation at r* = 0 explains the rest)
    assert res.controller_log["disturbance_torque"][-1] == pytest.approx(0.1, rel=0.1)


def test_pulse_near_the_end_stays_off_the_stops_where_lqr_hits_them(mpc):
    dist = Disturbance((Pulse(channel="load_torque", start=0.2, value=0.4, duration=0.3),))
    kw = dict(x0=_at_rest(0.09), reference=SetPoint(0.09), duration=3.0, disturbance=dist)
    res = simulate(RIG, mpc, **kw)
    lqr = simulate(RIG, make_controller("lqr-ff", RIG), **kw)
    assert np.min(lqr.states[:, 0]) <= -HALF  # lqr-ff goes into the far stop
    assert np.max(np.abs(res.states[:, 0])) < HALF
    assert np.max(np.abs(res.force)) <= 5.0
    assert np.all(res.controller_log["mpc_status"] == 0)


class _Broken:
    def solve(self, vectors, warm_w, warm_y):
        raise RuntimeError("solver crashed")


def test_solver_failure_falls_back_to_lqr_and_says_so():
    ctl = make_controller("mpc", RIG)
    ctl.solver = _Broken()
    res = simulate(RIG, ctl, x0=_at_rest(0.0), reference=SetPoint(0.06), duration=4.0)
    assert res.status == "ok"
    assert np.all(res.controller_log["mpc_status"] == 1)
    assert abs(res.states[-1, 0] - 0.06) < 1e-3  # the LQR fallback still tracks


def test_resolve_every_holds_in_between():
    ctl = make_controller("mpc", RIG, {"resolve_every": 5})
    res = simulate(RIG, ctl, x0=_at_rest(0.0), reference=SetPoint(0.03), duration=0.02)
    status = res.controller_log["mpc_status"]
    assert list(status[:6]) == [0, 2, 2, 2, 2, 0]


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"horizon": 1}, "controller.horizon"),
        ({"moves": 0}, "controller.moves"),
        ({"dt_pred": 1e-4}, "controller.dt_pred"),
        ({"stroke_margin": 0.2}, "controller.stroke_margin"),
        ({"solver": "cplex"}, "controller.solver"),
        ({"disturbance_noise": [1.0]}, "controller.disturbance_noise"),
        ({"force_limit": -1.0}, "controller.force_limit"),
    ],
)
def test_bad_settings_name_the_field(settings, field):
    with pytest.raises(ParameterError) as err:
        make_controller("mpc", RIG, settings)
    assert str(err.value).startswith(field) and "\n" not in str(err.value)


def test_theta_and_rate_limits_add_rows():
    ctl = make_controller("mpc", RIG, {"theta_limit": 0.05, "rate_limit": 50.0})
    plain = make_controller("mpc", RIG)
    assert ctl.qp.n_slack == 2 and ctl.qp.n_rows == plain.qp.n_rows + 2 * 50 + 12
    res = simulate(RIG, ctl, x0=_at_rest(-0.05), reference=SetPoint(0.05), duration=1.0)
    df = np.abs(np.diff(res.force))
    assert np.max(df) <= 50.0 * 1e-3 + 1e-9


def test_the_lab_lists_mpc_with_editable_settings_and_runs_it():
    pytest.importorskip("fastapi")
    from cartseesaw.app.server import controller_catalogue
    from cartseesaw.app.session import LabConfig, LabSession

    entry = next(c for c in controller_catalogue() if c["name"] == "mpc")
    assert entry["settings"]["horizon"] == 50 and entry["settings"]["theta_limit"] is None
    session = LabSession("test", LabConfig(), seed=1)
    session.set_controller("mpc", {"horizon": 30, "moves": 8, "q": [100, 1, 10, 100]})
    session.set_setpoint(0.05)
    session.advance(300)
    assert session.controller.qp.horizon == 30 and session.controller_settings["moves"] == 8
    with pytest.raises(ParameterError, match="controller.moves"):
        session.set_controller("mpc", {"horizon": 5, "moves": 8})


def test_design_mpc_prints_the_problem_size_and_solve_times(capsys):
    from cartseesaw.cli import main

    assert main(["design", "mpc", "--duration", "0.3", "--set", "horizon=30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["problem"]["horizon_steps"] == 30 and out["problem"]["variables"] == 13
    assert out["samples"] == 301 and 0 < out["solve_time"]["p50_us"] <= out["solve_time"]["max_us"]
    assert main(["design", "mpc", "--set", "moves=99"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller.moves" in err


@pytest.mark.slow
def test_offset_free_under_a_load_torque_on_the_homed_pneumatic_rig():
    """Issue 16's floor on the realistic rig: examples/pneumatic_load_torque.toml (r* = 60 mm,
    0.1 N·m from 4 s, the homing's zeros, Kalman filter, 30 s) leaves < 0.1 mm in the true r."""
    from pathlib import Path

    from cartseesaw.analysis.metrics import compute_metrics
    from cartseesaw.io.config import load_scenario
    from cartseesaw.scenario import run_scenario

    path = Path(__file__).parents[2] / "examples" / "pneumatic_load_torque.toml"
    metrics = compute_metrics(run_scenario(load_scenario(path)))
    assert abs(metrics["steady_state_error_r"]) < MPC_STEADY_STATE
