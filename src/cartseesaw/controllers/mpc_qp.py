r"""The quadratic program of the ``mpc`` controller, and the QP solvers it can call.

The problem (docs/mpc.md) is linear MPC on the zero-order-hold model of the linearisation at r*
(:func:`cartseesaw.plant.CartSeesawPlant.linearize`, discretised by
:func:`cartseesaw.controllers.lqr.zoh`) on a prediction grid of ``horizon`` steps of ``dt_pred``
seconds. The input is blocked: ``blocks[j]`` consecutive steps share move ``v_j``. In deviations
``z = x − x_s`` and ``v = u − u_s`` from the offset-free steady-state target ``(x_s, u_s)``::

    min  Σ_{k=1}^{N-1} z_kᵀ Q z_k + z_Nᵀ P z_N + Σ_k R v_k² + ρ₂ Σ s_i² + ρ₁ Σ s_i
    s.t. z_{k+1} = Ad z_k + Bd v_k,               z_0 given
         |r_k| <= r_max + s_r,   |θ_k| <= θ_max + s_θ   (k = 1..N, soft: slacks s >= 0)
         |F_j| <= F_max                           (hard, on every move)
         |F_j − F_{j-1}| <= rate_max · step        (optional, hard)

with P the Riccati solution of the discrete LQR on the same grid. Condensed, the decision vector
is ``w = [v_1 .. v_m, s_r (, s_θ)]`` (the r and θ rows and slacks in mm and mrad,
:data:`ROW_SCALE`) and the QP is ``min ½ wᵀHw + fᵀw`` subject to ``lb <= w <= ub`` and
``lo <= G w <= hi``. H and G are constant; ``f``, the bounds and the row
limits are affine in the controller's state (:meth:`MpcQP.vectors`), so one sample costs a few
small matrix-vector products and one solve.

Solvers: ``daqp`` (dense dual active set, warm-started from the last active set), ``osqp``,
``piqp`` and ``proxsuite``, each behind :func:`make_solver`. They are optional dependencies
(the ``mpc`` extra installs the default, DAQP); a missing one raises an error naming the install
command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError, field_error

SOLVERS = ("daqp", "osqp", "piqp", "proxsuite")
"""QP solvers the controller can call; the first is the default (docs/benchmarks.md)."""
INSTALL = {
    "daqp": "pip install daqp (a dependency of cartseesaw: reinstall it)",
    "osqp": "pip install osqp",
    "piqp": "pip install piqp",
    "proxsuite": "pip install proxsuite",
}
"""How to install each solver."""
BIG = 1e20
"""Stand-in for an infinite bound, for the solvers that refuse inf."""
SLACK_QUADRATIC = 1e6
"""ρ₂: quadratic weight of a constraint slack [1/m² or 1/rad²], far above Q's entries."""
SLACK_LINEAR = 1e5
"""ρ₁: linear weight of a slack: large enough that the soft constraint is exact when feasible."""
ROW_SCALE = 1e3
"""The r and θ rows and their slacks are in mm and mrad: every entry of H and G is then O(1) to
O(1e3) (in metres the slack's 2ρ₂ = 2e6 set the condition number of H to 1e6)."""


def move_blocks(horizon: int, moves: int) -> tuple[int, ...]:
    """Block lengths for ``moves`` input moves over ``horizon`` steps: short first, then growing.

    Block boundaries follow a geometric progression, so the moves are dense near the present
    (where they matter) and sparse near the end of the horizon.

    Examples
    --------
    >>> move_blocks(50, 12)
    (1, 1, 1, 1, 1, 1, 3, 4, 5, 7, 11, 14)
    >>> move_blocks(5, 5)
    (1, 1, 1, 1, 1)
    """
    if moves >= horizon:
        return (1,) * horizon
    ratio = (horizon + 1.0) ** (1.0 / moves)
    bounds = [0]
    for i in range(1, moves + 1):
        target = round(ratio**i) - 1
        lo = bounds[-1] + 1
        hi = horizon - (moves - i)
        bounds.append(min(max(target, lo), hi))
    bounds[-1] = horizon
    return tuple(int(b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True))


