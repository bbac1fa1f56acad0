import subprocess
import sys

from cartseesaw.cli import main
from tests.labtools import ROOT, free_port, lab_server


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


def test_another_host_prints_a_warning():
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cartseesaw", "lab", "--host", "0.0.0.0", "--port", str(port)],
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"},
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = proc.stderr.readline()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        proc.stderr.close()
    assert "warning" in line and "0.0.0.0" in line and "no login" in line
