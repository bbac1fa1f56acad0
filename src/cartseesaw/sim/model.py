"""The simulated rig: the rigid plant plus its actuator, as one continuous-time model.

This is where the physics modules are composed; it holds no equation of its own beyond the
composition. The full state is ``[r, r_dot, theta, theta_dot, actuator states...]``. The model is
described to the compiled code by three parameter vectors:

- ``pp``, the plant: the seesaw block of :func:`cartseesaw.plant.seesaw_vector`, then a flag and
  the matrices of the linearised plant (``plant = "linear"``);
- ``pa``, the actuator: its kind and its parameters, then the pneumatic block
  (:func:`cartseesaw.pneumatics.pneumatic_vector`) and the friction block
  (:func:`cartseesaw.friction.friction_vector`), present (zeros) whatever the kind;
- ``ps``, the sensors (:func:`cartseesaw.sensors.sensor_vector`).

State layout: the 4 mechanical states, then for ``pneumatic`` the 7 actuator states
``p_a, p_b`` [Pa abs], ``spool_a, spool_b`` [1], ``p_reg`` [Pa abs], ``temp_a, temp_b`` [K]
(:data:`cartseesaw.pneumatics.PNEUMATIC_STATE_NAMES`), then, when any friction is
on, the LuGre bristle states ``z_seal`` [m] and ``z_pivot`` [rad];
``pa[ACTUATOR.friction_index]`` says where the friction states start. Input ``u``: the force
[N] for ``ideal``; the valve and transducer voltages ``[v_a, v_b, v_reg]`` [V] for
``pneumatic``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ..errors import field_error
from ..friction import (
    FRICTION_STATE_NAMES,
    N_FRICTION_PARAMS,
    friction_vector,
    libm_exp,
    pivot_friction,
    seal_friction,
)
from ..layout import declare
from ..params import RigParams
from ..plant import N_MECH, N_SEESAW_PARAMS, CartSeesawPlant, accelerations, seesaw_vector
from ..pneumatics import (
    N_PNEUMATIC_PARAMS,
    N_PNEUMATIC_STATES,
    PN_AREA,
    PNEUMATIC_INPUT_NAMES,
    PNEUMATIC_STATE_NAMES,
    balance_pressure,
    cylinder_force,
    pneumatic_inputs,
    pneumatic_state_rates,
    pneumatic_vector,
)
from ..sensors import sensor_vector

PLANT = declare(
    "PlantVector",
    ("seesaw", N_SEESAW_PARAMS),
    "linear",
    ("lin_a", 16),
    ("lin_b", 4),
    ("lin_bd", 4),
    ("lin_x", 4),
    "lin_u",
)
"""Layout of ``pp``: the seesaw block, then the flag (1.0) and the matrices of the linearised
plant, row-major A, B, the load-torque column, the operating state and force."""
ACTUATOR = declare(
    "ActuatorVector",
    "kind",
    "force_limit",
    "friction_on",
    "friction_index",
    ("pneumatic", N_PNEUMATIC_PARAMS),
    ("friction", N_FRICTION_PARAMS),
)
"""Layout of ``pa``: the actuator kind and force limit [N], whether friction is on and where its
states start in the full state, then the pneumatic and the friction blocks (zeros when unused)."""
N_PLANT_PARAMS = PLANT.size
N_ACTUATOR_PARAMS = ACTUATOR.size
ACTUATOR_IDEAL = 0.0
ACTUATOR_PNEUMATIC = 1.0
I_PA = N_MECH
"""Index of p_a in the full state of a pneumatic rig (p_b, spool_a, spool_b, p_reg, temp_a,
temp_b follow)."""

PLANT_KINDS = ("nonlinear", "linear")


@intrinsic
def as_tuple(typingctx, arr, length):
    """The first ``length`` elements (a compile-time constant) of a 1-d array as a tuple.

    Plain loads, no checks: the caller makes sure the array is that long. (numba's own
    ``to_fixed_tuple`` costs about 0.8 µs for 80 elements, more than a whole sample's physics.)
    """
    if not isinstance(length, types.IntegerLiteral):
        return None
    size = length.literal_value
    tuple_type = types.UniTuple(arr.dtype, size)

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        items = [
            builder.load(
                cgutils.get_item_pointer(
                    context, builder, sig.args[0], ary, [context.get_constant(types.intp, i)]
                )
            )
            for i in range(size)
        ]
        return context.make_tuple(builder, tuple_type, items)

    return tuple_type(arr, length), codegen


@njit(cache=True, inline="always")
def schedule_row(t, times):
    """Row of a piecewise-constant schedule that holds at time ``t`` (−1 before ``times[0]``).

    A schedule of one row (no disturbance: ``times`` is ``[0]``) needs no search.
    """
    if times.size == 1:
        return 0 if t >= times[0] else -1
    return np.searchsorted(times, t, side="right") - 1


@njit(cache=True)
def piecewise(t, times, values, col):
    """Value of column ``col`` of a piecewise-constant schedule at time ``t``."""
    i = schedule_row(t, times)
    if i < 0:
        return 0.0
    return values[i, col]


@njit(cache=True, inline="always")
def disturbance_at(t, times, values):
    """(load torque τ_d [N·m], cart push [N]) of a disturbance schedule at ``t`` (one search)."""
    i = schedule_row(t, times)
    if i < 0:
        return 0.0, 0.0
    return values[i, 0], values[i, 1]


@njit(cache=True, inline="always")
def cart_force(x, u, pa):
    """Actuator force on the cart [N] for state ``x`` and actuator input ``u``.

    ``ideal``: the input force. ``pneumatic``: the cylinder force A (p_A − p_B).
    """
    if pa[ACTUATOR.kind] == ACTUATOR_PNEUMATIC:
        return cylinder_force(x[I_PA], x[I_PA + 1], pa[ACTUATOR.pneumatic + PN_AREA])
    return u[0]


@njit(cache=True, inline="always")
def friction_forces(x, pa):
    """(seal friction [N], pivot friction torque [N·m], ż_seal, ż_pivot) at state ``x``."""
    if pa[ACTUATOR.friction_on] == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    iz = int(pa[ACTUATOR.friction_index])
    f_seal, dz_seal = seal_friction(x[1], x[iz], pa, ACTUATOR.friction)
    t_pivot, dz_pivot = pivot_friction(x[3], x[iz + 1], pa, ACTUATOR.friction)
    return f_seal, t_pivot, dz_seal, dz_pivot


@njit(cache=True, inline="always")
def stage_inputs(u0, u1, u2, pa):
    """The actuator inputs as the stages read them, computed once per sample.

    ``ideal``: the force [N] in the first. ``pneumatic``: the voltages become the two spool
    commands and the transducer's target pressure (:func:`cartseesaw.pneumatics
    .pneumatic_inputs`), which depend on the held input only.
    """
    if pa[ACTUATOR.kind] == ACTUATOR_PNEUMATIC:
        return pneumatic_inputs(u0, u1, u2, pa, ACTUATOR.pneumatic)
    return u0, u1, u2


@njit(cache=True)
def rates_into(x, u0, u1, u2, tau_d, push, pp, pa, dx):
    """Write dx/dt of the full rig state into ``dx``, the disturbance already evaluated.

    ``u0, u1, u2`` are the actuator inputs of :func:`stage_inputs`, ``tau_d`` and
    ``push`` the load torque [N·m] and the cart push [N] at this instant; ``pp`` and ``pa`` the
    parameter vectors of :func:`build_model`. :func:`derivative` calls it; it hands the physics
    the parameter vectors as tuples, because numba counts a reference (an atomic operation) on
    every array argument of an inlined call. (:func:`advance_into` inlines :func:`rates_from`
    once for its four stages and packs the tuples once per sample instead.)
    """
    if pp.size != N_PLANT_PARAMS or pa.size != N_ACTUATOR_PARAMS:
        raise ValueError("rates_into: pp and pa must be the parameter vectors of build_model")
    rates_from(
        x,
        u0,
        u1,
        u2,
        tau_d,
        push,
        as_tuple(pp, N_PLANT_PARAMS),
        as_tuple(pa, N_ACTUATOR_PARAMS),
        dx,
    )


@njit(cache=True, inline="always")
def actuator_rates(x, iz, u0, u1, u2, pa, expf, pneumatic, friction):
    """The actuator's and the friction's part of dx/dt at state ``x``.

    Returns (force on the cart [N] after seal friction, pivot friction torque [N·m], ż_seal,
    ż_pivot, the 7 pneumatic rates as a tuple): zeros for what the rig lacks. ``pneumatic`` and
    ``friction`` say what it has (:func:`rates_from` passes the tests of ``pa``; a lane kernel
    for one kind of rig passes constants, which LLVM folds: a runtime test around these parts
    stops the loop over lanes vectorising). ``iz`` is where the friction states start,
    ``u0, u1, u2`` the inputs of :func:`stage_inputs`, ``expf`` LuGre's exponential
    (:func:`cartseesaw.friction.libm_exp`, or :func:`cartseesaw.friction.exp_poly` over lanes).
    ``x`` and ``pa`` may be arrays or tuples.
    """
    if pneumatic:
        force = cylinder_force(x[I_PA], x[I_PA + 1], pa[ACTUATOR.pneumatic + PN_AREA])
    else:
        force = u0
    t_pivot = 0.0
    dz_seal = 0.0
    dz_pivot = 0.0
    if friction:
        f_seal, dz_seal = seal_friction(x[1], x[iz], pa, ACTUATOR.friction, expf)
        t_pivot, dz_pivot = pivot_friction(x[3], x[iz + 1], pa, ACTUATOR.friction, expf)
        force -= f_seal
    rates = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if pneumatic:
        rates = pneumatic_state_rates(
            x[0], x[1], x[I_PA], x[I_PA + 1], x[I_PA + 2], x[I_PA + 3], x[I_PA + 4],
            x[I_PA + 5], x[I_PA + 6], u0, u1, u2, pa, ACTUATOR.pneumatic,
        )  # fmt: skip
    return force, t_pivot, dz_seal, dz_pivot, rates


@njit(cache=True, inline="always")
def rates_from(x, u0, u1, u2, tau_d, push, pp, pa, dx):
    """Write dx/dt of the full rig state into ``dx``, the disturbance already evaluated.

    ``u0, u1, u2`` are the actuator inputs of :func:`stage_inputs`, ``tau_d`` and
    ``push`` the load torque [N·m] and the cart push [N] at this instant. ``pp`` and ``pa`` may
    be the parameter arrays or the same values as tuples (:func:`rates_into` passes tuples).
    """
    pneumatic = pa[ACTUATOR.kind] == ACTUATOR_PNEUMATIC
    friction = pa[ACTUATOR.friction_on] != 0.0
    iz = int(pa[ACTUATOR.friction_index]) if friction else 0
    force, t_pivot, dz_seal, dz_pivot, rates = actuator_rates(
        x, iz, u0, u1, u2, pa, libm_exp, pneumatic, friction
    )
    if friction:
        tau_d -= t_pivot
        dx[iz] = dz_seal
        dx[iz + 1] = dz_pivot
    if pneumatic:
        for k in range(N_PNEUMATIC_STATES):
            dx[I_PA + k] = rates[k]
    if pp[PLANT.linear] != 0.0:
        for i in range(N_MECH):
            acc = (
                pp[PLANT.lin_b + i] * (force + push - pp[PLANT.lin_u])
                + pp[PLANT.lin_bd + i] * tau_d
            )
            for j in range(N_MECH):
                acc += pp[PLANT.lin_a + 4 * i + j] * (x[j] - pp[PLANT.lin_x + j])
            dx[i] = acc
        return
    r_ddot, theta_ddot = accelerations(x[0], x[1], x[2], x[3], force + push, tau_d, pp)
    dx[0] = x[1]
    dx[1] = r_ddot
    dx[2] = x[3]
    dx[3] = theta_ddot


@njit(cache=True, inline="always")
def held_inputs(u):
    """The actuator input ``u`` as three scalars (zeros past its length)."""
    u1 = u[1] if u.size > 1 else 0.0
    u2 = u[2] if u.size > 2 else 0.0
    return u[0], u1, u2


@njit(cache=True)
def derivative(t, x, u, pp, pa, dist_times, dist_values, dx):
    """Write dx/dt of the full rig state into ``dx``."""
    tau_d, push = disturbance_at(t, dist_times, dist_values)
    u0, u1, u2 = held_inputs(u)
    u0, u1, u2 = stage_inputs(u0, u1, u2, pa)
    rates_into(x, u0, u1, u2, tau_d, push, pp, pa, dx)


@njit(cache=True)
def advance_into(x, u, t0, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs, y):
    """Advance the rig over [t0, t0 + dt) with the input held, by n_sub RK4 steps, into ``y``.

    The work arrays ``k1 … k4``, ``xs`` and the result ``y`` have the state's length; ``y`` may be
    ``x`` itself. Nothing is allocated, so the compiled batch engine calls this in its inner loop.
    The stages are those of :func:`derivative` (:func:`rates_from`), in the same order and the
    same arithmetic; the disturbance is read once per stage time, or once for the whole sample
    when the schedule has a single row (no disturbance).
    """
    if pp.size != N_PLANT_PARAMS or pa.size != N_ACTUATOR_PARAMS:
        raise ValueError("advance_into: pp and pa must be the parameter vectors of build_model")
    n = x.size
    h = dt / n_sub
    u0, u1, u2 = held_inputs(u)
    u0, u1, u2 = stage_inputs(u0, u1, u2, pa)
    steady = dist_times.size == 1 and t0 >= dist_times[0]
    tau1, push1 = disturbance_at(t0, dist_times, dist_values)
    tau2, push2 = tau1, push1
    tau4, push4 = tau1, push1
    ppt = as_tuple(pp, N_PLANT_PARAMS)
    pat = as_tuple(pa, N_ACTUATOR_PARAMS)
    for i in range(n):
        y[i] = x[i]
    for s in range(n_sub):
        t = t0 + s * h
        if not steady:
            tau1, push1 = disturbance_at(t, dist_times, dist_values)
            tau2, push2 = disturbance_at(t + 0.5 * h, dist_times, dist_values)
            tau4, push4 = disturbance_at(t + h, dist_times, dist_values)
        for stage in range(4):
            # One call site of the inlined stage function for the four stages (four copies
            # took LLVM a minute to compile), with the parameter vectors as tuples packed once
            # per sample (packing them at every stage, as rates_into does, cost ~60 ns of a
            # ~190 ns evaluation).
            if stage == 0:
                src, out, tau, push = y, k1, tau1, push1
            else:
                prev = k1 if stage == 1 else (k2 if stage == 2 else k3)
                c = h if stage == 3 else 0.5 * h
                for i in range(n):
                    xs[i] = y[i] + c * prev[i]
                src = xs
                out = k2 if stage == 1 else (k3 if stage == 2 else k4)
                tau, push = (tau4, push4) if stage == 3 else (tau2, push2)
            rates_from(src, u0, u1, u2, tau, push, ppt, pat, out)
        for i in range(n):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def advance(x, u, t0, dt, n_sub, pp, pa, dist_times, dist_values):
    """Advance the rig over one sample [t0, t0 + dt) with the input held, by n_sub RK4 steps."""
    n = x.size
    y = x.copy()
    advance_into(
        x,
        u,
        t0,
        dt,
        n_sub,
        pp,
        pa,
        dist_times,
        dist_values,
        np.empty(n),
        np.empty(n),
        np.empty(n),
        np.empty(n),
        np.empty(n),
        y,
    )
    return y


@dataclass(frozen=True)
class RigModel:
    """A rig ready to simulate: parameter vectors, state layout and input layout."""

    rig: RigParams
    plant_kind: str
    pp: np.ndarray
    pa: np.ndarray
    ps: np.ndarray
    actuator_state_names: tuple[str, ...]
    input_names: tuple[str, ...]

    @property
    def nx(self) -> int:
        """Length of the full state."""
        return N_MECH + len(self.actuator_state_names)

    @property
    def nu(self) -> int:
        """Length of the actuator input."""
        return max(1, len(self.input_names))

    @property
    def plant(self) -> CartSeesawPlant:
        """The rigid plant view of this rig."""
        return CartSeesawPlant(self.rig.seesaw)

    @property
    def is_pneumatic(self) -> bool:
        """Whether the actuator is the pneumatic one."""
        return self.pa[ACTUATOR.kind] == ACTUATOR_PNEUMATIC

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The full initial state for a mechanical initial state ``x0``.

        A pneumatic rig starts pressurised and at rest: the transducer at its steady output,
        spools centred and both chambers at the air temperature and the pressure where the
        closed valves' leakage balances (so the cylinder force is zero). Friction bristles start
        relaxed.
        """
        x = np.asarray(x0, dtype=float).copy()
        if self.nx == N_MECH:
            return x
        full = np.zeros(self.nx)
        full[:N_MECH] = x
        if self.is_pneumatic:
            pn = self.rig.pneumatic
            p_reg = pn.regulated_pressure_abs
            p0 = balance_pressure(pn, p_reg)
            temp = pn.air_temperature
            full[I_PA : I_PA + N_PNEUMATIC_STATES] = (p0, p0, 0.0, 0.0, p_reg, temp, temp)
        return full

    def force_from(self, x: np.ndarray, u: np.ndarray) -> float:
        """The actuator force on the cart [N] (the cylinder force for ``pneumatic``)."""
        return float(cart_force(x, u, self.pa))

    def friction_from(self, x: np.ndarray) -> tuple[float, float]:
        """(seal friction on the cart [N], pivot friction torque [N·m]), opposing motion."""
        f_seal, t_pivot, _, _ = friction_forces(x, self.pa)
        return float(f_seal), float(t_pivot)


def build_model(rig: RigParams, plant: str = "nonlinear", linearize_at: float = 0.0) -> RigModel:
    """Compose the simulated rig for ``rig``.

    Parameters
    ----------
    rig : RigParams
        The rig configuration.
    plant : {"nonlinear", "linear"}
        ``linear`` replaces Eq. (3) by its linearisation at the equilibrium for ``linearize_at``.
    linearize_at : float
        Operating point r* [m] of the linear plant.
    """
    if plant not in PLANT_KINDS:
        raise field_error("plant", plant, f"one of {', '.join(PLANT_KINDS)}")
    pp = np.zeros(PLANT.size)
    pp[:N_SEESAW_PARAMS] = seesaw_vector(rig.seesaw)
    if plant == "linear":
        view = CartSeesawPlant(rig.seesaw)
        eq = view.equilibrium(linearize_at)
        a, b = view.jacobian(eq.state(), eq.tau)
        pp[PLANT.linear] = 1.0
        pp[PLANT.lin_a : PLANT.lin_a + 16] = a.ravel()
        pp[PLANT.lin_b : PLANT.lin_b + 4] = b
        pp[PLANT.lin_bd + 3] = 1.0 / (rig.seesaw.seesaw_inertia + rig.seesaw.cart_mass * eq.r**2)
        pp[PLANT.lin_x : PLANT.lin_x + 4] = eq.state()
        pp[PLANT.lin_u] = eq.tau
    pa = np.zeros(ACTUATOR.size)
    pneumatic = rig.actuator.kind == "pneumatic"
    pa[ACTUATOR.kind] = ACTUATOR_PNEUMATIC if pneumatic else ACTUATOR_IDEAL
    pa[ACTUATOR.force_limit] = rig.actuator.force_limit
    pa[ACTUATOR.pneumatic : ACTUATOR.friction] = pneumatic_vector(
        rig.pneumatic, rig.seesaw.half_stroke
    )
    pa[ACTUATOR.friction :] = friction_vector(rig.friction)
    names: tuple[str, ...] = PNEUMATIC_STATE_NAMES if pneumatic else ()
    if rig.friction.enabled:
        pa[ACTUATOR.friction_on] = 1.0
        pa[ACTUATOR.friction_index] = N_MECH + len(names)
        names = names + FRICTION_STATE_NAMES
    return RigModel(
        rig=rig,
        plant_kind=plant,
        pp=pp,
        pa=pa,
        ps=sensor_vector(rig.sensors),
        actuator_state_names=names,
        input_names=PNEUMATIC_INPUT_NAMES if pneumatic else (),
    )