@dataclass(frozen=True, eq=False)
class MpcQP:
    """The condensed QP's constant matrices and the maps that make its vectors.

    Attributes
    ----------
    H : (nw, nw)
        Hessian of ½ wᵀHw (positive definite).
    f_z : (nw, 4)
        ``f = f_z @ z0 + f_slack``.
    f_slack : (nw,)
        The slacks' linear weights.
    G : (nc, nw)
        Constraint rows (r upper, r lower, θ upper, θ lower, rate), in that order.
    g_z : (nc, 4)
        Row values' dependence on z0 (moved to the limits: lo − g_z z0 <= G w <= hi − g_z z0).
    n_moves, n_slack : int
        Number of input moves and of slacks.
    blocks : tuple of int
        Block lengths of the moves.
    """

    H: np.ndarray
    f_z: np.ndarray
    f_slack: np.ndarray
    G: np.ndarray
    g_z: np.ndarray
    n_moves: int
    n_slack: int
    blocks: tuple[int, ...]
    horizon: int
    r_max: float
    theta_max: float
    rate_step: float
    rate_first: float
    n_r: int
    n_theta: int
    n_rate: int

    @property
    def n_vars(self) -> int:
        """Number of decision variables (moves + slacks)."""
        return self.n_moves + self.n_slack

    @property
    def n_rows(self) -> int:
        """Number of general constraint rows."""
        return self.G.shape[0]

    def vectors(
        self,
        z0: np.ndarray,
        r_off: float,
        theta_off: float,
        u_lo: float,
        u_hi: float,
        v_prev: float,
    ) -> tuple[np.ndarray, ...]:
        """``(f, lb, ub, lo, hi)`` for the initial deviation ``z0``.

        ``r_off``/``theta_off`` are the absolute r and θ of the target (so r_k = r_off + z_k[0]),
        ``u_lo``/``u_hi`` the move bounds (the force limits minus the target force) and ``v_prev``
        the last applied move (for the rate limit).
        """
        f = self.f_z @ z0 + self.f_slack
        m, ns = self.n_moves, self.n_slack
        lb = np.empty(m + ns)
        ub = np.empty(m + ns)
        lb[:m], ub[:m] = u_lo, u_hi
        lb[m:], ub[m:] = 0.0, math.inf
        shift = self.g_z @ z0
        lo = np.full(self.n_rows, -math.inf)
        hi = np.full(self.n_rows, math.inf)
        n_r, n_t = self.n_r, self.n_theta
        sc = ROW_SCALE
        hi[:n_r] = sc * (self.r_max - r_off)
        lo[n_r : 2 * n_r] = sc * (-self.r_max - r_off)
        a = 2 * n_r
        if n_t:
            hi[a : a + n_t] = sc * (self.theta_max - theta_off)
            lo[a + n_t : a + 2 * n_t] = sc * (-self.theta_max - theta_off)
            a += 2 * n_t
        if self.n_rate:
            lo[a], hi[a] = v_prev - self.rate_first, v_prev + self.rate_first
            lo[a + 1 :], hi[a + 1 :] = -self.rate_step, self.rate_step
        lo -= shift
        hi -= shift
        return f, lb, ub, lo, hi


