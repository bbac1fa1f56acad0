from cartseesaw.cli import main
from tests.labtools import lab_server


def test_lab_help_has_examples(capsys):
    assert main(["lab", "--help"]) == 0
    out = capsys.readouterr().out
    assert "cartseesaw lab --open" in out and "127.0.0.1" in out


def test_nidaq_rig_is_a_one_line_error(capsys):
    assert main(["lab", "--rig", "nidaq"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cartseesaw: error: --rig nidaq") and "\n" not in err


def test_bad_port_is_a_one_line_error(capsys):
    assert main(["lab", "--port", "70000"]) == 2
    assert "--port: got 70000" in capsys.readouterr().err


def test_default_host_is_loopback():
    with lab_server() as url:
        assert url.startswith("http://127.0.0.1:")


def test_another_host_without_classroom_is_refused_before_binding(capsys):
    assert main(["lab", "--host", "0.0.0.0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cartseesaw: error: --host: got '0.0.0.0'") and "--classroom" in err
    assert "\n" not in err


def test_classroom_prints_the_join_link_and_the_teachers_page(tmp_path):
    log = tmp_path / "lab.log"
    with lab_server("--classroom", log=log) as url:
        import json
        import urllib.error
        import urllib.request

        with urllib.request.urlopen(url + "api/mode", timeout=5) as resp:
            assert json.load(resp) == {"classroom": True}
        try:
            urllib.request.urlopen(url + "api/info", timeout=5)
            raise AssertionError("/api/info answered without a token")
        except urllib.error.HTTPError as exc:
            assert exc.code == 401
    text = log.read_text()
    assert f"students join at {url}?class=" in text and f"{url}teacher#key=" in text
