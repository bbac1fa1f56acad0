"""The pneumatic rig's fast batch kernel (lanes) against the exact one.

The lane kernel runs the exact sample's functions in the same order with the same libm ``exp``
and no FMA contraction, so its metrics equal the exact kernel's bit for bit: the tests compare
with ``assert_array_equal`` (a tolerance of zero, stricter than issue 11's 1e-9). A looser
tolerance would not do for this rig anyway: ``exp_poly`` and FMA (1-ulp differences per
evaluation) grow through LuGre's stick-slip to ~1e-2 relative in a metric within 1 s
(docs/pneumatic.md, "Cost of a sample").
"""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from cartseesaw.controllers import make_controller
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.params import PNEUMATIC, with_overrides
from cartseesaw.sim import Timing
from cartseesaw.sim.batch import simulate_batch
from cartseesaw.sim.compiled import LANES, METRIC_NAMES, compiled_controller_names
from cartseesaw.trajectories import SetPointSequence

NO_FRICTION = {
    "seal_coulomb_friction": 0.0,
    "seal_static_friction": 0.0,
    "seal_viscous_friction": 0.0,
    "pivot_coulomb_friction": 0.0,
    "pivot_static_friction": 0.0,
}


def varied_rigs(n, rng, extra=None):
    """Rigs of the Monte-Carlo floor command: cart mass and spring drawn per rollout."""
    rigs = []
    for _ in range(n):
        over = {
            "cart_mass": float(rng.uniform(0.33, 0.40)),
            "spring_stiffness": float(PNEUMATIC.seesaw.spring_stiffness * rng.uniform(0.95, 1.05)),
        }
        rigs.append(with_overrides(PNEUMATIC, over | (extra or {})))
    return rigs


def assert_same_metrics(fast, exact):
    for key in METRIC_NAMES:
        assert_array_equal(fast.metrics[key], exact.metrics[key], err_msg=key)


SCENARIOS = {
    "one set point": {},
    "set-point sequence, disturbance, delay": dict(
        reference=SetPointSequence(((0.0, 0.0), (0.3, 0.03), (0.6, -0.02))),
        disturbance=Disturbance(
            (
                Pulse(channel="load_torque", start=0.2, value=0.02, duration=0.2),
                Pulse(channel="cart_force", start=0.5, value=0.3, duration=0.1),
            )
        ),
        timing=Timing(delay_steps=1),
    ),
}


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", compiled_controller_names(PNEUMATIC))
def test_fast_kernel_equals_exact_on_the_pneumatic_rig(name, scenario):
    rng = np.random.default_rng(5)
    n = LANES + 5  # a partial last block
    rigs = varied_rigs(n, rng)
    x0 = np.zeros((n, 4))
    x0[:, 0] = rng.uniform(-0.05, 0.05, n)
    x0[-1] = [0.0, 0.0, 0.3, 20.0]  # falls over: the stop path
    ctl = make_controller(name, PNEUMATIC)
    kw = dict(x0=x0, duration=0.8, seeds=11) | SCENARIOS[scenario]
    exact = simulate_batch(rigs, ctl, kernel="exact", **kw)
    fast = simulate_batch(rigs, ctl, **kw)  # the default kernel
    assert fast.info["kernel"] == "fast" and exact.info["kernel"] == "exact"
    assert "kernel_note" not in fast.info
    assert exact.metrics["status"][-1] == 2.0  # the last rollout fell
    assert np.ptp(exact.metrics["iae_r"][:-1]) > 1e-4  # the rollouts differ
    assert_same_metrics(fast, exact)


def test_rollouts_are_grouped_by_actuator_and_keep_their_order():
    # two supply pressures interleaved: two groups, each padded to whole blocks
    rng = np.random.default_rng(2)
    n = 2 * LANES + 3
    rigs = [
        with_overrides(r, {"supply_pressure_abs": 6.5e5 if i % 2 else 7.0e5})
        for i, r in enumerate(varied_rigs(n, rng))
    ]
    ctl = make_controller("paper-supervisory", PNEUMATIC)
    kw = dict(x0=[0.03, 0.0, 0.0, 0.0], duration=0.5, seeds=4)
    exact = simulate_batch(rigs, ctl, kernel="exact", **kw)
    fast = simulate_batch(rigs, ctl, **kw)
    serial = simulate_batch(rigs, ctl, parallel=False, **kw)
    assert fast.info["kernel"] == "fast"
    assert_same_metrics(fast, exact)
    assert_same_metrics(serial, exact)
    odd, even = exact.metrics["peak_force"][1::2], exact.metrics["peak_force"][0::2]
    assert not np.array_equal(odd[: even.size - 1], even[: even.size - 1])


@pytest.mark.parametrize(
    "case, words",
    [
        ("no friction", "pneumatic actuator with friction"),
        ("linear plant", "nonlinear plant"),
        ("traces", "traces"),
        ("many actuators", "actuator parameter sets"),
    ],
)
def test_the_exact_kernel_runs_where_the_lanes_do_not_apply_and_says_why(case, words):
    rig = PNEUMATIC
    kw = dict(x0=[0.02, 0.0, 0.0, 0.0], duration=0.1, seeds=3, n=3)
    if case == "no friction":
        rig = with_overrides(PNEUMATIC, NO_FRICTION)
    elif case == "linear plant":
        from cartseesaw.sim import build_model

        rig = build_model(PNEUMATIC, plant="linear")
    elif case == "traces":
        kw["trace_every"] = 10
    else:  # every rollout its own supply pressure: lane blocks of one rollout each
        rig = [
            with_overrides(PNEUMATIC, {"supply_pressure_abs": 6.0e5 + 1e3 * i}) for i in range(3)
        ]
        kw.pop("n")
    ctl = make_controller("lqr", PNEUMATIC)
    default = simulate_batch(rig, ctl, **kw)
    exact = simulate_batch(rig, ctl, kernel="exact", **kw)
    assert default.info["kernel"] == "exact"
    note = default.info["kernel_note"]
    assert "fast kernel does not cover" in note and words in note and "\n" not in note
    assert_same_metrics(default, exact)