def build_qp(
    ad: np.ndarray,
    bd: np.ndarray,
    q: np.ndarray,
    r: float,
    p: np.ndarray,
    blocks: tuple[int, ...],
    *,
    r_max: float,
    theta_max: float = math.inf,
    rate_step: float = math.inf,
    rate_first: float = math.inf,
) -> MpcQP:
    """Condense the MPC problem of the module docstring into an :class:`MpcQP`."""
    n = int(sum(blocks))
    m = len(blocks)
    nx = ad.shape[0]
    bd = bd.reshape(nx)
    # S_x: z_k = Ad^k z0 (k = 1..N); S_u: effect of the input held at step j on z_k.
    sx = np.empty((n, nx, nx))
    power = np.eye(nx)
    for k in range(n):
        power = ad @ power
        sx[k] = power
    impulse = np.empty((n, nx))  # Ad^i Bd
    col = bd.copy()
    for i in range(n):
        impulse[i] = col
        col = ad @ col
    step_of_move = np.repeat(np.arange(m), blocks)
    sv = np.zeros((n, nx, m))
    for k in range(n):  # z_{k+1} = Σ_{i<=k} Ad^{k-i} Bd u_i
        for i in range(k + 1):
            sv[k, :, step_of_move[i]] += impulse[k - i]
    qbar = [q] * (n - 1) + [p]
    h_v = np.zeros((m, m))
    f_z = np.zeros((m, nx))
    for k in range(n):
        h_v += sv[k].T @ qbar[k] @ sv[k]
        f_z += sv[k].T @ qbar[k] @ sx[k]
    h_v += np.diag(r * np.asarray(blocks, dtype=float))
    n_theta = n if math.isfinite(theta_max) else 0
    n_slack = 1 + (1 if n_theta else 0)
    nw = m + n_slack
    hess = np.zeros((nw, nw))
    hess[:m, :m] = 2.0 * h_v
    hess[m:, m:] = np.eye(n_slack) * 2.0 * SLACK_QUADRATIC / ROW_SCALE**2
    hess = 0.5 * (hess + hess.T)
    fz = np.zeros((nw, nx))
    fz[:m] = 2.0 * f_z
    f_slack = np.zeros(nw)
    f_slack[m:] = SLACK_LINEAR / ROW_SCALE
    rows, shifts = [], []
    sv_r, sx_r = ROW_SCALE * sv[:, 0, :], ROW_SCALE * sx[:, 0, :]
    rows += [np.hstack([sv_r, -np.ones((n, 1)), np.zeros((n, n_slack - 1))])]
    rows += [np.hstack([sv_r, np.ones((n, 1)), np.zeros((n, n_slack - 1))])]
    shifts += [sx_r, sx_r]
    if n_theta:
        sv_t, sx_t = ROW_SCALE * sv[:, 2, :], ROW_SCALE * sx[:, 2, :]
        rows += [np.hstack([sv_t, np.zeros((n, 1)), -np.ones((n, 1))])]
        rows += [np.hstack([sv_t, np.zeros((n, 1)), np.ones((n, 1))])]
        shifts += [sx_t, sx_t]
    n_rate = m if math.isfinite(rate_step) else 0
    if n_rate:
        diff = np.eye(m) - np.eye(m, k=-1)
        rows += [np.hstack([diff, np.zeros((m, n_slack))])]
        shifts += [np.zeros((m, nx))]
    return MpcQP(
        H=hess,
        f_z=fz,
        f_slack=f_slack,
        G=np.ascontiguousarray(np.vstack(rows)),
        g_z=np.vstack(shifts),
        n_moves=m,
        n_slack=n_slack,
        blocks=tuple(int(b) for b in blocks),
        horizon=n,
        r_max=float(r_max),
        theta_max=float(theta_max),
        rate_step=float(rate_step),
        rate_first=float(rate_first),
        n_r=n,
        n_theta=n_theta,
        n_rate=n_rate,
    )


@dataclass(frozen=True, slots=True)
class QPSolution:
    """One solve: primal ``w``, duals ``y`` (bounds then rows), ``ok``, ``iterations``, status."""

    w: np.ndarray
    y: np.ndarray
    ok: bool
    iterations: int
    status: str


