r"""The grey-box fit: the simulator's own model, replayed over recorded inputs.

The model is :func:`cartseesaw.sim.build_model` advanced by its jitted
:func:`~cartseesaw.sim.model.advance_into` and read through :func:`cartseesaw.sensors.measure`,
so no equation exists twice. The recorded applied inputs (valve and transducer voltages, or the
force) drive it: in closed loop the command depends on the noise, but it is *known*, so it is an
input of the fit and the noise never enters the regressors.

The rig is open-loop unstable (its cart mode is a saddle with a 0.5 s time constant), so a
single simulation over a 20 s record diverges from any small error. The fit is therefore by
**multiple shooting**: each record is cut into segments (1 s by default) and each segment
starts from its own state, [r, ṙ, θ, θ̇] and on the pneumatic rig the two chamber pressures,
estimated together with the rig parameters by ``scipy.optimize.least_squares`` (trust region,
bounded, finite-difference Jacobian with its block-sparse structure). The spools start at the
recorded command, the transducer at its steady output, the air at the wall temperature, and the
friction bristles relaxed. Residuals are the measurement errors of r and θ, each divided by its
sensor noise (noise and ADC quantum), so the cost is a negative log-likelihood and the standard
errors come from the Jacobian: cov = s² (JᵀJ)⁻¹, the segment states marginalised.

Bounds come from the parameter metadata (``min``/``max`` in :mod:`cartseesaw.params`), starting
values from the starting rig. A fitted Coulomb friction carries its breakaway level along at the
same ratio (the two must stay ordered), unless that is fitted too.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange

from ..errors import ParameterError, field_error
from ..params import RigParams, parameter_table, with_overrides
from ..pneumatics import spool_command
from ..sensors import N_NOISE, measure, sensor_vector
from ..sim.model import I_PA, advance_into, build_model
from .data import RunData

SEGMENT_TIME = 1.0
"""Multiple-shooting segment [s]: an initial-state error grows by e^(1.95·1) ≈ 7 over it."""
STATE_SCALES = (1e-3, 1e-2, 1e-3, 1e-2, 1e3, 1e3)
"""Scales of the segment states r [m], ṙ [m/s], θ [rad], θ̇ [rad/s], p_a, p_b [Pa]."""
DIVERGED_RESIDUAL = 1e4
"""Residual of a sample after the replay left the finite numbers (pushes the fit back)."""
SINGULAR_RCOND = 1e-12
"""Reciprocal condition of the parameters' information matrix below which it is singular."""
UNIDENTIFIED_RSE = 0.25
"""Relative standard error above which a parameter is reported as not identified."""
NOISE_FLOOR = (1e-6, 1e-6)
"""σ [m, rad] used for an ideal sensor (no noise, no ADC) so residuals stay finite."""
FIT_TOLERANCE = 1e-5
"""Relative change of the cost (and of the scaled variables) at which the fit stops: the cost is
a sum of ~1e5 noise-normalised squares, so 1e-5 of it is far below what one parameter's error at
the floors' size changes."""
DIFF_STEP = 1e-6
"""Relative finite-difference step (of the scaled variables)."""
LINKED = {
    "seal_coulomb_friction": "seal_static_friction",
    "pivot_coulomb_friction": "pivot_static_friction",
}
"""A fitted Coulomb level scales its breakaway level with it (they must stay ordered)."""
OFFSETS = {"position_offset_error": "position_quantum", "angle_offset_error": "angle_quantum"}
"""Sensor offsets start at zero; their scale is one ADC count of their channel."""


