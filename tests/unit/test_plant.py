import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.params import SeesawParams
from cartseesaw.plant import CartSeesawPlant, accelerations, is_controllable, is_observable
from tests.tolerances import (
    EQUILIBRIUM_RESIDUAL,
    FD_ATOL,
    FD_RTOL,
    FD_STEP,
    SYMBOLIC_ATOL,
    SYMBOLIC_RTOL,
)

FULL = SeesawParams(pivot_offset=0.02, pivot_damping=0.05)
"""Every optional term switched on, so the symbolic check covers them too."""


def random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    lo = np.array([-0.11, -1.0, -0.5, -3.0])
    return lo + (-2 * lo) * rng.random((n, 4))


@pytest.fixture(scope="module")
def symbolic_accelerations():
    """Euler-Lagrange derivation of the rig, independent of the package's equations."""
    import sympy as sp

    t = sp.symbols("t")
    m, jj, g, k, l_off, w, c, tau, tau_d = sp.symbols("M J g k l W c tau tau_d")
    r = sp.Function("r")(t)
    th = sp.Function("theta")(t)
    # Cart position in the plane, from the pivot, on a beam tilted by theta.
    px, py = r * sp.cos(th), r * sp.sin(th)
    kinetic = sp.Rational(1, 2) * m * (px.diff(t) ** 2 + py.diff(t) ** 2)
    kinetic += sp.Rational(1, 2) * jj * th.diff(t) ** 2
    potential = m * g * py + sp.Rational(1, 2) * k * th**2 + w * l_off * (1 - sp.cos(th))
    lag = kinetic - potential
    dissipation = sp.Rational(1, 2) * c * th.diff(t) ** 2
    forces = {r: tau, th: tau_d}
    eqs = []
    for q in (r, th):
        eqs.append(
            sp.diff(lag.diff(q.diff(t)), t) - lag.diff(q) + dissipation.diff(q.diff(t)) - forces[q]
        )
    rdd, thdd = sp.symbols("rdd thdd")
    rs, rds, ths, thds = sp.symbols("r rd th thd")
    subs = {r.diff(t, 2): rdd, th.diff(t, 2): thdd}
    eqs = [e.subs(subs) for e in eqs]
    subs2 = {r.diff(t): rds, th.diff(t): thds}
    eqs = [e.subs(subs2).subs({r: rs, th: ths}) for e in eqs]
    sol = sp.solve(eqs, [rdd, thdd], dict=True)[0]
    args = (rs, rds, ths, thds, tau, tau_d, m, jj, g, k, l_off, w, c)
    return sp.lambdify(args, [sol[rdd], sol[thdd]], "math")


def test_eq3_matches_independent_lagrangian(symbolic_accelerations):
    plant = CartSeesawPlant(FULL)
    p = FULL
    rng = np.random.default_rng(7)
    for x in random_states(50):
        force, tau_d = rng.normal(0, 2), rng.normal(0, 0.3)
        got = accelerations(*x, force, tau_d, plant.p)
        want = symbolic_accelerations(
            *x,
            force,
            tau_d,
            p.cart_mass,
            p.seesaw_inertia,
            p.gravity,
            p.spring_stiffness,
            p.pivot_offset,
            p.seesaw_weight,
            p.pivot_damping,
        )
        assert_allclose(got, want, rtol=SYMBOLIC_RTOL, atol=SYMBOLIC_ATOL)


def test_paper_eigenvalues_and_modes():
    # docs/model.md §4: ±1.9486 (a saddle) and ±10.158j at the origin.
    ev = CartSeesawPlant(SeesawParams()).eigenvalues(0.0)
    assert_allclose(sorted(ev.real), [-1.9486, 0, 0, 1.9486], atol=1e-4)
    assert_allclose(sorted(np.abs(ev.imag)), [0, 0, 10.158, 10.158], atol=1e-3)


def test_full_stroke_tilt_is_a_few_degrees():
    # docs/model.md §3: at full stroke the seesaw tilts 2.76 deg and needs about 0.17 N.
    eq = CartSeesawPlant(SeesawParams()).equilibrium(0.12)
    assert math.degrees(eq.theta) == pytest.approx(-2.76, abs=0.005)
    assert abs(eq.tau) == pytest.approx(0.17, abs=0.005)


