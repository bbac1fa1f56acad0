"""The pneumatic rig's state-step over lanes: RK4 for a block of rollouts at once.

A building block for lane kernels of the pneumatic rig (a fast ``simulate_batch`` and vector env,
issue 14): :func:`advance_lanes` advances a block of rigs, each a column of a structure-of-arrays
state table, over one sample with the input held, by the RK4 stages of
:func:`cartseesaw.sim.model.advance_into`. Each stage is a loop over the lanes that inlines the
same composition as the scalar path (:func:`cartseesaw.sim.model.actuator_rates` with the rig's
kind given as constants, which LLVM folds), the same
:func:`cartseesaw.plant.eq3_accelerations` (through :func:`cartseesaw.sim.fast.acc_lane` and its
polynomial sin/cos) and LuGre with :func:`cartseesaw.friction.exp_poly`. It differs from
``advance_into`` only by those two functions (within 2 ulp of libm) and FMA contraction.

It covers the pneumatic actuator with friction on the nonlinear plant (13 states), the rig of
the ``pneumatic`` preset, one rig per block of lanes. :func:`rk4_lanes` is its RK4 on packed
parameters, with the seesaw's per lane if wanted: the batch kernel
(:mod:`cartseesaw.sim.fast_pneumatic_batch`) calls it with libm's ``exp`` and no contraction,
equal to ``advance_into`` bit for bit. The stage loop vectorises (AVX2) once LLVM may emit the
runtime alias checks it needs (:data:`VECTORIZE_MEMORY_CHECKS`).
"""

from __future__ import annotations

import llvmlite.binding as llvm  # type: ignore[import-untyped]
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from ..friction import exp_poly, libm_exp
from ..pneumatics import N_PNEUMATIC_STATES
from .fast import N_SEESAW_LANE, acc_lane, load_at, seesaw_tuple
from .model import (
    ACTUATOR,
    ACTUATOR_PNEUMATIC,
    I_PA,
    N_ACTUATOR_PARAMS,
    N_PLANT_PARAMS,
    PLANT,
    actuator_rates,
    as_tuple,
)

VECTORIZE_MEMORY_CHECKS = 4096
"""LLVM's limit on the runtime alias checks the loop vectoriser may emit for one loop.

A stage's loop over lanes reads 16 rows of two tables and writes 13 rows of a third, each row
a pointer of its own (the row stride is a runtime value), so vectorising it needs over 128
pairwise checks, LLVM's default (``-vectorize-memory-check-threshold``): it then leaves the
loop scalar ("loop not vectorized: too many memory checks needed", seen with
``-pass-remarks-analysis=loop-vectorize``). Raised for the process when this module is
imported, before numba compiles a lane kernel. The vectorised loop gives the same doubles as
the scalar one (no reassociation; ``math.exp`` is ``llvm.exp``, which becomes four calls of
libm's ``exp``).
"""
llvm.set_option("", f"-vectorize-memory-check-threshold={VECTORIZE_MEMORY_CHECKS}")

N_STATES = I_PA + N_PNEUMATIC_STATES + 2
"""States of a lane: the mechanical 4, the pneumatic 7, the two bristles."""


@intrinsic
def column_tuple(typingctx, arr, col, length):
    """Rows 0 … ``length``−1 (a compile-time constant) of column ``col`` of a 2-d array, a tuple.

    Plain loads, no checks (like :func:`cartseesaw.sim.model.as_tuple`): a lane's state from a
    structure-of-arrays table without a view.
    """
    if not isinstance(length, types.IntegerLiteral) or arr.ndim != 2:
        return None
    size = length.literal_value
    tuple_type = types.UniTuple(arr.dtype, size)

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        j = args[1]
        items = [
            builder.load(
                cgutils.get_item_pointer(
                    context, builder, sig.args[0], ary, [context.get_constant(types.intp, i), j]
                )
            )
            for i in range(size)
        ]
        return context.make_tuple(builder, tuple_type, items)

    return tuple_type(arr, col, length), codegen


def seesaw_at(seesaw, ln):
    """Lane ``ln``'s seesaw parameters as :func:`cartseesaw.sim.fast.acc_lane` takes them.

    ``seesaw`` is one tuple shared by all lanes (:func:`seesaw_tuple`) or a table
    (:data:`N_SEESAW_LANE`, L) of one column per lane (:func:`seesaw_columns`).
    """


@overload(seesaw_at, inline="always")
def _seesaw_at(seesaw, ln):
    if isinstance(seesaw, types.BaseTuple):
        return lambda seesaw, ln: seesaw
    return lambda seesaw, ln: column_tuple(seesaw, ln, N_SEESAW_LANE)


@njit(cache=True, inline="always")
def seesaw_columns(pp, table, ln):
    """Write :func:`seesaw_tuple` of ``pp`` into column ``ln`` of ``table`` (10, L)."""
    p = seesaw_tuple(pp)
    for j in range(N_SEESAW_LANE):
        table[j, ln] = p[j]


