"""Seal and pivot friction (LuGre) and the end stops (issue 4)."""

import numpy as np
import pytest

from cartseesaw.controllers import ConstantForce, ZeroForce
from cartseesaw.controllers.base import AbstractController
from cartseesaw.friction import lugre
from cartseesaw.params import PAPER, with_overrides
from cartseesaw.plant import CartSeesawPlant
from cartseesaw.sim import Timing, build_model, simulate
from tests.tolerances import ENERGY_GAIN_MAX, PRESLIDING_MAX, STOP_PENETRATION_MAX

BREAKAWAY = 0.15
# Ideal actuator, no gravity along the beam (the seesaw stays level), the pneumatic rig's seal.
FLAT = with_overrides(
    PAPER,
    {
        "gravity": 0.0,
        "seal_coulomb_friction": 0.1,
        "seal_static_friction": BREAKAWAY,
        "seal_viscous_friction": 0.5,
        "seal_bristle_stiffness": 1500.0,
        "seal_bristle_damping": 12.0,
    },
)


def test_friction_states_only_when_friction_is_on():
    assert build_model(PAPER).nx == 4
    model = build_model(FLAT)
    assert model.actuator_state_names == ("z_seal", "z_pivot")


class Ramp(AbstractController):
    """A force ramped from 0 to ``level`` over ``ramp`` seconds, then held (quasi-static)."""

    name = "ramp"

    def __init__(self, level, ramp=0.5):
        self.level, self.ramp = level, ramp

    def initial_state(self):
        return None

    def step(self, state, measurement, reference, t):
        return self.level * min(t / self.ramp, 1.0), state


def test_cart_sticks_below_breakaway():
    res = simulate(FLAT, Ramp(0.9 * BREAKAWAY), duration=2.0)
    r, v = res.states[:, 0], res.states[:, 1]
    assert np.abs(r).max() < PRESLIDING_MAX
    assert abs(v[-1]) < 1e-6  # held still, not creeping
    # No chattering: the bristle's ringing decays, and the friction force holds smoothly.
    assert np.abs(v[1000:]).max() < 1e-5
    friction = res.controller_log["friction"][1000:]
    assert np.ptp(friction) < 0.01 * 0.9 * BREAKAWAY


def test_cart_slides_above_breakaway():
    res = simulate(FLAT, Ramp(1.2 * BREAKAWAY), duration=1.5)
    assert res.states[-1, 0] > 0.01
    assert res.states[-1, 1] > 0.01
    # While sliding the friction is the Coulomb + viscous level, below breakaway.
    v = res.states[-1, 1]
    assert res.controller_log["friction"][-1] == pytest.approx(0.1 + 0.5 * v, rel=1e-2)


def test_lugre_is_coulomb_plus_viscous_in_steady_sliding():
    v = 0.3
    z_ss = 0.1 / 1500.0  # g(v) = F_c far above the Stribeck velocity
    force, z_dot = lugre(v, z_ss, 0.1, 0.15, 0.01, 1500.0, 12.0, 0.5, 1e4)
    assert z_dot == pytest.approx(0.0, abs=1e-12)
    assert force == pytest.approx(0.1 + 0.5 * v)


def test_pivot_friction_damps_the_seesaw():
    rig = with_overrides(PAPER, {"pivot_coulomb_friction": 0.005, "pivot_static_friction": 0.006})
    x0 = [0.0, 0.0, 0.01, 0.0]
    free = simulate(with_overrides(PAPER, {"end_stops": False}), ZeroForce(), x0=x0, duration=1.0)
    damped = simulate(rig, ZeroForce(), x0=x0, duration=1.0)
    # Hold the cart: compare only the seesaw's amplitude in the first second.
    assert np.abs(damped.states[300:, 2]).max() < np.abs(free.states[300:, 2]).max()


@pytest.mark.parametrize("speed", [0.5, 1.0, 3.0])
def test_end_stop_neither_tunnels_nor_adds_energy(speed):
    rig = with_overrides(PAPER, {"gravity": 0.0})
    plant = CartSeesawPlant(rig.seesaw)
    res = simulate(rig, ZeroForce(), x0=[0.1, speed, 0.0, 0.0], duration=0.3)
    r = res.states[:, 0]
    assert r.max() < rig.seesaw.half_stroke + STOP_PENETRATION_MAX
    assert np.all(np.abs(r) <= rig.seesaw.half_stroke + STOP_PENETRATION_MAX)
    e = np.array([plant.energy(x) for x in res.states])
    assert np.all(np.diff(e) <= ENERGY_GAIN_MAX * e[0])
    assert res.states[:, 1].min() < 0  # bounced back
    assert e[-1] < e[0]  # the contact damper dissipated


def test_end_stop_on_the_pneumatic_rig_does_not_tunnel():
    # Valve A wide open throws the cart into the stop at full force (about 90 N).
    res = simulate(
        with_overrides(PAPER.__class__(name="x"), {"actuator": "pneumatic"}),
        ConstantForce(80.0),
        duration=0.5,
        timing=Timing(n_sub=10),
    )
    assert res.ok
    assert res.states[:, 0].max() < 0.12 + STOP_PENETRATION_MAX


def test_friction_vector_reciprocals_give_lugre_doubles():
    # seal_friction and pivot_friction read 1/v_s and 1/sigma0 from the friction block (computed
    # once per rig); lugre computes them per call: the same doubles, sliding and in pre-sliding.
    from cartseesaw.friction import pivot_friction, seal_friction
    from cartseesaw.params import PNEUMATIC
    from cartseesaw.sim.model import ACTUATOR

    f = PNEUMATIC.friction
    pa = build_model(PNEUMATIC).pa
    o = ACTUATOR.friction
    for v in np.concatenate([np.linspace(-2.0, 2.0, 801), np.geomspace(1e-7, 0.1, 60), [0.0]]):
        for z in (-1e-4, 0.0, 3e-5):
            assert seal_friction(v, z, pa, o) == lugre(
                v, z, f.seal_coulomb_friction, f.seal_static_friction, f.seal_stribeck_velocity,
                f.seal_bristle_stiffness, f.seal_bristle_damping, f.seal_viscous_friction,
                f.bristle_rate_limit,
            )  # fmt: skip
            assert pivot_friction(v, z, pa, o) == lugre(
                v, z, f.pivot_coulomb_friction, f.pivot_static_friction,
                f.pivot_stribeck_velocity, f.pivot_bristle_stiffness, f.pivot_bristle_damping,
                0.0, f.bristle_rate_limit,
            )  # fmt: skip
