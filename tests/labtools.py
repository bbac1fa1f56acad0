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
    from starlette.testclient import TestClient as _StarletteTestClient


class TestClient(_StarletteTestClient):
    """starlette's TestClient speaking to the lab as ``127.0.0.1`` (its default ``testserver``
    is not a name the lab answers to: the Host check refuses it, as it should)."""

    __test__ = False

    def __init__(self, app, base_url: str = "http://127.0.0.1", **kwargs) -> None:
        super().__init__(app, base_url=base_url, **kwargs)

    def websocket_connect(self, url: str, *args, **kwargs):
        from urllib.parse import urljoin

        return super().websocket_connect(urljoin("ws://127.0.0.1", url), *args, **kwargs)


ROOT = Path(__file__).resolve().parents[1]
SERVER_START_TIMEOUT = 60.0
"""Seconds to wait for ``cartseesaw lab`` to answer (numba loads its cache on the first run)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def lab_server(*extra: str, log: Path | None = None) -> Iterator[str]:
    """Start ``cartseesaw lab`` on 127.0.0.1 on a free port; yield its URL; stop it.

    The server's stdout and stderr go to ``log`` (a temporary file if None), never to a pipe
    nobody reads (a chatty server would block on a full pipe).
    """
    import tempfile

    port = free_port()
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    out = open(log, "w+") if log is not None else tempfile.TemporaryFile("w+")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "cartseesaw", "lab", "--port", str(port), *extra],
        env=env,
        stdout=out,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        while True:
            if proc.poll() is not None:
                out.seek(0)
                raise RuntimeError(f"cartseesaw lab exited: {out.read()}")
            try:
                with urllib.request.urlopen(url + "api/mode", timeout=2):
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
        out.close()
