import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.params import PAPER
from cartseesaw.sweep.grid import pareto_front
from cartseesaw.sweep.spec import draw_values, parse_grid, parse_variation


def test_variation_forms():
    assert parse_variation("cart_mass=10%", PAPER).distribution == "uniform"
    v = parse_variation("spring_stiffness=normal:5%", PAPER)
    assert (v.distribution, v.spread) == ("normal", 0.05)


def test_uniform_draws_stay_in_their_band_and_are_seeded():
    v = [parse_variation("cart_mass=10%", PAPER)]
    a = draw_values(v, PAPER, 1000, seed=3)["cart_mass"]
    assert a.min() >= 0.368 * 0.9 and a.max() <= 0.368 * 1.1
    assert a.max() - a.min() > 0.368 * 0.19
    assert_allclose(draw_values(v, PAPER, 1000, seed=3)["cart_mass"], a, rtol=0, atol=0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("cart_mas=10%", "valid names: cart_mass"),
        ("cart_mass=10", "a percentage"),
        ("cart_mass=cauchy:10%", "a distribution"),
        ("pivot_offset=10%", "not 0"),
        ("cart_mass", "NAME=SPREAD"),
    ],
)
def test_bad_variations(text, match):
    with pytest.raises(ValueError, match=match):
        parse_variation(text, PAPER)


def test_non_physical_draw_is_refused():
    v = [parse_variation("cart_mass=normal:60%", PAPER)]
    with pytest.raises(ValueError, match="non-physical: cart_mass: got -"):
        draw_values(v, PAPER, 1000, seed=0)


def test_grid_forms():
    assert_allclose(parse_grid("q=1:1000:log:4", PAPER, {"q": 1.0}).values, [1, 10, 100, 1000])
    assert parse_grid("cart_mass=0.3,0.4", PAPER, {}).values == (0.3, 0.4)
    assert parse_grid("cart_mass=0.3:0.4:lin:3", PAPER, {}).kind == "param"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("cart_mass=1:2:lin:0", "at least one point"),
        ("cart_mass=", "at least one point"),
        ("cart_mass=0:1:log:3", "> 0 for a log grid"),
        ("cart_mass=1:2:cubic:3", "log or lin"),
        ("nothing=1,2", "valid: "),
    ],
)
def test_bad_grids(text, match):
    with pytest.raises(ValueError, match=match):
        parse_grid(text, PAPER, {})


def test_pareto_front():
    obj = np.array([[1, 5, 1], [2, 2, 2], [3, 3, 3], [0.5, 9, 9], [1, 5, 1]], dtype=float)
    front = pareto_front(obj, np.array([True, True, True, True, False]))
    assert sorted(front.tolist()) == [0, 1, 3]


def test_random_search_draws_within_the_axes():
    from cartseesaw.scenario import Scenario
    from cartseesaw.sweep.grid import SweepPlan

    axes = (
        parse_grid("q_r=1:1000:log:2", PAPER, {"q": [1.0, 1, 1, 1]}),
        parse_grid("cart_mass=0.3:0.4:lin:2", PAPER, {}),
        parse_grid("spring_stiffness=8,9", PAPER, {}),
    )
    plan = SweepPlan(Scenario(), axes, random=500)
    pts = plan.points()
    assert plan.n == 500 and pts["q_r"].size == 500
    assert 1 <= pts["q_r"].min() and pts["q_r"].max() <= 1000
    assert np.mean(pts["q_r"] < 31.6) == pytest.approx(0.5, abs=0.1)  # log-uniform
    assert 0.3 <= pts["cart_mass"].min() and pts["cart_mass"].max() <= 0.4
    assert set(pts["spring_stiffness"]) == {8.0, 9.0}
    assert_allclose(SweepPlan(Scenario(), axes, random=500).points()["q_r"], pts["q_r"])
