"""Issue #12 §3 and §4: bad input is refused in one line naming the field; honest messages."""

import pytest

from cartseesaw.cli import main


def one_line_error(capsys, argv, *needles):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("cartseesaw: error: ") and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["reproduce", "--dpi", "0"], ["--dpi: got 0", "1 to"]),
        (["experiment", "run", "fig9", "--dpi", "-5"], ["--dpi: got -5"]),
        (["run", "--realtime-priority", "200"], ["--realtime-priority: got 200", "1 to 99"]),
        (["run", "--realtime-priority", "0"], ["--realtime-priority: got 0"]),
        (["simulate", "--out", ""], ["--out: got ''"]),
        (["simulate", "--controller", ""], ["--controller: got ''"]),
        (["simulate", "--controller", " "], ["--controller: got ' '"]),
        (["experiment", "run", "fig9", "--controller", ""], ["--controller: got ''"]),
        (["simulate", "--n-sub", "100000000"], ["n_sub: got 100000000", "at most 1000"]),
        (["simulate", "--rig-file", "/no/such/rig.toml"], ["--rig-file: got '/no/such/rig.toml'"]),
        (["run", "--rig-config", "/no/such/rig.toml"], ["--rig-config: got '/no/such/rig.toml'"]),
        (
            ["montecarlo", "--n", "4", "--vary", "cart_mass=10%", "--vary", "cart_mass=5%"],
            ["--vary: got 'cart_mass'", "once"],
        ),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) and v and v[0][0] != "-" else None,
)
def test_accepted_silently_before_now_refused(capsys, argv, needles):
    one_line_error(capsys, argv, *needles)


def test_n_sub_at_the_cap_is_still_accepted(capsys):
    from cartseesaw.scenario import MAX_N_SUB

    argv = ["simulate", "--n-sub", str(MAX_N_SUB), "--duration", "0.002", "--json"]
    assert main(argv) == 0, capsys.readouterr().err


def test_a_soft_stroke_limit_beyond_the_end_stops_is_refused(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text("[limits]\nstroke_mm = 500\n")
    one_line_error(
        capsys,
        ["run", "--rig-config", str(rig), "--duration", "0.1", "--no-record"],
        "limits.stroke_mm: got 500",
        "120 mm",
    )


# §4: messages that say the truth


def test_numpy_values_are_echoed_as_plain_numbers():
    import numpy as np

    from cartseesaw.errors import field_error

    assert str(field_error("x", np.float64(0.5), "y")) == "x: got 0.5, expected y"
    assert "np." not in str(field_error("x", np.array([0.5, 1.0]), "y"))


def test_a_setpoint_in_mm_is_echoed_in_mm_without_a_wrong_hint(capsys):
    err = one_line_error(capsys, ["simulate", "--setpoint-mm", "500"], "500 mm", "120 mm")
    assert "_mm" not in err  # the value was already in mm: no hint to use an _mm key
    err = one_line_error(capsys, ["simulate", "--setpoint", "50"], "50 m = 50000 mm")
    assert "--setpoint-mm" in err  # 50 m was surely meant in mm


def test_design_lqr_with_zero_q_blames_q_and_shows_the_gain_as_a_gain(capsys):
    err = one_line_error(capsys, ["design", "lqr", "--q", "0,0,0,0"], "--q: got '0,0,0,0'")
    assert "they give K = [" in err


def test_design_lqr_with_a_tiny_r_blames_r(capsys):
    err = one_line_error(capsys, ["design", "lqr", "--r", "1e-300"], "--r: got '1e-300'")
    assert "--q" not in err


def test_simulate_lqr_weights_blame_the_right_flag_too(capsys):
    err = one_line_error(
        capsys, ["simulate", "--controller", "lqr", "--q", "0,0,0,0"], "--q: got '0,0,0,0'"
    )
    assert "they give K = [" in err
    err = one_line_error(
        capsys, ["simulate", "--controller", "lqr-ff", "--r", "1e-300"], "--r: got '1e-300'"
    )
    assert "--q" not in err


def test_a_grid_over_lqr_weights_without_a_controller_suggests_one(capsys):
    one_line_error(capsys, ["sweep", "--grid", "q_r=1:1000:log:3"], "add --controller lqr")


def test_a_unit_in_a_param_value_hints_the_suffix(capsys):
    one_line_error(
        capsys, ["simulate", "--param", "half_stroke=120mm"], "half_stroke_mm=120", "got '120mm'"
    )


def test_verify_on_a_folder_that_is_not_a_run_is_exit_2(capsys, tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    one_line_error(capsys, ["recordings", "verify", str(tmp_path)], "PATH: got")


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--controller", "lqr", "--x0", "-0.05,0,0,0", "--duration", "0.05"],
        ["design", "place", "--poles", "-3+3j,-3-3j,-4+10j,-4-10j"],
        ["design", "check", "--gains", "-6.73,-2.23,0.38,0.16"],
        ["design", "lqr", "--q", "100,1,10,100", "--at", "-0.05"],
        ["montecarlo", "--n", "2", "--x0", "-0.02,0,0,0", "--duration", "0.05", "--rerun", "0"],
    ],
    ids=["x0", "poles", "gains", "at", "montecarlo-x0"],
)
def test_a_comma_list_starting_with_a_minus_needs_no_equals(capsys, argv):
    code = main([*argv, "--json"])
    err = capsys.readouterr().err
    assert "expected one argument" not in err
    assert code in (0, 2), err  # 2 only for a gain that is (rightly) unstable
    if argv[1] in ("place", "lqr") or argv[0] == "simulate":
        assert code == 0, err