class QPSolver:
    """A solver for one :class:`MpcQP`: constant matrices set up once, vectors per solve.

    ``solve`` takes every vector and the warm start explicitly. A workspace keeps only the
    factorised constant data, so a solve depends on nothing but its arguments (OSQP keeps its
    step size ρ fixed for this reason).
    """

    name = "qp"

    def __init__(self, qp: MpcQP, tol: float) -> None:
        self.qp = qp
        self.tol = tol

    def solve(self, vectors: tuple[np.ndarray, ...], warm_w, warm_y) -> QPSolution:
        """Solve with ``vectors = (f, lb, ub, lo, hi)``; warm start from ``warm_w``/``warm_y``."""
        raise NotImplementedError


def _finite(a: np.ndarray) -> np.ndarray:
    return np.clip(a, -BIG, BIG)


class DaqpSolver(QPSolver):
    """DAQP (Arnström et al. 2022): dense dual active set, warm-started from the last duals."""

    name = "daqp"

    def __init__(self, qp: MpcQP, tol: float) -> None:
        super().__init__(qp, tol)
        self._daqp = _import("daqp")
        self._sense = np.zeros(qp.n_vars + qp.n_rows, dtype=np.int32)

    def solve(self, vectors, warm_w, warm_y) -> QPSolution:  # noqa: D102 - as QPSolver.solve
        f, lb, ub, lo, hi = vectors
        upper = _finite(np.concatenate([ub, hi]))
        lower = _finite(np.concatenate([lb, lo]))
        kw: dict[str, Any] = {"primal_tol": self.tol}
        if warm_y is not None:
            kw["dual_start"] = warm_y
        w, _, flag, info = self._daqp.solve(
            self.qp.H, f, self.qp.G, upper, lower, self._sense, **kw
        )
        ok = flag >= 1
        return QPSolution(
            np.asarray(w), np.asarray(info["lam"]), ok, int(info["iterations"]), f"daqp:{flag}"
        )


class OsqpSolver(QPSolver):
    """OSQP (Stellato et al. 2020): ADMM, one factorisation reused, fixed ρ, polished."""

    name = "osqp"

    def __init__(self, qp: MpcQP, tol: float) -> None:
        super().__init__(qp, tol)
        osqp = _import("osqp")
        from scipy import sparse

        n = qp.n_vars
        self._a = sparse.csc_matrix(np.vstack([np.eye(n), qp.G]))
        self._prob = osqp.OSQP()
        self._prob.setup(
            P=sparse.triu(sparse.csc_matrix(qp.H), format="csc"),
            q=np.zeros(n),
            A=self._a,
            l=np.full(self._a.shape[0], -math.inf),
            u=np.full(self._a.shape[0], math.inf),
            eps_abs=tol,
            eps_rel=tol,
            polishing=True,
            adaptive_rho=False,
            max_iter=20000,
            verbose=False,
        )

    def solve(self, vectors, warm_w, warm_y) -> QPSolution:  # noqa: D102 - as QPSolver.solve
        f, lb, ub, lo, hi = vectors
        self._prob.update(q=f, l=np.concatenate([lb, lo]), u=np.concatenate([ub, hi]))
        if warm_w is not None:
            self._prob.warm_start(x=warm_w, y=warm_y)
        else:
            self._prob.warm_start(x=np.zeros(self.qp.n_vars), y=np.zeros(self._a.shape[0]))
        res = self._prob.solve()
        status = str(res.info.status)
        ok = status.lower().startswith("solved") and "inaccurate" not in status.lower()
        return QPSolution(
            np.asarray(res.x), np.asarray(res.y), ok, int(res.info.iter), f"osqp:{status}"
        )


