import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.errors import ParameterError, ScenarioError
from cartseesaw.params import PAPER
from cartseesaw.plant import CartSeesawPlant
from cartseesaw.scenario import scenario_from_dict
from cartseesaw.trajectories import SetPointSequence, Transfer, TransferSequence, septic
from tests.tolerances import EQ6_RESIDUAL, TRANSFER_END

PLANT = CartSeesawPlant(PAPER.seesaw)


def test_septic_is_a_smooth_unit_step():
    tau = np.linspace(0, 1, 1001)
    s, ds, dds = septic(tau)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0)
    assert np.all(np.diff(s) >= 0)
    assert ds[0] == ds[-1] == 0 and dds[0] == 0 and dds[-1] == pytest.approx(0, abs=1e-12)
    assert_allclose(np.gradient(s, tau), ds, atol=1e-3)


def test_transfer_connects_equilibria_and_solves_eq6():
    time = np.arange(0, 4.0, 1e-3)
    rows = Transfer(0.0, 0.06, 1.0, 3.0).evaluate(time, PLANT)
    eq0, eq1 = PLANT.equilibrium(0.0), PLANT.equilibrium(0.06)
    inside = (time >= 1.0) & (time < 3.0)
    assert_allclose(
        rows[time < 1.0][:, [0, 2, 4]], [[eq0.r, eq0.theta, eq0.tau]] * int((time < 1).sum())
    )
    assert_allclose(rows[time >= 3.0][:, [0, 2, 4]][0], [eq1.r, eq1.theta, eq1.tau])
    last = rows[inside][-1]
    assert last[2] == pytest.approx(eq1.theta, abs=TRANSFER_END * 1e3)
    # Eq. (6): (M r² + J) θ̈ + 2 M r ṙ θ̇ + M g r cosθ + k θ = 0 along the nominal path
    p = PAPER.seesaw
    m, jj, g, k = p.cart_mass, p.seesaw_inertia, p.gravity, p.spring_stiffness
    r, rd, th, thd = (rows[inside][:, i] for i in range(4))
    thdd = np.gradient(thd, 1e-3)
    resid = (m * r**2 + jj) * thdd + 2 * m * r * rd * thd + m * g * r * np.cos(th) + k * th
    assert np.max(np.abs(resid[2:-2])) < EQ6_RESIDUAL
    # and τ* is the cart row of Eq. (3): M r̈ = τ* − M g sinθ + M r θ̇²
    rdd = np.gradient(rd, 1e-3)
    tau = m * (rdd + g * np.sin(th) - r * thd**2)
    assert_allclose(rows[inside][2:-2, 4], tau[2:-2], atol=1e-5)


def test_transfer_shooting_lands_at_rest():
    rows = Transfer(0.02, -0.08, 0.5, 1.2).evaluate(np.linspace(0.5, 1.2 - 1e-9, 50), PLANT)
    eq1 = PLANT.equilibrium(-0.08)
    assert rows[-1, 2] == pytest.approx(eq1.theta, abs=1e-6)
    assert abs(rows[-1, 3]) < 1e-4


@pytest.mark.parametrize(
    "args,match",
    [
        ((0.0, 0.05, 0.0, 1.0), "t_i"),
        ((0.0, 0.05, 2.0, 1.0), "t_f"),
        ((0.0, 0.2, 1.0, 2.0), "inside the stroke"),
    ],
)
def test_bad_transfers(args, match):
    with pytest.raises(ParameterError, match=match):
        Transfer(*args).evaluate(np.zeros(1), PLANT)


def test_overlapping_transfers_rejected():
    with pytest.raises(ParameterError, match="may not overlap"):
        TransferSequence(((0.0, 0.0), (1.0, 0.05), (1.5, 0.0)), 1.0)


def test_scenario_reference_forms():
    s = scenario_from_dict(
        {"reference": {"transfer": {"from_mm": 0, "to_mm": 50, "t_i": 1, "t_f": 2}}}
    )
    assert isinstance(s.reference, TransferSequence)
    assert s.reference.points[1] == (1.0, pytest.approx(0.05))
    assert s.to_dict()["reference"] == {"sequence": [[0.0, 0.0], [1.0, 0.05]], "transition": 1.0}
    s2 = scenario_from_dict({"reference": {"sequence_mm": [[0, 10], [1, -10]]}})
    assert isinstance(s2.reference, SetPointSequence)
    assert s2.reference.points[1][1] == pytest.approx(-0.01)
    s3 = scenario_from_dict({"reference": {"sequence": [[0, 0.0], [1, 0.03]], "transition": 0.5}})
    assert isinstance(s3.reference, TransferSequence)
    with pytest.raises(ScenarioError, match="transfer"):
        scenario_from_dict({"reference": {"transfer": {"from": 0.0, "to": 0.05}}})
    with pytest.raises(ScenarioError, match="one of setpoint, sequence or transfer"):
        scenario_from_dict({"reference": {"setpoint": 0.0, "sequence": [[0, 0.0]]}})
