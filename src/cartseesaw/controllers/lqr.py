r"""Linear-quadratic regulators and linear state feedback about an operating point.

The paper's Eq. (8)–(11): minimise ``∫ (x_δᵀ Q x_δ + u_δᵀ R u_δ) dt`` for the linearisation of
Eq. (3) about the equilibrium ``(x*, τ*)`` of a cart position ``r*`` (docs/model.md §4), and apply
``u = −kᵀ (x − x*)``, optionally plus the holding force ``τ*`` (the paper's ``u_δ = τ − τ*``).

- :func:`design_lqr` solves the continuous algebraic Riccati equation (CARE, Eq. 10) or, with
  ``discrete=True``, the discrete one (DARE) for the zero-order-hold model at the sample period
  ``dt`` (``scipy.signal.cont2discrete(..., "zoh")``), which is what the sampled-data loop sees.
- :func:`analyze_gains` reports the closed-loop poles, damping ratios and a stability verdict for
  any given gain; the paper's printed gains go through it.
- :class:`LinearFeedback` is the controller: plain scalar arithmetic, no state.

Units: K is [N/m, N·s/m, N/rad, N·s/rad]; Q weights [1/m², s²/m², 1/rad², s²/rad²] (relative to
R [1/N²]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import field_error
from ..params import RigParams, SeesawParams
from ..plant import CartSeesawPlant, is_controllable
from .base import AbstractKernelController
from .basic import check_gains, linear_params
from .kernels import FAMILY

PAPER_GAINS = (6.73, 2.23, -0.38, -0.16)
"""The paper's printed gains k = [k1, k2, k3, k4] (Sec. 5), in SI units (docs/model.md §5)."""
DEFAULT_Q = (100.0, 1.0, 10.0, 100.0)
"""Default LQR state weights diag(Q): weighting θ̇ damps the seesaw mode (ζ ≈ 0.29,
docs/model.md §5)."""
DEFAULT_R = 1.0
"""Default LQR input weight R [1/N²]."""
DEFAULT_DT = 1e-3
"""Sample period of the discrete design [s]: the rig's 1 ms (Sec. 5.1)."""
PSD_RTOL = 1e-10
"""Relative tolerance on the smallest eigenvalue of Q and on its asymmetry."""
Q_WEIGHT_MAX = 1e8
"""Largest accepted entry of Q: the one range for the factory, the lab's designer and its schema."""
R_WEIGHT_RANGE = (1e-6, 1e6)
"""Accepted input weight R [1/N²], shared the same way (outside it the Riccati solution is
ill-conditioned: K spans more than 12 decades)."""
STABILITY_MARGIN = 1e-9
"""A continuous pole with Re(s) >= -margin [1/s] (or |z| >= 1 - margin) is not stable."""


def _seesaw(plant: Any) -> CartSeesawPlant:
    if isinstance(plant, CartSeesawPlant):
        return plant
    if isinstance(plant, RigParams):
        return CartSeesawPlant(plant.seesaw)
    if isinstance(plant, SeesawParams):
        return CartSeesawPlant(plant)
    raise TypeError(f"expected a CartSeesawPlant, RigParams or SeesawParams, got {plant!r}")


