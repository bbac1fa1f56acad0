import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from cartseesaw.controllers import controller_names, make_controller
from cartseesaw.controllers.lqr import (
    DEFAULT_Q,
    PAPER_GAINS,
    analyze_gains,
    design_lqr,
    zoh,
)
from cartseesaw.controllers.placement import design_place, hurwitz_coefficients
from cartseesaw.controllers.supervisory import PaperSupervisory, SmoothSupervisory
from cartseesaw.errors import ParameterError
from cartseesaw.params import PAPER, with_overrides
from cartseesaw.plant import CartSeesawPlant
from tests.tolerances import GAIN_RTOL, PAPER_GAIN_RTOL, POLE_ATOL, RICCATI_RESIDUAL

PLANT = CartSeesawPlant(PAPER.seesaw)
NEW = (
    "paper-lqr",
    "paper-supervisory",
    "lqr",
    "lqr-ff",
    "supervisory-smooth",
    "pid",
    "place",
)


def test_every_controller_is_registered():
    assert set(NEW) <= set(controller_names())


@pytest.mark.parametrize("r_star", [0.0, 0.06, -0.1])
def test_lqr_matches_scipy_oracle_and_riccati_residual(r_star):
    q = np.diag(DEFAULT_Q)
    a, b = PLANT.linearize(r_star)
    b = b.reshape(4, 1)
    p = scipy.linalg.solve_continuous_are(a, b, q, np.eye(1))
    d = design_lqr(PLANT, DEFAULT_Q, 1.0, r_star=r_star)
    assert_allclose(d.K, (b.T @ p)[0], rtol=GAIN_RTOL)
    resid = a.T @ d.riccati + d.riccati @ a - d.riccati @ b @ b.T @ d.riccati + q
    assert np.max(np.abs(resid)) < RICCATI_RESIDUAL
    assert d.riccati_residual < RICCATI_RESIDUAL
    assert d.stable
    assert np.all(d.closed_loop_poles.real < 0)
    assert_allclose(
        np.sort_complex(d.closed_loop_poles), np.sort_complex(np.linalg.eigvals(a - b @ d.K[None]))
    )


def test_discrete_lqr_on_zoh_model():
    d = design_lqr(PAPER, DEFAULT_Q, 1.0, discrete=True, dt=1e-3)
    ad, bd = zoh(*PLANT.linearize(0.0), 1e-3)
    p = scipy.linalg.solve_discrete_are(ad, bd, np.diag(DEFAULT_Q), np.eye(1))
    k = np.linalg.solve(np.eye(1) + bd.T @ p @ bd, bd.T @ p @ ad)[0]
    assert_allclose(d.K, k, rtol=GAIN_RTOL)
    assert d.riccati_residual < RICCATI_RESIDUAL
    assert d.stable and np.all(np.abs(d.closed_loop_poles) < 1)
    # at 1 ms the discrete design is close to the continuous one
    assert_allclose(d.K, design_lqr(PAPER).K, rtol=0.05)
    assert d.to_dict()["pole_domain"] == "z"


def test_paper_gains_are_stable_but_barely_damped_on_the_corrected_model():
    d = analyze_gains(PAPER, PAPER_GAINS)
    assert d.stable
    assert d.min_damping < 0.01  # the seesaw mode is almost undamped (docs/model.md §5)
    # and they are the LQR gain for Q ≈ diag(27.1, 0.108, 0, 0), R = 1
    assert_allclose(
        design_lqr(PAPER, [27.1, 0.108, 0, 0], 1.0).K, PAPER_GAINS, rtol=PAPER_GAIN_RTOL
    )
    assert design_lqr(PAPER).min_damping > 0.25


