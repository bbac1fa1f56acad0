"""Homing (issues 15 and 16): the sensors' zero correction, the homing run, its closed form."""

import math

import numpy as np
import pytest

from cartseesaw.cli import main
from cartseesaw.controllers.excitation import HomingPlan
from cartseesaw.controllers.registry import make_controller
from cartseesaw.experiments.pneumatic import homing_scenario
from cartseesaw.identification.homing import homing_estimate, seesaw_period
from cartseesaw.params import (
    OFFSET_BOUND_ANGLE,
    OFFSET_BOUND_POSITION,
    PAPER,
    PNEUMATIC,
    with_overrides,
)
from cartseesaw.sensors import N_NOISE, measure, sensor_vector
from tests.tolerances import FAST_KERNEL_ATOL, FAST_KERNEL_RTOL, RECOVERY_OFFSET_COUNTS

SWING_COULOMB = 1.5
"""Synthetic swing: the Coulomb shift of each half swing's centre [ADC counts of the angle]."""
STUCK_COUNTS = 3.0
"""Synthetic swing: where in the stiction band the seesaw comes to rest [ADC counts]."""
SYNTHETIC_COUNTS = 0.05
"""The closed form on noise-free synthetic readings: exact up to the smoothing of the turning
points and the rounding of the readings' means [ADC counts]."""


def test_zero_is_subtracted_after_the_adc():
    x = np.array([0.0123, 0.0, -0.0211, 0.0])
    noise = np.array([0.3, -1.2])
    plain, zeroed = np.empty(2), np.empty(2)
    measure(x, noise, sensor_vector(PNEUMATIC.sensors), plain, 0.0)
    zeros = {"position_zero": 0.00031, "angle_zero": -0.0007}
    measure(x, noise, sensor_vector(with_overrides(PNEUMATIC, zeros).sensors), zeroed, 0.0)
    # the ADC reads the same counts; the software's zero moves the calibrated value only
    assert zeroed[0] == plain[0] - 0.00031 and zeroed[1] == plain[1] + 0.0007
    y = np.empty(2)
    measure(x, np.zeros(N_NOISE), sensor_vector(PAPER.sensors), y, 0.0)
    assert y[0] == x[0] and y[1] == x[2]  # the ideal rig still reads the state bit for bit


def test_plan_is_one_schedule_for_reference_controller_and_reads():
    plan = HomingPlan(half_stroke=0.12)
    scenario = homing_scenario("pneumatic")
    assert scenario.duration == plan.duration
    assert scenario.reference.points == plan.points()
    ctl = make_controller("homing", PNEUMATIC, dict(scenario.controller_settings))
    state = ctl.initial_state()
    x = np.zeros(4)
    pressed = []
    for k in range(int(plan.duration / 0.01)):
        t = k * 0.01
        u, state = ctl.step(state, x, np.zeros(5), t)
        pressed.append(state[1])
    pressed = np.array(pressed)
    for side, t0, t1 in plan.press_windows():
        inside = np.arange(pressed.size) * 0.01
        inside = (inside >= t0 + 1e-9) & (inside < t1 - 1e-9)
        assert np.all(pressed[inside] == side)
    assert set(np.unique(pressed)) == {-1.0, 0.0, 1.0}
    for side, r0, r1 in plan.read_windows():
        assert any(t0 <= r0 and r1 <= t1 for s, t0, t1 in plan.press_windows() if s == side)


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"margin": 0.07}, "controller.margin: got 0.07"),
        ({"read": 5.0}, "controller.read: got 5"),
        ({"press_force": -1.0}, "controller.press_force: got -1"),
        ({"base": "homing"}, "controller.base: got 'homing'"),
    ],
)
def test_bad_plan_settings_name_the_field(settings, match):
    with pytest.raises(ValueError, match=match):
        make_controller("homing", PNEUMATIC, settings)


def coulomb_swing(tau: np.ndarray, omega: float, start: float, coulomb: float, band: float):
    """A spring swing with Coulomb friction about 0 from rest at ``start``, stuck inside ``band``.

    Each half swing is a cosine about ±``coulomb`` (the friction shifts it toward where it
    started), so the turning points fall by 2·``coulomb`` a half swing.
    """
    out = np.empty_like(tau)
    a, t0, half = start, 0.0, math.pi / omega
    while True:
        sel = tau >= t0
        if abs(a) <= band:
            out[sel] = a
            return out
        c = math.copysign(coulomb, a)
        part = sel & (tau < t0 + half)
        out[part] = c + (a - c) * np.cos(omega * (tau[part] - t0))
        a, t0 = 2 * c - a, t0 + half


