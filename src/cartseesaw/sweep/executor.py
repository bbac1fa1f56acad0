"""Run chunked tasks on a ``concurrent.futures`` executor, write each result as it arrives.

Four executors share one shape:

- in process (the default): one chunk at a time on a background thread, each chunk spread over
  all cores by the batch kernels' own threads (numba ``prange``), so no worker starts, loads
  the numba cache or unpickles a task;
- a local process pool (``workers=N``), each worker running its chunk on one thread;
- a Dask ``LocalCluster`` on 127.0.0.1 (``dask_local=N``) with its scratch folder in a
  temporary directory;
- an existing Dask cluster (``scheduler="tcp://HOST:PORT"``) through ``client.get_executor()``.

:func:`run_chunks` submits every unfinished chunk, writes each finished one to
``chunks/chunk_NNNNN.npz`` atomically, and resubmits a chunk whose worker died (a broken
process pool is rebuilt). With ``resume`` the chunks already on disk are loaded, not rerun.

Each chunk file carries its index, the hash of the plan it belongs to and a SHA-256 checksum of
its columns, so a chunk copied over another, one of another sweep, or a truncated one is found on
``--resume``, reported and recomputed (:func:`check_chunk`).

Local workers die with their driver: each one asks Linux to kill it when its parent dies
(``prctl(PR_SET_PDEATHSIG)``) and, on every platform, a watcher thread exits when the parent pid
changes. An interrupted run (Ctrl-C) terminates its workers instead of waiting for their chunks.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import hashlib
import logging
import os
import re
import signal
import sys
import tempfile
import threading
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
PARENT_POLL_S = 0.25
"""How often a local worker's watcher thread checks that its driver is alive."""
ABORT_JOIN_S = 1.0
"""How long an aborted process pool waits for its manager thread to notice the dead workers."""
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_META = ("_chunk_index", "_plan_hash", "_checksum")
"""Integrity entries of a chunk file, next to its columns."""


class InProcessExecutor(cf.Executor):
    """Run submitted calls one at a time, in order, on one daemon thread of this process.

    The batch kernels release the GIL, so the driver stays responsive (Ctrl-C, progress) while
    a chunk runs; being a daemon, the thread never holds up the exit of an interrupted run.
    """

    def __init__(self) -> None:
        import queue

        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="cartseesaw-chunks", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            fut, fn, args, kwargs = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args, **kwargs))
            except BaseException as exc:
                fut.set_exception(exc)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        """Queue ``fn(*args, **kwargs)``; its future completes when the thread has run it."""
        if self._closed:
            raise RuntimeError("cannot submit to a closed executor")
        fut: cf.Future = cf.Future()
        self._queue.put((fut, fn, args, kwargs))
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop taking work; with ``cancel_futures`` drop what is queued; ``wait`` for the rest."""
        self._closed = True
        if cancel_futures:
            import queue

            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is not None:
                    item[0].cancel()
        self._queue.put(None)
        if wait:
            self._thread.join()


class Pool:
    """An executor that can be rebuilt after a worker died, and closed."""

    def __init__(
        self,
        make: Callable[[], cf.Executor],
        close: Callable[[], None],
        label: str,
        local: bool = True,
        processes: Callable[[], Sequence[Any]] | None = None,
        in_process: bool = False,
    ):
        self.local = local
        """Whether the workers run on this machine (and share its numba cache)."""
        self.in_process = in_process
        """Whether chunks run in this process, each one on all cores (numba threads)."""
        self._make = make
        self._close_extra = close
        self._processes = processes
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

    def abort(self) -> None:
        """Stop now (after Ctrl-C or an error): terminate local workers, drop queued chunks."""
        procs = list(self._processes()) if self._processes else []
        # A process pool's manager thread; shutdown(wait=False) forgets it.
        manager = getattr(self.executor, "_executor_manager_thread", None)
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.terminate()
        with contextlib.suppress(Exception):
            self.executor.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.join(timeout=1.0)
                if proc.is_alive():
                    proc.kill()
        if isinstance(manager, threading.Thread):
            # With its workers gone it finds the pool broken and closes its wake-up pipe. Left
            # running, that can race the interpreter's exit hook, which writes to the same pipe
            # ("Exception ignored ... OSError: Bad file descriptor" after a Ctrl-C).
            manager.join(timeout=ABORT_JOIN_S)
        self._close_extra()


def exit_with_parent(parent_pid: int) -> None:
    """Initializer of a local worker: exit when the driver ``parent_pid`` dies (kill -9 too).

    On Linux the kernel delivers SIGKILL when the parent dies (``PR_SET_PDEATHSIG``; it fires
    when the thread that started the worker exits, which for a pool is the driver's submitting
    thread). Everywhere, a daemon thread also polls the parent pid every
    :data:`PARENT_POLL_S`; it needs the GIL, so it is the fallback, not the first line.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    if os.getppid() != parent_pid:  # died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="cartseesaw-parent-watch", daemon=True).start()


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
    """Open the executor the flags ask for; close it (and any cluster) afterwards.

    No flag: chunks run in this process (:class:`InProcessExecutor`). ``workers``: a local pool
    of that many worker processes.
    """
    if scheduler is not None and dask_local is not None:
        raise field_error("--scheduler", scheduler, "either --scheduler or --dask-local")
    if scheduler is not None:
        pool = _scheduler_pool(scheduler)
    elif dask_local is not None:
        pool = _local_cluster_pool(dask_local, scratch_dir)
    elif workers is None:
        import numba

        pool = Pool(
            InProcessExecutor,
            lambda: None,
            f"in process, {numba.get_num_threads()} threads",
            in_process=True,
        )
    else:
        count = workers
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise field_error("--workers", workers, "an integer >= 1")
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        pool = Pool(
            lambda: cf.ProcessPoolExecutor(
                max_workers=count,
                mp_context=ctx,
                initializer=exit_with_parent,
                initargs=(os.getpid(),),
            ),
            lambda: None,
            f"local process pool, {count} workers",
            processes=multiprocessing.active_children,
        )
    try:
        yield pool
    except BaseException:
        pool.abort()  # Ctrl-C or an error: do not wait for running chunks
        raise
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


