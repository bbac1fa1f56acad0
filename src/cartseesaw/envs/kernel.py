"""The environments' step: the engine's sample functions around a policy's action, for N envs.

One call of :func:`step_all` advances every environment of a vector env by one step (``repeat``
samples with the action held), in parallel over the environments. Each sample is the one the
engine runs (:mod:`cartseesaw.sim.sample`): the action's force command goes through
:func:`~cartseesaw.sim.sample.actuate` (saturation, force adapter, tube delay line,
computation delay), :func:`~cartseesaw.sim.sample.advance_sample` moves the rig over the sample,
and :func:`~cartseesaw.sensors.measure` with :func:`~cartseesaw.sim.sample.estimate_ideal` give
the next sample's measurement and estimate. So an episode driven by a controller equals
``simulate`` with that controller.

Row ``i`` of every table belongs to environment ``i``: its rig (the ``pp, pa, ps, pw`` vectors
of :mod:`cartseesaw.sim.model` and :mod:`cartseesaw.sim.sample`), its full state, actuation
state, sample counter, reference schedule and disturbance schedule, and its pages of pre-drawn
measurement noise (:data:`NOISE_PAGE` samples each; the Python side refills them from the
environment's own generator, so the noise is the stream ``simulate`` draws for the same seed).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..layout import declare
from ..plant import SEESAW
from ..sensors import N_MEAS, N_NOISE, measure
from ..sim.fast import _acc_lane
from ..sim.model import ACTUATOR, ACTUATOR_PNEUMATIC, cart_force
from ..sim.rigid import rk4_rigid
from ..sim.sample import (
    ACT,
    N_INPUTS_MAX,
    WIRE,
    actuate,
    advance_sample,
    estimate_ideal,
    hold_force,
)

ENV = declare(
    "EnvVector",
    "dt",
    "n_sub",
    "repeat",
    "n_samples",
    "angle_limit",
    "valves",
    "v_max",
    "obs_mode",
    "prev_action",
    ("q", 4),
    "r_weight",
    "penalty",
    "use_noise",
    "use_p_noise",
    ("bound", 4),
    "lanes",
)
"""Layout of the settings vector ``cfg``: sample period [s], RK4 sub-steps, samples per step,
samples per episode, the fall-over angle [rad], valve action (1.0) or force action, the valve
voltage range [V], the observation mode (:data:`OBS_MODES`), previous action observed (1.0), the
reward weights Q (4) and R, the termination penalty, noise on (1.0) for the sensors and for the
pressure sensors, the observation box half-widths of r [m], ṙ [m/s], θ [rad], θ̇ [rad/s], then
whether the lane-batched RK4 (:func:`_step_lanes`) runs."""

OBS_MODES = ("state", "estimate", "sensors")
"""Observation modes: the true state, the ideal estimator's estimate, the two sensor readings."""
NOISE_PAGE = 256
"""Samples of pre-drawn noise per page; each environment holds two pages (a ring)."""
BLOCK = 32
"""Environments one parallel task steps in turn, with its scratch arrays allocated once."""
REF_COLS = 5
"""Columns of a reference row: r*, ṙ*, θ*, θ̇*, τ* (``AbstractController.step``'s reference)."""


@njit(cache=True, inline="always")
def _ref_row(ref_t, i, ri, t):
    """Row ``ri`` on: the index of env ``i``'s reference row in force at ``t`` (breakpoint <= t)."""
    while ri + 1 < ref_t.shape[1] and ref_t[i, ri + 1] <= t:
        ri += 1
    return ri


@njit(cache=True)
def pass_valves(v_a, v_b, v_reg, pw, act, u):
    """Valve voltages straight to the rig: the tube delay line and the computation delay.

    The valve action's path, which skips the force adapter: the voltages enter the tube delay
    line of :func:`~cartseesaw.sim.sample.actuate` (the same ring of ``act``), then, with a
    computation delay, the input applied is the one computed last sample. The tail of
    ``actuate``'s pneumatic branch; it has to be its own function here because
    ``sim/sample.py`` keeps it inline (to be moved there, so both call it).
    """
    pend = ACT.pending
    tube = int(pw[WIRE.tube])
    if tube:
        slot = int(act[ACT.slot])
        row = ACT.line + slot * N_INPUTS_MAX
        now_a = act[row]
        now_b = act[row + 1]
        now_reg = act[row + 2]
        act[row] = v_a
        act[row + 1] = v_b
        act[row + 2] = v_reg
        act[ACT.slot] = (slot + 1) % tube
    else:
        now_a = v_a
        now_b = v_b
        now_reg = v_reg
    if pw[WIRE.delay_steps] != 0.0:
        u[0] = act[pend]
        u[1] = act[pend + 1]
        u[2] = act[pend + 2]
    else:
        u[0] = now_a
        u[1] = now_b
        u[2] = now_reg
    act[pend] = now_a
    act[pend + 1] = now_b
    act[pend + 2] = now_reg