def synthetic_homing(offsets: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, object]:
    """Readings of a homing run made by hand: presses, Coulomb-damped swings, stuck seesaw.

    Both swings start on the same side of their equilibrium, so the seesaw comes to rest
    ``STUCK_COUNTS`` counts above it at both stops: the resting mean is off, not mirrored.
    """
    scenario = homing_scenario("pneumatic")
    rig = scenario.rig()
    plan = HomingPlan(half_stroke=rig.seesaw.half_stroke)
    q = rig.sensors.angle_quantum
    t = np.arange(0.0, plan.duration, 1e-3)
    y = np.zeros((t.size, 2))
    omega = 2 * math.pi / seesaw_period(rig)
    for side, t0, t1 in plan.press_windows():
        inside = (t >= t0) & (t < t1)
        y[inside, 0] = side * (rig.seesaw.half_stroke + 2e-5)
        start = (STUCK_COUNTS + 2 * SWING_COULOMB * 6) * q  # 6 half swings, then at rest
        swing = coulomb_swing(
            t[inside] - t0, omega, start, SWING_COULOMB * q, 1.01 * STUCK_COUNTS * q
        )
        y[inside, 1] = -side * 0.048 + swing
    y[:, 0] += offsets[0]
    y[:, 1] += offsets[1]
    return t, y, scenario


def test_closed_form_on_synthetic_readings():
    # The resting angle sits 3 counts off the equilibrium (stiction) on the same side of both
    # stops; the swing's turning points still give the equilibrium.
    offsets = (0.00041, -0.0021)
    t, y, scenario = synthetic_homing(offsets)
    est = homing_estimate(t, y, scenario)
    s = scenario.rig().sensors
    assert est.position_offset == pytest.approx(
        offsets[0], abs=SYNTHETIC_COUNTS * s.position_quantum
    )
    assert est.angle_offset == pytest.approx(offsets[1], abs=SYNTHETIC_COUNTS * s.angle_quantum)
    assert all(stop["swings"] > 0 for stop in est.stops)
    rest = np.mean([stop["angle_rest"] for stop in est.stops])
    assert abs(rest - offsets[1]) > 2 * s.angle_quantum  # what the resting mean would get wrong
    assert est.deflection == pytest.approx(2e-5, abs=1e-9)


def test_homing_refuses_a_cart_that_moves_or_another_run():
    t, y, scenario = synthetic_homing((0.0, 0.0))
    moving = y.copy()
    moving[:, 0] += 0.01 * np.sin(t)
    with pytest.raises(ValueError, match=r"homing: got 'r moving by .* at the \+ stop'"):
        homing_estimate(t, moving, scenario)
    with pytest.raises(ValueError, match="a homing run .*'cartseesaw excite homing'"):
        homing_estimate(t, y, scenario.replace(controller="lqr", controller_settings={}))


@pytest.mark.slow
def test_homing_recovers_offsets_within_one_count(tmp_path, capsys):
    # Issue 15 floor: the pneumatic rig with its noise, 12-bit ADC and friction, offsets drawn
    # by the test within the parameters' bounds; excite homing, identify, then the calibrated
    # rig file reads the offsets back as the zeros.
    from cartseesaw.identification.rigfile import load_rig_file

    rng = np.random.default_rng(15)
    s = PNEUMATIC.sensors
    for trial in range(2):
        truth = {
            "position_offset_error": float(rng.uniform(-1, 1) * OFFSET_BOUND_POSITION),
            "angle_offset_error": float(rng.uniform(-1, 1) * OFFSET_BOUND_ANGLE),
        }
        run, fit = tmp_path / f"home{trial}", tmp_path / f"cal{trial}"
        argv = ["excite", "homing", "--rig", "pneumatic", "--estimator", "kalman"]
        argv += ["--seed", str(trial), "--out", str(run)]
        for k, v in truth.items():
            argv += ["--param", f"{k}={v!r}"]
        assert main(argv) == 0
        assert "homing: position zero" in capsys.readouterr().out
        assert main(["identify", str(run), "--out", str(fit)]) == 0
        rig = load_rig_file(fit / "fitted.toml")
        errors = (
            (rig.sensors.position_zero - truth["position_offset_error"]) / s.position_quantum,
            (rig.sensors.angle_zero - truth["angle_offset_error"]) / s.angle_quantum,
        )
        assert max(map(abs, errors)) < RECOVERY_OFFSET_COUNTS, (truth, errors)
        assert rig.sensors.position_offset_error == rig.sensors.position_zero
    out = capsys.readouterr().out
    assert "calibrated the sensors from 1 homing run" in out