def plan_hash(manifest: dict[str, Any]) -> str:
    """A short hash of a plan's manifest (stored in every chunk it writes)."""
    import json

    text = json.dumps(manifest, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunk_checksum(result: dict[str, np.ndarray]) -> str:
    """SHA-256 over a chunk's columns: names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(k for k in result if k not in _META):
        a = np.ascontiguousarray(result[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _write_chunk(folder: Path, index: int, result: dict[str, np.ndarray], digest: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    final = chunk_path(folder, index)
    tmp = final.with_suffix(".partial.npz")
    meta = {
        "_chunk_index": np.array(index, dtype=np.int64),
        "_plan_hash": np.array(digest),
        "_checksum": np.array(chunk_checksum(result)),
    }
    np.savez(tmp, **result, **meta)
    os.replace(tmp, final)


def check_chunk(
    folder: Path, index: int, digest: str = ""
) -> tuple[dict[str, np.ndarray] | None, str | None]:
    """(the chunk's columns, None) if chunk ``index`` on disk is sound, else (None, why).

    ``why`` is None when the file does not exist (nothing to report); otherwise it names the
    fault: unreadable or truncated, no integrity record, another chunk's index, another plan,
    or a checksum mismatch.
    """
    path = chunk_path(folder, index)
    if not path.exists():
        return None, None
    try:
        with path.open("rb") as fh, np.load(fh, allow_pickle=False) as data:
            loaded = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        return None, f"unreadable ({type(exc).__name__}: truncated or damaged)"
    if any(k not in loaded for k in _META):
        return None, "no integrity record (index, plan hash, checksum)"
    stored = int(loaded["_chunk_index"])
    if stored != index:
        return None, f"it holds chunk {stored}, not chunk {index} (copied over?)"
    if str(loaded["_plan_hash"]) != digest:
        return None, "it belongs to another plan (plan hash differs)"
    result = {k: v for k, v in loaded.items() if k not in _META}
    if chunk_checksum(result) != str(loaded["_checksum"]):
        return None, "checksum mismatch (contents changed)"
    return result, None


def load_chunk(folder: Path, index: int, digest: str = "") -> dict[str, np.ndarray] | None:
    """A finished, sound chunk, or None if it is missing or fails :func:`check_chunk`."""
    return check_chunk(folder, index, digest)[0]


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
    digest: str = "",
    notify: Callable[[str], None] | None = None,
    before_first: Callable[[], None] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Run ``fn(task)`` for every task, writing each result to ``folder`` as it arrives.

    Returns the results in task order. A chunk whose future fails (its worker died, or the
    process pool broke) is resubmitted up to ``max_retries`` times; errors the package raises on
    purpose (bad input) are not retried. With ``resume``, sound chunks of plan ``digest`` are
    reused; ``notify`` hears how many, and every damaged chunk that is recomputed.
    ``before_first`` runs once, only if some chunk is left to compute (a warm-up).
    """
    results: dict[int, dict[str, np.ndarray]] = {}
    if resume:
        for i in range(len(tasks)):
            done, problem = check_chunk(folder, i, digest)
            if done is not None:
                results[i] = done
            elif problem and notify:
                notify(
                    f"chunk {i} ({chunk_path(folder, i).name}) is bad: {problem}; recomputing it"
                )
        if notify:
            notify(
                f"resume: reused {len(results)} of {len(tasks)} chunks, "
                f"computing {len(tasks) - len(results)}"
            )
    tries = dict.fromkeys(range(len(tasks)), 0)
    if progress:
        progress.update(len(results))
    pending: dict[cf.Future, int] = {}
    if before_first and len(results) < len(tasks):
        before_first()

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
            _write_chunk(folder, i, result, digest)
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