def check_q(q: Any, field_name: str = "q") -> np.ndarray:
    """Validate a state weight: four diagonal entries or a 4×4 symmetric PSD matrix.

    Raises
    ------
    ParameterError
        For a wrong shape, a non-finite entry, an asymmetric or an indefinite matrix.
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise field_error(field_name, q, "4 numbers (diag Q) or a 4x4 matrix") from None
    if arr.shape == (4,):
        arr = np.diag(arr)
    if arr.shape != (4, 4):
        raise field_error(
            field_name, q, f"4 numbers (diag Q) or a 4x4 matrix, not shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise field_error(field_name, q, "finite weights")
    if np.max(np.abs(arr)) > Q_WEIGHT_MAX:
        raise field_error(field_name, q, f"weights of at most {Q_WEIGHT_MAX:g}")
    scale = max(float(np.max(np.abs(arr))), 1.0)
    if np.max(np.abs(arr - arr.T)) > PSD_RTOL * scale:
        raise field_error(field_name, q, "a symmetric matrix")
    low = float(np.min(np.linalg.eigvalsh(arr)))
    if low < -PSD_RTOL * scale:
        raise field_error(
            field_name,
            q.tolist() if isinstance(q, np.ndarray) else q,
            f"a positive semi-definite weight (smallest eigenvalue is {low:.4g})",
        )
    return 0.5 * (arr + arr.T)


def check_r(r: Any, field_name: str = "r") -> np.ndarray:
    """Validate the input weight R: a finite number > 0 (or a 1×1 matrix)."""
    try:
        arr = np.asarray(r, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise field_error(field_name, r, "a number > 0") from None
    if arr.size != 1 or isinstance(r, bool):
        raise field_error(field_name, r, "one number > 0 (the system has one input)")
    if not math.isfinite(arr[0]) or arr[0] <= 0:
        raise field_error(field_name, r, "a finite number > 0")
    lo, hi = R_WEIGHT_RANGE
    if not lo <= arr[0] <= hi:
        raise field_error(field_name, r, f"a number in [{lo:g}, {hi:g}]")
    return arr.reshape(1, 1)


def _operating_point(plant: CartSeesawPlant, r_star: Any) -> float:
    if isinstance(r_star, bool) or not isinstance(r_star, (int, float)):
        raise field_error("at", r_star, "a cart position r* [m]")
    half = plant.params.half_stroke
    if not math.isfinite(r_star) or abs(r_star) >= half:
        raise field_error("at", r_star, f"a cart position |r*| < {half:g} m [m]")
    return float(r_star)


def _check_dt(dt: Any) -> float:
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise field_error("dt", dt, "a sample period > 0 [s]")
    return float(dt)


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold discretisation (Ad, Bd) of (A, B) at period ``dt``."""
    from scipy.signal import cont2discrete

    b2 = np.asarray(b, dtype=float).reshape(-1, 1)
    ad, bd, *_ = cont2discrete((a, b2, np.eye(a.shape[0]), np.zeros((a.shape[0], 1))), dt, "zoh")
    return ad, bd