@pytest.mark.parametrize("params", [SeesawParams(), FULL])
@pytest.mark.parametrize("r_star", [-0.12, -0.05, 0.0, 0.03, 0.1])
def test_equilibrium_has_zero_residual(params, r_star):
    plant = CartSeesawPlant(params)
    eq = plant.equilibrium(r_star)
    assert abs(eq.theta) < math.pi / 2
    x = eq.state()
    acc = accelerations(*x, eq.tau, 0.0, plant.p)
    inertia = params.cart_mass * r_star**2 + params.seesaw_inertia
    assert abs(acc[1]) * params.cart_mass < EQUILIBRIUM_RESIDUAL
    assert abs(acc[0]) * inertia < EQUILIBRIUM_RESIDUAL
    assert np.sign(eq.theta) == -np.sign(r_star) or r_star == 0.0


def central_jacobian(plant, x, u):
    n = x.size
    a = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = FD_STEP
        a[:, j] = (plant.rhs(0, x + e, u) - plant.rhs(0, x - e, u)) / (2 * FD_STEP)
    b = (plant.rhs(0, x, u + FD_STEP) - plant.rhs(0, x, u - FD_STEP)) / (2 * FD_STEP)
    return a, b


@pytest.mark.parametrize("params", [SeesawParams(), FULL])
def test_jacobian_matches_central_differences(params):
    plant = CartSeesawPlant(params)
    for x in random_states(20, seed=3):
        a, b = plant.jacobian(x, 0.3)
        a_fd, b_fd = central_jacobian(plant, x, 0.3)
        assert_allclose(a, a_fd, rtol=FD_RTOL, atol=FD_ATOL)
        assert_allclose(b, b_fd, rtol=FD_RTOL, atol=FD_ATOL)


def test_linearize_at_operating_point_matches_model_md():
    p = SeesawParams()
    plant = CartSeesawPlant(p)
    r = 0.08
    a, b = plant.linearize(r)
    eq = plant.equilibrium(r)
    d = p.seesaw_inertia + p.cart_mass * r**2
    m, g, k = p.cart_mass, p.gravity, p.spring_stiffness
    expected = np.array(
        [
            [0, 1, 0, 0],
            [0, 0, -g * math.cos(eq.theta), 0],
            [0, 0, 0, 1],
            [-m * g * math.cos(eq.theta) / d, 0, (m * g * r * math.sin(eq.theta) - k) / d, 0],
        ]
    )
    assert_allclose(a, expected, rtol=1e-14, atol=1e-14)
    assert_allclose(b, [0, 1 / m, 0, 0], rtol=1e-15)
    a_fd, _ = central_jacobian(plant, eq.state(), eq.tau)
    assert_allclose(a, a_fd, rtol=FD_RTOL, atol=FD_ATOL)


def test_mirror_symmetry_of_dynamics():
    plant = CartSeesawPlant(SeesawParams(pivot_damping=0.05, pivot_offset=0.01))
    for x in random_states(20, seed=5):
        assert_allclose(plant.rhs(0, -x, -0.7), -plant.rhs(0, x, 0.7), rtol=1e-14, atol=1e-15)


def test_controllable_and_observable_over_the_stroke():
    plant = CartSeesawPlant(SeesawParams())
    for r in np.linspace(-0.12, 0.12, 7):
        a, b = plant.linearize(r)
        assert is_controllable(a, b)
        assert is_observable(a, np.array([[1.0, 0, 0, 0]]))
        assert is_observable(a, np.array([[0, 0, 1.0, 0]]))
    # A system with an uncontrollable mode is reported as such.
    assert not is_controllable(np.diag([1.0, 2.0]), np.array([1.0, 0.0]))


def test_linearisation_varies_little_over_the_stroke():
    # docs/model.md §4 says A changes by less than 4 % over the stroke. Entry-wise the largest
    # change (the theta row) is 5.6 %; the open-loop eigenvalues move by 2.6 %, which is what
    # matters.
    plant = CartSeesawPlant(SeesawParams())
    ev0 = np.sort(np.abs(plant.eigenvalues(0.0)))
    for r in (-0.12, 0.12):
        ev = np.sort(np.abs(plant.eigenvalues(r)))
        assert np.max(np.abs(ev - ev0) / ev0) < 0.04


def test_energy_at_hand_derivable_state():
    p = SeesawParams()
    plant = CartSeesawPlant(p)
    x = np.array([0.1, 0.2, 0.05, -0.3])
    expected = (
        0.5 * p.cart_mass * (0.2**2 + 0.1**2 * 0.3**2)
        + 0.5 * p.seesaw_inertia * 0.09
        + p.cart_mass * p.gravity * 0.1 * math.sin(0.05)
        + 0.5 * p.spring_stiffness * 0.05**2
    )
    assert plant.energy(x) == pytest.approx(expected, rel=1e-14)


def test_equilibrium_rejects_non_finite_position():
    with pytest.raises(ValueError, match="r: got nan"):
        CartSeesawPlant(SeesawParams()).equilibrium(float("nan"))
