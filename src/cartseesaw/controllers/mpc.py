r"""``mpc``: constrained linear MPC with offset-free tracking, in the 1 ms loop.

Per sample (docs/mpc.md gives the full statement):

1. **Disturbance observer.** A steady-state Kalman filter on the 1 ms ZOH model of the
   linearisation at ``at``, augmented with two constant disturbances: a force bias d_F [N] on
   the cart and a load torque d_τ [N·m] on the seesaw. It uses the measured positions r, θ (two
   outputs, two disturbances: the offset-free condition) and the last command.
2. **Target.** The steady state (x_s, u_s) of the linear model under (d_F, d_τ) with the cart at
   r*: gravity, a load torque and any constant model error leave no steady-state error in r.
3. **QP.** :mod:`cartseesaw.controllers.mpc_qp`: ``horizon`` steps of ``dt_pred`` with ``moves``
   blocked input moves, hard |F| <= force limit, soft |r| <= half stroke − ``stroke_margin``
   (a slack keeps it feasible when no admissible input can hold the cart inside), optional soft
   |θ| and hard rate limits, the discrete LQR Riccati solution on the same grid as terminal cost,
   warm-started from the last solution's duals.
4. **Fallback.** If the solver fails (or raises), the sample uses the LQR law about the same
   target, ``u = u_s − K (x̂ − x_s)``, and logs ``mpc_status = 1``. The loop never stops.

The QP is solved every ``resolve_every`` samples (1 by default: every 1 ms sample); in between
the last command is held (``mpc_status = 2``). State, all explicit: ``(xi, u_prev, count,
warm_w, warm_y, status, iterations, slack, n_fallback)`` with ``xi`` the observer's 6 floats.
The solver object keeps only the constant matrices; a solve depends only on its arguments.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import field_error
from ..params import RigParams
from ..signals import Signal, register_signal
from .base import AbstractController
from .lqr import (
    DEFAULT_DT,
    DEFAULT_Q,
    DEFAULT_R,
    _seesaw,
    check_q,
    check_r,
    design_lqr,
    force_bound,
    zoh,
)
from .mpc_qp import ROW_SCALE, SOLVERS, MpcQP, build_qp, check_solver, make_solver, move_blocks

register_signal(Signal("mpc_status", "", "mpc status (0 QP, 1 LQR fallback, 2 held)", "", 1.0))
register_signal(Signal("mpc_iterations", "", "QP iterations", "", 1.0))
register_signal(Signal("mpc_slack", "m", "stroke constraint slack", "mm", 1e3))
register_signal(Signal("disturbance_force", "N", "estimated force bias", "N", 1.0))
register_signal(Signal("disturbance_torque", "N*m", "estimated load torque", "N*m", 1.0))

STATUS_QP, STATUS_FALLBACK, STATUS_HELD = 0.0, 1.0, 2.0
"""Values of the ``mpc_status`` log column."""
STATE_NOISE = (1e-6, 1e-4, 1e-6, 1e-4)
"""Observer process-noise std of r, ṙ, θ, θ̇ per sample [m, m/s, rad, rad/s]: a near-exact model."""
SLACK_REPORT = 1e-6
"""A slack above this [m] means the stroke limit could not be met over the horizon."""

MPC_SETTINGS: dict[str, Any] = {
    "q": list(DEFAULT_Q),
    "r": DEFAULT_R,
    "at": 0.0,
    "dt": DEFAULT_DT,
    "dt_pred": 0.01,
    "horizon": 50,
    "moves": 12,
    "stroke_margin": 0.005,
    "force_limit": 5.0,
    "theta_limit": math.inf,
    "rate_limit": math.inf,
    "resolve_every": 1,
    "solver": SOLVERS[0],
    "disturbance_noise": [1e-3, 1e-3],
    "measurement_noise": [1e-4, 1e-4],
}
"""Defaults of ``mpc``: the ``lqr`` weights; 50 steps of 10 ms (0.5 s) with 12 blocked moves;
|r| <= 115 mm; |F| <= 5 N (the smaller of this and the rig's limit); no θ or rate limit; solved
every sample by DAQP; observer noise: force bias and load torque random walks of 1e-3 N and
1e-3 N·m per sample against 0.1 mm / 0.1 mrad of position noise."""


def _number(name: str, value: Any, unit: str, *, lo: float = 0.0, allow_inf: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise field_error(f"controller.{name}", value, f"a number > {lo:g} [{unit}]")
    if value <= lo or (math.isinf(value) and not allow_inf):
        what = "a number" + (" (inf for none)" if allow_inf else "")
        raise field_error(f"controller.{name}", value, f"{what} > {lo:g} [{unit}]")
    return float(value)


def _integer(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise field_error(f"controller.{name}", value, f"an integer in [{lo}, {hi}]")
    return int(value)


def _pair(name: str, value: Any, unit: str) -> tuple[float, float]:
    try:
        arr = [float(v) for v in value]
    except (TypeError, ValueError):
        raise field_error(f"controller.{name}", value, f"two numbers > 0 [{unit}]") from None
    if len(arr) != 2 or not all(math.isfinite(v) and v > 0 for v in arr):
        raise field_error(f"controller.{name}", value, f"two finite numbers > 0 [{unit}]")
    return arr[0], arr[1]


class MpcController(AbstractController):
    """The ``mpc`` controller of the module docstring (build it with :func:`make_mpc`)."""

    log_names = (
        "mpc_status",
        "mpc_iterations",
        "mpc_slack",
        "disturbance_force",
        "disturbance_torque",
    )

    def __init__(self, rig: RigParams, **settings: Any) -> None:
        s = settings
        plant = _seesaw(rig)
        half = plant.params.half_stroke
        qm, rm = check_q(s["q"], "controller.q"), check_r(s["r"], "controller.r")
        self.dt = _number("dt", s["dt"], "s")
        self.dt_pred = _number("dt_pred", s["dt_pred"], "s")
        if self.dt_pred < self.dt:
            raise field_error("controller.dt_pred", s["dt_pred"], f"a step >= dt = {self.dt:g} s")
        self.horizon = _integer("horizon", s["horizon"], 2, 400)
        self.moves = _integer("moves", s["moves"], 1, self.horizon)
        self.stroke_margin = _number("stroke_margin", s["stroke_margin"], "m", lo=-1e-300)
        if self.stroke_margin >= half:
            raise field_error(
                "controller.stroke_margin", s["stroke_margin"], f"a margin < {half:g} m"
            )
        self.force_max = force_bound(rig, s["force_limit"])
        self.theta_limit = _number("theta_limit", s["theta_limit"], "rad", allow_inf=True)
        self.rate_limit = _number("rate_limit", s["rate_limit"], "N/s", allow_inf=True)
        self.resolve_every = _integer("resolve_every", s["resolve_every"], 1, 1000)
        self.solver_name = check_solver(s["solver"])
        self.disturbance_noise = _pair("disturbance_noise", s["disturbance_noise"], "N, N*m")
        self.measurement_noise = _pair("measurement_noise", s["measurement_noise"], "m, rad")
        self.settings = dict(s)
        self.name = "mpc"

        self.fallback = design_lqr(rig, qm, rm, r_star=s["at"])  # validates ``at``
        at = self.fallback.r_star
        eq = plant.equilibrium(at)
        terminal = design_lqr(rig, qm, rm, r_star=at, discrete=True, dt=self.dt_pred)
        self.r_at, self.theta_at, self.tau_at = eq.r, eq.theta, eq.tau
        a, b = plant.linearize(at)
        mp = plant.params
        b_tau = np.array([0.0, 0.0, 0.0, 1.0 / (mp.cart_mass * at * at + mp.seesaw_inertia)])
        # Augmented continuous model [x; d_F; d_tau]: the disturbances are constant states.
        a_aug = np.zeros((6, 6))
        a_aug[:4, :4], a_aug[:4, 4], a_aug[:4, 5] = a, b, b_tau
        b_aug = np.concatenate([b, [0.0, 0.0]])
        self.phi, gam = zoh(a_aug, b_aug, self.dt)
        self.gamma = gam.reshape(6)
        self.observer_gain = self._kalman_gain()
        # Steady-state target: [A B; e_r 0] [x_s; u_s] = [-B_d d; r_t].
        m_ss = np.zeros((5, 5))
        m_ss[:4, :4], m_ss[:4, 4], m_ss[4, 0] = a, b, 1.0
        rhs = np.zeros((5, 3))
        rhs[:4, 0], rhs[:4, 1], rhs[4, 2] = -b, -b_tau, 1.0
        self.target_map = np.linalg.solve(m_ss, rhs)
        self.ad, self.bd = zoh(a, b, self.dt_pred)
        self.blocks = move_blocks(self.horizon, self.moves)
        if terminal.riccati is None:  # an LQR design always carries its Riccati solution
            raise ValueError("mpc: the terminal LQR design has no Riccati solution")
        self.qp: MpcQP = build_qp(
            self.ad,
            self.bd,
            qm,
            float(rm[0, 0]),
            terminal.riccati,
            self.blocks,
            r_max=half - self.stroke_margin,
            theta_max=self.theta_limit,
            rate_step=self.rate_limit * self.dt_pred,
            rate_first=self.rate_limit * self.dt,
        )
        self.k_fallback = self.fallback.K.copy()
        self.solver = make_solver(self.solver_name, self.qp)

    def _kalman_gain(self) -> np.ndarray:
        import scipy.linalg

        c = np.zeros((2, 6))
        c[0, 0] = c[1, 2] = 1.0
        qn = np.diag(np.square([*STATE_NOISE, *self.disturbance_noise]))
        rn = np.diag(np.square(self.measurement_noise))
        p = scipy.linalg.solve_discrete_are(self.phi.T, c.T, qn, rn)
        return p @ c.T @ np.linalg.inv(c @ p @ c.T + rn)

    def initial_state(self) -> tuple:
        """No estimate yet (count 0), no warm start."""
        return ((0.0,) * 6, 0.0, 0, None, None, STATUS_QP, 0.0, 0.0, 0)

    def step(self, state, measurement, reference, t):
        """Observer, target, QP (or the LQR fallback); see the module docstring."""
        xi, u_prev, count, warm_w, warm_y, _, _, _, n_fb = state
        y_r = float(measurement[0]) - self.r_at
        y_t = float(measurement[2]) - self.theta_at
        if count == 0:
            xi = np.array([y_r, float(measurement[1]), y_t, float(measurement[3]), 0.0, 0.0])
        else:
            prior = self.phi @ np.asarray(xi) + self.gamma * (u_prev - self.tau_at)
            innov = np.array([y_r - prior[0], y_t - prior[2]])
            xi = prior + self.observer_gain @ innov
        target = self.target_map @ np.array([xi[4], xi[5], float(reference[0]) - self.r_at])
        x_s, u_s = target[:4], float(target[4])
        z0 = xi[:4] - x_s
        u_base = self.tau_at + u_s
        f_max = self.force_max
        iterations, slack = 0.0, 0.0
        if count % self.resolve_every:
            u, status = u_prev, STATUS_HELD
        else:
            vectors = self.qp.vectors(
                z0,
                self.r_at + x_s[0],
                self.theta_at + x_s[2],
                -f_max - u_base,
                f_max - u_base,
                u_prev - u_base,
            )
            try:
                sol = self.solver.solve(vectors, warm_w, warm_y)
                ok = sol.ok and bool(np.all(np.isfinite(sol.w)))
            except Exception:  # noqa: BLE001 - any solver failure falls back, the loop goes on
                sol, ok = None, False
            if ok:
                u, status = u_base + float(sol.w[0]), STATUS_QP
                iterations = float(sol.iterations)
                slack = float(sol.w[self.qp.n_moves]) / ROW_SCALE
                warm_w, warm_y = sol.w, sol.y
            else:
                u, status = u_base - float(self.k_fallback @ z0), STATUS_FALLBACK
                warm_w = warm_y = None
                n_fb += 1
        u = min(max(u, -f_max), f_max)
        new_state = (
            tuple(float(v) for v in xi),
            float(u),
            count + 1,
            warm_w,
            warm_y,
            status,
            iterations,
            slack,
            n_fb,
        )
        return float(u), new_state

    def log_values(self, state):
        """(status, iterations, slack [m], d_F [N], d_τ [N·m])."""
        return (state[5], state[6], state[7], state[0][4], state[0][5])

    def problem_size(self) -> dict[str, Any]:
        """The QP's dimensions (``cartseesaw design mpc``)."""
        qp = self.qp
        return {
            "variables": qp.n_vars,
            "moves": qp.n_moves,
            "slacks": qp.n_slack,
            "constraint_rows": qp.n_rows,
            "bounds": qp.n_vars,
            "horizon_steps": qp.horizon,
            "dt_pred": self.dt_pred,
            "horizon_s": qp.horizon * self.dt_pred,
            "blocks": list(qp.blocks),
        }

    def describe(self) -> dict[str, Any]:
        """Settings and the problem size."""
        out = {"name": self.name, **self.settings, "force_max": self.force_max}
        out["problem"] = self.problem_size()
        out["fallback_gains"] = [float(v) for v in self.k_fallback]
        return out


def make_mpc(rig: RigParams, **settings: Any) -> MpcController:
    """The registered factory of ``mpc``."""
    return MpcController(rig, **settings)


def _register() -> None:
    from .registry import register_controller

    register_controller(
        "mpc",
        make_mpc,
        dict(MPC_SETTINGS),
        "constrained linear MPC: |r| and |F| limits, offset-free (force-bias and load-torque "
        "observer), LQR terminal cost, LQR fallback; QP by DAQP",
    )


_register()