@njit(cache=True, inline="always")
def _observe(i, x, x_hat, y, ref, prev, na, cfg, obs):
    """Write environment ``i``'s observation; whether it was inside the box (before clipping)."""
    mode = int(cfg[ENV.obs_mode])
    c = 0
    inside = True
    if mode == 2:
        for j in range(N_MEAS):
            b = cfg[ENV.bound + 2 * j]
            v = y[j]
            if not abs(v) <= b:
                inside = False
                v = min(max(v, -b), b) if math.isfinite(v) else 0.0
            obs[i, c] = v
            c += 1
    else:
        for j in range(4):
            b = cfg[ENV.bound + j]
            v = x[j] if mode == 0 else x_hat[j]
            if not abs(v) <= b:
                inside = False
                v = min(max(v, -b), b) if math.isfinite(v) else 0.0
            obs[i, c] = v
            c += 1
    obs[i, c] = ref[0]
    obs[i, c + 1] = ref[2]
    c += 2
    if cfg[ENV.prev_action] != 0.0:
        for j in range(na):
            obs[i, c + j] = prev[i, j]
    return inside


@njit(cache=True)
def reset_obs(i, x, act0, act, x_hat, y, prev, k, ri, ps, noise, ref_t, ref_rows, cfg, obs):
    """Start environment ``i`` at sample 0: its actuation state, first measurement, observation.

    ``x[i]`` holds the initial full state and ``act0`` the rig's initial actuation state
    (:func:`~cartseesaw.sim.sample.initial_actuation`); the noise page 0 is loaded.
    """
    act[i, :] = 0.0
    act[i, : act0.size] = act0
    k[i] = 0
    ri[i] = 0
    for j in range(prev.shape[1]):
        prev[i, j] = 0.0
    xi = x[i].copy()
    yi = np.zeros(N_MEAS)
    xh = np.zeros(4)
    nrow = np.zeros(N_NOISE)
    if cfg[ENV.use_noise] != 0.0:
        nrow[0] = noise[i, 0, 0]
        nrow[1] = noise[i, 0, 1]
    measure(xi, nrow, ps[i], yi, 0.0)
    estimate_ideal(yi, xi, xh)
    for j in range(N_MEAS):
        y[i, j] = yi[j]
    for j in range(4):
        x_hat[i, j] = xh[j]
    _observe(i, xi, xh, yi, ref_rows[i, 0], prev, prev.shape[1], cfg, obs)


