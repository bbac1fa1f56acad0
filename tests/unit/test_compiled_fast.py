"""The fast batch kernel (lanes, polynomial sin/cos) against the exact one."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from cartseesaw.controllers import make_controller
from cartseesaw.controllers.base import AbstractController
from cartseesaw.errors import CartSeesawError
from cartseesaw.params import PAPER, with_overrides
from cartseesaw.sim import Timing
from cartseesaw.sim.batch import simulate_batch
from cartseesaw.sim.compiled import LANES, METRIC_NAMES, compiled_controller_names, fast_sincos
from tests.tolerances import FAST_KERNEL_ATOL, FAST_KERNEL_RTOL, FAST_SINCOS_ATOL

DISCRETE = ("status", "within_stroke", "settled", "switch_count")
NOISY = with_overrides(PAPER, {"position_noise_std": 2e-4})


def test_fast_sincos_matches_libm():
    xs = np.concatenate([np.linspace(-2.0, 2.0, 20001), [0.0, -0.0, math.pi / 4, 1e-300]])
    for x in xs:
        s, c = fast_sincos(x)
        assert abs(s - math.sin(x)) <= FAST_SINCOS_ATOL, x
        assert abs(c - math.cos(x)) <= FAST_SINCOS_ATOL, x
    s, c = fast_sincos(math.nan)
    assert math.isnan(s) and math.isnan(c)


@pytest.mark.parametrize("name", compiled_controller_names())
def test_fast_kernel_agrees_with_exact(name):
    rng = np.random.default_rng(1)
    n = 2 * LANES + 5  # a partial last block
    rigs = [with_overrides(PAPER, {"cart_mass": float(m)}) for m in rng.uniform(0.9, 1.1, 3)]
    rigs = [rigs[i % 3] for i in range(n)]
    x0 = np.zeros((n, 4))
    x0[:, 0] = rng.uniform(-0.12, 0.12, n)
    x0[-1] = [0.0, 0.0, 1.5, 30.0]  # falls over: the stop path
    ctl = make_controller(name, PAPER)
    kw = dict(x0=x0, duration=2.0, timing=Timing(n_sub=2))
    exact = simulate_batch(rigs, ctl, **kw)
    fast = simulate_batch(rigs, ctl, kernel="fast", **kw)
    assert fast.info["kernel"] == "fast"
    assert exact.metrics["status"][-1] == 2.0
    for key in METRIC_NAMES:
        if key in DISCRETE:
            assert_array_equal(fast.metrics[key], exact.metrics[key], err_msg=key)
        else:
            assert_allclose(
                fast.metrics[key], exact.metrics[key], rtol=FAST_KERNEL_RTOL,
                atol=FAST_KERNEL_ATOL, err_msg=key,
            )  # fmt: skip


class Scripted(AbstractController):
    name = "scripted"

    def initial_state(self):
        return 0

    def step(self, state, measurement, reference, t):
        return 0.0, state


def test_fast_kernel_refuses_what_it_does_not_cover():
    ctl = make_controller("paper-lqr", PAPER)
    with pytest.raises(CartSeesawError, match="ideal sensors"):
        simulate_batch(NOISY, ctl, n=2, duration=0.1, kernel="fast")
    with pytest.raises(CartSeesawError, match="compiled kernel"):
        simulate_batch(PAPER, Scripted(), n=2, duration=0.1, kernel="fast")
    with pytest.raises(CartSeesawError, match="kernel"):
        simulate_batch(PAPER, ctl, n=2, duration=0.1, kernel="quick")
