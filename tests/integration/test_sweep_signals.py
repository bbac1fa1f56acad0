"""montecarlo as a process: kill -9 leaves no workers behind, Ctrl-C stops promptly."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.tolerances import INTERRUPT_STOP_S, ORPHAN_EXIT_S

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc"),
]

LONG_MC = ["montecarlo", "--controller", "lqr", "--setpoint-mm", "50", "--duration", "30",
           "--n", "4000", "--vary", "cart_mass=10%", "--workers", "2"]  # fmt: skip
"""About a minute of work on 2 workers: it is always killed long before the end."""


def children(pid):
    """(pid, cmdline) of the live processes whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            state = stat.rsplit(")", 1)[1].split()[0]
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and state != "Z":
            out.append((int(entry.name), cmd))
    return out


def alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start(tmp_path):
    # Output goes to files, not pipes: orphaned workers would hold a pipe open forever.
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    with (tmp_path / "out.txt").open("w") as out, (tmp_path / "err.txt").open("w") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "cartseesaw", *LONG_MC, "--out", str(tmp_path / "mc")],
            stdout=out,
            stderr=err,
            env=env,
        )


def wait_for_workers(proc, count, timeout=300.0):
    # The second worker starts after the warm-up compile, which on an empty numba cache and a busy
    # 2-core machine has taken over 120 s.
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"montecarlo ended early: {proc.returncode}"
        kids = children(proc.pid)
        workers = [p for p, cmd in kids if "spawn_main" in cmd]
        if len(workers) >= count:
            return kids
        time.sleep(0.1)
    raise AssertionError(f"no {count} workers within {timeout} s: {children(proc.pid)}")


def reap(pids):
    for pid in pids:
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_kill_9_of_the_driver_takes_workers_and_resource_tracker_along(tmp_path):
    proc = start(tmp_path)
    kids = []
    try:
        kids = wait_for_workers(proc, 2)
        assert any("resource_tracker" in cmd for _, cmd in kids), kids
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + ORPHAN_EXIT_S
        while time.monotonic() < deadline and any(alive(p) for p, _ in kids):
            time.sleep(0.05)
        left = [(p, cmd) for p, cmd in kids if alive(p)]
        assert not left, f"still alive {ORPHAN_EXIT_S} s after kill -9 of the driver: {left}"
    finally:
        proc.kill()
        proc.wait(timeout=10)
        reap(p for p, _ in kids)


@pytest.mark.parametrize("phase", ["warm-up", "chunks"])
def test_ctrl_c_stops_within_about_a_second(tmp_path, phase):
    proc = start(tmp_path)
    kids = []
    try:
        kids = wait_for_workers(proc, 1 if phase == "warm-up" else 2)
        if phase == "chunks":
            time.sleep(1.0)  # chunks are running on both workers
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        took = time.monotonic() - sent
        err = (tmp_path / "err.txt").read_text()
        assert proc.returncode == 130, err
        assert "interrupted" in err and "Traceback" not in err
        assert took < INTERRUPT_STOP_S, f"took {took:.1f} s to stop"
        time.sleep(0.5)
        assert not [p for p, _ in kids if alive(p)]
    finally:
        proc.kill()
        proc.wait(timeout=10)
        reap(p for p, _ in kids)
