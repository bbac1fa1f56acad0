import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from numpy.testing import assert_allclose, assert_array_equal

from cartseesaw.controllers import ConstantForce, StateFeedback, ZeroForce
from cartseesaw.controllers.base import AbstractController
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.params import PAPER, SeesawParams, SensorParams, with_overrides
from cartseesaw.plant import CartSeesawPlant
from cartseesaw.sim import Timing, build_model, simulate
from cartseesaw.sim.model import advance
from cartseesaw.trajectories import SetPoint
from tests.tolerances import (
    ENERGY_DRIFT_REL,
    RK4_ORDER_MAX,
    RK4_ORDER_MIN,
    ROUNDOFF_ATOL,
    ROUNDOFF_RTOL,
)

PAPER_GAINS = [6.73, 2.23, -0.38, -0.16]


class Scripted(AbstractController):
    """Plays back a fixed force sequence, one value per sample."""

    name = "scripted"

    def __init__(self, forces):
        self.forces = np.asarray(forces)

    def initial_state(self):
        return 0

    def step(self, state, measurement, reference, t):
        return float(self.forces[min(state, self.forces.size - 1)]), state + 1


def linear_model(r_star=0.0):
    return build_model(PAPER, plant="linear", linearize_at=r_star)


def augmented_expm(a, b, u, x0, t):
    """Exact solution of x' = A x + B u with u constant, through the augmented exponential."""
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a
    m[:n, n] = b * u
    return (scipy.linalg.expm(m * t) @ np.append(x0, 1.0))[:n]


def test_rk4_convergence_order_against_expm():
    model = linear_model()
    a = model.pp[12:28].reshape(4, 4)
    b = model.pp[28:32]
    x0 = np.array([0.05, 0.0, 0.01, 0.0])
    u = 0.3
    horizon = 0.2
    exact = augmented_expm(a, b, u, x0, horizon)
    times, values = Disturbance().schedule()
    errors, steps = [], [2, 4, 8, 16]
    for n_sub in steps:
        got = advance(x0, np.array([u]), 0.0, horizon, n_sub, model.pp, model.pa, times, values)
        errors.append(np.linalg.norm(got - exact))
    order = -np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert RK4_ORDER_MIN < order < RK4_ORDER_MAX


def test_sampled_data_equals_zoh_discretisation():
    model = linear_model()
    a = model.pp[12:28].reshape(4, 4)
    b = model.pp[28:32].reshape(4, 1)
    ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), 1e-3, "zoh")
    rng = np.random.default_rng(0)
    forces = rng.normal(0, 0.5, 2001)
    x0 = np.array([0.02, 0.0, -0.01, 0.1])
    # RK4 at 0.1 ms, as ROUNDOFF_RTOL assumes (the rig's default n_sub = 1 errs ~2e-10 here).
    res = simulate(model, Scripted(forces), x0=x0, duration=2.0, timing=Timing(n_sub=10))
    x = x0.copy()
    expected = [x]
    for k in range(2000):
        x = ad @ x + bd[:, 0] * forces[k]
        expected.append(x)
    assert_allclose(res.states, np.array(expected), rtol=ROUNDOFF_RTOL, atol=ROUNDOFF_ATOL)


def test_energy_conserved_without_input_or_damping():
    rig = with_overrides(PAPER, {"end_stops": False})
    plant = CartSeesawPlant(rig.seesaw)
    x0 = [0.05, 0.0, 0.02, 0.0]
    drifts = {}
    for dt, n_sub in ((1e-3, 10), (0.02, 1), (0.02, 2)):
        res = simulate(rig, ZeroForce(), x0=x0, duration=1.5, timing=Timing(dt=dt, n_sub=n_sub))
        assert res.ok
        e = np.array([plant.energy(x) for x in res.states])
        drifts[dt / n_sub] = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drifts[1e-4] < ENERGY_DRIFT_REL
    # At coarse steps the drift is RK4 truncation, not round-off: halving the step cuts it by
    # about 2^4 (2^5 per step, over twice the steps).
    assert 10 < drifts[0.02] / drifts[0.01] < 40


def test_mirror_symmetry_of_closed_loop():
    ctl = StateFeedback(PAPER_GAINS)
    a = simulate(PAPER, ctl, x0=[0.08, 0.0, 0.01, 0.0], duration=3.0)
    b = simulate(PAPER, ctl, x0=[-0.08, 0.0, -0.01, 0.0], duration=3.0)
    assert_allclose(a.states, -b.states, rtol=0, atol=1e-15)


def test_paper_gains_stabilise_and_leave_gravity_offset():
    res = simulate(
        PAPER,
        StateFeedback(PAPER_GAINS),
        x0=[0.0, 0, 0, 0],
        reference=SetPoint(0.05),
        duration=60.0,
    )
    assert res.ok
    eq = CartSeesawPlant(PAPER.seesaw).equilibrium(0.05)
    # Without tau* the cart settles off target, offset by about tau*/k1 + k3/k1 theta-error.
    final = res.states[-5000:, 0].mean()
    assert abs(final - 0.05) > 0.005
    ff = simulate(
        PAPER,
        StateFeedback(PAPER_GAINS, feedforward=True),
        x0=eq.state(),
        reference=SetPoint(0.05),
        duration=1.0,
    )
    assert_allclose(ff.states[-1], eq.state(), atol=1e-12)


