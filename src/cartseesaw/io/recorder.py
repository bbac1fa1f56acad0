"""The crash-safe recorder of live runs, and its verifier.

A live run folder is written in place, as the run goes:

- ``meta.json`` first, with ``"status": "recording"``, the column names and the period;
- ``trace.csv``: the header row, then one line per sample, appended as the sample is taken. The
  Python buffer is flushed to the kernel every :data:`FLUSH_EVERY` seconds of samples and synced
  to disk (``fsync``, in a helper thread so the loop never blocks on the disk) every
  :data:`FSYNC_EVERY`. A killed process (``kill -9``) loses at most the unflushed tail, and the
  file ends, at worst, in one torn line;
- ``events.jsonl``: one JSON object per line, each flushed at once: start, every operator command
  and its application, faults, the safe state, the end;
- when the run closes: ``metrics.json``, ``timing.json`` and the final ``meta.json`` (status,
  row count, the SHA-256 of ``trace.csv``, timing statistics, commands), each written to a
  temporary name and renamed.

:func:`verify_recording` checks such a folder (or a bare ``trace.csv``): every complete line has
every column and parses as numbers, time increases on the period's grid, and, for a closed run,
the row count and checksum match the metadata. A torn last line is reported, not counted as
damage: that is how a killed recording ends.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import field_error
from ..plain import plain

FLUSH_EVERY = 0.1
"""Seconds of samples between flushes of ``trace.csv`` to the kernel."""
FSYNC_EVERY = 1.0
"""Seconds between syncs of ``trace.csv`` to disk."""
ROW_FORMAT = "%.17g"
"""Full double precision, as ``simulate``'s trace: a value round-trips bit for bit."""
GRID_TOL = 1e-6
"""Fraction of a period by which a time stamp may miss the sample grid (round-off)."""


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w") as fh:
        fh.write(json.dumps(plain(dict(data)), indent=2) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class LiveRecorder:
    """Append a run to a folder as it goes (see the module docstring).

    Parameters
    ----------
    out : path
        The run folder; new or empty (see :func:`~cartseesaw.io.runfolder.prepare_out_dir`).
    columns : sequence of str
        The trace columns, ``t`` first.
    dt : float
        The sample period [s].
    scenario_toml : str
        The resolved scenario, written as ``scenario.toml``.
    meta : mapping
        Provenance for ``meta.json``.
    overwrite : bool
        Replace a previous cartseesaw run folder.
    thread_setup : callable or None
        Called first in the sync thread, with no argument: the caller's way to tune it (the
        real-time runner gives it a ``SCHED_FIFO`` priority just below the loop's).
    """

    def __init__(
        self,
        out: str | Path,
        columns: Sequence[str],
        dt: float,
        scenario_toml: str,
        meta: Mapping[str, Any],
        *,
        overwrite: bool = False,
        thread_setup: Callable[[], None] | None = None,
    ) -> None:
        from .runfolder import prepare_out_dir

        out = prepare_out_dir(out, overwrite)
        if out.exists() and overwrite:
            for child in out.iterdir():
                if child.is_file():
                    child.unlink()
        out.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.columns = tuple(columns)
        self.dt = float(dt)
        self.rows = 0
        self._meta = {
            **dict(meta),
            "status": "recording",
            "recording": {
                "format": "trace.csv (see docs/realtime.md)",
                "columns": list(self.columns),
                "dt": self.dt,
                "flush_every_s": FLUSH_EVERY,
                "fsync_every_s": FSYNC_EVERY,
            },
        }
        (out / "scenario.toml").write_text(scenario_toml)
        _write_json_atomic(out / "meta.json", self._meta)
        self._fmt = ",".join([ROW_FORMAT] * len(self.columns)) + "\n"
        self._trace = (out / "trace.csv").open("w", buffering=1 << 16)
        self._trace.write(",".join(self.columns) + "\n")
        self._trace.flush()
        os.fsync(self._trace.fileno())
        self._events = (out / "events.jsonl").open("w", buffering=1)
        self._next_flush_t = FLUSH_EVERY
        self._last_sync = time.monotonic()
        self._thread_setup = thread_setup
        self._sync_wanted = threading.Event()
        self._stop = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, name="recorder-fsync", daemon=True)
        self._syncer.start()
        self._closed = False

    def append(self, row: Sequence[float]) -> None:
        """Append one sample (one value per column, sample time first)."""
        self._trace.write(self._fmt % tuple(row))
        self.rows += 1
        if row[0] >= self._next_flush_t:  # by sample time: missed periods do not delay it
            self._trace.flush()
            self._next_flush_t = row[0] + FLUSH_EVERY
            now = time.monotonic()
            if now - self._last_sync >= FSYNC_EVERY:
                self._last_sync = now
                self._sync_wanted.set()

    def event(self, record: Mapping[str, Any]) -> None:
        """Append one event (a JSON object) to ``events.jsonl`` and flush it."""
        self._events.write(json.dumps(plain(dict(record))) + "\n")
        self._events.flush()

    def close(self, final_meta: Mapping[str, Any], files: Mapping[str, Mapping[str, Any]]) -> None:
        """Finish the folder: sync the trace, write ``files`` (name -> JSON) and the final meta."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._sync_wanted.set()
        self._syncer.join(timeout=5)
        self._trace.flush()
        os.fsync(self._trace.fileno())
        self._trace.close()
        self._events.flush()
        os.fsync(self._events.fileno())
        self._events.close()
        for name, data in files.items():
            _write_json_atomic(self.out / name, data)
        meta = {
            **self._meta,
            **dict(final_meta),
            "recording": {
                **self._meta["recording"],
                "rows": self.rows,
                "sha256": file_sha256(self.out / "trace.csv"),
            },
        }
        _write_json_atomic(self.out / "meta.json", meta)

    def abandon(self) -> None:
        """Close the files without finishing the folder (it then reads as an interrupted run)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._sync_wanted.set()
        self._syncer.join(timeout=5)
        self._trace.close()
        self._events.close()

    def _sync_loop(self) -> None:
        if self._thread_setup is not None:
            self._thread_setup()
        while not self._stop.is_set():
            self._sync_wanted.wait()
            self._sync_wanted.clear()
            if self._stop.is_set():
                return
            try:
                os.fsync(self._trace.fileno())  # releases the GIL while the disk works
            except (OSError, ValueError):
                return


