"""Where no admissible input can keep the cart inside the stroke: the largest load-torque pulse.

:func:`largest_feasible_pulse` answers, for a cart held at r* and a load-torque pulse of a given
duration, how large the pulse may be before **no** force within ±F_max keeps |r| <= r_max. It
is an upper bound on what any controller can do: the input is chosen knowing the whole pulse in
advance (full preview), on the ZOH model of the linearisation at r* (the same ``linearize`` and
``zoh`` as the controllers), and must bring the state back to rest at r* by the end of the
window (so what follows is not a disaster postponed). Feasibility of each amplitude is a linear
program (scipy's HiGHS); the amplitude is found by bisection.

:func:`largest_pulse_held` finds, by simulation on the nonlinear rig, the largest pulse a given
controller keeps inside the stroke (it knows nothing in advance). docs/mpc.md shows both.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.lqr import zoh
from ..params import RigParams
from ..plant import CartSeesawPlant

LP_STEP = 0.01
"""Time step of the feasibility program [s] (the input is held over each step)."""
LP_WINDOW = 4.0
"""Length of the feasibility window [s]: the pulse, then time to come back to rest."""
BISECT_TOL = 1e-3
"""Bisection stops when the bracket is narrower than this [N·m]."""


def _prediction(rig: RigParams, r_star: float, dt: float, n: int):
    plant = CartSeesawPlant(rig.seesaw)
    a, b = plant.linearize(r_star)
    p = rig.seesaw
    b_tau = np.array([0.0, 0.0, 0.0, 1.0 / (p.cart_mass * r_star**2 + p.seesaw_inertia)])
    a_aug = np.zeros((5, 5))
    a_aug[:4, :4], a_aug[:4, 4] = a, b_tau
    phi, _ = zoh(a_aug, np.concatenate([b, [0.0]]), dt)
    ad, bd = zoh(a, b, dt)
    g_tau = phi[:4, 4]
    # z_k = Σ_{i<k} Ad^{k-1-i} (Bd u_i + g_tau d_i): impulse responses of both inputs
    imp_u = np.empty((n, 4))
    imp_d = np.empty((n, 4))
    cu, cd = bd.reshape(4).copy(), g_tau.copy()
    for i in range(n):
        imp_u[i], imp_d[i] = cu, cd
        cu, cd = ad @ cu, ad @ cd
    su = np.zeros((n, 4, n))
    for k in range(n):  # z_{k+1}
        for i in range(k + 1):
            su[k, :, i] = imp_u[k - i]
    return plant.equilibrium(r_star), su, imp_d


def pulse_feasible(
    rig: RigParams,
    amplitude: float,
    *,
    r_star: float,
    duration: float,
    force_max: float,
    r_max: float | None = None,
    _cache: dict[str, Any] | None = None,
) -> bool:
    """Whether some force with |F| <= ``force_max`` keeps |r| <= ``r_max`` through the pulse.

    Examples
    --------
    >>> from cartseesaw.params import preset
    >>> kw = dict(r_star=0.09, duration=0.3, force_max=5.0)
    >>> pulse_feasible(preset("paper"), 0.4, **kw), pulse_feasible(preset("paper"), 6.0, **kw)
    (True, False)
    """
    from scipy.optimize import linprog

    n = int(round(LP_WINDOW / LP_STEP))
    cache = _cache if _cache is not None else {}
    if "su" not in cache:
        cache["eq"], cache["su"], cache["imp_d"] = _prediction(rig, r_star, LP_STEP, n)
    eq, su, imp_d = cache["eq"], cache["su"], cache["imp_d"]
    r_max = rig.seesaw.half_stroke if r_max is None else r_max
    d = np.zeros(n)
    d[: int(round(duration / LP_STEP))] = amplitude
    free = np.zeros((n, 4))  # the pulse's effect with u = 0
    for k in range(n):
        free[k] = imp_d[: k + 1][::-1].T @ d[: k + 1]
    rows = su[:, 0, :]
    a_ub = np.vstack([rows, -rows])
    b_ub = np.concatenate([r_max - r_star - free[:, 0], r_max + r_star + free[:, 0]])
    a_eq, b_eq = su[-1], -free[-1]  # back at rest at r* at the end of the window
    bounds = [(-force_max - eq.tau, force_max - eq.tau)] * n
    res = linprog(
        np.zeros(n), A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs"
    )
    return bool(res.status == 0)


def _bisect(feasible, hi: float) -> float:
    lo = 0.0
    if not feasible(lo):
        return 0.0
    while feasible(hi):
        lo, hi = hi, 2.0 * hi
    while hi - lo > BISECT_TOL:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def largest_feasible_pulse(
    rig: RigParams,
    *,
    r_star: float,
    duration: float,
    force_max: float,
    r_max: float | None = None,
) -> float:
    """The largest pulse amplitude [N·m] for which an admissible input exists (full preview)."""
    cache: dict[str, Any] = {}

    def ok(a: float) -> bool:
        return pulse_feasible(
            rig,
            a,
            r_star=r_star,
            duration=duration,
            force_max=force_max,
            r_max=r_max,
            _cache=cache,
        )

    return _bisect(ok, 1.0)


def largest_pulse_held(
    rig: RigParams,
    controller: Any,
    *,
    r_star: float,
    duration: float,
    run_time: float = 3.0,
    hi: float = 0.5,
) -> float:
    """The largest pulse [N·m] that ``controller`` keeps off the end stops (nonlinear rig)."""
    from ..disturbances import Disturbance, Pulse
    from ..sim import simulate
    from ..trajectories import SetPoint

    eq = CartSeesawPlant(rig.seesaw).equilibrium(r_star)
    half = rig.seesaw.half_stroke

    def ok(a: float) -> bool:
        dist = Disturbance((Pulse(channel="load_torque", start=0.1, value=a, duration=duration),))
        res = simulate(
            rig,
            controller,
            x0=(r_star, 0.0, eq.theta, 0.0),
            reference=SetPoint(r_star),
            duration=run_time,
            disturbance=dist,
        )
        r = res.states[:, 0]
        return res.status == "ok" and bool(np.all(np.abs(r[np.isfinite(r)]) < half))

    return _bisect(ok, hi) if math.isfinite(hi) else math.nan
