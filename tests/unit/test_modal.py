import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.modal import modal_analysis
from cartseesaw.params import SeesawParams
from cartseesaw.plant import CartSeesawPlant
from cartseesaw.units import DEG, MM
from tests.tolerances import EIGEN_RTOL

PLANT = CartSeesawPlant(SeesawParams())


@pytest.mark.parametrize("r_star", [0.0, 0.06, -0.1])
def test_modes_are_eigenpairs_of_the_linearisation(r_star):
    a, _ = PLANT.linearize(r_star)
    result = modal_analysis(PLANT, r_star)
    assert len(result.modes) == 4
    for mode in result.modes:
        assert_allclose(a @ mode.shape, mode.eigenvalue * mode.shape, rtol=0, atol=EIGEN_RTOL)
        # normalised: the cart moves 1 mm with zero phase
        assert mode.shape[0] == pytest.approx(MM, rel=EIGEN_RTOL)
        # the velocity part is lambda times the position part
        assert_allclose(mode.shape[1], mode.eigenvalue * mode.shape[0], rtol=EIGEN_RTOL)


def test_origin_modes_match_the_characteristic_equation():
    # docs/model.md: J λ⁴ + k λ² − M g² = 0 at r* = 0; and the r row of A gives λ² v_r = −g v_θ
    p = PLANT.params
    j, k, m, g = p.seesaw_inertia, p.spring_stiffness, p.cart_mass, p.gravity
    lam2 = np.roots([j, k, -m * g * g])
    saddle_sq, seesaw_sq = max(lam2), min(lam2)
    result = modal_analysis(PLANT, 0.0)
    assert result.saddle.eigenvalue.real == pytest.approx(math.sqrt(saddle_sq), rel=EIGEN_RTOL)
    assert result.saddle.kind == "unstable"
    assert result.seesaw.eigenvalue.imag == pytest.approx(math.sqrt(-seesaw_sq), rel=EIGEN_RTOL)
    assert result.seesaw.frequency_hz == pytest.approx(1.617, abs=1e-3)
    assert result.seesaw.damping == pytest.approx(0.0, abs=1e-12)
    # mode shapes: θ/r = −λ²/g [rad/m], shown in deg/mm
    assert result.saddle.theta_per_r == pytest.approx(saddle_sq / g * MM / DEG, rel=EIGEN_RTOL)
    assert result.saddle.theta_phase_deg == pytest.approx(180.0)  # cart right, seesaw clockwise
    assert result.seesaw.theta_per_r == pytest.approx(-seesaw_sq / g * MM / DEG, rel=EIGEN_RTOL)
    assert result.seesaw.theta_phase_deg == 0.0


def test_seesaw_mode_slows_as_the_cart_moves_out():
    f = [modal_analysis(PLANT, r).seesaw.frequency_hz for r in (0.0, 0.05, 0.1)]
    assert f[0] > f[1] > f[2]
    assert modal_analysis(PLANT, 0.1).seesaw.frequency_hz == pytest.approx(
        modal_analysis(PLANT, -0.1).seesaw.frequency_hz, rel=EIGEN_RTOL
    )
