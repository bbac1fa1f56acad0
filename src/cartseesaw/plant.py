r"""The rigid cart-seesaw plant of Eq. (3), written once as numba-compilable scalar math.

Equations of motion (docs/model.md §2, from K = ½M(ṙ² + r²θ̇²) + ½Jθ̇² and
V = M g r sinθ + ½kθ² + W l (1 − cosθ))::

    M r̈ + M g sinθ − M r θ̇²                                  = τ + F_stop(r, ṙ) + F_ext
    (M r² + J) θ̈ + 2 M r ṙ θ̇ + M g r cosθ + k θ + W l sinθ + c θ̇ = τ_d

=========  ========================  ============  =====================================
symbol     field                     unit          meaning
=========  ========================  ============  =====================================
M          ``cart_mass``             kg            cart mass
J          ``seesaw_inertia``        kg·m²         seesaw inertia about the pivot
k          ``spring_stiffness``      N·m/rad       torsion springs
g          ``gravity``               m/s²          gravity
l          ``pivot_offset``          m             centre of gravity below the pivot
W          ``seesaw_mass`` · g       N             seesaw weight
c          ``pivot_damping``         N·m·s/rad     viscous pivot damping
τ          actuator force            N             along the seesaw, on the cart
τ_d        load torque               N·m           on the seesaw, counter-clockwise positive
F_ext      external cart force       N             a push on the cart, along the seesaw
=========  ========================  ============  =====================================

Signs: r > 0 to the right of the pivot, θ > 0 counter-clockwise. A cart on the right tips the
seesaw clockwise, so its equilibrium angle is negative. The paper's Eq. (5) drops the factor M
from the gravity term of the last row; this module builds from Eq. (3).

End stops (on by default): past |r| = ``half_stroke`` a penalty contact pushes the cart back with
``F = −sign(r)·max(0, k_s δ + c_s δ̇)``, δ the penetration and δ̇ its rate. The clamp stops the
damper from pulling the cart into the stop, so the contact can only dissipate energy, never add
it. The cylinder force, friction and stops act between cart and seesaw along the beam, so they
appear in the r equation only.

The parameter vector ``p`` (see :func:`seesaw_vector`) packs the fields for the compiled code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import field_error
from .layout import declare
from .params import SeesawParams

EQUILIBRIUM_ANGLE_MARGIN = 1e-12
"""How far inside ±90° [rad] the equilibrium search brackets θ: cos θ stays > 0 at the ends."""
EQUILIBRIUM_ANGLE_XTOL = 1e-15
"""Absolute tolerance of the equilibrium angle [rad]: below an ulp of θ near 1 rad."""
RANK_RTOL = 1e-9
"""Singular values below this fraction of the largest count as zero in the rank tests."""

SEESAW = declare(
    "SeesawVector",
    "cart_mass",
    "seesaw_inertia",
    "spring_stiffness",
    "gravity",
    "pivot_offset",
    "seesaw_weight",
    "pivot_damping",
    "half_stroke",
    "end_stops",
    "end_stop_stiffness",
    "end_stop_damping",
)
"""Layout of the mechanical block of the parameter vector (:func:`seesaw_vector`). Other blocks
(actuator, friction, sensors) follow at their own offsets."""
N_SEESAW_PARAMS = SEESAW.size

N_MECH = 4
"""Number of mechanical states: [r, r_dot, theta, theta_dot]."""


def seesaw_vector(params: SeesawParams) -> np.ndarray:
    """Pack :class:`SeesawParams` into the float64 vector read by the compiled functions."""
    values = {
        "seesaw_weight": params.seesaw_weight,
        "end_stops": 1.0 if params.end_stops else 0.0,
    }
    return np.array([values.get(name, getattr(params, name, None)) for name in SEESAW.names])


def mode_period(p: SeesawParams) -> float:
    """Period [s] of the undamped seesaw mode at the origin (about 0.62 s on Table I)."""
    jj, k, m, g = p.seesaw_inertia, p.spring_stiffness, p.cart_mass, p.gravity
    lam2 = (-k - math.sqrt(k * k + 4 * jj * m * g * g)) / (2 * jj)  # J λ⁴ + k λ² − M g² = 0
    return 2 * math.pi / math.sqrt(-lam2)


# fdlibm's Cody-Waite split of pi/2 and its __kernel_sin / __kernel_cos minimax polynomials
# (error < 1 ulp on [-pi/4, pi/4]).
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(cache=True, inline="always")
def fast_sincos(x):
    """(sin x, cos x) without libm calls: inlined, and a loop over lanes vectorises.

    Range reduction by a three-part pi/2 (exact for |x| < 1e5 to well below an ulp), then the
    fdlibm polynomials and a branch-free quadrant select: within 2 ulp of libm for the angles a
    seesaw can reach (|x| < 2). NaN in, NaN out.
    """
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    y = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_2T
    z = y * y
    s = y + y * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    poly = _C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))
    c = w + (((1.0 - w) - hz) + z * z * poly)
    q = n - 4.0 * np.floor(0.25 * n)
    sn = s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))
    cs = c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
    return sn, cs


@njit(cache=True, inline="always")
def end_stop_contact(r, r_dot, half_stroke, on, stiffness, damping):
    """Contact force of the end stops on the cart [N] (zero inside the stroke, or when off).

    Written without branches (selects only), so a loop over lanes of rollouts vectorises.
    """
    over = stiffness * (r - half_stroke) + damping * r_dot
    under = stiffness * (-half_stroke - r) - damping * r_dot
    f = (-max(over, 0.0) if r > half_stroke else 0.0) + (
        max(under, 0.0) if r < -half_stroke else 0.0
    )
    return f if on != 0.0 else 0.0


@njit(cache=True, inline="always")
def end_stop_force(r, r_dot, p):
    """Contact force of the end stops on the cart [N] for the parameter vector ``p``."""
    return end_stop_contact(
        r,
        r_dot,
        p[SEESAW.half_stroke],
        p[SEESAW.end_stops],
        p[SEESAW.end_stop_stiffness],
        p[SEESAW.end_stop_damping],
    )


@njit(cache=True, inline="always")
def eq3_accelerations(
    r, r_dot, theta, theta_dot, sin_theta, cos_theta, f_total, tau_d, m, g, jj, k, wl, c
):
    """Eq. (3) solved for (r̈, θ̈), given sinθ and cosθ and the total force on the cart.

    The one place the equations of motion are written. ``wl`` is W·l [N·m]; the other arguments
    are the fields of the module docstring. Taking sinθ and cosθ as arguments lets the lane-batched
    kernel supply them with FMA contraction; :func:`accelerations` passes :func:`fast_sincos`.
    """
    r_ddot = f_total / m - g * sin_theta + r * theta_dot * theta_dot
    inertia = m * r * r + jj
    torque = (
        tau_d
        - 2.0 * m * r * r_dot * theta_dot
        - m * g * r * cos_theta
        - k * theta
        - wl * sin_theta
        - c * theta_dot
    )
    return r_ddot, torque / inertia


@njit(cache=True, inline="always")
def accelerations(r, r_dot, theta, theta_dot, force, tau_d, p):
    """Accelerations (r̈, θ̈) of Eq. (3) for a total force on the cart along the beam.

    ``force`` is everything that acts on the cart along the beam except the end stops, which are
    added here: the actuator force, friction and any external push [N]. ``tau_d`` is the load
    torque on the seesaw [N·m].
    """
    f_total = force + end_stop_force(r, r_dot, p)
    sin_theta, cos_theta = fast_sincos(theta)
    return eq3_accelerations(
        r,
        r_dot,
        theta,
        theta_dot,
        sin_theta,
        cos_theta,
        f_total,
        tau_d,
        p[SEESAW.cart_mass],
        p[SEESAW.gravity],
        p[SEESAW.seesaw_inertia],
        p[SEESAW.spring_stiffness],
        p[SEESAW.seesaw_weight] * p[SEESAW.pivot_offset],
        p[SEESAW.pivot_damping],
    )


@njit(cache=True)
def accelerations_called(r, r_dot, theta, theta_dot, force, tau_d, p):
    """:func:`accelerations` as a called function, the same doubles.

    numba inlines ``accelerations`` here once; a caller that takes this one (the interpreted
    engine's rigid sample) does not inline Eq. (3) into each of its four RK4 stages, which cost
    ~6 s of a first run's compile. The compiled rollout inlines :func:`accelerations` (0.4 ms
    faster per 10 s rollout).
    """
    return accelerations(r, r_dot, theta, theta_dot, force, tau_d, p)


@njit(cache=True)
def mechanical_energy(r, r_dot, theta, theta_dot, p):
    """Total mechanical energy [J]: kinetic + gravity + springs + pendulum (+ end-stop spring)."""
    m = p[SEESAW.cart_mass]
    kinetic = 0.5 * m * (r_dot * r_dot + r * r * theta_dot * theta_dot)
    kinetic += 0.5 * p[SEESAW.seesaw_inertia] * theta_dot * theta_dot
    potential = (
        m * p[SEESAW.gravity] * r * math.sin(theta)
        + 0.5 * p[SEESAW.spring_stiffness] * theta * theta
    )
    potential += p[SEESAW.seesaw_weight] * p[SEESAW.pivot_offset] * (1.0 - math.cos(theta))
    if p[SEESAW.end_stops] != 0.0:
        excess = abs(r) - p[SEESAW.half_stroke]
        if excess > 0.0:
            potential += 0.5 * p[SEESAW.end_stop_stiffness] * excess * excess
    return kinetic + potential


@dataclass(frozen=True, slots=True)
class Equilibrium:
    """An equilibrium: cart at ``r`` [m], seesaw at ``theta`` [rad], held by ``tau`` [N]."""

    r: float
    theta: float
    tau: float

    def state(self) -> np.ndarray:
        """The equilibrium state [r, 0, theta, 0]."""
        return np.array([self.r, 0.0, self.theta, 0.0])


class CartSeesawPlant:
    """NumPy-facing view of the rigid plant for one parameter set.

    Parameters
    ----------
    params : SeesawParams
        The seesaw parameters (SI).

    Examples
    --------
    >>> from cartseesaw.params import SeesawParams
    >>> plant = CartSeesawPlant(SeesawParams())
    >>> eq = plant.equilibrium(0.1)
    >>> round(eq.theta, 6), round(eq.tau, 6)
    (-0.040151, -0.14491)
    >>> ev = plant.eigenvalues(0.0)
    >>> round(float(ev.real.max()), 4)
    1.9486
    """

    def __init__(self, params: SeesawParams) -> None:
        self.params = params
        self.p = seesaw_vector(params)

    # -- dynamics ---------------------------------------------------------------------------
    def rhs(self, t: float, x: np.ndarray, u: float, tau_d: float = 0.0) -> np.ndarray:
        """State derivative for state ``x`` (shape (4,)) and actuator force ``u`` [N]."""
        r, r_dot, theta, theta_dot = (float(v) for v in x)
        r_ddot, theta_ddot = accelerations(r, r_dot, theta, theta_dot, float(u), tau_d, self.p)
        return np.array([r_dot, r_ddot, theta_dot, theta_ddot])

    def energy(self, x: np.ndarray) -> float:
        """Total mechanical energy [J] at state ``x``."""
        r, r_dot, theta, theta_dot = (float(v) for v in x)
        return float(mechanical_energy(r, r_dot, theta, theta_dot, self.p))

    # -- equilibria and linearisation -------------------------------------------------------
    def equilibrium(self, r_star: float, tau_d: float = 0.0) -> Equilibrium:
        """The equilibrium with the cart held at ``r_star`` [m].

        Solves ``M g r* cosθ + kθ + W l sinθ = τ_d`` for the unique root with |θ| < π/2
        (docs/model.md §4) and returns the holding force ``τ* = M g sinθ*``.
        """
        from scipy.optimize import brentq

        r_star = float(r_star)
        if not math.isfinite(r_star):
            raise field_error("r", r_star, "a finite cart position [m]")
        pr = self.params
        m, g, k = pr.cart_mass, pr.gravity, pr.spring_stiffness
        wl = pr.seesaw_weight * pr.pivot_offset

        def residual(th: float) -> float:
            return m * g * r_star * math.cos(th) + k * th + wl * math.sin(th) - tau_d

        lo, hi = -math.pi / 2 + EQUILIBRIUM_ANGLE_MARGIN, math.pi / 2 - EQUILIBRIUM_ANGLE_MARGIN
        if residual(lo) * residual(hi) > 0:
            raise field_error("r", r_star, "a position with an equilibrium angle |θ| < 90°")
        theta = brentq(
            residual, lo, hi, xtol=EQUILIBRIUM_ANGLE_XTOL, rtol=4 * np.finfo(float).eps, maxiter=200
        )
        return Equilibrium(r=r_star, theta=float(theta), tau=float(m * g * math.sin(theta)))

    def jacobian(
        self, x: np.ndarray, u: float, tau_d: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Analytic Jacobians (∂f/∂x, ∂f/∂u) of the smooth dynamics inside the stroke."""
        pr = self.params
        m, jj, g, k = pr.cart_mass, pr.seesaw_inertia, pr.gravity, pr.spring_stiffness
        wl = pr.seesaw_weight * pr.pivot_offset
        c = pr.pivot_damping
        r, rd, th, thd = (float(v) for v in x)
        inertia = m * r * r + jj
        torque = (
            tau_d
            - 2 * m * r * rd * thd
            - m * g * r * math.cos(th)
            - k * th
            - wl * math.sin(th)
            - c * thd
        )
        a = np.zeros((4, 4))
        a[0, 1] = 1.0
        a[1, 0] = thd * thd
        a[1, 2] = -g * math.cos(th)
        a[1, 3] = 2.0 * r * thd
        a[2, 3] = 1.0
        d_torque_dr = -2 * m * rd * thd - m * g * math.cos(th)
        a[3, 0] = d_torque_dr / inertia - torque * 2 * m * r / inertia**2
        a[3, 1] = -2 * m * r * thd / inertia
        a[3, 2] = (m * g * r * math.sin(th) - k - wl * math.cos(th)) / inertia
        a[3, 3] = (-2 * m * r * rd - c) / inertia
        b = np.array([0.0, 1.0 / m, 0.0, 0.0])
        return a, b

    def linearize(self, r_star: float = 0.0, tau_d: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """A (4×4) and B (4,) of the linearisation at the equilibrium (x*, τ*) for ``r_star``.

        docs/model.md §4: the paper's Eq. (7) linearises at x = 0; this linearises at the operating
        point.
        """
        eq = self.equilibrium(r_star, tau_d)
        return self.jacobian(eq.state(), eq.tau, tau_d)

    def eigenvalues(self, r_star: float = 0.0) -> np.ndarray:
        """Open-loop eigenvalues at the equilibrium for ``r_star``, sorted by real part."""
        a, _ = self.linearize(r_star)
        ev = np.linalg.eigvals(a)
        return ev[np.lexsort((ev.imag, -ev.real))]


def controllability_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[B, AB, A²B, …] for a (n×n) and b (n,) or (n×m)."""
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    blocks = [b]
    for _ in range(a.shape[0] - 1):
        blocks.append(a @ blocks[-1])
    return np.hstack(blocks)


def observability_matrix(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """[C; CA; CA²; …] for a (n×n) and c (p×n)."""
    c = np.atleast_2d(np.asarray(c, dtype=float))
    blocks = [c]
    for _ in range(a.shape[0] - 1):
        blocks.append(blocks[-1] @ a)
    return np.vstack(blocks)


def is_controllable(a: np.ndarray, b: np.ndarray, rtol: float = RANK_RTOL) -> bool:
    """Whether (A, B) is controllable, by the rank of the scaled controllability matrix."""
    return _full_rank(controllability_matrix(a, b), a.shape[0], rtol)


def is_observable(a: np.ndarray, c: np.ndarray, rtol: float = RANK_RTOL) -> bool:
    """Whether (A, C) is observable, by the rank of the scaled observability matrix."""
    return _full_rank(observability_matrix(a, c), a.shape[0], rtol)


def _full_rank(m: np.ndarray, n: int, rtol: float) -> bool:
    s = np.linalg.svd(m, compute_uv=False)
    return bool(s.size >= n and s[n - 1] > rtol * s[0])
