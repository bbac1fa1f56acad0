"""Run the paper's experiments from the lab and serve their report to the session that asked.

The job is ``cartseesaw reproduce --out DIR`` in a child process (at low priority, so the live
sessions keep their pace), with DIR a fresh temporary folder owned by the session. The report is
served from that folder only, to that session only, and the folder is deleted with the session.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

REPORT_NAME = "report.html"
NICENESS = 10
"""Scheduling priority of the experiments (nice value): below the live sessions."""


def reproduce_argv(out: Path, only: tuple[str, ...] = ()) -> list[str]:
    """The ``cartseesaw`` arguments that run the paper's experiments into ``out``.

    These are the documented flags of ``cartseesaw reproduce`` (``docs/experiments.md``), so the
    lab needs nothing from the command line's internals; ``tests/unit/test_app_experiments.py``
    parses them with the real command line.

    Examples
    --------
    >>> reproduce_argv(Path("out"), ("fig9",))
    ['reproduce', '--out', 'out', '--only', 'fig9']
    """
    return ["reproduce", "--out", str(out), *(arg for name in only for arg in ("--only", name))]


class ExperimentJob:
    """One ``cartseesaw reproduce`` run for one session."""

    def __init__(self, only: tuple[str, ...] = ()) -> None:
        self.only = tuple(only)
        self.folder = Path(tempfile.mkdtemp(prefix="cartseesaw-lab-experiments-"))
        self.out = self.folder / "report"
        self.state = "idle"
        self.message = ""
        self.proc: subprocess.Popen | None = None
        self.task: asyncio.Task | None = None

    def status(self) -> dict[str, Any]:
        """What the panel shows."""
        return {
            "type": "experiments",
            "state": self.state,
            "message": self.message,
            "report": REPORT_NAME if self.state == "done" else None,
        }

    def start(
        self,
        notify: Callable[[dict[str, Any]], Awaitable[None]],
        slots: asyncio.Semaphore | None = None,
    ) -> None:
        """Start the run in the background; ``notify`` gets the status when it starts and ends.

        ``slots`` is the server's cap on experiment children, all sessions together: while none
        is free the job waits in the queue (state ``queued``).
        """
        if self.state in ("running", "queued"):
            return
        self.state, self.message = "queued", "waiting for a free experiment slot..."
        self.task = asyncio.create_task(self._queued(notify, slots))

    async def _queued(self, notify, slots: asyncio.Semaphore | None) -> None:
        if slots is None:
            self.state, self.message = "running", "running the paper's experiments..."
            await self._run(notify)
            return
        async with slots:
            self.state, self.message = "running", "running the paper's experiments..."
            with contextlib.suppress(Exception):
                await notify(self.status())
            await self._run(notify)

    def command(self) -> list[str]:
        """The child's command line."""
        return [sys.executable, "-m", "cartseesaw", *reproduce_argv(self.out, self.only)]

    async def _run(self, notify: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        shutil.rmtree(self.out, ignore_errors=True)
        env = dict(os.environ)
        src = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        # A plain Popen (reaped by its own wait), not asyncio's subprocess: a session that ends
        # while the event loop is shutting down must still leave no child behind.
        self.proc = subprocess.Popen(
            self.command(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, self.proc.pid, NICENESS)
        _, err = await asyncio.to_thread(self.proc.communicate)
        if self.proc.returncode == 0 and (self.out / REPORT_NAME).is_file():
            self.state, self.message = "done", "the report is ready"
        else:
            lines = err.decode(errors="replace").strip().splitlines()
            self.state = "failed"
            self.message = lines[-1] if lines else f"exit code {self.proc.returncode}"
        with contextlib.suppress(Exception):
            await notify(self.status())

    def file(self, relative: str) -> Path | None:
        """A file of the finished report, or None for anything outside it."""
        if self.state != "done":
            return None
        root = self.out.resolve()
        try:
            path = (root / relative).resolve()
        except (OSError, ValueError):
            return None
        if not path.is_relative_to(root) or not path.is_file():
            return None
        return path

    async def aclose(self) -> None:
        """Stop a running job, reap it and delete the folder."""
        proc = self.proc
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=5)
        if self.task is not None and not self.task.done():
            self.task.cancel()
        self.close()

    def close(self) -> None:
        """Delete the folder (the job must have ended; see :meth:`aclose`)."""
        shutil.rmtree(self.folder, ignore_errors=True)