def file_sha256(path: Path) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class VerifyReport:
    """What :func:`verify_recording` found."""

    path: str
    rows: int = 0
    t_end: float = math.nan
    closed: bool = False
    status: str = "unknown"
    torn_tail_bytes: int = 0
    events: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def intact(self) -> bool:
        """True when every complete row (and event) up to the end is sound."""
        return not self.problems

    def summary(self) -> str:
        """A few lines for people."""
        state = "closed" if self.closed else "not closed (interrupted or still running)"
        lines = [
            f"{self.path}: {'intact' if self.intact else 'DAMAGED'}",
            f"  {self.rows} rows, ends at t = {self.t_end:.6g} s; {state}; status: {self.status}",
        ]
        if self.torn_tail_bytes:
            lines.append(f"  torn last line ({self.torn_tail_bytes} bytes) ignored")
        lines.append(f"  {self.events} events")
        lines += [f"  problem: {p}" for p in self.problems]
        return "\n".join(lines)


def verify_recording(path: str | Path) -> VerifyReport:
    """Check a live run folder or a ``trace.csv`` and report where it ends."""
    path = Path(path)
    if path.is_dir():
        folder, trace = path, path / "trace.csv"
    elif path.is_file():
        folder, trace = path.parent, path
    else:
        raise field_error("PATH", str(path), "a run folder or a trace.csv file")
    if path.is_dir() and not trace.is_file() and not (path / "meta.json").is_file():
        raise field_error(
            "PATH", str(path), "a run folder or a trace.csv file", hint="it holds neither"
        )
    report = VerifyReport(path=str(path))
    if not trace.is_file():
        report.problems.append(f"no trace file {trace}")
        return report
    meta: dict[str, Any] = {}
    meta_path = folder / "meta.json"
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            report.problems.append(f"meta.json is not valid JSON: {exc}")
    recording = meta.get("recording", {}) if isinstance(meta, dict) else {}
    report.status = str(meta.get("status", "unknown"))
    report.closed = "sha256" in recording
    _check_trace(trace, recording, report)
    if report.closed:
        if recording.get("rows") != report.rows:
            report.problems.append(
                f"meta.json says {recording.get('rows')} rows, the trace has {report.rows}"
            )
        if report.torn_tail_bytes:
            report.problems.append("a closed recording ends in a torn line")
        if file_sha256(trace) != recording.get("sha256"):
            report.problems.append("trace.csv does not match the checksum in meta.json")
    events = folder / "events.jsonl"
    if events.is_file() and trace.parent == folder:
        _check_events(events, report)
    return report


def _check_trace(trace: Path, recording: Mapping[str, Any], report: VerifyReport) -> None:
    data = trace.read_bytes()
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends in a newline
    report.torn_tail_bytes = len(tail)
    if not lines:
        report.problems.append("no header line")
        return
    header = lines[0].decode(errors="replace").split(",")
    expected = recording.get("columns")
    if expected is not None and header != list(expected):
        report.problems.append("the header does not match the columns in meta.json")
    if not header or header[0] != "t":
        report.problems.append(f"the first column is {header[0]!r}, expected 't'")
        return
    dt = recording.get("dt")
    width = len(header)
    last_t = -math.inf
    for number, raw in enumerate(lines[1:], start=2):
        fields = raw.split(b",")
        if len(fields) != width:
            report.problems.append(f"line {number}: {len(fields)} fields, expected {width}")
            return
        try:
            t = float(fields[0])
            for f in fields[1:]:
                float(f)
        except ValueError:
            report.problems.append(f"line {number}: not a row of numbers")
            return
        if not t > last_t:
            report.problems.append(f"line {number}: time {t!r} does not increase")
            return
        if dt and abs(t / dt - round(t / dt)) > GRID_TOL * max(1.0, t / dt):
            report.problems.append(f"line {number}: time {t!r} is off the {dt:g} s grid")
            return
        last_t = t
        report.rows += 1
    report.t_end = last_t if report.rows else math.nan


def _check_events(events: Path, report: VerifyReport) -> None:
    data = events.read_bytes()
    lines = data.split(b"\n")
    lines.pop()
    for number, raw in enumerate(lines, start=1):
        try:
            json.loads(raw)
        except ValueError:
            report.problems.append(f"events.jsonl line {number} is not JSON")
            return
        report.events += 1
