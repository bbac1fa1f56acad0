"""The pneumatic vector env's lane path: blocks of environments advance their rigs together.

:func:`_step_pneumatic_lanes` (``kernel="fast"`` on the pneumatic rig, the default there) runs the
sample of :func:`cartseesaw.envs.kernel._step_block` with one change: the rig's state-step. Each
environment's command path, reward term, measurement, estimate, episode ends and observation are
the same per-env functions (:func:`~cartseesaw.envs.kernel.command`,
:func:`~cartseesaw.envs.kernel.drive`, :func:`~cartseesaw.envs.kernel.sense`,
:func:`~cartseesaw.envs.kernel.finish`); then the :data:`PNEUMATIC_LANES` environments of a block,
which share one rig, advance over the sample in one call of
:func:`cartseesaw.sim.fast_pneumatic.rk4_lanes` in the arithmetic of ``advance_into`` (libm's
``exp``, no FMA contraction), so the lane path equals the per-env one bit for bit.

It covers the rig :func:`~cartseesaw.sim.fast_pneumatic.advance_lanes` covers (the pneumatic
actuator with friction on the nonlinear plant), one rig for all environments (no domain
randomisation) and no disturbance (the ``stabilise`` and ``track`` tasks): the load task gives
every environment its own load schedule, which ``advance_lanes`` (one schedule, one clock for
the block) cannot take. Elsewhere the vector env takes the per-env path
(:func:`cartseesaw.envs.core.lanes_unsupported` says why); a block whose environments do not
share a rig row falls back to it here too.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..plant import SEESAW
from ..sensors import N_MEAS, N_NOISE
from ..sim.fast import seesaw_tuple
from ..sim.fast_pneumatic import rk4_lanes
from ..sim.model import N_ACTUATOR_PARAMS, as_tuple, stage_inputs
from ..sim.sample import N_INPUTS_MAX, WIRE
from . import kernel
from .kernel import ENV, _ref_row, _step_block, command, drive, finish, sense

PNEUMATIC_LANES = 32
"""Environments one call of ``rk4_lanes`` advances (its work tables, 6 × 13 × 32 doubles,
stay in the L1 cache)."""
LANES_PNEUMATIC = 2.0
"""``cfg[ENV.lanes]`` of this path (1.0 is the ideal rig's lane kernel, 0.0 the per-env one)."""


@njit(cache=True)
def _step_pneumatic_lanes(
    lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # The arguments and results of _step_block. A lane that ends inside an action repeat is
    # written back then and left out of the later samples' per-env work (rk4_lanes still
    # moves its column, which nothing reads again).
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    if dist_t.shape[1] > 1:  # a load schedule per env: the per-env path
        return _step_block(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise,
                           p_noise, sched, cfg, out)  # fmt: skip
    L = PNEUMATIC_LANES
    nx = x.shape[1]
    s = np.zeros((nx, L))
    w = np.zeros((3, L))
    work = np.empty((5, nx, L))
    xh_l = np.zeros((L, 4))
    y_l = np.zeros((L, N_MEAS))
    cmds = np.zeros((3, L))
    cost = np.zeros(L)
    steps = np.zeros(L, dtype=np.int64)
    refs = np.zeros(L, dtype=np.int64)
    alive = np.zeros(L, dtype=np.bool_)
    ended = np.zeros(L, dtype=np.bool_)
    cut = np.zeros(L, dtype=np.bool_)
    xi = np.empty(nx)
    acti = np.empty(act.shape[1])
    u = np.zeros(N_INPUTS_MAX)
    yi = np.zeros(N_MEAS)
    xh = np.zeros(4)
    work8 = np.zeros(8)
    nrow = np.zeros(N_NOISE)
    prow = np.zeros(2)
    ppi = np.empty(pp.shape[1])
    pai = np.empty(pa.shape[1])
    psi = np.empty(ps.shape[1])
    pwi = np.empty(pw.shape[1])
    q = pwi[WIRE.adapter :]
    dti = np.zeros(1)
    dvi = np.zeros((1, 2))
    loaded = -1
    n_done = 0
    dt = cfg[ENV.dt]
    n_sub = int(cfg[ENV.n_sub])
    repeat = int(cfg[ENV.repeat])
    valves = cfg[ENV.valves] != 0.0
    for b0 in range(lo, hi, L):
        nl = min(L, hi - b0)
        shared = True
        for ln in range(1, nl):
            shared = shared and rows[b0 + ln] == rows[b0]
        if not shared:
            n_done += _step_block(b0, b0 + nl, a, x, act, x_hat, y, prev, k, ri, rows, tables,
                                  noise, p_noise, sched, cfg, out)  # fmt: skip
            continue
        if rows[b0] != loaded:
            for j in range(ppi.size):
                ppi[j] = pp[b0, j]
            for j in range(pai.size):
                pai[j] = pa[b0, j]
            for j in range(psi.size):
                psi[j] = ps[b0, j]
            for j in range(pwi.size):
                pwi[j] = pw[b0, j]
            loaded = rows[b0]
        half = ppi[SEESAW.half_stroke]
        for ln in range(L):
            i = b0 + min(ln, nl - 1)  # lanes past the envs advance a copy of the last one
            for j in range(nx):
                s[j, ln] = x[i, j]
            for j in range(4):
                xh_l[ln, j] = x_hat[i, j]
            cmds[0, ln], cmds[1, ln], cmds[2, ln] = command(
                a, i, valves, cfg[ENV.v_max], pwi[WIRE.force_limit]
            )
            steps[ln] = k[i]
            refs[ln] = ri[i]
            cost[ln] = 0.0
            alive[ln] = ln < nl
            ended[ln] = False
            cut[ln] = False
        for _ in range(repeat):
            # the command path per env, then its inputs as rk4_lanes' stages read them
            for ln in range(nl):
                if not alive[ln]:
                    continue
                i = b0 + ln
                kk = steps[ln]
                refs[ln] = _ref_row(ref_t, i, refs[ln], kk * dt)
                for j in range(nx):
                    xi[j] = s[j, ln]
                for j in range(acti.size):
                    acti[j] = act[i, j]
                for j in range(4):
                    xh[j] = xh_l[ln, j]
                cmd3 = (cmds[0, ln], cmds[1, ln], cmds[2, ln])
                force, c = drive(i, kk, refs[ln], cmd3, xi, xh, acti, u, work8, prow, p_noise,
                                 psi, pai, pwi, q, ref_rows, cfg)  # fmt: skip
                cost[ln] += c
                for j in range(acti.size):
                    act[i, j] = acti[j]
                w[0, ln], w[1, ln], w[2, ln] = stage_inputs(u[0], u[1], u[2], pai)
            # advance_into's doubles (libm exp, no FMA: this function does not contract), so the
            # lane path equals the per-env one bit for bit; the rig is the one advance_lanes
            # checks, which lanes_unsupported (envs.core) made sure of before picking this path
            rk4_lanes(s, w, 0.0, dt, n_sub, as_tuple(pai, N_ACTUATOR_PARAMS), seesaw_tuple(ppi),
                      False, dti, dvi, False, work)  # fmt: skip
            # the measurement, estimate and episode ends per env
            n_live = 0
            for ln in range(nl):
                if not alive[ln]:
                    continue
                i = b0 + ln
                steps[ln] += 1
                for j in range(nx):
                    xi[j] = s[j, ln]
                for j in range(4):
                    xh[j] = xh_l[ln, j]
                terminated, truncated = sense(i, steps[ln], xi, nrow, noise, psi, yi, xh, half,
                                              cfg)  # fmt: skip
                for j in range(4):
                    xh_l[ln, j] = xh[j]
                for j in range(N_MEAS):
                    y_l[ln, j] = yi[j]
                if terminated or truncated:
                    ended[ln] = terminated
                    cut[ln] = truncated
                    alive[ln] = False
                    for j in range(nx):  # its final state, before rk4_lanes moves it on
                        x[i, j] = xi[j]
                else:
                    n_live += 1
            if n_live == 0:
                break
        for ln in range(nl):
            i = b0 + ln
            if alive[ln]:
                for j in range(nx):
                    x[i, j] = s[j, ln]
            for j in range(nx):
                xi[j] = x[i, j]
            for j in range(4):
                xh[j] = xh_l[ln, j]
            for j in range(N_MEAS):
                yi[j] = y_l[ln, j]
            rr, done = finish(i, a, steps[ln], refs[ln], cost[ln], ended[ln], cut[ln], xi, xh,
                              yi, prev, ref_t, ref_rows, cfg, out)  # fmt: skip
            n_done += 1 if done else 0
            k[i] = steps[ln]
            ri[i] = rr
            for j in range(4):
                x_hat[i, j] = xh[j]
            for j in range(N_MEAS):
                y[i, j] = yi[j]
    return n_done


@njit(cache=True, parallel=True)
def _step_parallel_lanes(
    a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # kernel._step_parallel's chunks of envs over numba's threads (tuples rebuilt inside the
    # loop, as there), each chunk a run of lane blocks
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    n = x.shape[0]
    size = PNEUMATIC_LANES * max(1, int(cfg[ENV.chunk]))
    chunks = -(-n // size)
    n_done = 0
    for b in prange(chunks):
        lo = b * size
        hi = min(n, lo + size)
        tables_b = (pp, pa, ps, pw)
        sched_b = (ref_t, ref_rows, dist_t, dist_v)
        out_b = (obs, reward, term, trunc)
        n_done += _step_pneumatic_lanes(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows,
                                        tables_b, noise, p_noise, sched_b, cfg, out_b)  # fmt: skip
    return n_done


def step_all(parallel, *args):
    """:func:`cartseesaw.envs.kernel.step_all`, with this module's path where ``cfg`` names it."""
    if args[-2][ENV.lanes] != LANES_PNEUMATIC:
        return kernel.step_all(parallel, *args)
    if parallel:
        return _step_parallel_lanes(*args)
    return _step_pneumatic_lanes(0, args[1].shape[0], *args)