def test_seeded_noise_is_deterministic():
    rig = with_overrides(PAPER, {"position_noise_std": 1e-4, "angle_noise_std": 1e-4})
    ctl = StateFeedback(PAPER_GAINS)
    runs = [simulate(rig, ctl, x0=[0.05, 0, 0, 0], duration=1.0, seed=s) for s in (3, 3, 4)]
    assert_array_equal(runs[0].states, runs[1].states)
    assert_array_equal(runs[0].measurements, runs[1].measurements)
    assert not np.array_equal(runs[0].measurements, runs[2].measurements)
    noise = runs[0].measurements[:, 0] - runs[0].states[:, 0]
    assert np.std(noise) == pytest.approx(1e-4, rel=0.1)


def test_one_sample_delay_shifts_the_input():
    forces = np.linspace(0, 1, 11)
    plain = simulate(PAPER, Scripted(forces), duration=0.01)
    delayed = simulate(PAPER, Scripted(forces), duration=0.01, timing=Timing(delay_steps=1))
    assert_array_equal(delayed.force[1:], plain.force[:-1])
    assert delayed.force[0] == 0.0


def test_force_limit_saturates():
    rig = with_overrides(PAPER, {"force_limit": 0.5})
    res = simulate(rig, ConstantForce(3.0), duration=0.05)
    assert_array_equal(res.force, 0.5)
    assert_array_equal(res.force_cmd, 3.0)


def test_load_torque_step_enters_at_its_time():
    dist = Disturbance((Pulse(channel="load_torque", start=0.5, value=0.2),))
    res = simulate(PAPER, ZeroForce(), duration=1.0, disturbance=dist)
    k = int(0.5 / 1e-3)
    assert_array_equal(res.states[: k + 1, 2], 0.0)
    assert res.states[k + 10, 3] > 0  # counter-clockwise torque tips the seesaw up
    assert res.disturbance[k, 0] == 0.2 and res.disturbance[k - 1, 0] == 0.0


def test_end_stops_hold_the_cart_and_dissipate():
    rig = with_overrides(PAPER, {"spring_stiffness": 50.0})
    res = simulate(rig, ConstantForce(5.0), x0=[0.1, 0, 0, 0], duration=1.0)
    assert res.ok
    assert res.states[:, 0].max() < 0.12 + 0.003  # penetration of a few mm, no tunnelling
    assert res.states[-1, 0] == pytest.approx(0.12, abs=1e-3)


def test_open_loop_is_unstable():
    # The saddle at +1.95 1/s: a cart right of centre tips the seesaw clockwise and slides on.
    free = simulate(
        with_overrides(PAPER, {"end_stops": False}), ZeroForce(), x0=[0.005, 0, 0, 0], duration=5.0
    )
    assert free.states[-1, 0] > 1.0
    stopped = simulate(PAPER, ZeroForce(), x0=[0.005, 0, 0, 0], duration=5.0)
    assert stopped.states[-1, 0] == pytest.approx(0.12, abs=2e-3)


def test_seesaw_falling_over_stops_the_run():
    rig = with_overrides(PAPER, {"spring_stiffness": 0.01})
    res = simulate(rig, ZeroForce(), x0=[0.1, 0, 0, 0], duration=20.0)
    assert "fell over" in res.status
    last = np.flatnonzero(np.isfinite(res.states[:, 0]))[-1]
    assert abs(res.states[last, 2]) >= math.pi / 2
    assert np.all(np.isnan(res.states[last + 1 :, 0]))


def test_non_finite_command_is_an_error():
    with pytest.raises(ValueError, match="non-finite force command"):
        simulate(PAPER, Scripted([math.nan]), duration=0.01)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, "duration: got -1.0"),
        ({"duration": math.inf}, "duration: got inf"),
        ({"duration": 1e9}, "fits in memory"),
        ({"x0": [0, 0, math.pi / 2, 0]}, "x0.theta"),
        ({"x0": [0.2, 0, 0, 0]}, "x0.r"),
        ({"x0": [0, 0, 0]}, "x0: got"),
        ({"reference": SetPoint(0.2)}, "setpoint: got 0.2"),
    ],
)
def test_bad_simulation_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate(PAPER, ZeroForce(), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt: got 0.0"),
        ({"dt": -1e-3}, "dt: got"),
        ({"n_sub": 0}, "n_sub: got 0"),
        ({"delay_steps": 2}, "delay_steps"),
    ],
)
def test_bad_timing(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Timing(**kwargs)


def test_bad_parameters_name_the_field():
    with pytest.raises(
        ValueError, match=r"cart_mass: got -0.1, expected a finite number > 0 \[kg\]"
    ):
        SeesawParams(cart_mass=-0.1)
    with pytest.raises(ValueError, match="seesaw_inertia: got nan"):
        SeesawParams(seesaw_inertia=math.nan)
    with pytest.raises(ValueError, match="position_noise_std: got inf"):
        SensorParams(position_noise_std=math.inf)
    with pytest.raises(ValueError, match="valid names: .*cart_mass"):
        with_overrides(PAPER, {"cart_mas": 1.0})


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_number_as_reference_is_a_set_point(engine):
    """``reference=0.05`` means SetPoint(0.05): the same trace, bit for bit, on both engines."""
    ctl = StateFeedback([6.73, 2.23, -0.38, -0.16])
    kw = dict(duration=0.5, timing=Timing(n_sub=1), engine=engine)
    by_number = simulate(PAPER, ctl, reference=0.05, **kw)
    by_object = simulate(PAPER, ctl, reference=SetPoint(0.05), **kw)
    assert_array_equal(by_number.states, by_object.states)
    assert by_number.reference[-1, 0] == 0.05


def test_a_reference_that_is_not_one_names_the_field():
    with pytest.raises(ValueError, match=r"reference: got 'x', expected a set point in m"):
        simulate(PAPER, ZeroForce(), reference="x", duration=0.1)
