"""Named tolerances for the test suite, each with the reason for its size."""

SYMBOLIC_RTOL = 1e-12
"""Compiled Eq. (3) against the sympy Lagrangian: both are a few dozen flops in double precision."""
SYMBOLIC_ATOL = 1e-12
"""Absolute floor for accelerations that vanish at symmetric states [SI]."""

FD_STEP = 1e-6
"""Central-difference step for Jacobian checks: balances truncation (h²) and round-off (eps/h)."""
FD_RTOL = 1e-6
"""Central differences at h = 1e-6 are good to about 1e-8 relative; 1e-6 leaves margin."""
FD_ATOL = 1e-7
"""Absolute floor for Jacobian entries that are zero."""

EQUILIBRIUM_RESIDUAL = 1e-12
"""Torque residual [N·m] at a computed equilibrium: brentq solves to a few ulps of θ."""

ROUNDOFF_RTOL = 1e-10
"""Sampled-data vs exact ZOH discretisation: RK4 at 0.1 ms on a 10 rad/s plant errs ~1e-15 per
step; over 2000 steps round-off accumulates to ~1e-12, so 1e-10 is round-off level with margin."""
ROUNDOFF_ATOL = 1e-13
"""Absolute floor for states near zero [SI]."""

RK4_ORDER_MIN = 3.8
"""Fitted convergence order of RK4 must be close to its theoretical 4."""
RK4_ORDER_MAX = 4.3
"""... and not suspiciously above it (that would mean the test is not measuring truncation)."""

ENERGY_DRIFT_REL = 1e-9
"""Relative energy drift of the free rigid plant over 10 s at the default 0.1 ms sub-step (RK4
error per step ~ (ωh)^5 with ωh ~ 1e-3)."""

# -- pneumatic rig (issue 4) -------------------------------------------------------------------
FLOW_CONTINUITY_RTOL = 1e-6
"""ISO 6358 choked/subsonic (and subsonic/laminar) branches at their junction, probed 1e-9 away:
the flow's slope there is finite, so the jump is ~1e-9 relative; 1e-6 leaves margin."""
PRESSURE_BOUND_PA = 1.0
"""How far [Pa] a chamber may stray outside [atmospheric, supply]: RK4 overshoot of an
exponential approach at 0.1 ms sub-steps is far below 1 Pa on a 1e5 Pa scale."""
CLOSED_CHAMBER_RTOL = 1e-7
"""p·V^α of a closed chamber over 1 s of motion: RK4 truncation at 0.1 ms on a smooth motion."""
FORCE_HOLD_RTOL = 1e-3
"""Relative change of the cylinder force over 0.5 s with valves closed and no leakage while the
cart rests against a stop (sub-mm penetration changes the volumes by <1e-3)."""
PRESLIDING_MAX = 5e-4
"""Largest cart displacement [m] at 0.9 of breakaway: LuGre pre-sliding is
x = −(F_s/σ0) ln(1 − F/F_s) = 0.23 mm at σ0 = 1500 N/m, F_s = 0.15 N; 0.5 mm leaves margin for the
Stribeck dip, a slide would be centimetres."""
STOP_PENETRATION_MAX = 0.01
"""Deepest end-stop penetration [m] at 1 m/s into a 1e5 N/m stop: v·sqrt(M/k) ~ 2 mm; 10 mm would
mean the contact let the cart through."""
ENERGY_GAIN_MAX = 1e-9
"""Relative energy the end-stop contact may appear to add (round-off of the energy sum only)."""
SUBSTEP_CONVERGENCE_ORDER_MIN = 1.5
"""Observed convergence order of the pneumatic rig in n_sub: RK4 is 4th order on smooth parts, the
dead-band and LuGre kinks lower it; below 1.5 would mean the sub-step is not resolving them."""
SUBSTEP_ACCURACY_PA = 10.0
"""Chamber pressure accuracy [Pa] (of ~5e5) the stated n_sub must reach against a 16x finer
reference: 10 Pa is 2 mN of cylinder force, 1 % of the smallest holding force (0.17 N)."""

# --- controllers (issue 3) ---
RICCATI_RESIDUAL = 1e-8
"""Largest entry of the CARE/DARE residual: scipy's Schur solvers reach ~1e-10 on entries of
size ~1e3 (P scales with Q = diag(100, ...)), so 1e-8 is round-off with margin."""
GAIN_RTOL = 1e-9
"""Our LQR gain against the scipy.linalg oracle computed the textbook way: same solver, so only
the K = R⁻¹BᵀP product can differ, by a few ulps."""
POLE_ATOL = 1e-6
"""Placed poles against the targets [1/s]: Ackermann on a 4-state plant with a condition number
~1e4 loses about 8 digits of 15."""
PAPER_GAIN_RTOL = 0.01
"""The paper prints its gains to three significant digits and its Q not at all; docs/model.md's
Q ≈ diag(27.1, 0.108, 0, 0) (itself rounded) reproduces them to about 0.4 %."""
MASS_BALANCE_RTOL = 1e-4
"""Chamber mass change against the trapezoid integral of the valve's mass flow, sampled at 0.1 ms:
the flows vary on a ~20 ms scale, so the quadrature error is ~(0.1/20)^2/12 ~ 2e-6; 1e-4 margin."""