@njit(cache=True, parallel=True)
def replay(x0s, starts, lengths, us, t0, dt, n_sub, pp, pa, dist_times, dist_values, ps, y_out):
    """Advance each segment from its state with the recorded inputs; write measurements.

    Segment ``s`` covers samples ``starts[s] .. starts[s] + lengths[s] - 1``; ``y_out[k]`` is
    the noise-free measurement [r, θ] at sample k, before the input of sample k is applied.
    Segments are independent, so they run in parallel. Returns the number of samples that
    left the finite numbers.
    """
    nx = x0s.shape[1]
    n_seg = x0s.shape[0]
    bad = np.zeros(n_seg, dtype=np.int64)
    for s in prange(n_seg):
        x = x0s[s].copy()
        k1 = np.empty(nx)
        k2 = np.empty(nx)
        k3 = np.empty(nx)
        k4 = np.empty(nx)
        xs = np.empty(nx)
        nz = np.zeros(N_NOISE)
        y = np.empty(2)
        ok = True
        for j in range(lengths[s]):
            k = starts[s] + j
            t = t0 + k * dt
            if ok:
                measure(x, nz, ps, y, t)
                ok = math.isfinite(y[0]) and math.isfinite(y[1])
            if not ok:
                y_out[k, 0] = math.nan
                y_out[k, 1] = math.nan
                bad[s] += 1
                continue
            y_out[k, 0] = y[0]
            y_out[k, 1] = y[1]
            advance_into(
                x, us[k], t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs, x
            )
    return bad.sum()


@dataclass(frozen=True)
class FitParameter:
    """A fitted parameter: its flat name, start, scale and bounds (SI)."""

    name: str
    start: float
    scale: float
    lower: float
    upper: float


def fit_parameters(rig: RigParams, names: Sequence[str]) -> list[FitParameter]:
    """Starting values, scales and bounds of ``names`` from ``rig`` and the metadata."""
    rows = {row["name"]: row for row in parameter_table(rig)}
    metas = {}
    for group in rig.groups().values():
        for f in dataclasses.fields(group):
            metas[f.name] = f.metadata
    out = []
    seen = set()
    for name in names:
        if name in seen:
            raise field_error("--fit", name, "each parameter once")
        seen.add(name)
        meta = metas.get(name)
        if name not in rows or not meta or "unit" not in meta:
            valid = ", ".join(sorted(n for n, m in metas.items() if m and "unit" in m))
            raise field_error("--fit", name, f"a numeric rig parameter; one of {valid}")
        start = float(rows[name]["value"])
        if name in OFFSETS:
            scale = float(getattr(rig.sensors, OFFSETS[name])) or 1e-4
        else:
            scale = abs(start) or 1e-3
        lo = meta.get("min")
        hi = meta.get("max")
        lower = -math.inf if lo is None else float(lo)
        if lo is not None and meta.get("min_exclusive"):
            lower = float(lo) + 1e-6 * scale
        upper = math.inf if hi is None else float(hi)
        out.append(FitParameter(name, start, scale, lower, upper))
    return out


def rig_with(rig: RigParams, params: Sequence[FitParameter], values: np.ndarray) -> RigParams:
    """``rig`` with the fitted values (and linked breakaway levels) applied."""
    fitted = {p.name for p in params}
    changes: dict[str, Any] = {}
    for p, v in zip(params, values, strict=True):
        changes[p.name] = float(v)
        partner = LINKED.get(p.name)
        if partner and partner not in fitted and p.start > 0:
            base = float(getattr(rig.friction, partner))
            changes[partner] = base * float(v) / p.start
    return with_overrides(rig, changes)


def _sensor_model(rig: RigParams, recorded: RigParams | None = None) -> np.ndarray:
    """The sensor vector without noise and quantisation: the expected measurement.

    The zero correction (``position_zero``, ``angle_zero``) is the software's setting, not a
    property of the rig: it is the one the run was ``recorded`` with.
    """
    zeros = recorded.sensors if recorded is not None else rig.sensors
    quiet = dataclasses.replace(
        rig.sensors,
        position_noise_std=0.0,
        angle_noise_std=0.0,
        adc_bits=0,
        position_zero=zeros.position_zero,
        angle_zero=zeros.angle_zero,
    )
    return sensor_vector(quiet)


def measurement_sigma(rig: RigParams) -> np.ndarray:
    """σ of r and θ [m, rad]: sensor noise and ADC quantum (q²/12), floored."""
    s = rig.sensors
    return np.array(
        [
            max(
                math.hypot(s.position_noise_std, s.position_quantum / math.sqrt(12)), NOISE_FLOOR[0]
            ),
            max(math.hypot(s.angle_noise_std, s.angle_quantum / math.sqrt(12)), NOISE_FLOOR[1]),
        ]
    )


@dataclass
class _Segments:
    """The multiple-shooting layout of one run."""

    run: RunData
    starts: np.ndarray
    lengths: np.ndarray
    states0: np.ndarray
    """(n_seg, n_free) starting guesses of the free segment states."""