def test_identify_without_fit_or_homing_is_one_line(tmp_path, capsys):
    run = tmp_path / "rest"
    assert main(["simulate", "--duration", "2.5", "--out", str(run)]) == 0
    capsys.readouterr()
    code = main(["identify", str(run), "--out", str(tmp_path / "fit")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "--fit: got ''" in err and "homing run" in err


def test_fit_replays_each_run_with_its_recorded_zero():
    from cartseesaw.identification.fit import _sensor_model
    from cartseesaw.sensors import SENSORS

    fitted = with_overrides(PNEUMATIC, {"position_zero": 3e-4, "angle_zero": 1e-3})
    recorded = with_overrides(PNEUMATIC, {"position_zero": -1e-4})
    ps = _sensor_model(fitted, recorded)
    assert ps[SENSORS.position_zero] == -1e-4 and ps[SENSORS.angle_zero] == 0.0
    assert ps[SENSORS.position_offset_error] == PNEUMATIC.sensors.position_offset_error
    y = np.empty(2)
    measure(np.array([0.01, 0.0, 0.0, 0.0]), np.zeros(N_NOISE), ps, y, 0.0)
    assert y[0] == pytest.approx(0.01 + PNEUMATIC.sensors.position_offset_error + 1e-4, abs=1e-15)


@pytest.mark.slow
def test_identify_combines_homing_with_a_dynamic_fit(tmp_path, capsys):
    # The ideal rig with a 12-bit ADC and offsets (cheap): the homing run gives the zeros, the
    # chirp the cart mass, with the offsets held at the homing values; one fitted.toml has both.
    from cartseesaw.identification.rigfile import load_rig_file

    sensors = ["adc_bits=12", "position_noise_std=2e-5", "angle_noise_std=2e-5"]
    sensors += ["position_offset_error=0.0005", "angle_offset_error=-0.002", "cart_mass=0.4"]
    params = [a for p in sensors for a in ("--param", p)]
    home, chirp, fit = tmp_path / "home", tmp_path / "chirp", tmp_path / "fit"
    argv = ["excite", "homing", *params, "--controller", "lqr", "--estimator", "kalman"]
    assert main([*argv, "--out", str(home)]) == 0
    argv = ["excite", "chirp", *params, "--length", "3", "--duration", "3", "--start", "0.1"]
    assert main([*argv, "--amplitude", "0.5", "--out", str(chirp)]) == 0
    code = main(["identify", str(home), str(chirp), "--fit", "cart_mass", "--out", str(fit)])
    assert code == 0
    rig = load_rig_file(fit / "fitted.toml")
    q = with_overrides(PAPER, {"adc_bits": 12}).sensors  # the recording's ADC
    assert abs(rig.sensors.position_zero - 0.0005) < RECOVERY_OFFSET_COUNTS * q.position_quantum
    assert abs(rig.sensors.angle_zero + 0.002) < RECOVERY_OFFSET_COUNTS * q.angle_quantum
    assert rig.seesaw.cart_mass == pytest.approx(0.4, rel=0.02)
    assert "sensor zeros from homing" in capsys.readouterr().out


def test_engines_and_batch_agree_with_a_zero_correction():
    # One measure kernel: the interpreted and compiled engines read the same calibrated values,
    # and the batch's fast kernel applies the zero as the exact one does.
    from numpy.testing import assert_array_equal

    from cartseesaw.sim import simulate
    from cartseesaw.sim.batch import simulate_batch

    rig = with_overrides(PAPER, {"adc_bits": 12, "position_zero": 4e-4, "angle_zero": -1e-3})
    ctl = make_controller("lqr", rig)
    kw = {"duration": 0.3, "x0": (0.01, 0.0, 0.0, 0.0)}
    a = simulate(rig, ctl, **kw)
    b = simulate(rig, ctl, engine="compiled", **kw)
    assert_array_equal(a.measurements, b.measurements)
    assert_array_equal(a.states, b.states)
    assert a.measurements[0, 0] == pytest.approx(0.01 - 4e-4, abs=rig.sensors.position_quantum)
    # a zero correction alone (ideal otherwise) is measured by the fast batch kernel too
    zeroed = with_overrides(PAPER, {"position_zero": 4e-4})
    runs = {
        (z, kernel): simulate_batch(rg, ctl, kernel=kernel, n=2, **kw).metrics[
            "steady_state_error_r"
        ]
        for z, rg in (("zero", zeroed), ("none", PAPER))
        for kernel in ("fast", "exact")
    }
    fast, exact = runs["zero", "fast"], runs["zero", "exact"]
    assert np.allclose(fast, exact, rtol=FAST_KERNEL_RTOL, atol=FAST_KERNEL_ATOL)
    assert abs(runs["zero", "fast"][0] - runs["none", "fast"][0]) > 1e-4  # the zero moved r
