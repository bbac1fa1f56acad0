"""Where numba caches the package's compiled functions: a folder keyed on a hash of the sources.

numba's own cache checks only the file that defines a function. A function that calls (and so
inlines) code from another module keeps its stale machine code when only that other module
changes. Keying the cache folder on a hash of every ``.py`` file of the package makes any edit
start a fresh cache:

    ``${XDG_CACHE_HOME:-~/.cache}/cartseesaw/numba/<hash of the sources>/``

It runs first in ``cartseesaw/__init__.py``, before any jitted module is imported, and reads
only the package's own files, so it works from a read-only install too. A ``NUMBA_CACHE_DIR``
the user set is left alone (then the user owns the cache, and stale code with it). If the
folder cannot be written, numba falls back to its own locations. See ``docs/batch.md``.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Any

PACKAGE_DIR = Path(__file__).resolve().parent
HASH_CHARS = 16
"""Hex digits of the sha256 kept in the folder name (64 bits: no collision among versions)."""
MARKER = "CARTSEESAW_NUMBA_CACHE_DIR"
"""Set beside ``NUMBA_CACHE_DIR`` when this module chose it, so a child process (which inherits
both) tells its parent's choice from the user's and keys the folder on its own sources."""


def source_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """A short sha256 over the sorted relative paths and the bytes of every ``.py`` file."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:HASH_CHARS]


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/cartseesaw/numba``, or ``~/.cache/cartseesaw/numba``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cartseesaw" / "numba"


def configure() -> str | None:
    """Point numba's cache at the folder of these sources; return it (None: the user's is kept)."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and given != os.environ.get(MARKER):
        return None
    folder = str(cache_root() / source_hash())
    os.environ["NUMBA_CACHE_DIR"] = folder
    os.environ[MARKER] = folder
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported (by the user): its config has read the environment
        numba.config.CACHE_DIR = folder
    return folder


def is_cached(dispatcher: Any) -> bool | None:
    """Whether numba's on-disk cache holds ``dispatcher`` for this machine (None: unknown).

    False means its first call compiles it; with ``cache=True`` later processes load it.
    """
    try:
        magic = dispatcher.targetctx.codegen().magic_tuple()
        index = dispatcher._cache._cache_file._load_index()
        return any(key[1] == magic for key in index)
    except Exception:  # numba internals moved: say nothing rather than guess
        return None


COMPILING_NOTICE = "compiling kernels (first run only) ..."
"""What a command prints on stderr before its first run compiles the numba kernels."""


NUMBA_CACHE_FOLDER = configure()
"""The folder numba caches this package's functions in (None: the user's ``NUMBA_CACHE_DIR``)."""