@dataclass(frozen=True)
class FeedbackDesign:
    """A state-feedback gain with its closed-loop analysis, on the linearisation at ``r_star``.

    Attributes
    ----------
    K : ndarray, shape (4,)
        Gain [N/m, N·s/m, N/rad, N·s/rad]; the law is u = −K (x − x*).
    closed_loop_poles : ndarray, shape (4,)
        Eigenvalues of A − B K (continuous, s-plane [1/s]) or Ad − Bd K (discrete, z-plane).
    damping : ndarray, shape (4,)
        Damping ratio ζ = −Re(s)/|s| of each pole; discrete poles are mapped by s = ln(z)/dt.
    stable : bool
        All continuous poles in the open left half-plane (discrete: inside the unit circle).
    method : str
        ``lqr``, ``dlqr``, ``place`` or ``given``.
    r_star : float
        Operating point [m] of the linearisation.
    discrete : bool
        Whether the poles are z-plane poles of the ZOH model.
    dt : float
        Sample period of the discrete model [s] (NaN for continuous).
    a, b : ndarray
        The (continuous or ZOH-discrete) model the gain was analysed on.
    riccati : ndarray or None
        The Riccati solution P (LQR designs only).
    riccati_residual : float
        Largest absolute entry of the Riccati equation's residual (NaN if not an LQR design).
    q, r : ndarray or None
        The weights of an LQR design.
    """

    K: np.ndarray
    closed_loop_poles: np.ndarray
    damping: np.ndarray
    stable: bool
    method: str
    r_star: float
    discrete: bool
    dt: float
    a: np.ndarray
    b: np.ndarray
    riccati: np.ndarray | None = None
    riccati_residual: float = math.nan
    q: np.ndarray | None = None
    r: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """K as a tuple of plain floats."""
        return tuple(float(v) for v in self.K)  # type: ignore[return-value]

    @property
    def continuous_poles(self) -> np.ndarray:
        """Closed-loop poles in the s-plane [1/s] (discrete poles mapped by s = ln(z)/dt)."""
        if not self.discrete:
            return self.closed_loop_poles
        return np.log(self.closed_loop_poles.astype(complex)) / self.dt

    @property
    def min_damping(self) -> float:
        """The smallest damping ratio of the closed loop."""
        return float(np.min(self.damping))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``K``, ``closed_loop_poles`` as [re, im] pairs, ``damping``, ..."""
        out: dict[str, Any] = {
            "K": [float(v) for v in self.K],
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in self.closed_loop_poles],
            "damping": [float(z) for z in self.damping],
            "stable": bool(self.stable),
            "method": self.method,
            "r_star": self.r_star,
            "discrete": self.discrete,
            "pole_domain": "z" if self.discrete else "s",
        }
        if self.discrete:
            out["dt"] = self.dt
        if self.riccati is not None:
            out["riccati_residual"] = self.riccati_residual
        out.update(self.extra)
        return out


def _sort_poles(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((p.imag, p.real))]


def damping_ratios(poles: np.ndarray, discrete: bool = False, dt: float = math.nan) -> np.ndarray:
    """ζ = −Re(s)/|s| per pole; z-plane poles are first mapped by s = ln(z)/dt. ζ(0) = 0."""
    s = np.asarray(poles, dtype=complex)
    if discrete:
        s = np.log(s) / dt
    mag = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), 0.0)
    return zeta.astype(float)


def _verdict(poles: np.ndarray, discrete: bool) -> bool:
    if discrete:
        return bool(np.all(np.abs(poles) < 1.0 - STABILITY_MARGIN))
    return bool(np.all(poles.real < -STABILITY_MARGIN))


def _model(
    plant: CartSeesawPlant, r_star: float, discrete: bool, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    a, b = plant.linearize(r_star)
    b = b.reshape(4, 1)
    if discrete:
        return zoh(a, b, dt)
    return a, b


def analyze_gains(
    plant: Any,
    gains: Any,
    *,
    r_star: float = 0.0,
    discrete: bool = False,
    dt: float = DEFAULT_DT,
    method: str = "given",
    field_name: str = "gains",
) -> FeedbackDesign:
    """Closed-loop poles, damping and stability of u = −K (x − x*) on the linearised plant.

    Parameters
    ----------
    plant : CartSeesawPlant, RigParams or SeesawParams
        The plant.
    gains : array_like, shape (4,)
        K [N/m, N·s/m, N/rad, N·s/rad].
    r_star : float
        Operating point r* [m].
    discrete : bool
        Analyse on the ZOH model at ``dt`` (z-plane poles).

    Examples
    --------
    >>> from cartseesaw.params import SeesawParams
    >>> d = analyze_gains(SeesawParams(), PAPER_GAINS)
    >>> d.stable, round(d.min_damping, 4)
    (True, 0.0028)
    """
    view = _seesaw(plant)
    k = check_gains(gains, field_name)
    r_star = _operating_point(view, r_star)
    dt = _check_dt(dt) if discrete else math.nan
    a, b = _model(view, r_star, discrete, dt)
    poles = _sort_poles(np.linalg.eigvals(a - b @ k.reshape(1, 4)))
    return FeedbackDesign(
        K=k,
        closed_loop_poles=poles,
        damping=damping_ratios(poles, discrete, dt),
        stable=_verdict(poles, discrete),
        method=method,
        r_star=r_star,
        discrete=discrete,
        dt=dt,
        a=a,
        b=b,
    )


def require_stable(design: FeedbackDesign, field_name: str = "gains") -> FeedbackDesign:
    """Raise a one-line :class:`ParameterError` unless ``design`` is closed-loop stable."""
    if design.stable:
        return design
    worst = design.closed_loop_poles[
        int(
            np.argmax(
                np.abs(design.closed_loop_poles)
                if design.discrete
                else design.closed_loop_poles.real
            )
        )
    ]
    where = "outside the unit circle" if design.discrete else "not in the open left half-plane"
    raise field_error(
        field_name,
        [round(float(v), 6) for v in design.K],
        "gains that stabilise the linearised plant at "
        f"r* = {design.r_star:g} m (closed-loop pole "
        f"{worst.real:+.4g}{worst.imag:+.4g}j is {where})",
    )


def design_lqr(
    plant: Any,
    q: Any = DEFAULT_Q,
    r: Any = DEFAULT_R,
    *,
    r_star: float = 0.0,
    discrete: bool = False,
    dt: float = DEFAULT_DT,
) -> FeedbackDesign:
    """LQR gain for the linearisation at the equilibrium of ``r_star`` (Eq. 8–10).

    Parameters
    ----------
    plant : CartSeesawPlant, RigParams or SeesawParams
        The plant.
    q : array_like, shape (4,) or (4, 4)
        State weight: diag(Q) or the full symmetric positive semi-definite matrix.
    r : float
        Input weight R > 0 [1/N²].
    r_star : float
        Operating point r* [m] (docs/model.md §4: linearise at (x*, τ*), not at x = 0).
    discrete : bool
        Solve the DARE of the ZOH model at ``dt`` instead of the CARE.
    dt : float
        Sample period of the discrete design [s].

    Returns
    -------
    FeedbackDesign
        K = R⁻¹BᵀP (continuous) or (R + BdᵀPBd)⁻¹BdᵀPAd (discrete), with the closed-loop poles,
        the damping ratios, the stability verdict and the Riccati residual.

    Raises
    ------
    ParameterError
        For invalid weights, or when the Riccati equation has no stabilising solution.

    Examples
    --------
    >>> from cartseesaw.params import SeesawParams
    >>> d = design_lqr(SeesawParams(), [27.1, 0.108, 0.0, 0.0], 1.0)
    >>> [round(float(v), 2) for v in d.K]
    [6.7, 2.25, -0.38, -0.16]
    """
    import scipy.linalg

    view = _seesaw(plant)
    qm, rm = check_q(q), check_r(r)
    r_star = _operating_point(view, r_star)
    if not isinstance(discrete, bool):
        raise field_error("discrete", discrete, "true or false")
    dt = _check_dt(dt) if discrete else math.nan
    a, b = _model(view, r_star, discrete, dt)
    if not is_controllable(a, b):
        raise field_error("at", r_star, "an operating point where the plant is controllable")
    try:
        if discrete:
            p = scipy.linalg.solve_discrete_are(a, b, qm, rm)
            k = np.linalg.solve(rm + b.T @ p @ b, b.T @ p @ a)
            resid = a.T @ p @ a - p - a.T @ p @ b @ k + qm
        else:
            p = scipy.linalg.solve_continuous_are(a, b, qm, rm)
            k = np.linalg.solve(rm, b.T @ p)
            resid = a.T @ p + p @ a - p @ b @ np.linalg.solve(rm, b.T @ p) + qm
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise field_error(
            "q",
            np.diag(qm).tolist(),
            "weights for which the Riccati equation has a stabilising solution "
            f"(scipy: {str(exc).splitlines()[0]})",
            hint="weight every unstable mode, e.g. a positive weight on r",
        ) from None
    k = k.reshape(4)
    if not np.all(np.isfinite(k)):
        raise field_error("q", np.diag(qm).tolist(), "weights giving a finite gain")
    poles = _sort_poles(np.linalg.eigvals(a - b @ k.reshape(1, 4)))
    design = FeedbackDesign(
        K=k,
        closed_loop_poles=poles,
        damping=damping_ratios(poles, discrete, dt),
        stable=_verdict(poles, discrete),
        method="dlqr" if discrete else "lqr",
        r_star=r_star,
        discrete=discrete,
        dt=dt,
        a=a,
        b=b,
        riccati=p,
        riccati_residual=float(np.max(np.abs(resid))),
        q=qm,
        r=rm,
    )
    return require_stable(design, "q")


def as_floats(values: Any, n: int) -> list[float]:
    """The first ``n`` entries of a measurement or reference row as Python floats.

    Scalar arithmetic on Python floats is several times faster than on NumPy scalars and gives
    the same IEEE results, so the laws below unpack their inputs once per sample.
    """
    if isinstance(values, np.ndarray):
        return values[:n].tolist()
    return [float(v) for v in values[:n]]


def force_bound(
    rig: RigParams, force_limit: Any, field_name: str = "controller.force_limit"
) -> float:
    """The controller's force bound: the smaller of its own setting and the rig's actuator limit."""
    if (
        isinstance(force_limit, bool)
        or not isinstance(force_limit, (int, float))
        or math.isnan(force_limit)
        or force_limit <= 0
    ):
        raise field_error(field_name, force_limit, "a force bound > 0 [N] (inf for none)")
    return float(min(force_limit, rig.actuator.force_limit))


class LinearFeedback(AbstractKernelController):
    """Linear state feedback about the reference, with optional τ* feedforward and saturation.

    The law (the ``linear`` kernel of :mod:`cartseesaw.controllers.kernels`), with
    ``x = measurement`` ([r, ṙ, θ, θ̇]) and ``ref = reference`` ([r*, ṙ*, θ*, θ̇*, τ*])::

        u = sat(−K (x − x*) + [feedforward] τ*)    with sat(u) = min(max(u, −u_max), u_max)

    The four products of K are summed in the order r, ṙ, θ, θ̇. No state (an empty row).

    Parameters
    ----------
    design : FeedbackDesign
        The gain and its analysis.
    feedforward : bool
        Add τ* (docs/model.md §5: this removes the gravity offset exactly).
    force_max : float
        Saturation bound u_max [N] (inf for none).
    name : str
        Registered name, for the trace.
    """

    family = FAMILY.linear

    def __init__(
        self, design: FeedbackDesign, *, feedforward: bool, force_max: float, name: str
    ) -> None:
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.design = design
        self.k = design.gains
        self.feedforward = feedforward
        self.force_max = float(force_max)
        self.name = name
        self.params = linear_params(self.k, feedforward, self.force_max)
        self.state0 = np.zeros(0)

    def describe(self) -> dict[str, Any]:
        """Settings and the closed-loop analysis."""
        return {
            "name": self.name,
            "gains": list(self.k),
            "feedforward": self.feedforward,
            "force_max": self.force_max,
            "design": self.design.to_dict(),
        }


def lqr_gain_design(
    rig: RigParams, q: Any, r: Any, at: Any, discrete: Any, dt: Any
) -> FeedbackDesign:
    """The LQR design of a controller's settings (field names as in the scenario)."""
    return design_lqr(rig, q, r, r_star=at, discrete=discrete, dt=dt)