@pytest.mark.parametrize(
    "q,r,match",
    [
        ([1, 1, 1], 1.0, "4 numbers"),
        ([1, -1, 1, 1], 1.0, "positive semi-definite"),
        ([[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], 1.0, "symmetric"),
        ([1, 1, 1, math.nan], 1.0, "finite"),
        (DEFAULT_Q, 0.0, "r: got 0.0"),
        (DEFAULT_Q, -1.0, "> 0"),
    ],
)
def test_bad_weights_are_rejected(q, r, match):
    with pytest.raises(ParameterError, match=match):
        design_lqr(PAPER, q, r)


def test_unstable_or_nonfinite_gain_rejected():
    with pytest.raises(ParameterError, match="stabilise"):
        make_controller("paper-lqr", PAPER, {"gains": [-6.73, 2.23, -0.38, -0.16]})
    with pytest.raises(ParameterError, match="finite"):
        make_controller("paper-lqr", PAPER, {"gains": [math.inf, 2.23, -0.38, -0.16]})


def test_placement_from_poles_and_from_gamma():
    poles = [complex(-3, 3), complex(-3, -3), complex(-4, 10), complex(-4, -10)]
    d = design_place(PAPER, poles)
    assert_allclose(np.sort_complex(d.closed_loop_poles), np.sort_complex(poles), atol=POLE_ATOL)
    gamma = hurwitz_coefficients(poles)
    d2 = design_place(PAPER, gamma=gamma)
    assert_allclose(d2.K, d.K, rtol=1e-8)
    # the characteristic polynomial has the gammas as coefficients (Eq. 11 indexing)
    a, b = PLANT.linearize(0.0)
    c = np.poly(a - b.reshape(4, 1) @ d.K[None])
    assert_allclose(c[1:], [gamma[3], gamma[2], gamma[1], gamma[0]], rtol=1e-8)
    # repeated poles work (Ackermann)
    d3 = design_place(PAPER, [-3, -3, -3, -3])
    assert_allclose(d3.closed_loop_poles.real, -3, atol=1e-2)


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"poles": [-1, -2, -3, 0.5]}, "left half-plane"),
        ({"poles": [-1, -2, [-3, 1], [-3, 2]]}, "conjugate"),
        ({"poles": [-1, -2, -3]}, "4 poles"),
        ({"poles": None, "gamma": [1, 1, 1, 1]}, "Hurwitz"),
        ({"poles": None, "gamma": [-1, 2, 3, 4]}, "Hurwitz"),
    ],
)
def test_bad_placements_rejected(kw, match):
    poles = kw.pop("poles")
    with pytest.raises(ParameterError, match=match):
        design_place(PAPER, poles, **kw)


def _run(ctrl, meas, refs, dt=1e-3):
    state = ctrl.initial_state()
    out = []
    for k, (m, r) in enumerate(zip(meas, refs, strict=True)):
        u, state = ctrl.step(state, np.asarray(m, float), np.asarray(r, float), k * dt)
        assert state is None or all(isinstance(v, float) for v in state)
        out.append((u, state))
    return out


def test_paper_supervisory_switches_on_the_band_and_integrates_always():
    ctrl = make_controller("paper-supervisory", PAPER)
    assert isinstance(ctrl, PaperSupervisory)
    ref = [0.05, 0, 0, 0, 0]
    errors = [0.001, 0.001, 0.003, 0.003, 0.001]  # inside, inside, outside, outside, inside
    meas = [[0.05 + e, 0, 0, 0] for e in errors]
    out = _run(ctrl, meas, [ref] * len(errors))
    modes = [s[2] for _, s in out]
    assert modes == [0.0, 0.0, 1.0, 1.0, 0.0]
    z = [s[0] for _, s in out]
    assert_allclose(z, np.cumsum([0.0] + [1e-3 * e for e in errors[1:]]), rtol=1e-12)
    # the integral acts with the stabilising negative sign, only while the mode is on
    k0 = PAPER_GAINS[0]
    assert out[2][0] == pytest.approx(-k0 * 0.003 - 1.0 * z[2], rel=1e-12)
    assert out[4][0] == pytest.approx(-k0 * 0.001, rel=1e-12)


def test_smooth_supervisory_blend_hold_and_bumpless():
    ctrl = make_controller("supervisory-smooth", PAPER, {"hold_time": 0.002, "blend_time": 0.004})
    assert isinstance(ctrl, SmoothSupervisory)
    n = 12
    meas = [[0.051, 0, 0, 0]] * n
    out = _run(ctrl, meas, [[0.05, 0, 0, 0, 0]] * n)
    sig = [s[2] for _, s in out]
    assert sig[0] == 0.0 and sig[2] == 0.0  # held after the (initial) set-point change
    assert all(b >= a for a, b in zip(sig, sig[1:], strict=False))  # blends in monotonically
    assert sig[-1] == 1.0
    v = [s[0] for _, s in out]
    assert v[-1] < 0  # cart right of target -> integral pulls left
    # a set-point change holds the integral (no reset) and restarts the hold
    state = out[-1][1]
    x = np.array([0.051, 0, 0, 0])
    u_before, s1 = ctrl.step(state, x, np.array([0.05, 0, 0, 0, 0]), 0.012)
    u_after, s2 = ctrl.step(state, x, np.array([0.0511, 0, 0, 0, 0]), 0.012)
    assert s2[0] == state[0] and s2[2] == 0.0
    kick = ctrl.k[0] * (0.0511 - 0.05)  # the proportional kick of the new set point, nothing else
    assert u_after - u_before == pytest.approx(kick + s2[0] - s1[0], rel=1e-9)
    # far from the target the integral is frozen (conditional integration)
    far = _run(
        make_controller("supervisory-smooth", PAPER, {"hold_time": 0.0}),
        [[0.2 - 0.1, 0, 0, 0]] * 5,
        [[0.0, 0, 0, 0, 0]] * 5,
    )
    assert all(s[0] == 0.0 for _, s in far)


