"""The compiled engine against the interpreted one: equal traces, bit for bit, and the same metrics.

Both engines run the same controller kernels and the same sample path (sim/sample.py), so every
comparison of traces here is ``assert_array_equal``; only the streaming metrics against
``compute_metrics`` (another summation order) use a tolerance.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from cartseesaw.analysis.metrics import compute_metrics
from cartseesaw.controllers import ConstantForce, StateFeedback, ZeroForce, make_controller
from cartseesaw.controllers.base import AbstractController, AbstractKernelController
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.params import PAPER, preset, with_overrides
from cartseesaw.sim import Timing, build_model, simulate
from cartseesaw.sim.batch import simulate_batch
from cartseesaw.sim.compiled import METRIC_NAMES, compiled_controller_names
from cartseesaw.trajectories import SetPoint, SetPointSequence
from tests.tolerances import STREAMING_METRICS_ATOL, STREAMING_METRICS_RTOL

PAPER_GAINS = [6.73, 2.23, -0.38, -0.16]
NOISY = with_overrides(PAPER, {"position_noise_std": 2e-4, "angle_noise_std": 1e-4})
PNEUMATIC = preset("pneumatic")
PNEUMATIC_P = with_overrides(PNEUMATIC, {"pressure_sensors": True})
FRICTION = with_overrides(
    NOISY,
    {"seal_viscous_friction": 0.5, "pivot_coulomb_friction": 0.005, "pivot_static_friction": 0.006},
)
X0 = [0.08, 0.0, 0.0, 0.0]


def controller_cases():
    """One controller per family that has a compiled twin, built the way users build them."""
    cases = {
        "none": ZeroForce(),
        "constant": ConstantForce(0.05),
        "state-feedback": StateFeedback(PAPER_GAINS),
        "state-feedback+ff": StateFeedback(PAPER_GAINS, feedforward=True),
    }
    for name in ("paper-lqr", "lqr", "lqr-ff", "paper-supervisory", "supervisory-smooth", "pid",
                 "place"):  # fmt: skip
        try:
            cases[name] = make_controller(name, PAPER)
        except ValueError:
            continue  # not on this branch
    return cases


CASES = controller_cases()
TRACE_FIELDS = (
    "states",
    "force",
    "force_cmd",
    "measurements",
    "estimates",
    "reference",
    "disturbance",
)


def assert_same_run(a, b):
    assert a.status == b.status
    for name in (*TRACE_FIELDS, "actuator_states", "inputs"):
        assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert list(a.controller_log) == list(b.controller_log)
    for name, values in a.controller_log.items():
        assert_array_equal(b.controller_log[name], values, err_msg=name)


def both(rig, controller, **kw):
    return (
        simulate(rig, controller, **kw),
        simulate(rig, controller, engine="compiled", **kw),
    )


PYTHON_CONTROLLERS = {"mpc"}
"""Registered controllers written in Python (a QP solver per sample): they take the Python loop."""


def test_every_registered_controller_runs_on_a_kernel():
    from cartseesaw.controllers import controller_names

    assert set(compiled_controller_names()) == set(controller_names()) - PYTHON_CONTROLLERS
    assert all(isinstance(c, AbstractKernelController) for c in CASES.values())
    assert set(CASES) >= set(controller_names()) - PYTHON_CONTROLLERS


@pytest.mark.parametrize("rig", [PAPER, NOISY], ids=["ideal-sensors", "noisy"])
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_equals_interpreted(name, rig):
    a, b = both(rig, CASES[name], x0=X0, reference=SetPoint(0.02), duration=2.0, seed=7)
    assert_same_run(a, b)
    if rig is NOISY:
        assert not np.array_equal(a.measurements[:, 0], a.states[:, 0])


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_equals_interpreted_delay_disturbance_sequence_limit(name):
    rig = with_overrides(NOISY, {"force_limit": 0.3})
    dist = Disturbance(
        (
            Pulse(channel="load_torque", start=0.3, value=0.05, duration=0.2),
            Pulse(channel="cart_force", start=0.70005, value=-0.1),
        )
    )
    kw = dict(
        x0=[0.05, 0.01, -0.01, 0.0],
        reference=SetPointSequence(((0.0, 0.0), (0.5, 0.03), (1.2, -0.02))),
        duration=1.5,
        timing=Timing(dt=2e-3, n_sub=3, delay_steps=1),
        disturbance=dist,
        seed=11,
    )
    a, b = both(rig, CASES[name], **kw)
    assert_same_run(a, b)


def test_the_model_kept_for_a_rig_follows_the_rig():
    # simulate() keeps the composed model of the last rigs: another rig must not reuse it.
    from cartseesaw.sim import sampled_data

    ctl = make_controller("state-feedback", PAPER)
    kw = dict(x0=X0, duration=0.2, engine="compiled")
    limit = 0.05  # [N], well under the ~0.5 N the controller asks for at r = 0.08 m
    free = simulate(PAPER, ctl, **kw)
    capped = simulate(with_overrides(PAPER, {"force_limit": limit}), ctl, **kw)
    assert np.max(np.abs(capped.force)) <= limit < np.max(np.abs(free.force))
    assert_same_run(simulate(PAPER, ctl, **kw), free)
    assert sampled_data._model_of(PAPER) is sampled_data._model_of(PAPER)


def test_linear_plant_takes_the_generic_path_and_agrees():
    model = build_model(PAPER, plant="linear", linearize_at=0.05)
    a, b = both(model, StateFeedback(PAPER_GAINS, True), x0=X0, reference=SetPoint(0.05),
                duration=1.0)  # fmt: skip
    assert_same_run(a, b)


def test_fall_over_stops_both_engines_at_the_same_sample():
    rig = with_overrides(PAPER, {"spring_stiffness": 0.01})
    a, b = both(rig, ZeroForce(), x0=[0.1, 0, 0, 0], duration=20.0)
    assert "fell over" in a.status
    assert_same_run(a, b)
    ma, mb = compute_metrics(a), compute_metrics(b)
    assert ma["settling_time_r"] == mb["settling_time_r"]


class Scripted(AbstractController):
    name = "scripted"

    def initial_state(self):
        return 0

    def step(self, state, measurement, reference, t):
        return 0.0, state + 1


def test_compiled_engine_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="compiled kernel"):
        simulate(PAPER, Scripted(), duration=0.1, engine="compiled")
    with pytest.raises(ValueError, match="engine: got 'fast'"):
        simulate(PAPER, ZeroForce(), duration=0.1, engine="fast")


def test_nonfinite_command_is_an_error_in_both_engines():
    ctl = ConstantForce(0.0)
    ctl.params[0, 0] = math.nan  # only reachable by mutating a built controller's kernel row
    for engine in ("interpreted", "compiled"):
        with pytest.raises(ValueError, match="non-finite force command"):
            simulate(PAPER, ctl, duration=0.01, engine=engine)


def batch_inputs():
    rigs = [
        with_overrides(NOISY, {"cart_mass": m, "spring_stiffness": k})
        for m, k in ((0.368, 8.98), (0.40, 8.5), (0.33, 9.4), (0.38, 9.0))
    ]
    x0 = np.array([[0.08, 0, 0, 0], [0.05, 0, 0.01, 0], [-0.06, 0.1, 0, 0], [0.0, 0, 0, 0.2]])
    ctls = [StateFeedback(PAPER_GAINS), StateFeedback([7.0, 2.5, -0.3, -0.2], True)] * 2
    return rigs, x0, ctls, [5, 6, 7, 100]


def test_batch_equals_stack_of_single_calls():
    rigs, x0, ctls, seeds = batch_inputs()
    ref = SetPointSequence(((0.0, 0.0), (1.0, 0.02)))
    res = simulate_batch(rigs, ctls, x0=x0, reference=ref, duration=2.0, seeds=seeds,
                         trace_every=1)  # fmt: skip
    for i in range(4):
        single = simulate(rigs[i], ctls[i], x0=x0[i], reference=ref, duration=2.0,
                          seed=seeds[i])  # fmt: skip
        assert_array_equal(res.states[i], single.states)  # fmt: skip
        assert_array_equal(res.force[i], single.force)  # fmt: skip
        expected = compute_metrics(single)
        got = res.row(i)
        for name in METRIC_NAMES[2:]:
            if name in expected:
                assert_allclose(got[name], float(expected[name]), rtol=STREAMING_METRICS_RTOL,
                                atol=STREAMING_METRICS_ATOL, err_msg=name)  # fmt: skip
        assert res.status_text(i) == single.status


def test_batch_traces_are_decimated():
    res = simulate_batch(PAPER, StateFeedback(PAPER_GAINS), x0=X0, duration=1.0, n=3,
                         trace_every=100)  # fmt: skip
    assert res.states.shape == (3, 11, 4)
    assert_allclose(res.trace_time, np.arange(11) * 0.1, rtol=0, atol=1e-15)
    full = simulate(PAPER, StateFeedback(PAPER_GAINS), x0=X0, duration=1.0)
    assert_array_equal(res.states[1], full.states[::100])
    none = simulate_batch(PAPER, StateFeedback(PAPER_GAINS), x0=X0, duration=1.0, n=3)
    assert none.traces is None


def test_batch_is_deterministic_and_parallel_equals_serial():
    rigs, x0, ctls, seeds = batch_inputs()
    runs = [
        simulate_batch(rigs, ctls, x0=x0, duration=1.0, seeds=seeds, parallel=p)
        for p in (True, True, False)
    ]
    for other in runs[1:]:
        for name in METRIC_NAMES:
            assert_array_equal(other.metrics[name], runs[0].metrics[name])
    shifted = simulate_batch(rigs, ctls, x0=x0, duration=1.0, seeds=[1, 2, 3, 4])
    assert not np.array_equal(shifted.metrics["iae_r"], runs[0].metrics["iae_r"])


def test_integer_seed_gives_consecutive_seeds():
    res = simulate_batch(NOISY, ZeroForce(), duration=0.05, n=3, seeds=10)
    assert_array_equal(res.seeds, [10, 11, 12])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": 0}, "n: got 0"),
        ({"x0": np.zeros((2, 4)), "n": 3}, "length 3"),
        ({"seeds": -1}, "seeds: got -1"),
        ({"trace_every": -1}, "trace_every"),
        ({"x0": [0.3, 0, 0, 0]}, "x0.r"),
    ],
)
def test_batch_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate_batch(PAPER, ZeroForce(), duration=0.1, **kwargs)


def test_batch_refuses_traces_that_do_not_fit():
    with pytest.raises(ValueError, match="trace_every"):
        simulate_batch(PAPER, ZeroForce(), duration=10.0, n=100_000, trace_every=1)


def test_smooth_transfer_reference_in_both_engines_and_the_batch():
    from cartseesaw.trajectories import TransferSequence

    ref = TransferSequence(((0.0, 0.0), (0.2, 0.05)), 0.6)
    ctl = make_controller("lqr-ff", PAPER)
    a, b = both(NOISY, ctl, reference=ref, duration=1.2, seed=2)
    assert_same_run(a, b)
    assert np.unique(a.reference[:, 0]).size > 100  # a transfer, not steps
    rigs = [NOISY, with_overrides(NOISY, {"cart_mass": 0.4}), NOISY]
    res = simulate_batch(rigs, ctl, reference=ref, duration=1.2, seeds=[2, 3, 4], trace_every=1)
    assert_array_equal(res.states[0], a.states)  # fmt: skip
    heavy = simulate(rigs[1], ctl, reference=ref, duration=1.2, seed=3)
    assert_array_equal(res.states[1], heavy.states)  # fmt: skip


@pytest.mark.parametrize(
    "rig", [PNEUMATIC, PNEUMATIC_P, FRICTION], ids=["pneumatic", "pressure-sensors", "friction"]
)
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_equals_interpreted_on_the_realistic_rig(name, rig):
    controller = CASES[name] if rig is FRICTION else controller_cases_for(rig)[name]
    a, b = both(rig, controller, x0=X0, reference=SetPoint(0.02), duration=0.6, seed=5)
    assert_same_run(a, b)
    assert_array_equal(b.actuator_states, a.actuator_states)  # fmt: skip
    assert_array_equal(b.inputs, a.inputs)  # fmt: skip


def controller_cases_for(rig):
    cases = dict(CASES)
    for name in list(cases):
        if name in ("none", "constant") or name.startswith("state-feedback"):
            continue
        cases[name] = make_controller(name, rig)
    return cases


def test_pneumatic_batch_equals_single_calls():
    rigs = [PNEUMATIC_P, with_overrides(PNEUMATIC_P, {"cart_mass": 0.4})]
    ctl = make_controller("paper-supervisory", PNEUMATIC)
    res = simulate_batch(rigs, ctl, x0=X0, duration=0.5, seeds=[8, 9], trace_every=1)
    for i in range(2):
        single = simulate(rigs[i], ctl, x0=X0, duration=0.5, seed=8 + i)
        assert_array_equal(res.states[i], single.states)  # fmt: skip
        assert_allclose(res.row(i)["iae_r"], compute_metrics(single)["iae_r"],
                        rtol=STREAMING_METRICS_RTOL)  # fmt: skip


@pytest.mark.parametrize("name", ["supervisory-smooth", "pid", "paper-supervisory", "lqr-ff"])
def test_compiled_equals_interpreted_through_long_saturation(name):
    # Anti-windup (back-calculation, clamping) only acts while the actuator sits at its limit.
    rig = with_overrides(NOISY, {"force_limit": 0.2})
    controller = make_controller(name, rig)
    ref = SetPointSequence(((0.0, 0.0), (1.0, 0.06), (3.0, -0.04)))
    a, b = both(rig, controller, x0=X0, reference=ref, duration=5.0, seed=1)
    assert np.count_nonzero(np.abs(a.force) >= 0.2) > 100
    assert_same_run(a, b)