EQ6_RESIDUAL = 1e-6
"""Eq. (6) residual [N·m] of the nominal transfer, by central differences of the dense DOP853
solution at rtol 1e-10 on a 1 ms grid: the difference quotient errs ~h²·θ⁗ ~ 1e-7."""
TRANSFER_END = 1e-9
"""How close [rad, rad/s] the shooting puts θ*, θ̇* on the final equilibrium (root xtol 1e-12)."""
OFFSET_REMOVED = 1e-6
"""A steady-state error [m] below 1 µm counts as removed (the acceptance threshold of findings)."""

# --- real-time runtime (issue 6) ---
SAFE_STATE_PERIODS = 2
"""Acceptance (issue 6): a fault ends in the safe state within 2 periods of its detection."""
KILL_LOSS_S = 1.0
"""Acceptance (issue 6): after kill -9 everything up to the last second of the run is on disk."""
TEST_MAX_LATENESS_S = 0.25
"""Watchdog limit in functional tests: generous, so a busy shared machine cannot trip it; the
latency-spike test uses a spike well above it."""

LAB_MIN_UPDATE_RATE = 40.0
"""Web lab: telemetry messages and chart redraws per second in the browser (issue 7's floor; the
server sends 50/s, so 40 leaves room for a busy 2-core machine)."""
LAB_MIN_REDRAW_RATE = 20.0
"""Web lab: chart redraws per second. They follow Chromium's animation frames (60/s when idle),
which a loaded 2-core machine starves first (39.5/s seen at load average 7); 20/s still shows a
live chart, and a chart that stopped redrawing fails."""
LAB_RESPONSE_THETA_DEG = 0.05
"""A 0.3 N·m load-torque step deflects the seesaw about 1.9° quasi-statically (0.3 / k); 0.05°
is far above round-off and far below the response, so the test sees a response, not noise."""

STREAMING_METRICS_RTOL = 1e-9
"""In-kernel streaming sums vs NumPy's pairwise sums over 10^3-10^4 samples: round-off ~1e-13."""
STREAMING_METRICS_ATOL = 1e-12
"""Absolute floor for metrics near zero (steady-state errors) [SI]."""
FAST_SINCOS_ATOL = 5e-16
"""The fast kernel's polynomial sin/cos vs libm on |x| < 2: fdlibm's polynomials are within 1 ulp
and the three-part pi/2 reduction adds none; 5e-16 is ~2 ulp of values of magnitude <= 1."""
FAST_KERNEL_RTOL = 1e-9
"""Fast vs exact batch kernel metrics: ulp-level differences per sin/cos and FMA contraction, fed
through a stable closed loop for 2e3-1e4 samples, stay near 1e-12 relative; 1e-9 leaves room
for sums of many terms and still catches any wrong equation (those differ by > 1e-4)."""
FAST_KERNEL_ATOL = 1e-12
"""Absolute floor for fast-kernel metrics near zero (steady-state errors) [SI]."""

LAB_DISTURBANCE_ONSET_RTOL = 1e-3
"""Lab disturbance against simulate(), as a fraction of the response's peak: offline, RK4's last
stage of the interval before t_k already sees a pulse that starts at t_k, the lab's starts at the
sample; the traces then differ by 2e-4 (a torque step) to 6e-4 (a push) of the peak, measured."""
ORPHAN_EXIT_S = 5.0
"""Workers and the resource tracker must be gone this long after kill -9 of their driver: the
kernel's parent-death signal acts at once; 5 s leaves room for a loaded 2-core machine."""
INTERRUPT_STOP_S = 3.0
"""Ctrl-C of montecarlo must end the process within this (issue #12 asks for about a second;
the margin covers process teardown on a loaded 2-core machine)."""
LAB_STEP_TIME_ATOL = 5.5e-3
"""Live step metrics use the streamed samples (every 5th 1 ms sample): a time they find (rise,
settling) is within one stream interval (5 ms) of the full-rate run's, plus round-off."""
LAB_STEP_OVERSHOOT_ATOL = 0.2
"""Overshoot [% of the step] from 5 ms samples vs 1 ms: the peak of a ~1 s response moves by
< 0.1 % of the step between samples 5 ms apart."""
LAB_STEP_SSE_ATOL = 2e-5
"""Steady-state error [m] over whole seesaw periods, 5 ms vs 1 ms sampling of a settled tail."""
# -- modal analysis (issue 17) -----------------------------------------------------------------
EIGEN_RTOL = 1e-10
"""Eigenpairs from LAPACK on a 4x4 matrix with entries of order 1e2: residuals are ~1e-14
relative; 1e-10 leaves margin and still catches a wrong scaling or a swapped component."""
QP_AGREEMENT = 1e-6
"""MPC QP: DAQP (active set: exact on its final active set) against PIQP at 1e-12 (interior
point) on the same problem. The issue asks for 1e-6; on the benchmark's QPs they agree to 1e-8."""
MPC_STEADY_STATE = 1e-4
"""|steady-state r error| [m] after a load torque: the issue's floor of 0.1 mm."""
HELD_FORCE_RTOL = 0.05
"""Mean force the adapter delivers on a held cart: the 40 Pa dead zone of its smoothed dead-band
inverse and 500 Pa of pressure noise (0.1 N) averaged over 0.1 s."""
HELD_FORCE_NOISY_RTOL = 0.08
"""The same with measured pressures in the loop: the noise dithers the spools, and the rig's
chamber answers charging adiabatically while the adapter's inverse is isothermal (n = 1), which
biases the mean by about 5 % (docs/pneumatic.md)."""