def _make_paper_lqr(rig: RigParams, gains: Any, force_limit: Any) -> LinearFeedback:
    design = require_stable(
        analyze_gains(rig, gains, field_name="controller.gains"), "controller.gains"
    )
    return LinearFeedback(
        design, feedforward=False, force_max=force_bound(rig, force_limit), name="paper-lqr"
    )


def _lqr_factory(name: str, feedforward: bool):
    def make(
        rig: RigParams, q: Any, r: Any, at: Any, discrete: Any, dt: Any, force_limit: Any
    ) -> LinearFeedback:
        design = lqr_gain_design(rig, q, r, at, discrete, dt)
        return LinearFeedback(
            design, feedforward=feedforward, force_max=force_bound(rig, force_limit), name=name
        )

    return make


LQR_SETTINGS: dict[str, Any] = {
    "q": list(DEFAULT_Q),
    "r": DEFAULT_R,
    "at": 0.0,
    "discrete": False,
    "dt": DEFAULT_DT,
    "force_limit": math.inf,
}
"""Settings of the designed LQR controllers: weights, operating point r* [m], DARE at dt [s]."""


def _register() -> None:
    from .registry import register_controller

    register_controller(
        "paper-lqr",
        _make_paper_lqr,
        {"gains": list(PAPER_GAINS), "force_limit": math.inf},
        "the paper's LQR: printed gains [6.73, 2.23, -0.38, -0.16], u = -k(x - x*), no tau*",
    )
    register_controller(
        "lqr",
        _lqr_factory("lqr", False),
        dict(LQR_SETTINGS),
        "designed LQR, Q = diag(100, 1, 10, 100), R = 1 by default; no feedforward",
    )
    register_controller(
        "lqr-ff",
        _lqr_factory("lqr-ff", True),
        dict(LQR_SETTINGS),
        "designed LQR plus the holding force tau*(r*) fed forward (removes the gravity offset)",
    )


_register()
