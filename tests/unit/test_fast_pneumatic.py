"""The pneumatic state-step over lanes (issue 14) against the scalar one."""

import math

import numpy as np
import pytest

from cartseesaw.disturbances import Disturbance, Pulse
from cartseesaw.friction import EXP_MIN, exp_poly
from cartseesaw.params import PAPER, PNEUMATIC
from cartseesaw.sim import build_model
from cartseesaw.sim.fast_pneumatic import N_STATES, advance_lanes
from cartseesaw.sim.model import advance, stage_inputs
from tests.tolerances import EXP_POLY_ULP, LANE_STEP_RTOL

LANES = 16
SAMPLES = 300


def test_exp_poly_matches_libm():
    xs = np.concatenate([np.linspace(EXP_MIN, 709.0, 20001), np.linspace(-2.0, 2.0, 4001)])
    worst = max(abs(exp_poly(a) - math.exp(a)) / math.ulp(math.exp(a)) for a in xs)
    assert worst <= EXP_POLY_ULP
    assert exp_poly(EXP_MIN - 1.0) == 0.0
    assert math.isnan(exp_poly(math.nan))


@pytest.mark.parametrize("disturbed", [False, True], ids=["no disturbance", "load pulse"])
def test_advance_lanes_agrees_with_advance(disturbed):
    model = build_model(PNEUMATIC)
    dist = (
        Disturbance((Pulse(channel="load_torque", start=0.05, value=0.02, duration=0.1),))
        if disturbed
        else Disturbance()
    )
    times, values = dist.schedule()
    rng = np.random.default_rng(3)
    x = np.empty((N_STATES, LANES))
    for ln in range(LANES):
        x[:, ln] = model.initial_state(
            np.array([rng.uniform(-0.1, 0.1), 0.0, rng.uniform(-0.02, 0.02), 0.0])
        )
    volts = np.stack([rng.uniform(3.0, 7.0, LANES), rng.uniform(3.0, 7.0, LANES),
                      np.full(LANES, 5.0)])  # fmt: skip
    w = np.stack([stage_inputs(*volts[:, ln], model.pa) for ln in range(LANES)], axis=1)
    work = np.empty((5, N_STATES, LANES))
    lanes = x.copy()
    for k in range(SAMPLES):
        advance_lanes(lanes, w, k * 1e-3, 1e-3, 4, model.pp, model.pa, times, values,
                      disturbed, work)  # fmt: skip
    for ln in range(LANES):
        xi = x[:, ln].copy()
        for k in range(SAMPLES):
            xi = advance(xi, volts[:, ln], k * 1e-3, 1e-3, 4, model.pp, model.pa, times, values)
        x[:, ln] = xi
    scale = np.max(np.abs(x), axis=1, keepdims=True)
    assert np.all(np.abs(lanes - x) <= LANE_STEP_RTOL * scale)
    assert np.ptp(x[0]) > 1e-3  # the lanes move apart: the check is not of a flat line


def test_advance_lanes_refuses_other_rigs():
    model = build_model(PAPER)
    x = np.zeros((N_STATES, 2))
    with pytest.raises(ValueError):
        advance_lanes(x, np.zeros((3, 2)), 0.0, 1e-3, 4, model.pp, model.pa,
                      *Disturbance().schedule(), False, np.empty((5, N_STATES, 2)))  # fmt: skip
