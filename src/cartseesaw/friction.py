r"""Seal and pivot friction: the LuGre model, written once as numba-compilable scalar math.

LuGre (Canudas de Wit, Olsson, Åström and Lischinsky, 1995) gives each contact a bristle state z::

    g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²)          Coulomb + Stribeck (breakaway F_s at v = 0)
    ż    = v − σ0 |v| z / g(v)
    F    = σ0 z + σ1 exp(−(v/v_s)²) ż + σ2 v        friction opposing the motion

Why LuGre: below breakaway the bristle deflects elastically (|σ0 z| < F_s) and the cart stands
still, with no switching logic, so RK4 at fixed steps integrates it without chattering. Above
breakaway z saturates at g(v)/σ0 and the model gives Coulomb + Stribeck + viscous friction. The
σ1 term is faded out with the Stribeck exponential (Dupont et al., 2002), so bristle damping acts
in pre-sliding only and the model stays passive while sliding.

Stiffness: the bristle equation relaxes at rate λ = σ0 |v| / g(v); with the ``pneumatic`` preset
(σ0 = 1500 N/m, F_c = 0.1 N) that is 7.5e3 1/s at 0.5 m/s and grows without bound with speed (a
cart thrown into an end stop reaches several m/s). λ is therefore capped at
``bristle_rate_limit`` (1e4 1/s, a 0.1 ms bristle time constant): below the cap this is LuGre
exactly; above it the bristle reaches its sliding deflection within a fraction of a millisecond
instead of instantly, which changes no force by more than the bristle's own transient. RK4 is
stable for λ·h < 2.78, so the cap allows sub-steps up to 0.27 ms (n_sub >= 4 at 1 ms).

Parameter vector: :func:`friction_vector` packs :class:`~cartseesaw.params.FrictionParams` into a
block of ``pa`` at an offset chosen by ``sim/model.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from .layout import declare, pack
from .params import FrictionParams

FRICTION = declare(
    "FrictionVector",
    "has_seal_friction",
    "seal_coulomb_friction",
    "seal_static_friction",
    "seal_stribeck_velocity",
    "seal_viscous_friction",
    "seal_bristle_stiffness",
    "seal_bristle_damping",
    "has_pivot_friction",
    "pivot_coulomb_friction",
    "pivot_static_friction",
    "pivot_stribeck_velocity",
    "pivot_bristle_stiffness",
    "pivot_bristle_damping",
    "bristle_rate_limit",
    "seal_inv_stribeck",
    "seal_inv_stiffness",
    "pivot_inv_stribeck",
    "pivot_inv_stiffness",
)
"""Layout of the friction block (:func:`friction_vector`); the ``has_*`` slots are 1.0 or 0.0,
the ``inv_*`` slots the reciprocals of the Stribeck velocity and the bristle stiffness, computed
once per rig so the state-step divides by no parameter (0 where the parameter is 0)."""
DERIVED = {
    "seal_inv_stribeck": "seal_stribeck_velocity",
    "seal_inv_stiffness": "seal_bristle_stiffness",
    "pivot_inv_stribeck": "pivot_stribeck_velocity",
    "pivot_inv_stiffness": "pivot_bristle_stiffness",
}
N_FRICTION_PARAMS = FRICTION.size

FRICTION_STATE_NAMES = ("z_seal", "z_pivot")
"""Bristle deflections of the seal [m] and the pivot [rad] models."""


def friction_vector(params: FrictionParams) -> np.ndarray:
    """Pack :class:`FrictionParams` for the compiled code."""
    values = {name: float(getattr(params, name)) for name in FRICTION.names if name not in DERIVED}
    for name, of in DERIVED.items():
        values[name] = 1.0 / values[of] if values[of] != 0.0 else 0.0
    return pack(FRICTION, values)


@njit(cache=True, inline="always")
def libm_exp(a):
    """``math.exp`` as a function value: the exponential the scalar state-step hands LuGre."""
    return math.exp(a)


# exp by Cody-Waite reduction, a = n ln2 + r with |r| <= ln2/2, and the Taylor polynomial of
# degree 13 (truncation below 1e-17 relative), for loops over lanes: no libm call, so they
# vectorise. (In scalar code glibc's exp is faster.)
_INV_LN2 = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: n * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_ROUND = 6755399441055744.0  # 1.5 * 2**52: (x + _ROUND) - _ROUND rounds x to an integer
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13 = (
    1.0 / math.factorial(k) for k in range(2, 14)
)
EXP_MIN = -708.0
"""Below this argument :func:`exp_poly` returns 0 (libm: a subnormal under 3.3e-308)."""


@intrinsic
def _pow2(typingctx, n):
    """2**n for an integer-valued double n in [-1022, 1023], from its exponent bits."""
    if not isinstance(n, types.Float):
        return None

    def codegen(context, builder, sig, args):
        i64 = context.get_value_type(types.int64)
        k = builder.fptosi(args[0], i64)
        bits = builder.shl(builder.add(k, i64(1023)), i64(52))
        return builder.bitcast(bits, context.get_value_type(types.float64))

    return types.float64(types.float64), codegen


@njit(cache=True, inline="always")
def exp_poly(a):
    """e**a without libm, within 1 ulp of ``math.exp`` for a in [EXP_MIN, 709]; 0 below.

    NaN gives NaN. For loops over lanes (LuGre's exp(−(v/v_s)²) in a lane kernel).
    """
    n = (a * _INV_LN2 + _ROUND) - _ROUND
    r = (a - n * _LN2_HI) - n * _LN2_LO
    r2 = r * r
    r4 = r2 * r2
    q0 = (_E2 + r * _E3) + r2 * (_E4 + r * _E5)
    q1 = (_E6 + r * _E7) + r2 * (_E8 + r * _E9)
    q2 = (_E10 + r * _E11) + r2 * (_E12 + r * _E13)
    poly = 1.0 + r + r2 * (q0 + r4 * (q1 + r4 * q2))
    e = poly * _pow2(n if abs(n) <= 1023.0 else 0.0)
    return 0.0 if a < EXP_MIN else e


@njit(cache=True, inline="always")
def lugre_core(
    v, z, f_coulomb, f_static, inv_v_stribeck, sigma0, inv_sigma0, sigma1, sigma2, rl, expf
):
    """:func:`lugre` with the reciprocals 1/v_s and 1/σ0 given (``rl`` the rate limit).

    ``expf`` is the exponential: :func:`libm_exp`, or :func:`exp_poly` in a loop over lanes.
    """
    if f_static <= 0.0:
        return sigma2 * v, 0.0
    # The sign of z_ss as a product, not a branch.
    x = v * inv_v_stribeck
    fade = expf(-x * x)
    g = f_coulomb + (f_static - f_coulomb) * fade
    rate = sigma0 * abs(v) / g
    if rate > rl:
        rate = rl
    sign = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    z_ss = sign * g * inv_sigma0
    z_dot = rate * (z_ss - z)
    return sigma0 * z + sigma1 * fade * z_dot + sigma2 * v, z_dot


@njit(cache=True, inline="always")
def lugre(v, z, f_coulomb, f_static, v_stribeck, sigma0, sigma1, sigma2, rate_limit):
    """LuGre friction: returns (F, ż), F the friction force opposing velocity ``v``.

    The bristle law is written as ż = λ (z_ss − z) with λ = σ0 |v| / g(v) and
    z_ss = sign(v) g(v) / σ0, which is LuGre's ż = v − σ0 |v| z / g exactly; λ is capped at
    ``rate_limit`` so that fast sliding (where the bristle sits at z_ss anyway) stays within the
    stability region of fixed-step RK4. With ``f_static = 0`` the bristle is inactive (ż = 0)
    and only the viscous term remains.
    """
    if f_static <= 0.0:
        return sigma2 * v, 0.0
    return lugre_core(
        v, z, f_coulomb, f_static, 1.0 / v_stribeck, sigma0, 1.0 / sigma0, sigma1, sigma2,
        rate_limit, libm_exp,
    )  # fmt: skip


@njit(cache=True, inline="always")
def seal_friction(v, z, f, o, expf=libm_exp):
    """(F, ż) of the cylinder seal model in block ``f`` at offset ``o`` [N, m/s]."""
    if f[o + FRICTION.has_seal_friction] == 0.0:
        return f[o + FRICTION.seal_viscous_friction] * v, 0.0
    return lugre_core(
        v,
        z,
        f[o + FRICTION.seal_coulomb_friction],
        f[o + FRICTION.seal_static_friction],
        f[o + FRICTION.seal_inv_stribeck],
        f[o + FRICTION.seal_bristle_stiffness],
        f[o + FRICTION.seal_inv_stiffness],
        f[o + FRICTION.seal_bristle_damping],
        f[o + FRICTION.seal_viscous_friction],
        f[o + FRICTION.bristle_rate_limit],
        expf,
    )


@njit(cache=True, inline="always")
def pivot_friction(w, z, f, o, expf=libm_exp):
    """(T, ż) of the pivot model in block ``f`` at offset ``o`` [N·m, rad/s]."""
    if f[o + FRICTION.has_pivot_friction] == 0.0:
        return 0.0, 0.0
    return lugre_core(
        w,
        z,
        f[o + FRICTION.pivot_coulomb_friction],
        f[o + FRICTION.pivot_static_friction],
        f[o + FRICTION.pivot_inv_stribeck],
        f[o + FRICTION.pivot_bristle_stiffness],
        f[o + FRICTION.pivot_inv_stiffness],
        f[o + FRICTION.pivot_bristle_damping],
        0.0,
        f[o + FRICTION.bristle_rate_limit],
        expf,
    )