@njit(cache=True, inline="always")
def _stage(s, w, pat, seesaw, expf, tau, push, d):
    """dx/dt of every lane of the state table ``s`` into ``d`` (one RK4 stage).

    ``seesaw``: one tuple for all lanes or a per-lane table (:func:`seesaw_at`); ``expf``
    LuGre's exponential. Inlined into :func:`stage_exact` and :func:`stage_fma`, functions of
    their own: inlined into the RK4, where the tables it reads and writes are picked per
    stage, LLVM cannot bound its accesses and leaves the loop scalar.
    """
    for ln in range(s.shape[1]):
        xt = column_tuple(s, ln, N_STATES)
        force, t_pivot, dz_seal, dz_pivot, rates = actuator_rates(
            xt, N_STATES - 2, w[0, ln], w[1, ln], w[2, ln], pat, expf, True, True
        )
        r_ddot, theta_ddot = acc_lane(
            xt[0], xt[1], xt[2], xt[3], force + push, tau - t_pivot, seesaw_at(seesaw, ln)
        )
        d[0, ln] = xt[1]
        d[1, ln] = r_ddot
        d[2, ln] = xt[3]
        d[3, ln] = theta_ddot
        d[4, ln] = rates[0]
        d[5, ln] = rates[1]
        d[6, ln] = rates[2]
        d[7, ln] = rates[3]
        d[8, ln] = rates[4]
        d[9, ln] = rates[5]
        d[10, ln] = rates[6]
        d[11, ln] = dz_seal
        d[12, ln] = dz_pivot


@njit(cache=True, error_model="numpy")
def stage_exact(s, w, pat, seesaw, tau, push, d):
    """:func:`_stage` in IEEE arithmetic as written with libm's ``exp``: the scalar doubles."""
    _stage(s, w, pat, seesaw, libm_exp, tau, push, d)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def stage_fma(s, w, pat, seesaw, tau, push, d):
    """:func:`_stage` with ``exp_poly`` and multiply-adds contracted (:func:`advance_lanes`)."""
    _stage(s, w, pat, seesaw, exp_poly, tau, push, d)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def advance_lanes(x, w, t0, dt, n_sub, pp, pa, dist_times, dist_values, has_dist, work):
    """Advance every lane of ``x`` (:data:`N_STATES`, L) in place over [t0, t0 + dt).

    The lanes share one rig (``pp``, ``pa`` of :func:`cartseesaw.sim.model.build_model`: the
    pneumatic actuator with friction on the nonlinear plant) and the disturbance schedule
    (``has_dist`` False: none); ``w`` (3, L) holds each lane's inputs as
    :func:`cartseesaw.sim.model.stage_inputs` gives them, held over the sample. ``work`` is
    scratch of shape (5, :data:`N_STATES`, L). The stages and the update are those of
    ``advance_into``. (Parameters per lane, loaded as columns of a table at every stage, cost
    most of the gain: 1.1× instead of 1.7× over ``advance_into``.)
    """
    if pp.size != N_PLANT_PARAMS or pa.size != N_ACTUATOR_PARAMS or x.shape[0] != N_STATES:
        raise ValueError("advance_lanes: the pneumatic rig's vectors and 13 state rows")
    if pa[ACTUATOR.kind] != ACTUATOR_PNEUMATIC or pa[ACTUATOR.friction_on] == 0.0:
        raise ValueError("advance_lanes covers the pneumatic actuator with friction")
    if pp[PLANT.linear] != 0.0:
        raise ValueError("advance_lanes covers the nonlinear plant")
    rk4_lanes(
        x, w, t0, dt, n_sub, as_tuple(pa, N_ACTUATOR_PARAMS), seesaw_tuple(pp), True,
        dist_times, dist_values, has_dist, work,
    )  # fmt: skip


@njit(cache=True, inline="always")
def rk4_lanes(x, w, t0, dt, n_sub, pat, seesaw, fma, dist_times, dist_values, has_dist, work):
    """The RK4 of :func:`advance_lanes` on a packed rig, without its checks.

    ``pat`` is the actuator vector as a tuple (shared by the lanes), ``seesaw`` one
    :func:`seesaw_tuple` or a per-lane table (:func:`seesaw_columns`), ``fma`` a constant that
    picks the stage (:func:`stage_fma` or :func:`stage_exact`). The caller's rig is the
    pneumatic one with friction on the nonlinear plant. Inlined, so the RK4 combination's
    floating-point flags are the caller's: :func:`advance_lanes` contracts to FMA, the batch
    kernel does not.
    """
    n = x.shape[0]
    lanes = x.shape[1]
    h = dt / n_sub
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    for s in range(n_sub):
        t = t0 + s * h
        tau1, push1 = load_at(t, dist_times, dist_values, has_dist)
        tau2, push2 = load_at(t + 0.5 * h, dist_times, dist_values, has_dist)
        tau4, push4 = load_at(t + h, dist_times, dist_values, has_dist)
        for stage in range(4):
            # one inlined copy of the stage for the four (as advance_into does)
            if stage == 0:
                src, out, tau, push = x, k1, tau1, push1
            else:
                prev = k1 if stage == 1 else (k2 if stage == 2 else k3)
                c = h if stage == 3 else 0.5 * h
                for i in range(n):
                    for ln in range(lanes):
                        xs[i, ln] = x[i, ln] + c * prev[i, ln]
                src = xs
                out = k2 if stage == 1 else (k3 if stage == 2 else k4)
                tau, push = (tau4, push4) if stage == 3 else (tau2, push2)
            if fma:  # a constant: the stages are called as globals, so the callers cache
                stage_fma(src, w, pat, seesaw, tau, push, out)
            else:
                stage_exact(src, w, pat, seesaw, tau, push, out)
        for i in range(n):
            for ln in range(lanes):
                x[i, ln] += h / 6.0 * (k1[i, ln] + 2.0 * k2[i, ln] + 2.0 * k3[i, ln] + k4[i, ln])
