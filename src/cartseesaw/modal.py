r"""Modal analysis of the linearised cart-seesaw: eigenvalues, frequencies, damping, mode shapes.

The linearisation at the equilibrium of r* (``CartSeesawPlant.linearize``, docs/model.md) has
four eigenvalues λ. At r* = 0 they solve ``J λ⁴ + k λ² − M g² = 0``: a real saddle pair
±1.9486 1/s and an undamped seesaw pair ±10.158j 1/s (1.617 Hz). Each eigenvalue comes with a
mode shape, the eigenvector v of A. Its position part (v_r, v_θ) says how the cart and the
seesaw move together in that mode; the velocity part is λ times it.

The mode shape is reported with the cart's amplitude scaled to 1 mm and zero phase, so the
seesaw's part reads directly in degrees per millimetre of cart motion, with its phase relative
to the cart. A negative ratio with zero phase means the seesaw turns clockwise when the cart
moves right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .plant import CartSeesawPlant
from .units import DEG, MM

_ZERO_REAL = 1e-9
"""|Re λ| [1/s] below which a root is reported as undamped (round-off of eigvals)."""


@dataclass(frozen=True, slots=True)
class Mode:
    """One eigenvalue of the linearised plant and its mode shape.

    Attributes
    ----------
    eigenvalue : complex
        λ [1/s].
    shape : ndarray, shape (4,), complex
        The eigenvector in SI units [r, r_dot, theta, theta_dot], scaled so that its cart
        component is 1 mm (1e-3 m) with zero phase (or, where the cart does not move, so that
        θ is 1 degree).
    """

    eigenvalue: complex
    shape: np.ndarray

    @property
    def natural_frequency(self) -> float:
        """|λ| [rad/s]."""
        return float(abs(self.eigenvalue))

    @property
    def frequency_hz(self) -> float:
        """Oscillation frequency |Im λ|/2π [Hz]; 0 for a real mode."""
        return float(abs(self.eigenvalue.imag) / (2 * math.pi))

    @property
    def damping(self) -> float:
        """Damping ratio ζ = −Re λ / |λ| [-]; negative for an unstable mode."""
        mag = abs(self.eigenvalue)
        return float(-self.eigenvalue.real / mag) if mag > 0 else 0.0

    @property
    def time_constant(self) -> float:
        """The e-folding time 1/|Re λ| [s] of growth or decay; inf if undamped."""
        re = abs(self.eigenvalue.real)
        return float(1.0 / re) if re > _ZERO_REAL else math.inf

    @property
    def kind(self) -> str:
        """``"unstable"``, ``"oscillatory"`` (undamped or damped) or ``"stable"``."""
        if self.eigenvalue.real > _ZERO_REAL:
            return "unstable"
        if abs(self.eigenvalue.imag) > 0:
            return "oscillatory"
        return "stable"

    @property
    def theta_per_r(self) -> float:
        """|v_θ| / |v_r| [deg/mm]: seesaw amplitude per millimetre of cart amplitude."""
        vr, vth = self.shape[0], self.shape[2]
        return float(abs(vth) / DEG / (abs(vr) / MM)) if abs(vr) > 0 else math.inf

    @property
    def theta_phase_deg(self) -> float:
        """Phase of θ relative to r [deg], in (−180, 180]."""
        vr, vth = self.shape[0], self.shape[2]
        if abs(vr) == 0 or abs(vth) == 0:
            return 0.0
        phase = math.degrees(np.angle(vth / vr))
        if abs(phase) < 1e-9:  # round-off of an in-phase mode; no "-0.0"
            return 0.0
        return 180.0 if phase <= -180.0 + 1e-9 else float(phase)

    def to_dict(self) -> dict:
        """The mode as plain numbers: SI shape, plus the display-unit ratio [deg/mm] and phase."""
        return {
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "kind": self.kind,
            "natural_frequency": self.natural_frequency,
            "frequency_hz": self.frequency_hz,
            "damping": self.damping,
            "time_constant": self.time_constant if math.isfinite(self.time_constant) else None,
            "shape": [[float(v.real), float(v.imag)] for v in self.shape],
            "theta_deg_per_r_mm": self.theta_per_r if math.isfinite(self.theta_per_r) else None,
            "theta_phase_deg": self.theta_phase_deg,
        }


@dataclass(frozen=True, slots=True)
class ModalAnalysis:
    """The modes of the linearisation at the equilibrium of ``r_star``.

    Attributes
    ----------
    r_star : float
        Cart position of the equilibrium [m].
    theta_star : float
        Equilibrium seesaw angle [rad].
    tau_star : float
        Holding force [N].
    modes : tuple of Mode
        Sorted by decreasing real part, then by imaginary part.
    """

    r_star: float
    theta_star: float
    tau_star: float
    modes: tuple[Mode, ...]

    @property
    def saddle(self) -> Mode:
        """The unstable real mode (largest real part)."""
        return self.modes[0]

    @property
    def seesaw(self) -> Mode:
        """The seesaw oscillation mode (positive imaginary part, largest |Im λ|)."""
        return max(self.modes, key=lambda m: m.eigenvalue.imag)

    def to_dict(self) -> dict:
        """Everything as plain numbers (SI, plus the display-unit mode ratios)."""
        return {
            "r": self.r_star,
            "theta": self.theta_star,
            "tau": self.tau_star,
            "modes": [m.to_dict() for m in self.modes],
        }


def _normalise(v: np.ndarray) -> np.ndarray:
    """Scale an eigenvector so that r = 1 mm with zero phase (or θ = 1 deg if r is 0)."""
    if abs(v[0]) > 1e-12 * np.linalg.norm(v):
        return v * (MM / v[0])
    return v * (DEG / v[2])


def modal_analysis(
    plant: CartSeesawPlant, r_star: float = 0.0, tau_d: float = 0.0
) -> ModalAnalysis:
    """Eigenvalues and mode shapes of the linearisation at the equilibrium of ``r_star``.

    Parameters
    ----------
    plant : CartSeesawPlant
        The rigid plant.
    r_star : float
        Cart position of the equilibrium [m].
    tau_d : float
        Constant load torque on the seesaw [N·m].

    Returns
    -------
    ModalAnalysis
        The equilibrium and its four modes.

    Examples
    --------
    >>> from cartseesaw.params import SeesawParams
    >>> m = modal_analysis(CartSeesawPlant(SeesawParams()), 0.0)
    >>> round(m.saddle.eigenvalue.real, 4), round(m.seesaw.frequency_hz, 3)
    (1.9486, 1.617)
    """
    eq = plant.equilibrium(r_star, tau_d)
    a, _ = plant.jacobian(eq.state(), eq.tau, tau_d)
    values, vectors = np.linalg.eig(a)
    order = np.lexsort((values.imag, -values.real))
    modes = tuple(
        Mode(eigenvalue=complex(values[i]), shape=_normalise(vectors[:, i].astype(complex)))
        for i in order
    )
    return ModalAnalysis(r_star=eq.r, theta_star=eq.theta, tau_star=eq.tau, modes=modes)
