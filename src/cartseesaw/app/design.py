"""The lab's design view: operating point, linearisation, poles and an offline step preview.

Pure functions of the rig and a candidate controller; the server runs them in a worker thread so
the live loops keep their pace. The preview is :func:`cartseesaw.sim.simulate` itself, so what it
shows is what the same controller does in every other path of the package.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.registry import make_controller
from ..params import RigParams
from ..plant import CartSeesawPlant
from ..sim.sampled_data import simulate
from ..timing import Timing
from ..trajectories import SetPoint
from ..units import MM

PREVIEW_DURATION = 5.0
"""Length of the step-response preview [s]."""
PREVIEW_POINTS = 250
"""Points per preview curve sent to the browser."""


def design_lqr_gains(rig: RigParams, q: list[float], r: float, r_star: float = 0.0) -> np.ndarray:
    """LQR gain K (4,) at the operating point ``r_star`` for Q = diag(q) and R = r.

    This is :func:`cartseesaw.controllers.lqr.design_lqr`, the function behind the ``lqr`` and
    ``lqr-ff`` controllers and ``cartseesaw design lqr``, so the three show the same K.
    """
    from ..controllers.lqr import design_lqr

    return np.asarray(design_lqr(rig, q, r, r_star=r_star).K, dtype=float)


def _poles(matrix: np.ndarray) -> list[list[float]]:
    ev = np.linalg.eigvals(matrix)
    ev = ev[np.lexsort((ev.imag, -ev.real))]
    return [[float(e.real), float(e.imag)] for e in ev]


def controller_gains(controller: Any) -> np.ndarray | None:
    """The state-feedback gain K of a controller, if it has one."""
    design = getattr(controller, "design", None)
    if design is not None and getattr(design, "K", None) is not None:
        return np.asarray(design.K, dtype=float)
    for attr in ("gains", "K", "k"):
        k = getattr(controller, attr, None)
        if k is not None:
            try:
                arr = np.asarray(k, dtype=float).ravel()
            except (TypeError, ValueError):
                continue
            if arr.shape == (4,) and np.all(np.isfinite(arr)):
                return arr
    return None


def design_view(
    rig: RigParams,
    name: str,
    settings: dict[str, Any],
    r_star: float = 0.0,
    step: float = 0.05,
    timing: Timing | None = None,
) -> dict[str, Any]:
    """Everything the design view shows for a candidate controller.

    Parameters
    ----------
    rig : RigParams
        The rig (its ideal-actuator linearisation is used for poles).
    name, settings
        The candidate controller.
    r_star : float
        Operating point [m] of the linearisation.
    step : float
        Set point of the step preview [m], starting at rest at r = 0.

    Returns
    -------
    dict
        ``operating_point``, ``A``, ``B``, ``open_loop`` and ``closed_loop`` poles ([re, im]),
        ``gains`` (or None), and ``preview`` (t, r, theta, force, r_ref lists, SI) with its
        ``status``.
    """
    plant = CartSeesawPlant(rig.seesaw)
    eq = plant.equilibrium(r_star)
    a, b = plant.linearize(r_star)
    controller = make_controller(name, rig, settings)
    k = controller_gains(controller)
    closed = _poles(a - np.outer(b, k)) if k is not None else None
    result = simulate(
        rig,
        controller,
        x0=(0.0, 0.0, 0.0, 0.0),
        reference=SetPoint(step),
        duration=PREVIEW_DURATION,
        timing=timing or Timing(n_sub=4),
    )
    n = result.time.size
    idx = np.unique(np.linspace(0, n - 1, PREVIEW_POINTS).round().astype(int))

    def pick(values: np.ndarray) -> list[float | None]:
        return [float(v) if math.isfinite(v) else None for v in values[idx]]

    r = result.states[:, 0]
    final = r[np.isfinite(r)][-1] if np.isfinite(r).any() else math.nan
    peak = float(np.nanmax(np.abs(r - 0.0))) if np.isfinite(r).any() else math.nan
    return {
        "type": "design",
        "name": name,
        "operating_point": {"r": eq.r, "theta": eq.theta, "tau": eq.tau},
        "A": a.tolist(),
        "B": b.tolist(),
        "open_loop": _poles(a),
        "gains": k.tolist() if k is not None else None,
        "closed_loop": closed,
        # A controller with state (an integral) adds poles A - B K does not show.
        "dynamic": controller.initial_state() is not None,
        "stable": bool(max(p[0] for p in closed) < 0) if closed else None,
        "preview": {
            "t": pick(result.time),
            "r": pick(r),
            "theta": pick(result.states[:, 2]),
            "force": pick(result.force),
            "r_ref": pick(result.reference[:, 0]),
            "status": result.status,
            "step": step,
            "final_error_mm": (final - step) / MM if math.isfinite(final) else None,
            "peak_mm": peak / MM if math.isfinite(peak) else None,
        },
    }


def lqr_view(rig: RigParams, q: list[float], r: float, r_star: float = 0.0) -> dict[str, Any]:
    """K and the closed-loop poles of the LQR design for Q = diag(q), R = r."""
    k = design_lqr_gains(rig, q, r, r_star)
    a, b = CartSeesawPlant(rig.seesaw).linearize(r_star)
    return {
        "type": "lqr",
        "q": list(q),
        "r": r,
        "r_star": r_star,
        "gains": k.tolist(),
        "closed_loop": _poles(a - np.outer(b, k)),
        "open_loop": _poles(a),
    }