def test_smooth_supervisory_anti_windup_under_saturation():
    rig = with_overrides(PAPER, {"force_limit": 0.1})
    ctrl = make_controller("supervisory-smooth", rig, {"hold_time": 0.0, "blend_time": 1e-3})
    assert ctrl.force_max == 0.1
    # a persistent error whose feedback alone saturates the command: the integral must not wind
    # up (conditional integration) and must not absorb the feedback's excess either
    n = 2000
    out = _run(ctrl, [[-0.015, 0, 0, 0]] * n, [[0.0, 0, 0, 0, 0]] * n)
    assert all(u == 0.1 for u, _ in out)
    assert all(s[0] == 0.0 for _, s in out)
    free = make_controller("supervisory-smooth", PAPER, {"hold_time": 0.0, "blend_time": 1e-3})
    v_free = _run(free, [[-0.015, 0, 0, 0]] * n, [[0.0, 0, 0, 0, 0]] * n)[-1][1][0]
    assert v_free > 0.25  # without a limit the same error winds the integral up
    # an integral that pushes into the limit is bled back (back-calculation), not past zero
    k0 = ctrl.k[0]
    x = [-0.08 / k0, 0, 0, 0]  # feedback alone asks +0.08 N; with v = 0.1 the sum is 0.18 N
    state = (0.1, 0.0, 1.0, -0.08, 0.0, -10.0)
    vs = []
    for k in range(1, 1500):
        u, state = ctrl.step(state, np.array(x), np.zeros(5), k * 1e-3)
        vs.append(state[0])
        assert u <= 0.1
    assert vs[-1] == pytest.approx(0.02, abs=1e-3)  # u_unsat -> the limit: 0.08 + v = 0.1
    assert min(vs) > 0.0


def test_smooth_supervisory_survives_a_tight_force_limit():
    from cartseesaw.sim import simulate
    from cartseesaw.trajectories import SetPoint

    rig = with_overrides(PAPER, {"force_limit": 0.3})
    res = simulate(
        rig,
        make_controller("supervisory-smooth", rig),
        x0=(0.05, 0, 0, 0),
        reference=SetPoint(-0.04),
        duration=8.0,
    )
    assert res.ok
    assert np.max(np.abs(res.force)) <= 0.3
    assert res.states[-1, 0] == pytest.approx(-0.04, abs=1e-4)


def test_pid_back_calculation():
    rig = with_overrides(PAPER, {"force_limit": 0.2})
    ctrl = make_controller("pid", rig)
    out = _run(ctrl, [[-0.05, 0, 0, 0]] * 3000, [[0.0, 0, 0, 0, 0]] * 3000)
    assert all(u == 0.2 for u, _ in out)
    assert all(s[0] == 0.0 for _, s in out)  # no wind-up, no absorbed proportional excess
    # a wound-up integral is clamped to the actuator range at once
    u, s = ctrl.step((5.0, 0.0, 0.0), np.zeros(4), np.zeros(5), 1e-3)
    assert s[0] == 0.2 and u == 0.2


@pytest.mark.parametrize("name", NEW)
def test_controller_state_contract(name):
    ctrl = make_controller(name, PAPER)
    s = ctrl.initial_state()
    # The kernel's state row: a float64 vector (empty for a stateless law), never shared.
    assert isinstance(s, np.ndarray) and s.dtype == np.float64 and s.ndim == 1
    assert ctrl.initial_state() is not s
    u, s2 = ctrl.step(s, np.array([0.01, 0.0, -0.001, 0.0]), np.array([0.0, 0, 0, 0, 0]), 0.0)
    assert isinstance(u, float) and math.isfinite(u)
    assert len(ctrl.log_values(s2)) == len(ctrl.log_names)
    if name.startswith(("paper-sup", "supervisory")):
        assert ctrl.log_names[0] == "mode"