# -- identification (issue 15) ------------------------------------------------------------------
REPLAY_ATOL = 1e-12
"""The fit's replay against the simulator's own trace from the same state and inputs [m, rad]: the
same compiled arithmetic, so only the CSV's 17 significant digits separate them."""
RECOVERY_MECHANICS_RTOL = 0.02
"""Issue 15 floor: cart mass, seesaw inertia and spring stiffness within 2 %."""
RECOVERY_VALVE_RTOL = 0.10
"""Issue 15 floor: valve sonic conductance and dead band within 10 %."""
RECOVERY_FRICTION_RTOL = 0.20
"""Issue 15 floor: seal Coulomb friction within 20 %."""
RECOVERY_OFFSET_COUNTS = 1.0
"""Issue 15 floor: sensor offsets within one ADC count of their channel."""
PREDICTION_FIT_MIN = 90.0
"""Issue 15 floor: NRMSE fit [%] of r and θ on a held-out closed-loop run, in simulation."""

# -- Gymnasium environments (issue 14) -----------------------------------------------------------
ENV_SIMULATE_ATOL = 1e-12
"""Issue 14 floor: an env episode with a controller as the policy against ``simulate`` [m, rad,
m/s, rad/s]: the same sample functions; only the action's cmd / limit · limit round-off differs."""
ENV_REWARD_RTOL = 1e-12
"""The kernel's reward against the quadratic cost summed in NumPy from the same samples."""
ENV_FAST_ATOL = 1e-11
"""The envs' ``kernel="fast"`` against ``"exact"`` over 800 random actions [SI observation units]:
its sin/cos are within 2 ulp of libm and FMA contracts the stages (measured 8e-14). Also an
episode of either lane kernel against ``simulate``: the ideal rig's, and the pneumatic rig's
(equal to ``exact`` bit for bit, so within ``ENV_SIMULATE_ATOL`` too)."""

# -- pneumatic state-step speed-up (issue 11) --------------------------------------------------
STEP_REFERENCE_ATOL = {
    "r": 1e-9,
    "r_dot": 1e-8,
    "theta": 1e-9,
    "theta_dot": 1e-8,
    "p_a": 1.0,
    "p_b": 1.0,
    "spool_a": 1e-7,
    "spool_b": 1e-7,
    "p_reg": 1.0,
    "temp_a": 1e-6,
    "temp_b": 1e-6,
    "z_seal": 1e-9,
    "z_pivot": 1e-9,
}
"""How far [SI] a state may move from the code before the state-step was optimised: reciprocals
and shared sub-expressions change the last bits of each stage (1e-16 relative), which RK4 and the
closed loop carry over 1–2 s to far below these (1 nm, 1 nrad, 1 Pa, 1 µK). The spools [1] get
1e-7: they follow the force adapter, which inverts the valve flows and so carries their last-bit
changes into its command (measured 3e-9 on the closed loop)."""
LANE_STEP_RTOL = 1e-10
"""How far each state of :func:`cartseesaw.sim.fast_pneumatic.advance_lanes` may be from
``advance_into``'s, relative to that state's largest magnitude over the lanes, after 0.3 s of open
loop: the lanes differ only by ``exp_poly`` and ``fast_sincos`` (within 2 ulp of libm) and FMA
contraction; measured 4e-13 at most (the stiff bristle), so 1e-10 keeps a 250× margin."""
EXP_POLY_ULP = 1.0
"""Largest error of :func:`cartseesaw.friction.exp_poly` against ``math.exp`` in ulp of the
result on [EXP_MIN, 709] (measured 1.0: Cody-Waite reduction plus a degree-13 polynomial)."""
