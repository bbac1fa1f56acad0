r"""Pole placement, from desired poles or from the Hurwitz polynomial of Eq. (11).

Eq. (11) asks for gains k such that ``det(λI − A + B kᵀ) = λ⁴ + γ₄λ³ + γ₃λ² + γ₂λ + γ₁``, a
Hurwitz polynomial. With one input the gain is unique; it is computed by Ackermann's formula
``k = [0 0 0 1] C⁻¹ d(A)`` (C the controllability matrix), which, unlike
``scipy.signal.place_poles``, also places repeated poles.

Placements are rejected, with a one-line error, when a pole is not in the open left half-plane,
when complex poles do not come in conjugate pairs (no real gain places them), or when the plant
is not controllable at the operating point.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import field_error
from ..params import RigParams
from ..plant import controllability_matrix, is_controllable
from .base import AbstractController
from .lqr import (
    STABILITY_MARGIN,
    FeedbackDesign,
    LinearFeedback,
    _operating_point,
    _seesaw,
    _sort_poles,
    analyze_gains,
    force_bound,
)

DEFAULT_POLES = ((-3.0, 3.0), (-3.0, -3.0), (-4.0, 10.0), (-4.0, -10.0))
"""Default poles [re, im] of ``place``: the saddle mode at ζ = 0.71, the seesaw mode at ζ = 0.37."""
CONJUGATE_RTOL = 1e-9
"""Relative tolerance when pairing complex-conjugate poles."""


def _parse_poles(poles: Any, field_name: str) -> np.ndarray:
    """Poles as complex numbers, from complex values or [re, im] pairs."""
    out = []
    try:
        items = list(poles)
    except TypeError:
        raise field_error(field_name, poles, "4 poles (numbers or [re, im] pairs)") from None
    for p in items:
        if isinstance(p, (list, tuple, np.ndarray)) and len(p) == 2:
            c = complex(float(p[0]), float(p[1]))
        elif isinstance(p, (int, float, complex, np.number)) and not isinstance(p, bool):
            c = complex(p)
        else:
            raise field_error(field_name, poles, "4 poles (numbers or [re, im] pairs)")
        out.append(c)
    arr = np.array(out, dtype=complex)
    if arr.size != 4:
        raise field_error(field_name, poles, f"4 poles (one per state), not {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise field_error(field_name, poles, "finite poles")
    return arr


def _check_conjugate(poles: np.ndarray, field_name: str, shown: Any) -> None:
    scale = max(float(np.max(np.abs(poles))), 1.0)
    remaining = list(poles)
    while remaining:
        p = remaining.pop(0)
        if abs(p.imag) <= CONJUGATE_RTOL * scale:
            continue
        match = [
            i for i, q in enumerate(remaining) if abs(q - p.conjugate()) <= CONJUGATE_RTOL * scale
        ]
        if not match:
            raise field_error(
                field_name,
                shown,
                "complex poles in conjugate pairs (a real gain cannot place "
                f"{p.real:g}{p.imag:+g}j alone)",
            )
        remaining.pop(match[0])


def hurwitz_coefficients(poles: Any) -> tuple[float, float, float, float]:
    """γ₁…γ₄ of ``λ⁴ + γ₄λ³ + γ₃λ² + γ₂λ + γ₁`` with the given roots (Eq. 11's indexing)."""
    c = np.real_if_close(np.poly(_parse_poles(poles, "poles")), tol=1e6)
    return float(c[4].real), float(c[3].real), float(c[2].real), float(c[1].real)


def _ackermann(a: np.ndarray, b: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """Gain K with det(λI − A + b kᵀ) = λⁿ + c₁λⁿ⁻¹ + … + cₙ, coeffs = [1, c₁, …, cₙ]."""
    n = a.shape[0]
    phi = np.zeros_like(a)
    for c in coeffs:  # Horner: phi = (((A + c1) A + c2) A + ...)
        phi = phi @ a + c * np.eye(n)
    ctrb = controllability_matrix(a, b)
    last = np.zeros(n)
    last[-1] = 1.0
    return np.linalg.solve(ctrb.T, last) @ phi


def design_place(
    plant: Any,
    poles: Any = None,
    *,
    gamma: Any = None,
    r_star: float = 0.0,
) -> FeedbackDesign:
    """Gain that places the closed-loop poles of the linearisation at ``r_star``.

    Parameters
    ----------
    plant : CartSeesawPlant, RigParams or SeesawParams
        The plant.
    poles : sequence of 4 complex or [re, im] pairs, optional
        Desired continuous-time poles [1/s], strictly in the left half-plane.
    gamma : sequence of 4 floats, optional
        [γ₁, γ₂, γ₃, γ₄] of the Hurwitz polynomial of Eq. (11) (instead of ``poles``).
    r_star : float
        Operating point r* [m].

    Raises
    ------
    ParameterError
        For right-half-plane or unpaired complex poles, a non-Hurwitz polynomial, an
        uncontrollable operating point, or both/neither of ``poles`` and ``gamma``.

    Examples
    --------
    >>> from cartseesaw.params import SeesawParams
    >>> d = design_place(SeesawParams(), [-2, -3, -4, -5])
    >>> sorted(round(float(p.real), 6) for p in d.closed_loop_poles)
    [-5.0, -4.0, -3.0, -2.0]
    """
    view = _seesaw(plant)
    r_star = _operating_point(view, r_star)
    given_poles = poles is not None and not (isinstance(poles, (list, tuple)) and len(poles) == 0)
    given_gamma = gamma is not None and not (isinstance(gamma, (list, tuple)) and len(gamma) == 0)
    if given_poles == given_gamma:
        raise field_error("poles", poles, "either poles or gamma (Hurwitz coefficients), not both")
    if given_gamma:
        try:
            g = np.asarray(gamma, dtype=float)
        except (TypeError, ValueError):
            raise field_error(
                "gamma", gamma, "4 numbers [gamma1, gamma2, gamma3, gamma4]"
            ) from None
        if g.shape != (4,) or not np.all(np.isfinite(g)):
            raise field_error("gamma", gamma, "4 finite numbers [gamma1, gamma2, gamma3, gamma4]")
        coeffs = np.array([1.0, g[3], g[2], g[1], g[0]])
        roots = np.roots(coeffs)
        if np.any(roots.real >= -STABILITY_MARGIN):
            worst = roots[int(np.argmax(roots.real))]
            raise field_error(
                "gamma",
                g.tolist(),
                "the coefficients of a Hurwitz polynomial (it has the root "
                f"{worst.real:+.4g}{worst.imag:+.4g}j, not in the open left half-plane)",
            )
        target = roots
        shown: Any = g.tolist()
        field_name = "gamma"
    else:
        target = _parse_poles(poles, "poles")
        shown = [[float(p.real), float(p.imag)] if p.imag else float(p.real) for p in target]
        field_name = "poles"
        bad = target[target.real >= -STABILITY_MARGIN]
        if bad.size:
            raise field_error(
                "poles",
                shown,
                "poles in the open left half-plane (Re < 0); "
                f"{bad[0].real:g}{bad[0].imag:+g}j is not",
            )
        _check_conjugate(target, "poles", shown)
        coeffs = np.real(np.poly(target))
    a, b = view.linearize(r_star)
    b = b.reshape(4, 1)
    if not is_controllable(a, b):
        raise field_error("at", r_star, "an operating point where the plant is controllable")
    k = _ackermann(a, b, coeffs)
    if not np.all(np.isfinite(k)):
        raise field_error(field_name, shown, "poles that a finite gain can place")
    design = analyze_gains(view, k, r_star=r_star, method="place")
    want = _sort_poles(target)
    got = np.real(np.poly(design.a - design.b @ k.reshape(1, 4)))
    # compare characteristic polynomials, not roots: repeated roots are ill-conditioned
    if np.max(np.abs(got - coeffs) / np.maximum(np.abs(coeffs), 1.0)) > 1e-6:
        raise field_error(
            field_name, shown, "poles the plant can be given (placement is ill-conditioned)"
        )
    return dataclasses.replace(
        design,
        extra={
            "gamma": list(hurwitz_coefficients(target)),
            "target_poles": [[float(p.real), float(p.imag)] for p in want],
        },
    )


def _make_place(
    rig: RigParams, poles: Any, gamma: Any, at: Any, feedforward: Any, force_limit: Any
) -> AbstractController:
    design = design_place(rig, poles if not gamma else None, gamma=gamma or None, r_star=at)
    return LinearFeedback(
        design, feedforward=feedforward, force_max=force_bound(rig, force_limit), name="place"
    )


def _register() -> None:
    from .registry import register_controller

    register_controller(
        "place",
        _make_place,
        {
            "poles": [list(p) for p in DEFAULT_POLES],
            "gamma": [],
            "at": 0.0,
            "feedforward": True,
            "force_limit": math.inf,
        },
        "pole placement (Eq. 11) from poles [[re, im], ...] or Hurwitz gamma; tau* fed forward",
    )


_register()
