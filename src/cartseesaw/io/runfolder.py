"""Run folders: ``trace.csv``, ``metrics.json``, ``scenario.toml`` and ``meta.json``.

A folder is written under a temporary name beside its target and renamed when complete, so a
failed or interrupted write never leaves a folder that looks like a finished run. An existing
folder is never overwritten unless asked, and then only if it is a cartseesaw run folder.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import field_error
from ..plain import plain
from ..sim.result import TRACE_HEAD, SimResult

TRACE_FORMAT = "%.17g"
"""Full double precision: a trace round-trips bit for bit."""


def trace_table(result: SimResult) -> tuple[list[str], np.ndarray]:
    """Column names and the (n, m) table of ``trace.csv``."""
    cols = result.columns()
    names = list(cols)
    if tuple(names[: len(TRACE_HEAD)]) != TRACE_HEAD:
        raise RuntimeError(f"trace columns must start with {TRACE_HEAD}, got {names[:6]}")
    return names, np.column_stack([np.asarray(cols[n], dtype=float) for n in names])


def write_trace(result: SimResult, path: Path) -> None:
    """Write ``trace.csv``: one row per sample, SI units, a header row of signal names."""
    names, table = trace_table(result)
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=TRACE_FORMAT)


def read_trace(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``trace.csv`` back into columns."""
    path = Path(path)
    with path.open() as fh:
        names = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


def git_revision() -> str | None:
    """The git revision of the source tree this package runs from, if it is a checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def run_meta(seed: Any, wall_time: float, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Provenance: versions, git revision, seed, wall time and the command line."""
    import numba
    import scipy

    from .. import __version__

    return {
        "cartseesaw": __version__,
        "git_revision": git_revision(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
        "seed": seed,
        "wall_time_s": wall_time,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "argv": sys.argv,
        **(extra or {}),
    }


def prepare_out_dir(out: str | Path, overwrite: bool = False) -> Path:
    """Check that ``out`` may be written; refuse to clobber anything that is not a run folder."""
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise field_error("out", str(out), "a directory path, not an existing file")
        if any(out.iterdir()):
            if not overwrite:
                raise field_error(
                    "out",
                    str(out),
                    "a new or empty directory",
                    hint="choose another --out, or pass --overwrite to replace a "
                    "previous cartseesaw run",
                )
            if not (out / "meta.json").exists():
                raise field_error(
                    "out",
                    str(out),
                    "a cartseesaw run folder (with meta.json) before --overwrite replaces it",
                )
    return out


FOLDER_MODE = 0o777
"""Mode of a new run folder before the umask, as ``mkdir`` would give it."""


def _umask() -> int:
    """The process umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_run_folder(
    out: str | Path, writer: Callable[[Path], None], overwrite: bool = False
) -> Path:
    """Run ``writer(tmp_dir)`` and move the finished folder to ``out`` atomically.

    ``writer`` fills a temporary folder beside ``out``. If it raises, the temporary folder is
    removed and ``out`` is untouched.
    """
    out = prepare_out_dir(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    tmp.chmod(FOLDER_MODE & ~_umask())  # mkdtemp makes 0700; a run folder follows the umask
    try:
        writer(tmp)
        if out.exists():
            trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.replace(out, trash / out.name)
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def write_run(
    out: Path,
    result: SimResult,
    metrics: Mapping[str, Any],
    scenario_toml: str,
    meta: Mapping[str, Any],
) -> None:
    """Write the four files of a run into an existing folder ``out``."""
    write_trace(result, out / "trace.csv")
    (out / "metrics.json").write_text(json.dumps(plain(dict(metrics)), indent=2) + "\n")
    (out / "scenario.toml").write_text(scenario_toml)
    (out / "meta.json").write_text(json.dumps(plain(dict(meta)), indent=2) + "\n")