class PiqpSolver(QPSolver):
    """PIQP (Schwan et al. 2023): proximal interior point, dense backend."""

    name = "piqp"

    def __init__(self, qp: MpcQP, tol: float) -> None:
        super().__init__(qp, tol)
        piqp = _import("piqp")
        self._piqp = piqp
        self._s = piqp.DenseSolver()
        self._s.settings.eps_abs = tol
        self._s.settings.eps_rel = tol * 1e-3
        self._s.settings.verbose = False
        self._setup = False

    def solve(self, vectors, warm_w, warm_y) -> QPSolution:  # noqa: D102 - as QPSolver.solve
        f, lb, ub, lo, hi = vectors
        args = {"c": f, "h_l": lo, "h_u": hi, "x_l": lb, "x_u": ub}
        if not self._setup:
            self._s.setup(np.asfortranarray(self.qp.H), G=np.asfortranarray(self.qp.G), **args)
            self._setup = True
        else:
            self._s.update(**args)
        status = self._s.solve()
        ok = status == self._piqp.PIQP_SOLVED
        r = self._s.result
        y = np.concatenate([r.z_bu - r.z_bl, r.z_u - r.z_l])
        return QPSolution(np.array(r.x), y, ok, int(r.info.iter), f"piqp:{status}")


class ProxsuiteSolver(QPSolver):
    """proxsuite's ProxQP (Bambade et al. 2022): dense augmented Lagrangian, box constraints.

    Always cold-started (see :meth:`solve`).
    """

    name = "proxsuite"

    def __init__(self, qp: MpcQP, tol: float) -> None:
        super().__init__(qp, tol)
        proxsuite = _import("proxsuite")
        self._px = proxsuite.proxqp
        self._qp = proxsuite.proxqp.dense.QP(qp.n_vars, 0, qp.n_rows, True)
        self._qp.settings.eps_abs = tol
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.max_iter = 2000
        self._qp.settings.verbose = False
        self._init = False

    def solve(self, vectors, warm_w, warm_y) -> QPSolution:  # noqa: D102 - as QPSolver.solve
        f, lb, ub, lo, hi = vectors
        lo, hi, lb, ub = _finite(lo), _finite(hi), _finite(lb), _finite(ub)
        if not self._init:
            self._qp.init(self.qp.H, f, None, None, self.qp.G, lo, hi, lb, ub)
            self._init = True
        else:
            self._qp.update(g=f, l=lo, u=hi, l_box=lb, u_box=ub)
        # cold start: its WARM_START from our previous primal-dual pair stalled (hundreds of
        # thousands of iterations, docs/benchmarks.md), cold it needs ~40
        self._qp.settings.initial_guess = self._px.InitialGuess.NO_INITIAL_GUESS
        self._qp.solve()
        r = self._qp.results
        status = str(r.info.status)
        ok = status.endswith("SOLVED")
        n_rows = self.qp.n_rows
        z = np.asarray(r.z)
        y = np.concatenate([z[n_rows:], z[:n_rows]])
        return QPSolution(np.array(r.x), y, ok, int(r.info.iter), f"proxsuite:{status}")


_SOLVER_CLASSES: dict[str, type[QPSolver]] = {
    "daqp": DaqpSolver,
    "osqp": OsqpSolver,
    "piqp": PiqpSolver,
    "proxsuite": ProxsuiteSolver,
}


def _import(name: str) -> Any:
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        raise ParameterError(
            f"controller.solver: the QP solver '{name}' is not installed ({INSTALL[name]})"
        ) from None


def check_solver(name: Any) -> str:
    """Validate a solver name (one of :data:`SOLVERS`)."""
    if name not in SOLVERS:
        raise field_error("controller.solver", name, f"one of {', '.join(SOLVERS)}")
    return str(name)


DEFAULT_TOL = {"daqp": 1e-9, "osqp": 1e-6, "piqp": 1e-9, "proxsuite": 1e-6}
"""Default tolerance per solver: tight for the active-set and interior-point solvers; OSQP's ADMM
stops at 1e-6 and then polishes (solves the KKT system of the guessed active set); proxsuite's
augmented Lagrangian at 1e-6."""


def make_solver(name: str, qp: MpcQP, tol: float | None = None) -> QPSolver:
    """A solver named ``name`` set up for ``qp`` with tolerance ``tol`` (default per solver)."""
    name = check_solver(name)
    return _SOLVER_CLASSES[name](qp, DEFAULT_TOL[name] if tol is None else tol)
