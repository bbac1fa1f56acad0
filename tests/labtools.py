"""Helpers for the web-lab tests: a real server on a free port, and starlette's TestClient."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import urllib.request
import warnings
from collections.abc import Iterator
from pathlib import Path

with warnings.catch_warnings():
    # starlette 1.x warns that it would rather use httpx2; httpx is what the test extra installs.
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient as TestClient

ROOT = Path(__file__).resolve().parents[1]
SERVER_START_TIMEOUT = 60.0
"""Seconds to wait for ``cartseesaw lab`` to answer (numba loads its cache on the first run)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def lab_server(*extra: str) -> Iterator[str]:
    """Start ``cartseesaw lab`` on 127.0.0.1 on a free port; yield its URL; stop it."""
    port = free_port()
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen(
        [sys.executable, "-m", "cartseesaw", "lab", "--port", str(port), *extra],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"cartseesaw lab exited: {proc.stderr.read()}")
            try:
                with urllib.request.urlopen(url + "api/info", timeout=2):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
