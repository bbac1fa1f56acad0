"""Issue #12 §2: every bad output path, signal and closed pipe ends in one line, never a traceback.

Output paths are checked before anything is computed (one validator, ``cli/_validate.py``, for
every command), so these cases return at once.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cartseesaw.cli import main

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
SMALL_RUN = ["--controller", "lqr", "--x0", "0.05,0,0,0", "--duration", "0.2"]
"""Flags that make a quick run, for the commands that would otherwise take seconds."""
COMMANDS_WITH_OUT = {
    "simulate": ["simulate", *SMALL_RUN],
    "montecarlo": ["montecarlo", "--n", "4", *SMALL_RUN],
    "sweep": ["sweep", "--grid", "cart_mass=0.3,0.4", *SMALL_RUN],
    "run": ["run", *SMALL_RUN],
    "reproduce": ["reproduce", "--only", "fig9"],
    "experiment run": ["experiment", "run", "fig9"],
}
"""Every command that writes an output folder, each with quick flags."""


def one_line_error(capsys, argv, *needles):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("cartseesaw: error: ") and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize("command", COMMANDS_WITH_OUT)
@pytest.mark.parametrize(
    "out, needle",
    [
        ("/proc/cartseesaw-x", "cannot write in /proc"),
        ("", "expected a folder path"),
        ("{file}/sub", "is a file, not a folder"),
        ("{file}", "not an existing file"),
    ],
    ids=["proc", "empty", "file-sub", "file"],
)
def test_a_bad_out_is_refused_before_any_work(capsys, tmp_path, command, out, needle):
    afile = tmp_path / "afile"
    afile.write_text("x")
    start = time.perf_counter()
    one_line_error(capsys, [*COMMANDS_WITH_OUT[command], "--out", out.format(file=afile)], needle)
    assert time.perf_counter() - start < 1.0, "the check must come before the computation"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through permission bits")
@pytest.mark.parametrize("command", COMMANDS_WITH_OUT)
def test_an_unwritable_folder_is_refused(capsys, tmp_path, command):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    one_line_error(
        capsys, [*COMMANDS_WITH_OUT[command], "--out", str(locked / "x")], "cannot write in"
    )


def test_a_missing_parent_is_fine_it_is_created(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = Path("runs/deep/sim")
    assert main(["simulate", *SMALL_RUN, "--out", str(out)]) == 0
    assert (out / "trace.csv").exists()


def test_a_run_folder_follows_the_umask_not_mode_0700(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["simulate", *SMALL_RUN, "--out", str(tmp_path / "r")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "r").stat().st_mode & 0o777 == 0o755


def test_experiment_dpi_is_checked_before_the_run(capsys):
    one_line_error(capsys, ["experiment", "run", "fig9", "--dpi", "-5"], "--dpi: got -5")


def test_lab_port_in_use_is_one_line_before_serving():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "cartseesaw", "lab", "--port", str(port)],
            env=ENV,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert proc.returncode == 2 and proc.stdout == "", proc.stdout
    assert proc.stderr.strip().count("\n") == 0 and "is in use" in proc.stderr


def test_lab_bad_host_is_one_line(capsys):
    pytest.importorskip("fastapi")
    one_line_error(capsys, ["lab", "--host", "999.1.1.1"], "--host: got '999.1.1.1'")


def test_a_closed_pipe_ends_quietly():
    proc = subprocess.Popen(
        [sys.executable, "-m", "cartseesaw", "linearize", "--r", "0", "--json"],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # like `| head` that has gone: the first write meets a closed pipe
    err = proc.stderr.read().decode()
    proc.stderr.close()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode == 141 and err == ""


def test_a_closed_pipe_in_process_returns_141(monkeypatch, capsys):
    class ClosedPipe:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["equilibrium", "--r", "0.1", "--json"]) == 141


@pytest.mark.parametrize(
    "sig, code, line",
    [(signal.SIGINT, 130, "cartseesaw: interrupted"), (signal.SIGTERM, 143, "(SIGTERM)")],
)
def test_a_signal_while_run_starts_is_one_line_in_process(monkeypatch, capsys, sig, code, line):
    import cartseesaw.cli.run as run_cli

    def signalled(args):  # the signal arrives while the session is being built
        os.kill(os.getpid(), sig)
        time.sleep(5)  # the handler interrupts this
        raise AssertionError("the signal did not interrupt the command")

    monkeypatch.setattr(run_cli, "make_session", signalled)
    assert main(["run", *SMALL_RUN, "--no-record"]) == code
    err = capsys.readouterr().err.strip()
    assert line in err and "\n" not in err


def _wait_for_child(pid, timeout=60.0):
    """Wait until process ``pid`` has a child (the virtual-process rig): well inside start-up."""
    children = Path(f"/proc/{pid}/task/{pid}/children")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if children.exists() and children.read_text().strip():
            return
        time.sleep(0.01)
    raise AssertionError("the rig process never started")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_early_in_run_ends_in_one_line(sig, code, tmp_path):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cartseesaw",
            "run",
            "--backend",
            "virtual-process",
            *SMALL_RUN,
            "--duration",
            "5",
            "--out",
            str(tmp_path / "live"),
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_child(proc.pid)  # the rig process is starting: the ~1.6 s window of the issue
    proc.send_signal(sig)
    err = proc.stderr.read()
    proc.stderr.close()
    proc.wait(timeout=60)
    assert "Traceback" not in err, err
    assert proc.returncode == code and len(err.strip().splitlines()) <= 1, err


@pytest.mark.slow
def test_a_truncated_chunk_on_resume_is_one_line_and_recomputed(tmp_path, capsys):
    out = tmp_path / "mc"
    argv = ["montecarlo", "--n", "8", "--chunk-size", "4", "--workers", "1", *SMALL_RUN]
    argv += ["--out", str(out), "--json"]
    assert main(argv) == 0
    first = capsys.readouterr().out
    chunk = sorted((out / "chunks").glob("chunk_*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[:200])
    assert main([*argv, "--resume"]) == 0  # a BadZipFile would propagate out of main here
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if chunk.name in ln]
    assert len(lines) == 1 and "is bad: unreadable" in lines[0] and "recomputing it" in lines[0]
    metrics = ("fraction_settled", "fraction_within_stroke", "metrics")
    assert {k: json.loads(captured.out)[k] for k in metrics} == {
        k: json.loads(first)[k] for k in metrics
    }


def test_a_broken_socket_is_not_mistaken_for_a_closed_stdout(monkeypatch, capfd):
    import cartseesaw.cli.run as run_cli

    def rig_went_away(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(run_cli, "make_session", rig_went_away)
    assert main(["run", *SMALL_RUN, "--no-record"]) == 1
    err = capfd.readouterr().err.strip()
    assert err.startswith("cartseesaw: error: a connection closed unexpectedly") and "\n" not in err


@pytest.mark.slow
def test_the_reproduce_folder_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        assert main(["reproduce", "--only", "fig9", "--json", "--out", str(tmp_path / "p")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "p").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "p" / "fig9").stat().st_mode & 0o777 == 0o750