def _segments(run: RunData, rig: RigParams, segment_time: float, n_free: int) -> _Segments:
    n = run.time.size
    length = max(int(round(segment_time / run.dt)), 10)
    starts = np.arange(0, n, length)
    if n - starts[-1] < length // 2 and starts.size > 1:
        starts = starts[:-1]  # fold a short tail into the last segment
    lengths = np.diff(np.append(starts, n))
    cols = run.columns
    y = run.measurements
    guesses = np.zeros((starts.size, n_free))
    for s, k in enumerate(starts):
        zeros = run.scenario.rig().sensors
        guesses[s, 0] = y[k, 0] + zeros.position_zero - rig.sensors.position_offset_error
        guesses[s, 2] = y[k, 1] + zeros.angle_zero - rig.sensors.angle_offset_error
        for j, name in ((1, "r_dot_hat"), (3, "theta_dot_hat")):
            if name in cols:
                guesses[s, j] = cols[name][k]
            else:  # central difference of the measurement over ±10 samples
                a, b = max(k - 10, 0), min(k + 10, n - 1)
                guesses[s, j] = (y[b, j // 2] - y[a, j // 2]) / ((b - a) * run.dt)
        if n_free > 4:
            model_cols = ("p_a_model", "p_b_model")
            for j, name in zip((4, 5), model_cols, strict=True):
                guesses[s, j] = cols[name][k] if name in cols else math.nan
    return _Segments(run, starts, lengths, guesses)


@dataclass
class FitResult:
    """What :func:`identify` found."""

    names: list[str]
    start: np.ndarray
    estimate: np.ndarray
    std_error: np.ndarray
    correlation: np.ndarray
    rig: RigParams
    cost: float
    n_residuals: int
    nfev: int
    unidentified: list[str]
    fit_percent: dict[str, list[float]]
    """Multiple-shooting fit % of r and θ per fitted run."""
    predictions: list[np.ndarray] = field(repr=False)
    """Model measurements (n, 2) per fitted run, at the estimate."""
    runs: list[RunData] = field(repr=False)


class _Problem:
    """Residuals of the multiple-shooting fit over several runs."""

    def __init__(
        self,
        runs: Sequence[RunData],
        rig: RigParams,
        names: Sequence[str],
        segment_time: float,
        n_sub: int | None = None,
    ) -> None:
        self.rig = rig
        self.n_sub = n_sub
        self.params = fit_parameters(rig, names)
        self.pneumatic = rig.actuator.kind == "pneumatic"
        self.n_free = 6 if self.pneumatic else 4
        self.sigma = measurement_sigma(rig)
        self.segs = [_segments(r, rig, segment_time, self.n_free) for r in runs]
        model = build_model(rig)
        p_mid = model.initial_state(np.zeros(4))[I_PA] if self.pneumatic else 0.0
        for sg in self.segs:
            if self.pneumatic:
                sg.states0[:, 4:6] = np.where(
                    np.isnan(sg.states0[:, 4:6]), p_mid, sg.states0[:, 4:6]
                )
        self.ng = len(self.params)
        self.n_seg = sum(sg.starts.size for sg in self.segs)
        self.state_scale = np.array(STATE_SCALES[: self.n_free])

    # -- packing --------------------------------------------------------------------------------
    def z0(self) -> np.ndarray:
        g = np.array([p.start / p.scale for p in self.params])
        s = np.concatenate([sg.states0 for sg in self.segs]) / self.state_scale
        return np.concatenate([g, s.ravel()])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [p.lower / p.scale for p in self.params]
        hi = [p.upper / p.scale for p in self.params]
        ns = self.n_seg * self.n_free
        return np.array(lo + [-np.inf] * ns), np.array(hi + [np.inf] * ns)

    def values(self, z: np.ndarray) -> np.ndarray:
        return z[: self.ng] * np.array([p.scale for p in self.params])

    def sparsity(self) -> Any:
        from scipy.sparse import lil_matrix

        n_rows = sum(2 * sg.run.time.size for sg in self.segs)
        m = lil_matrix((n_rows, self.ng + self.n_seg * self.n_free), dtype=np.int8)
        m[:, : self.ng] = 1
        row, seg = 0, 0
        for sg in self.segs:
            for length in sg.lengths:
                c = self.ng + seg * self.n_free
                m[row : row + 2 * length, c : c + self.n_free] = 1
                row += 2 * length
                seg += 1
        return m.tocsr()

    # -- model ----------------------------------------------------------------------------------
    def predict(self, z: np.ndarray) -> list[np.ndarray]:
        rig = rig_with(self.rig, self.params, self.values(z))
        model = build_model(rig)
        states = z[self.ng :].reshape(self.n_seg, self.n_free) * self.state_scale
        out, seg = [], 0
        for sg in self.segs:
            run = sg.run
            n_s = sg.starts.size
            x0s = np.empty((n_s, model.nx))
            for s, k in enumerate(sg.starts):
                x = model.initial_state(states[seg + s, :4])
                if self.pneumatic:
                    x[I_PA : I_PA + 2] = states[seg + s, 4:6]
                    prev = run.inputs[max(k - 1, 0)]
                    v_max = rig.pneumatic.valve_voltage_max
                    x[I_PA + 2] = spool_command(prev[0], v_max)
                    x[I_PA + 3] = spool_command(prev[1], v_max)
                x0s[s] = x
            seg += n_s
            times, values = run.scenario.disturbance.schedule()
            ps = _sensor_model(rig, run.scenario.rig())
            y = np.empty((run.time.size, 2))
            replay(
                x0s,
                sg.starts,
                sg.lengths,
                np.ascontiguousarray(run.inputs, dtype=float),
                float(run.time[0]),
                run.dt,
                self.n_sub or run.scenario.timing.n_sub,
                model.pp,
                model.pa,
                times,
                values,
                ps,
                y,
            )
            out.append(y)
        return out

    def residuals(self, z: np.ndarray) -> np.ndarray:
        parts = []
        try:
            preds = self.predict(z)
        except ParameterError:  # a trial point the rig refuses (e.g. an ordering constraint)
            return np.full(sum(2 * sg.run.time.size for sg in self.segs), DIVERGED_RESIDUAL)
        for sg, y in zip(self.segs, preds, strict=True):
            e = (y - sg.run.measurements) / self.sigma
            e[~np.isfinite(e)] = DIVERGED_RESIDUAL
            parts.append(e.ravel())
        return np.concatenate(parts)


def nrmse_fit(measured: np.ndarray, model: np.ndarray) -> float:
    """NRMSE fit [%]: 100 (1 − ‖y − ŷ‖ / ‖y − mean y‖), as MATLAB's ``compare``."""
    spread = np.linalg.norm(measured - measured.mean())
    if spread == 0.0 or not np.all(np.isfinite(model)):
        return -math.inf
    return float(100.0 * (1.0 - np.linalg.norm(measured - model) / spread))


def identify(
    runs: Sequence[RunData],
    rig: RigParams,
    names: Sequence[str],
    *,
    segment_time: float = SEGMENT_TIME,
    max_nfev: int = 40,
    n_sub: int | None = None,
) -> FitResult:
    """Fit the parameters ``names`` of ``rig`` to the recorded ``runs`` (module docstring).

    ``n_sub`` overrides the runs' RK4 sub-steps per sample (the pneumatic rig is stable from 4).

    Raises
    ------
    ParameterError
        An unknown parameter, or data that cannot determine the parameters (no excitation: the
        information matrix is singular).
    """
    from scipy.optimize import least_squares

    if not names:
        raise field_error("--fit", "", "at least one parameter name")
    if segment_time <= 0 or not math.isfinite(segment_time):
        raise field_error("--segment", segment_time, "a segment length > 0 [s]")
    kinds = {r.scenario.rig().actuator.kind for r in runs} | {rig.actuator.kind}
    if len(kinds) > 1:
        raise field_error("RUN", ", ".join(r.path for r in runs), "runs of one actuator kind")
    problem = _Problem(runs, rig, names, segment_time, n_sub)
    z0 = problem.z0()
    lo, hi = problem.bounds()
    z0 = np.clip(z0, lo, hi)
    sol = least_squares(
        problem.residuals,
        z0,
        jac_sparsity=problem.sparsity(),
        bounds=(lo, hi),
        method="trf",
        x_scale=1.0,
        diff_step=DIFF_STEP,
        tr_solver="lsmr",
        max_nfev=max_nfev,
        ftol=FIT_TOLERANCE,
        xtol=FIT_TOLERANCE,
    )
    jac = sol.jac
    info = (jac.T @ jac).toarray() if hasattr(jac, "toarray") else jac.T @ jac
    ng = problem.ng
    # The parameters' information with the segment states marginalised (Schur complement).
    a = info[:ng, :ng]
    b = info[:ng, ng:]
    d = info[ng:, ng:]
    d_inv = np.linalg.pinv(d, hermitian=True)
    schur = a - b @ d_inv @ b.T
    col = np.sqrt(np.clip(np.diag(schur), 0.0, None))
    eig = np.linalg.eigvalsh(schur)
    if eig.max() <= 0.0 or eig.min() <= SINGULAR_RCOND * eig.max() or np.any(col == 0.0):
        weakest = [
            n for n, c in zip(names, col, strict=True) if c <= SINGULAR_RCOND**0.5 * col.max()
        ]
        what = ", ".join(weakest) if weakest else "a combination of " + ", ".join(names)
        raise field_error(
            "RUN",
            ", ".join(r.path for r in runs),
            f"data that excite the fitted parameters (no excitation: the Jacobian is singular; "
            f"{what} do not change the residual); record with 'cartseesaw excite' or fix them",
        )
    n_res = sol.fun.size
    dof = max(n_res - sol.x.size, 1)
    s2 = 2.0 * sol.cost / dof
    cov_scaled = s2 * np.linalg.inv(schur)
    scales = np.array([p.scale for p in problem.params])
    se = np.sqrt(np.diag(cov_scaled)) * scales
    dstd = np.sqrt(np.diag(cov_scaled))
    corr = cov_scaled / np.outer(dstd, dstd)
    estimate = problem.values(sol.x)
    unidentified = []
    for p, v, e in zip(problem.params, estimate, se, strict=True):
        limit = p.scale if p.name in OFFSETS else UNIDENTIFIED_RSE * abs(v)
        if not math.isfinite(e) or e > limit:
            unidentified.append(p.name)
    preds = problem.predict(sol.x)
    fits: dict[str, list[float]] = {"r": [], "theta": []}
    for sg, y in zip(problem.segs, preds, strict=True):
        fits["r"].append(nrmse_fit(sg.run.measurements[:, 0], y[:, 0]))
        fits["theta"].append(nrmse_fit(sg.run.measurements[:, 1], y[:, 1]))
    return FitResult(
        names=list(names),
        start=np.array([p.start for p in problem.params]),
        estimate=estimate,
        std_error=se,
        correlation=corr,
        rig=rig_with(rig, problem.params, estimate),
        cost=float(sol.cost),
        n_residuals=int(n_res),
        nfev=int(sol.nfev),
        unidentified=unidentified,
        fit_percent=fits,
        predictions=preds,
        runs=list(runs),
    )


def validate_run(run: RunData, rig: RigParams, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Simulate a held-out run's whole closed loop on the fitted rig; compare r and θ.

    The run's scenario (controller, estimator, reference, disturbances, timing) is replayed with
    the fitted parameters and without sensor noise, so the prediction is the model's, not a
    copy of the recorded noise. Returns the NRMSE fit % of r_meas and theta_meas and the
    simulated measurements. The sensors keep the zero correction the run was recorded with.
    """
    from ..scenario import run_scenario

    recorded = run.scenario.rig().sensors  # the zero correction in effect when it was recorded
    quiet = {
        **overrides,
        "position_noise_std": 0.0,
        "angle_noise_std": 0.0,
        "position_zero": recorded.position_zero,
        "angle_zero": recorded.angle_zero,
    }
    scenario = run.scenario.replace(preset=rig.name, params=quiet)
    result = run_scenario(scenario)
    sim = result.measurements
    n = min(sim.shape[0], run.measurements.shape[0])
    return {
        "path": run.path,
        "r": nrmse_fit(run.measurements[:n, 0], sim[:n, 0]),
        "theta": nrmse_fit(run.measurements[:n, 1], sim[:n, 1]),
        "simulated": sim[:n],
    }
