"""Run chunked tasks on a ``concurrent.futures`` executor, write each result as it arrives.

Three executors share one shape:

- a local process pool (the default, all cores);
- a Dask ``LocalCluster`` on 127.0.0.1 (``dask_local=N``) with its scratch folder in a
  temporary directory;
- an existing Dask cluster (``scheduler="tcp://HOST:PORT"``) through ``client.get_executor()``.

:func:`run_chunks` submits every unfinished chunk, writes each finished one to
``chunks/chunk_NNNNN.npz`` atomically, and resubmits a chunk whose worker died (a broken
process pool is rebuilt). With ``resume`` the chunks already on disk are loaded, not rerun.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import os
import re
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CartSeesawError, DependencyNotInstalled, field_error

MAX_RETRIES = 2
"""Times a chunk is resubmitted after its worker died or its future failed."""
SCHEDULER_TIMEOUT_S = 5.0
"""How long to wait for an existing Dask scheduler before giving up."""
_SCHEDULER_RE = re.compile(r"^(tcp|tls|inproc|ws|wss)://[^\s:/]+:\d{1,5}$")


class Pool:
    """An executor that can be rebuilt after a worker died, and closed."""

    def __init__(
        self,
        make: Callable[[], cf.Executor],
        close: Callable[[], None],
        label: str,
        local: bool = True,
    ):
        self.local = local
        """Whether the workers run on this machine (and share its numba cache)."""
        self._make = make
        self._close_extra = close
        self.label = label
        self.executor = make()

    def rebuild(self) -> None:
        """Replace a broken executor by a fresh one."""
        with contextlib.suppress(Exception):
            self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self._make()

    def close(self) -> None:
        """Shut the executor and whatever it runs on down."""
        with contextlib.suppress(Exception):
            self.executor.shutdown(wait=True, cancel_futures=True)
        self._close_extra()


def _dask():
    try:
        import distributed
    except ImportError:
        raise DependencyNotInstalled(
            "Dask is not installed: pip install 'cartseesaw[dask]'"
        ) from None
    return distributed


@contextlib.contextmanager
def open_pool(
    workers: int | None = None,
    dask_local: int | None = None,
    scheduler: str | None = None,
    scratch_dir: str | Path | None = None,
) -> Iterator[Pool]:
    """Open the executor the flags ask for; close it (and any cluster) afterwards."""
    if scheduler is not None and dask_local is not None:
        raise field_error("--scheduler", scheduler, "either --scheduler or --dask-local")
    if scheduler is not None:
        pool = _scheduler_pool(scheduler)
    elif dask_local is not None:
        pool = _local_cluster_pool(dask_local, scratch_dir)
    else:
        count = workers or os.cpu_count() or 1
        if count < 1:
            raise field_error("--workers", workers, "an integer >= 1")
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        pool = Pool(
            lambda: cf.ProcessPoolExecutor(max_workers=count, mp_context=ctx),
            lambda: None,
            f"local process pool, {count} workers",
        )
    try:
        yield pool
    finally:
        pool.close()


def _scheduler_pool(address: str) -> Pool:
    if not _SCHEDULER_RE.match(address):
        raise field_error("--scheduler", address, "an address like tcp://HOST:PORT")
    distributed = _dask()
    try:
        client = distributed.Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise field_error(
            "--scheduler",
            address,
            f"a reachable Dask scheduler (no answer within {SCHEDULER_TIMEOUT_S:g} s: "
            f"{type(exc).__name__})",
        ) from None
    return Pool(client.get_executor, client.close, f"Dask scheduler {address}", local=False)


def _local_cluster_pool(n_workers: int, scratch_dir: str | Path | None) -> Pool:
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise field_error("--dask-local", n_workers, "a number of workers >= 1")
    distributed = _dask()
    tmp = tempfile.TemporaryDirectory(prefix="cartseesaw-dask-", dir=scratch_dir)
    cluster = distributed.LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        local_directory=tmp.name,
        silence_logs=logging.ERROR,
    )
    client = distributed.Client(cluster)

    def close() -> None:
        with contextlib.suppress(Exception):
            client.close()
        with contextlib.suppress(Exception):
            cluster.close()
        tmp.cleanup()

    return Pool(client.get_executor, close, f"Dask LocalCluster, {n_workers} workers")


def chunk_path(folder: Path, index: int) -> Path:
    """Where chunk ``index`` is stored."""
    return folder / f"chunk_{index:05d}.npz"


def _write_chunk(folder: Path, index: int, result: dict[str, np.ndarray]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    final = chunk_path(folder, index)
    tmp = final.with_suffix(".partial.npz")
    np.savez(tmp, **result)
    os.replace(tmp, final)


def load_chunk(folder: Path, index: int) -> dict[str, np.ndarray] | None:
    """A finished chunk, or None if it is missing or unreadable (then it is rerun)."""
    path = chunk_path(folder, index)
    if not path.exists():
        return None
    try:
        with path.open("rb") as fh, np.load(fh) as data:  # (np.load leaks its file on a bad zip)
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        print(f"cartseesaw: {path} is damaged ({exc}); recomputing it", file=sys.stderr)
        return None


class Progress:
    """A one-line progress bar on a terminal; silent when the stream is not a TTY."""

    def __init__(self, total: int, label: str, stream: Any = None, enabled: bool | None = None):
        self.total = total
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        """Redraw with ``done`` of ``total`` finished."""
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(1, self.total))
        elapsed = time.perf_counter() - self.start
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
            f"chunks, {elapsed:.0f} s"
        )
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_chunks(
    fn: Callable[[Any], dict[str, np.ndarray]],
    tasks: Sequence[Any],
    folder: Path,
    pool: Pool,
    *,
    resume: bool = False,
    progress: Progress | None = None,
    max_retries: int = MAX_RETRIES,
) -> list[dict[str, np.ndarray]]:
    """Run ``fn(task)`` for every task, writing each result to ``folder`` as it arrives.

    Returns the results in task order. A chunk whose future fails (its worker died, or the
    process pool broke) is resubmitted up to ``max_retries`` times; errors the package raises on
    purpose (bad input) are not retried.
    """
    results: dict[int, dict[str, np.ndarray]] = {}
    if resume:
        for i in range(len(tasks)):
            done = load_chunk(folder, i)
            if done is not None:
                results[i] = done
    tries = dict.fromkeys(range(len(tasks)), 0)
    if progress:
        progress.update(len(results))
    pending: dict[cf.Future, int] = {}

    def submit(i: int) -> None:
        pending[pool.executor.submit(fn, tasks[i])] = i

    for i in range(len(tasks)):
        if i not in results:
            submit(i)
    while pending:
        done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
        broken = False
        failed: list[int] = []
        for fut in done:
            i = pending.pop(fut)
            try:
                result = fut.result()
            except CartSeesawError:
                raise
            except Exception as exc:  # a dead worker, a broken pool, a lost connection
                tries[i] += 1
                if tries[i] > max_retries:
                    raise RuntimeError(
                        f"chunk {i} failed {tries[i]} times on the {pool.label}; last error: "
                        f"{type(exc).__name__}: {exc}"
                    ) from exc
                broken = broken or isinstance(exc, cf.BrokenExecutor)
                failed.append(i)
                continue
            _write_chunk(folder, i, result)
            results[i] = result
            if progress:
                progress.update(len(results))
        if broken:
            # Every other future of a broken pool fails too: resubmit them all on a new pool.
            failed.extend(pending.values())
            pending.clear()
            pool.rebuild()
        for i in failed:
            submit(i)
    return [results[i] for i in range(len(tasks))]