@njit(cache=True)
def _step_block(
    lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # Rows of the tables are copied into block-local arrays, not taken as views: a view per
    # environment costs an atomic reference count on the shared table, which the threads
    # contend for. ``rows[i]`` names the rig of env i, so equal rigs are copied once.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    nx = x.shape[1]
    na = a.shape[1]
    xi = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xs = np.empty(nx)
    acti = np.empty(act.shape[1])
    u = np.zeros(N_INPUTS_MAX if pa[lo, ACTUATOR.kind] == ACTUATOR_PNEUMATIC else 1)
    yi = np.zeros(N_MEAS)
    xh = np.zeros(4)
    work = np.zeros(8)
    nrow = np.zeros(N_NOISE)
    prow = np.zeros(2)
    ppi = np.empty(pp.shape[1])
    pai = np.empty(pa.shape[1])
    psi = np.empty(ps.shape[1])
    pwi = np.empty(pw.shape[1])
    q = pwi[WIRE.adapter :]
    dti = np.empty(dist_t.shape[1])
    dvi = np.empty((dist_t.shape[1], 2))
    loaded = -1
    dt = cfg[ENV.dt]
    n_sub = int(cfg[ENV.n_sub])
    repeat = int(cfg[ENV.repeat])
    n_samples = int(cfg[ENV.n_samples])
    limit_angle = cfg[ENV.angle_limit]
    valves = cfg[ENV.valves] != 0.0
    v_max = cfg[ENV.v_max]
    use_noise = cfg[ENV.use_noise] != 0.0
    use_p = cfg[ENV.use_p_noise] != 0.0
    ring = noise.shape[1]
    for i in range(lo, hi):
        for j in range(nx):
            xi[j] = x[i, j]
        for j in range(acti.size):
            acti[j] = act[i, j]
        for j in range(4):
            xh[j] = x_hat[i, j]
        if rows[i] != loaded:
            for j in range(ppi.size):
                ppi[j] = pp[i, j]
            for j in range(pai.size):
                pai[j] = pa[i, j]
            for j in range(psi.size):
                psi[j] = ps[i, j]
            for j in range(pwi.size):
                pwi[j] = pw[i, j]
            loaded = rows[i]
        for j in range(dti.size):
            dti[j] = dist_t[i, j]
            dvi[j, 0] = dist_v[i, j, 0]
            dvi[j, 1] = dist_v[i, j, 1]
        half = ppi[SEESAW.half_stroke]
        kk = k[i]
        rr = ri[i]
        if valves:
            v_a = 0.5 * v_max * (1.0 + min(max(a[i, 0], -1.0), 1.0))
            v_b = 0.5 * v_max * (1.0 + min(max(a[i, 1], -1.0), 1.0))
            cmd = 0.0
        else:
            v_a = 0.0
            v_b = 0.0
            cmd = min(max(a[i, 0], -1.0), 1.0) * pwi[WIRE.force_limit]
        cost = 0.0
        terminated = False
        truncated = False
        for _ in range(repeat):
            t = kk * dt
            rr = _ref_row(ref_t, i, rr, t)
            if use_p:
                prow[0] = p_noise[i, kk % ring, 0]
                prow[1] = p_noise[i, kk % ring, 1]
            if valves:
                pass_valves(v_a, v_b, pwi[WIRE.v_reg], pwi, acti, u)
            else:
                actuate(cmd, xh[0], xh[1], xi, prow, psi, pwi, q, acti, u, work)
            force = cart_force(xi, u, pai)
            e = 0.0
            for j in range(4):
                d = xi[j] - ref_rows[i, rr, j]
                e += cfg[ENV.q + j] * d * d
            df = force - ref_rows[i, rr, 4]
            cost += dt * (e + cfg[ENV.r_weight] * df * df)
            advance_sample(
                xi, u, force, t, dt, n_sub, ppi, pai, dti, dvi, k1, k2, k3, k4, xs
            )  # fmt: skip
            kk += 1
            t = kk * dt
            if use_noise:
                nrow[0] = noise[i, kk % ring, 0]
                nrow[1] = noise[i, kk % ring, 1]
            measure(xi, nrow, psi, yi, t)
            estimate_ideal(yi, xi, xh)
            finite = True
            for j in range(nx):
                if not math.isfinite(xi[j]):
                    finite = False
            if not finite or abs(xi[2]) >= limit_angle or abs(xi[0]) >= half:
                terminated = True
                break
            if kk >= n_samples:
                truncated = True
                break
        rr = _ref_row(ref_t, i, rr, kk * dt)
        for j in range(na):
            prev[i, j] = min(max(a[i, j], -1.0), 1.0)
        inside = _observe(i, xi, xh, yi, ref_rows[i, rr], prev, na, cfg, obs)
        if not inside:
            terminated = True
        if terminated:
            truncated = False
        reward[i] = -cost - (cfg[ENV.penalty] if terminated else 0.0)
        term[i] = terminated
        trunc[i] = truncated
        k[i] = kk
        ri[i] = rr
        for j in range(nx):
            x[i, j] = xi[j]
        for j in range(acti.size):
            act[i, j] = acti[j]
        for j in range(4):
            x_hat[i, j] = xh[j]
        for j in range(N_MEAS):
            y[i, j] = yi[j]


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _step_lanes(
    lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # The ideal rigid rig without disturbances (``kernel="fast"``): the sample of _step_block,
    # with the RK4 sub-steps run across the block's environments as lanes, the stages of
    # rk4_rigid around the fast batch kernel's Eq. (3) (sim/fast.py: polynomial sin/cos, FMA),
    # so LLVM vectorises them. Everything else is the exact path's, per environment.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    n = hi - lo
    na = a.shape[1]
    r = np.empty(n)
    rd = np.empty(n)
    th = np.empty(n)
    thd = np.empty(n)
    m = np.empty(n)
    g = np.empty(n)
    jj = np.empty(n)
    ks = np.empty(n)
    wl = np.empty(n)
    cp = np.empty(n)
    rmax = np.empty(n)
    stops = np.empty(n)
    k_stop = np.empty(n)
    c_stop = np.empty(n)
    force = np.zeros(n)
    cmd = np.empty(n)
    pending = np.empty(n)
    cost = np.zeros(n)
    steps = np.empty(n, dtype=np.int64)
    refs = np.empty(n, dtype=np.int64)
    alive = np.ones(n, dtype=np.bool_)
    ended = np.zeros(n, dtype=np.bool_)
    cut = np.zeros(n, dtype=np.bool_)
    xi = np.empty(4)
    yi = np.zeros(N_MEAS)
    xh = np.empty((n, 4))
    ym = np.empty((n, N_MEAS))
    nrow = np.zeros(N_NOISE)
    dt = cfg[ENV.dt]
    n_sub = int(cfg[ENV.n_sub])
    h = dt / n_sub
    repeat = int(cfg[ENV.repeat])
    n_samples = int(cfg[ENV.n_samples])
    limit_angle = cfg[ENV.angle_limit]
    use_noise = cfg[ENV.use_noise] != 0.0
    ring = noise.shape[1]
    for ln in range(n):
        i = lo + ln
        r[ln] = x[i, 0]
        rd[ln] = x[i, 1]
        th[ln] = x[i, 2]
        thd[ln] = x[i, 3]
        m[ln] = pp[i, SEESAW.cart_mass]
        g[ln] = pp[i, SEESAW.gravity]
        jj[ln] = pp[i, SEESAW.seesaw_inertia]
        ks[ln] = pp[i, SEESAW.spring_stiffness]
        wl[ln] = pp[i, SEESAW.seesaw_weight] * pp[i, SEESAW.pivot_offset]
        cp[ln] = pp[i, SEESAW.pivot_damping]
        rmax[ln] = pp[i, SEESAW.half_stroke]
        stops[ln] = pp[i, SEESAW.end_stops]
        k_stop[ln] = pp[i, SEESAW.end_stop_stiffness]
        c_stop[ln] = pp[i, SEESAW.end_stop_damping]
        cmd[ln] = min(max(a[i, 0], -1.0), 1.0) * pw[i, WIRE.force_limit]
        pending[ln] = act[i, ACT.pending]
        steps[ln] = k[i]
        refs[ln] = ri[i]
        for j in range(4):
            xh[ln, j] = x_hat[i, j]
        for j in range(N_MEAS):
            ym[ln, j] = y[i, j]
    for _ in range(repeat):
        for ln in range(n):
            if not alive[ln]:
                continue
            i = lo + ln
            t = steps[ln] * dt
            rr = _ref_row(ref_t, i, refs[ln], t)
            refs[ln] = rr
            delay = pw[i, WIRE.delay_steps] != 0.0
            f, pending[ln] = hold_force(cmd[ln], pw[i, WIRE.force_limit], delay, pending[ln])
            force[ln] = f
            e = 0.0
            d = r[ln] - ref_rows[i, rr, 0]
            e += cfg[ENV.q] * d * d
            d = rd[ln] - ref_rows[i, rr, 1]
            e += cfg[ENV.q + 1] * d * d
            d = th[ln] - ref_rows[i, rr, 2]
            e += cfg[ENV.q + 2] * d * d
            d = thd[ln] - ref_rows[i, rr, 3]
            e += cfg[ENV.q + 3] * d * d
            df = f - ref_rows[i, rr, 4]
            cost[ln] += dt * (e + cfg[ENV.r_weight] * df * df)
        for _s in range(n_sub):
            for ln in range(n):
                f = force[ln]
                p = (m[ln], g[ln], jj[ln], ks[ln], wl[ln], cp[ln], rmax[ln], stops[ln],
                     k_stop[ln], c_stop[ln])  # fmt: skip
                r[ln], rd[ln], th[ln], thd[ln] = rk4_rigid(
                    r[ln], rd[ln], th[ln], thd[ln], h, f, 0.0, f, 0.0, f, 0.0, _acc_lane, p
                )
        for ln in range(n):
            if not alive[ln]:
                continue
            i = lo + ln
            steps[ln] += 1
            kk = steps[ln]
            xi[0] = r[ln]
            xi[1] = rd[ln]
            xi[2] = th[ln]
            xi[3] = thd[ln]
            if use_noise:
                nrow[0] = noise[i, kk % ring, 0]
                nrow[1] = noise[i, kk % ring, 1]
            measure(xi, nrow, ps[i], yi, kk * dt)
            ym[ln, 0] = yi[0]
            ym[ln, 1] = yi[1]
            xh[ln, 0] = yi[0]
            xh[ln, 1] = xi[1]
            xh[ln, 2] = yi[1]
            xh[ln, 3] = xi[3]
            finite = True
            for j in range(4):
                if not math.isfinite(xi[j]):
                    finite = False
            if not finite or abs(xi[2]) >= limit_angle or abs(xi[0]) >= rmax[ln]:
                ended[ln] = True
            elif kk >= n_samples:
                cut[ln] = True
            if ended[ln] or cut[ln]:
                alive[ln] = False
                _finish_lane(
                    i,
                    ln,
                    xi,
                    r,
                    rd,
                    th,
                    thd,
                    a,
                    x,
                    act,
                    x_hat,
                    y,
                    prev,
                    k,
                    ri,
                    pending,
                    refs,
                    steps,
                    xh,
                    ym,
                    ref_t,
                    ref_rows,
                    cost,
                    ended,
                    cut,
                    na,
                    cfg,
                    out,
                )
    for ln in range(n):
        if alive[ln]:
            _finish_lane(
                lo + ln,
                ln,
                xi,
                r,
                rd,
                th,
                thd,
                a,
                x,
                act,
                x_hat,
                y,
                prev,
                k,
                ri,
                pending,
                refs,
                steps,
                xh,
                ym,
                ref_t,
                ref_rows,
                cost,
                ended,
                cut,
                na,
                cfg,
                out,
            )


@njit(cache=True, inline="always")
def _finish_lane(
    i,
    ln,
    xi,
    r,
    rd,
    th,
    thd,
    a,
    x,
    act,
    x_hat,
    y,
    prev,
    k,
    ri,
    pending,
    refs,
    steps,
    xh,
    ym,
    ref_t,
    ref_rows,
    cost,
    ended,
    cut,
    na,
    cfg,
    out,
):
    """Write lane ``ln``'s step results back into env ``i``'s rows (as _step_block's tail)."""
    obs, reward, term, trunc = out
    dt = cfg[ENV.dt]
    rr = _ref_row(ref_t, i, refs[ln], steps[ln] * dt)
    xi[0] = r[ln]
    xi[1] = rd[ln]
    xi[2] = th[ln]
    xi[3] = thd[ln]
    for j in range(na):
        prev[i, j] = min(max(a[i, j], -1.0), 1.0)
    inside = _observe(i, xi, xh[ln], ym[ln], ref_rows[i, rr], prev, na, cfg, obs)
    terminated = ended[ln] or not inside
    reward[i] = -cost[ln] - (cfg[ENV.penalty] if terminated else 0.0)
    term[i] = terminated
    trunc[i] = cut[ln] and not terminated
    k[i] = steps[ln]
    ri[i] = rr
    for j in range(4):
        x[i, j] = xi[j]
        x_hat[i, j] = xh[ln, j]
    for j in range(N_MEAS):
        y[i, j] = ym[ln, j]
    act[i, ACT.pending] = pending[ln]


@njit(cache=True, parallel=True)
def _step_parallel(a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out):
    # Tuples are unpacked outside the parallel loop and rebuilt inside (as rollout.batch does):
    # numba's parfor lowering mishandles tuple arguments used directly in the loop body.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    n = x.shape[0]
    blocks = -(-n // BLOCK)
    lanes = cfg[ENV.lanes] != 0.0
    for b in prange(blocks):
        lo = b * BLOCK
        hi = min(n, lo + BLOCK)
        tables_b = (pp, pa, ps, pw)
        sched_b = (ref_t, ref_rows, dist_t, dist_v)
        out_b = (obs, reward, term, trunc)
        if lanes:
            _step_lanes(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables_b, noise, p_noise,
                        sched_b, cfg, out_b)  # fmt: skip
        else:
            _step_block(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables_b, noise, p_noise,
                        sched_b, cfg, out_b)  # fmt: skip


def step_all(parallel, *args):
    """Step every environment once (the arguments of :func:`_step_block` after ``lo, hi``).

    ``parallel`` spreads blocks of :data:`BLOCK` environments over the cores; a single
    environment runs the block directly (no thread launch).
    """
    if parallel:
        _step_parallel(*args)
    elif args[-2][ENV.lanes] != 0.0:
        _step_lanes(0, args[1].shape[0], *args)
    else:
        _step_block(0, args[1].shape[0], *args)
