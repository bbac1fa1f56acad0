import json

import pytest

from cartseesaw.cli import main


def test_modes_prints_display_units(capsys):
    assert main(["modes", "--r", "0"]) == 0
    out = capsys.readouterr().out
    assert "+1.9486" in out and "unstable" in out
    assert "1.617" in out and "deg/mm" in out
    assert "-0.0 " not in out


def test_modes_json_is_si(capsys):
    assert main(["modes", "--r", "0.1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["r"] == pytest.approx(0.1)
    assert [m["kind"] for m in data["modes"]] == [
        "unstable",
        "oscillatory",
        "oscillatory",
        "stable",
    ]
    assert data["modes"][1]["frequency_hz"] == pytest.approx(1.587, abs=1e-3)
    assert len(data["modes"][0]["shape"]) == 4


def test_modes_rejects_a_position_outside_the_stroke(capsys):
    assert main(["modes", "--r", "0.3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--r" in err and "0.3" in err
