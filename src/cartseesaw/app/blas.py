"""One BLAS thread for the lab server.

The lab's matrices are 4×4. OpenBLAS nevertheless starts a thread per core for them and lets
those threads spin between calls; on a shared 2-core machine that made one LQR design (a
controller change, which runs in the event loop) take about 100 ms instead of 1.6 ms, stalling
every session's stream meanwhile, and the spinning threads take CPU from the sessions. The
server therefore asks every OpenBLAS library loaded in the process (NumPy and SciPy each bundle
their own) for one thread, as ``OPENBLAS_NUM_THREADS=1`` would have done at start-up. Linux
only (it reads ``/proc/self/maps``); elsewhere, or when a library lacks the call, it does
nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
from pathlib import Path

SET_THREADS = (
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)
"""The OpenBLAS entry points that set the thread count, by build (64-bit ints or not)."""


def loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries loaded in this process."""
    maps = Path("/proc/self/maps")
    if not maps.is_file():
        return []
    found = {line.split()[-1] for line in maps.read_text().splitlines() if "openblas" in line}
    return sorted(p for p in found if p.startswith("/"))


def limit_blas_threads(n: int = 1) -> int:
    """Set every loaded OpenBLAS to ``n`` threads; return how many libraries were set."""
    import numpy  # noqa: F401  (load NumPy's and SciPy's BLAS first)
    import scipy.linalg  # noqa: F401

    done = 0
    for path in loaded_openblas():
        with contextlib.suppress(OSError):
            lib = ctypes.CDLL(path)
            for name in SET_THREADS:
                fn = getattr(lib, name, None)
                if fn is not None:
                    fn(ctypes.c_int(n))
                    done += 1
                    break
    return done
