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
