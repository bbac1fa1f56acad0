"""The fast batch kernel (lanes, polynomial sin/cos) against the exact one."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from cartseesaw.controllers import make_controller
from cartseesaw.controllers.base import AbstractController
from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.errors import CartSeesawError
from cartseesaw.params import PAPER, with_overrides
from cartseesaw.sim import Timing
from cartseesaw.sim.batch import simulate_batch
from cartseesaw.sim.compiled import LANES, METRIC_NAMES, compiled_controller_names, fast_sincos
from cartseesaw.trajectories import SetPointSequence
from tests.tolerances import FAST_KERNEL_ATOL, FAST_KERNEL_RTOL, FAST_SINCOS_ATOL

DISCRETE = ("status", "within_stroke", "settled", "switch_count")


def test_fast_sincos_matches_libm():
    xs = np.concatenate([np.linspace(-2.0, 2.0, 20001), [0.0, -0.0, math.pi / 4, 1e-300]])
    for x in xs:
        s, c = fast_sincos(x)
        assert abs(s - math.sin(x)) <= FAST_SINCOS_ATOL, x
        assert abs(c - math.cos(x)) <= FAST_SINCOS_ATOL, x
    s, c = fast_sincos(math.nan)
    assert math.isnan(s) and math.isnan(c)


def sensed_rig(mass):
    """The paper rig with the pneumatic preset's sensors: noise, a 12-bit ADC, offsets."""
    return with_overrides(
        PAPER,
        {"cart_mass": mass, "position_noise_std": 2e-5, "angle_noise_std": 2e-5, "adc_bits": 12,
         "position_offset_error": 3e-4, "angle_offset_error": 1e-3, "angle_offset_drift": 1e-4},
    )  # fmt: skip


SCENARIOS = {
    "ideal sensors, one set point": dict(rig=lambda m: with_overrides(PAPER, {"cart_mass": m})),
    "sensors, set-point sequence, disturbance, delay": dict(
        rig=sensed_rig,
        reference=SetPointSequence(((0.0, 0.0), (0.7, 0.03), (1.4, -0.02))),
        disturbance=Disturbance(
            (
                Pulse(channel="load_torque", start=0.5, value=0.02, duration=0.3),
                Pulse(channel="cart_force", start=1.1, value=0.3, duration=0.2),
            )
        ),
        timing=Timing(n_sub=2, delay_steps=1),
    ),
}


def assert_metrics_close(fast, exact):
    for key in METRIC_NAMES:
        if key in DISCRETE:
            assert_array_equal(fast.metrics[key], exact.metrics[key], err_msg=key)
        else:
            assert_allclose(
                fast.metrics[key], exact.metrics[key], rtol=FAST_KERNEL_RTOL,
                atol=FAST_KERNEL_ATOL, err_msg=key,
            )  # fmt: skip


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", compiled_controller_names())
def test_fast_kernel_agrees_with_exact(name, scenario):
    spec = dict(SCENARIOS[scenario])
    make_rig = spec.pop("rig")
    rng = np.random.default_rng(1)
    n = 2 * LANES + 5  # a partial last block
    rigs = [make_rig(float(m)) for m in rng.uniform(0.33, 0.40, 3)]
    rigs = [rigs[i % 3] for i in range(n)]
    x0 = np.zeros((n, 4))
    x0[:, 0] = rng.uniform(-0.1, 0.1, n)
    x0[-1] = [0.0, 0.0, 1.5, 30.0]  # falls over: the stop path
    ctl = make_controller(name, PAPER)
    kw = dict(x0=x0, duration=2.0, timing=Timing(n_sub=2), seeds=7) | spec
    exact = simulate_batch(rigs, ctl, kernel="exact", **kw)
    fast = simulate_batch(rigs, ctl, **kw)  # the default kernel
    assert fast.info["kernel"] == "fast" and exact.info["kernel"] == "exact"
    assert "kernel_note" not in fast.info
    assert exact.metrics["status"][-1] == 2.0
    assert_metrics_close(fast, exact)
    serial = simulate_batch(rigs, ctl, parallel=False, **kw)
    for key in METRIC_NAMES:
        assert_array_equal(serial.metrics[key], fast.metrics[key], err_msg=key)


class Scripted(AbstractController):
    name = "scripted"

    def initial_state(self):
        return 0

    def step(self, state, measurement, reference, t):
        return 0.0, state


def test_traces_take_the_exact_kernel_and_bad_kernels_are_refused():
    ctl = make_controller("paper-lqr", PAPER)
    res = simulate_batch(PAPER, ctl, n=2, duration=0.1, trace_every=10)
    assert res.info["kernel"] == "exact" and "traces" in res.info["kernel_note"]
    with pytest.raises(CartSeesawError, match="compiled kernel"):
        simulate_batch(PAPER, Scripted(), n=2, duration=0.1)
    with pytest.raises(CartSeesawError, match="kernel"):
        simulate_batch(PAPER, ctl, n=2, duration=0.1, kernel="quick")


def test_one_specialisation_of_the_fast_kernel_whatever_the_batch_size():
    from cartseesaw.sim.fast import batch_fast

    ctl = make_controller("paper-lqr", PAPER)  # no controller state: an empty state row
    for n in (1, 2, LANES, 2 * LANES + 1):
        simulate_batch(PAPER, ctl, n=n, duration=0.01)
    assert len(batch_fast.signatures) == 1, batch_fast.signatures
