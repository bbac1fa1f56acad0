"""Identification (issue 15): excitation, data checks, the fit's replay, recovery, rig files."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cartseesaw.cli import main
from cartseesaw.controllers.excitation import ExcitationSignal, prbs_bits
from cartseesaw.controllers.registry import make_controller
from cartseesaw.identification.data import load_run
from cartseesaw.identification.fit import _sensor_model, identify, replay
from cartseesaw.params import PAPER, PNEUMATIC, parameter_table, with_overrides
from cartseesaw.sim import build_model
from tests.tolerances import (
    RECOVERY_FRICTION_RTOL,
    RECOVERY_MECHANICS_RTOL,
    RECOVERY_VALVE_RTOL,
    REPLAY_ATOL,
)

RECOVERY_NFEV = 40
"""Function evaluations of the recovery fits (a 5 s record, 3 parameters): enough to converge."""


def test_prbs_is_maximum_length_and_balanced():
    bits = prbs_bits(2 * 511, seed=3)
    assert set(np.unique(bits)) == {-1.0, 1.0}
    assert_allclose(bits[:511], bits[511:])  # period 2^9 - 1 ...
    assert all(not np.array_equal(bits[:p], bits[p : 2 * p]) for p in (7, 73))  # ... not less
    assert bits[:511].sum() == 1.0  # one more +1 than -1: an m-sequence


def test_chirp_sweeps_its_band():
    sig = ExcitationSignal(kind="chirp", amplitude=0.5, start=1.0, length=10.0, f_start=1, f_stop=5)
    t = np.arange(0.0, 12.0, 1e-4)
    u = np.array([sig.value(x) for x in t])
    assert np.all(u[t < 1.0] == 0.0) and np.all(u[t >= 11.0] == 0.0)
    assert np.abs(u).max() == pytest.approx(0.5, rel=1e-3)
    up = t[1:][(u[1:] > 0) & (u[:-1] <= 0)]
    # Each period's frequency is the logarithmic sweep's at its middle.
    mid = 0.5 * (up[1:] + up[:-1]) - 1.0
    assert_allclose(1 / np.diff(up), 5.0 ** (mid / 10.0), rtol=0.01)
    assert 1 / np.diff(up)[-1] > 4.5


def test_excited_controller_adds_the_signal_to_any_controller():
    ctl = make_controller("excited", PAPER, {"base": "lqr", "signal": "prbs", "amplitude": 0.3})
    base = make_controller("lqr", PAPER)
    x, ref = np.array([0.01, 0.0, -0.002, 0.0]), np.zeros(5)
    state = ctl.initial_state()
    for k in range(1500):
        t = k * 1e-3
        u, state = ctl.step(state, x, ref, t)
        u0, _ = base.step(base.initial_state(), x, ref, t)
        assert u == pytest.approx(u0 + ctl.signal.value(t), abs=1e-12)
        assert ctl.log_values(state)[-1] == ctl.signal.value(t)
    assert ctl.log_names[-1] == "excitation"
    with pytest.raises(ValueError, match="controller.base: got 'excited'"):
        make_controller("excited", PAPER, {"base": "excited"})
    with pytest.raises(ValueError, match="signal: got 'noise'"):
        make_controller("excited", PAPER, {"signal": "noise"})


@pytest.fixture(scope="module")
def pneumatic_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ident") / "chirp"
    code = main(
        [
            "excite", "chirp", "--rig", "pneumatic", "--estimator", "kalman",
            "--param", "pressure_sensors=true", "--amplitude", "0.4", "--start", "0.2",
            "--length", "3", "--duration", "3", "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    return load_run(out)


def test_replay_is_the_simulator(pneumatic_run):
    # From the recorded true state, the fit's replay of the recorded inputs gives back the
    # recorded trajectory: the fit runs the simulator's own model, not a copy of it.
    run = pneumatic_run
    rig = run.scenario.rig()
    model = build_model(rig)
    names = ("r", "r_dot", "theta", "theta_dot", *model.actuator_state_names)
    x0 = np.array([run.columns[n][0] for n in names])
    y = np.empty((run.time.size, 2))
    times, values = run.scenario.disturbance.schedule()
    n = run.time.size
    replay(
        x0[None, :], np.array([0]), np.array([n]), run.inputs, 0.0, run.dt,
        run.scenario.timing.n_sub, model.pp, model.pa, times, values, _sensor_model(rig), y,
    )  # fmt: skip
    assert np.ptp(run.columns["r"]) > 1e-3  # the cart moved
    offset = rig.sensors.position_offset_error
    assert_allclose(y[:, 0], run.columns["r"] + offset, atol=REPLAY_ATOL)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda c: c.pop("valve_a_volts"), "no column valve_a_volts"),
        (lambda c: c["r_meas"].__setitem__(5, math.nan), "column r_meas: got 'nan at row 6'"),
        (lambda c: c.__setitem__("t", c["t"] * 2), "sample period: got '0.002"),
        (lambda c: [c.__setitem__(k, v[:1000]) for k, v in list(c.items())], "length: got '1 s'"),
    ],
)
def test_bad_data_is_one_line_exit_2(pneumatic_run, tmp_path, capsys, edit, match):
    import shutil

    from cartseesaw.io.runfolder import read_trace

    bad = tmp_path / "bad"
    shutil.copytree(pneumatic_run.path, bad)
    cols = read_trace(bad / "trace.csv")
    edit(cols)
    names = list(cols)
    np.savetxt(
        bad / "trace.csv", np.column_stack([cols[n] for n in names]), delimiter=",",
        header=",".join(names), comments="",
    )  # fmt: skip
    code = main(["identify", str(bad), "--fit", "cart_mass", "--out", str(tmp_path / "fit")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and match in err, err


def test_no_excitation_is_refused(tmp_path, capsys):
    # The ideal rig at rest with no controller: nothing the cart mass does reaches the data.
    run = tmp_path / "rest"
    assert main(["simulate", "--duration", "2.5", "--out", str(run)]) == 0
    code = main(["identify", str(run), "--fit", "cart_mass", "--out", str(tmp_path / "fit")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "no excitation" in err and len(err.splitlines()) == 1


def test_rig_file_reaches_simulate_and_design(tmp_path, capsys):
    from cartseesaw.identification.rigfile import rig_file_text

    path = tmp_path / "fitted.toml"
    path.write_text(rig_file_text("paper", {"cart_mass": 0.5}, {"runs": ["x"]}))
    out = tmp_path / "run"
    assert main(["simulate", "--rig-file", str(path), "--duration", "1", "--out", str(out)]) == 0
    assert "cart_mass = 0.5" in (out / "scenario.toml").read_text()
    capsys.readouterr()
    assert main(["design", "lqr", "--rig-file", str(path), "--json"]) == 0
    heavy = capsys.readouterr().out
    assert main(["design", "lqr", "--json"]) == 0
    assert heavy != capsys.readouterr().out  # the gains changed with the mass
    code = main(["simulate", "--rig-file", str(path), "--rig", "paper", "--duration", "1"])
    assert code == 2 and "either a rig file or a preset" in capsys.readouterr().err


def record_moved(tmp_path, names, seed, duration=5.0):
    """A PRBS-on-staircase recording of the pneumatic rig with ``names`` moved 5-15 % (seeded)."""
    rng = np.random.default_rng(seed)
    nominal = {row["name"]: row["value"] for row in parameter_table(PNEUMATIC)}
    truth = {}
    for name in names:
        factor = 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.15)
        truth[name] = float(nominal[name] * factor)
        if name == "seal_coulomb_friction":
            truth["seal_static_friction"] = float(nominal["seal_static_friction"] * factor)
    out = tmp_path / f"run{seed}"
    argv = ["excite", "prbs", "--rig", "pneumatic", "--estimator", "kalman", "--amplitude", "0.8"]
    argv += ["--start", "0.2", "--length", str(duration), "--duration", str(duration)]
    argv += ["--levels-mm=0,-40,40,-20,20", "--hold", str(duration / 5), "--seed", str(seed)]
    argv += ["--param", "pressure_sensors=true", "--out", str(out)]
    for k, v in truth.items():
        argv += ["--param", f"{k}={v!r}"]
    assert main(argv) == 0
    return load_run(out), truth


def fit_moved(tmp_path, names, seed):
    run, truth = record_moved(tmp_path, names, seed)
    start = with_overrides(PNEUMATIC, {"pressure_sensors": True})
    fit = identify([run], start, names, n_sub=5, max_nfev=RECOVERY_NFEV)
    return dict(zip(names, fit.estimate, strict=True)), truth, fit


@pytest.mark.slow
def test_recovers_mass_inertia_and_stiffness(tmp_path):
    names = ["cart_mass", "seesaw_inertia", "spring_stiffness"]
    est, truth, fit = fit_moved(tmp_path, names, seed=3)
    for n in names:
        assert est[n] == pytest.approx(truth[n], rel=RECOVERY_MECHANICS_RTOL), (n, est, truth)
    assert not fit.unidentified


@pytest.mark.slow
def test_recovers_valve_and_friction(tmp_path):
    names = ["valve_sonic_conductance", "valve_dead_band", "seal_coulomb_friction"]
    est, truth, fit = fit_moved(tmp_path, names, seed=4)
    tols = (RECOVERY_VALVE_RTOL, RECOVERY_VALVE_RTOL, RECOVERY_FRICTION_RTOL)
    for n, tol in zip(names, tols, strict=True):
        assert est[n] == pytest.approx(truth[n], rel=tol), (n, est, truth)
    assert not fit.unidentified


def test_identify_writes_a_preset_that_simulate_accepts(tmp_path, capsys):
    # End to end on the ideal rig (cheap): excite, identify the cart mass, reuse the preset.
    run, fit = tmp_path / "run", tmp_path / "fit"
    argv = ["excite", "chirp", "--param", "cart_mass=0.4", "--param", "position_noise_std=1e-5"]
    argv += ["--length", "3", "--duration", "3", "--start", "0.1", "--amplitude", "0.5"]
    assert main([*argv, "--out", str(run)]) == 0
    assert main(["identify", str(run), "--fit", "cart_mass", "--out", str(fit)]) == 0
    from cartseesaw.identification.rigfile import load_rig_file

    rig = load_rig_file(fit / "fitted.toml")
    assert rig.seesaw.cart_mass == pytest.approx(0.4, rel=RECOVERY_MECHANICS_RTOL)
    assert "cart_mass" in (fit / "report.md").read_text()
    assert (fit / "compare.png").stat().st_size > 0
    out = capsys.readouterr().out
    assert "cart_mass" in out and "fitted.toml" in out
    assert main(["simulate", "--rig-file", str(fit / "fitted.toml"), "--duration", "1"]) == 0
