"""The state of N cart-seesaw environments, with no Gymnasium in it: settings, tables, resets.

:class:`EnvCore` holds the structure-of-arrays tables the step kernel
(:func:`cartseesaw.envs.kernel.step_all`) reads and writes, one row per environment, and does
what happens between steps in Python: resets (a rig row of the domain-randomised pool, an initial
state, a noise seed, the task's reference or disturbance schedule, each drawn from the
environment's own generator) and refilling the pages of pre-drawn noise. Both the single env
and the vector env are thin Gymnasium shells around it (:mod:`cartseesaw.envs.cartseesaw_env`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.lqr import DEFAULT_Q, DEFAULT_R
from ..disturbances import Disturbance, Pulse
from ..errors import field_error
from ..params import RigParams, preset, with_overrides
from ..sensors import N_MEAS, N_NOISE
from ..sim.model import ACTUATOR, PLANT, RigModel, build_model
from ..sim.sample import actuation_vector, initial_actuation, reference_schedule, uses_noise
from ..timing import MAX_ABS_ANGLE, Timing, check_initial_state
from ..trajectories import SetPoint, SetPointSequence
from ..units import DEG
from ..variation import draw_values, parse_variation
from .kernel import ENV, NOISE_PAGE, OBS_MODES, REF_COLS, reset_obs
from .kernel_pneumatic import LANES_PNEUMATIC, step_all

TASKS = ("stabilise", "track", "load")
"""Tasks: hold a set point, track a random set-point sequence, reject a load-torque step."""
KERNELS = ("auto", "exact", "fast")
"""``exact``: the engine's sample, equal to ``simulate``; ``fast``: the same sample across lanes of
environments, on the ideal rigid rig (SIMD, the fast batch kernel's sin/cos) and on the pneumatic
rig (the state-step of :func:`~cartseesaw.sim.fast_pneumatic.rk4_lanes`, bit-equal to
``exact``); ``auto``: ``fast`` where it runs, else ``exact``."""
ACTIONS = ("force", "valves")
"""Action kinds: the force command, or (pneumatic rig) the two valve voltages."""
DEFAULT_FORCE_LIMIT = 10.0
"""The action scale [N]: action 1 commands this force (about twice the LQR's peak force from a
5 cm offset; the pneumatic cylinder can give about 90 N at the regulated pressure)."""
DEFAULT_PENALTY = 100.0
"""Reward subtracted once when an episode terminates early: far more than the quadratic cost of
any episode LQR survives from the default starting states, so falling never pays."""
PARALLEL_FROM = 64
"""Vector envs at least this large step in parallel threads (below, thread launch costs more)."""
LANE_CHUNK = 8
"""Lane blocks (of :data:`~cartseesaw.envs.kernel.LANES` envs) one parallel task steps."""


def lanes_unsupported(models: Sequence[RigModel], task: str = "stabilise") -> str:
    """Why the lane kernel cannot run these rigs and this task ('' when it can).

    The ideal rig's (:func:`cartseesaw.envs.kernel._step_lanes`): the ideal actuator on the
    nonlinear rigid plant without friction, any task and pool. The pneumatic rig's
    (:mod:`cartseesaw.envs.kernel_pneumatic`): the pneumatic actuator with friction on the
    nonlinear plant, one rig (no domain randomisation) and no load schedule.
    """
    m = models[0]
    if m.is_pneumatic:
        rigs_ok = all(
            x.is_pneumatic and x.pa[ACTUATOR.friction_on] != 0.0 and x.pp[PLANT.linear] == 0.0
            for x in models
        )
        if not rigs_ok:
            return "on the pneumatic rig it runs the actuator with friction on the nonlinear plant"
        if len(models) > 1:
            return "on the pneumatic rig it runs one rig for all envs (no randomize)"
        if task == "load":
            return "on the pneumatic rig it runs no load schedule (task 'load')"
        return ""
    for m in models:
        if m.nx != 4 or m.is_pneumatic or m.pp[PLANT.linear] != 0.0:
            return "it runs the ideal actuator on the nonlinear rigid plant without friction"
    return ""


@dataclass(frozen=True, slots=True, kw_only=True)
class EnvSettings:
    """What an environment runs; every field is an argument of the Gymnasium constructors.

    Attributes
    ----------
    rig : str or RigParams
        A rig preset name (``paper``, ``pneumatic``) or a rig.
    overrides : mapping
        Flat rig parameter overrides (``with_overrides`` names, unit suffixes allowed).
    randomize : sequence of str
        Domain randomisation, ``montecarlo --vary`` syntax (``cart_mass=10%``,
        ``spring_stiffness=normal:5%``): a pool of ``randomize_pool`` rigs is drawn once from
        ``randomize_seed``, and each reset picks one of them with the environment's generator.
    task : {"stabilise", "track", "load"}
        Hold ``setpoint``; track set points drawn uniformly in ±``setpoint_range`` [m], each held
        ``setpoint_hold`` [s]; or hold ``setpoint`` against a load-torque step of random sign and
        magnitude in [0.5, 1]·``load_torque`` [N·m] starting at a random time in [1 s, T/2].
    duration : float
        The time limit T of an episode [s] (truncation).
    dt, n_sub, delay_steps : float, int or None, int
        The sample period [s], RK4 sub-steps per sample (None: the engine's default, 10) and
        the computation delay (0 or 1).
    action_repeat : int
        Samples each action is held for (one env step is ``action_repeat`` samples).
    observation : {"state", "estimate", "sensors"}
        The true state [r, ṙ, θ, θ̇]; the ideal estimator's estimate (measured positions through
        noise, offsets and ADC, true velocities), what ``simulate``'s controllers see; or the two
        sensor readings [r, θ] only. The set point (r*, θ*) follows, then optionally the action.
    previous_action : bool
        Append the last action to the observation.
    action : {"force", "valves"}
        ``force``: one entry, ±1 is ±``force_limit`` [N]. ``valves`` (pneumatic rig): two entries,
        −1 … 1 is 0 … ``valve_voltage_max`` [V] for valves A and B, bypassing the force adapter.
    force_limit : float
        The action scale and the saturation of the force command [N], finite.
    reward_q, reward_r : sequence of 4 float, float
        Weights of the reward −∫ (x − x*)ᵀQ(x − x*) + R(F − τ*)² dt over each step (the LQR
        controllers' default Q and R).
    termination_penalty : float
        Subtracted from the reward of the step that terminates an episode early.
    angle_limit_deg : float
        The angle ``|θ|`` at which the seesaw counts as fallen over [deg].
    init_r, init_theta_deg : float
        Starting states: r uniform in ±init_r [m], θ in ±init_theta_deg [deg], at rest.
    r_dot_bound, theta_dot_bound : float
        Half-widths of the observation box for the velocities [m/s], [rad/s].
    kernel : {"auto", "exact", "fast"}
        ``exact`` runs the engine's sample (an episode equals ``simulate`` to 1e-12). ``fast``
        (the ideal rig: rigid, no friction; every task, observation and noise setting) runs
        the same sample for lanes of environments at once, each stage a SIMD loop over the
        lanes, with the fast batch kernel's polynomial sin/cos and FMA, as
        ``simulate_batch(kernel="fast")`` does: it agrees with ``exact`` to round-off. On the
        pneumatic rig (with friction, one rig, the ``stabilise`` and ``track`` tasks) ``fast``
        advances blocks of environments through
        :func:`~cartseesaw.sim.fast_pneumatic.rk4_lanes` (vectorised, in the per-env
        arithmetic), every other part of the sample per env as ``exact`` runs it: it equals
        ``exact`` bit for bit.
        ``auto`` (default): ``fast`` where it runs, ``exact`` elsewhere (domain randomisation
        or the load task on the pneumatic rig, a rig with friction and the ideal actuator).
    threads : bool or None
        Step a vector env in numba's threads (True) or in one (False). None (default): the
        exact kernel and the pneumatic rig from :data:`PARALLEL_FROM` environments on, the
        ideal rig's lane kernel in one thread
        (its step costs ~30 ns per env, so a thread launch pays only on idle cores; on a
        shared machine OpenMP's spinning workers made it several times slower, docs/gym.md).
    """

    rig: str | RigParams = "paper"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    randomize: Sequence[str] = ()
    randomize_pool: int = 64
    randomize_seed: int = 0
    task: str = "stabilise"
    setpoint: float = 0.0
    setpoint_range: float = 0.08
    setpoint_hold: float = 2.0
    load_torque: float = 0.1
    duration: float = 10.0
    dt: float = 1e-3
    n_sub: int | None = None
    delay_steps: int = 0
    action_repeat: int = 1
    observation: str = "state"
    previous_action: bool = False
    action: str = "force"
    force_limit: float = DEFAULT_FORCE_LIMIT
    reward_q: Sequence[float] = DEFAULT_Q
    reward_r: float = DEFAULT_R
    termination_penalty: float = DEFAULT_PENALTY
    angle_limit_deg: float = 30.0
    init_r: float = 0.03
    init_theta_deg: float = 2.0
    r_dot_bound: float = 5.0
    theta_dot_bound: float = 10.0
    kernel: str = "auto"
    threads: bool | None = None

    def timing(self) -> Timing:
        """The sample grid; ``n_sub`` None takes the rig's.

        That is :func:`~cartseesaw.timing.default_n_sub`: 1 on the ideal rig, 4 on the
        pneumatic one (docs/pneumatic.md, "Sub-steps per rig").
        """
        timing = Timing(dt=self.dt, n_sub=self.n_sub, delay_steps=self.delay_steps)
        return timing.for_rig(self.base_rig())

    def base_rig(self) -> RigParams:
        """The rig with the overrides applied."""
        rig = preset(self.rig) if isinstance(self.rig, str) else self.rig
        if not isinstance(rig, RigParams):
            raise field_error("rig", rig, "a preset name or a RigParams")
        if not isinstance(self.overrides, Mapping):
            raise field_error("overrides", self.overrides, "a mapping of rig parameter names")
        return with_overrides(rig, dict(self.overrides)) if self.overrides else rig

    def controller_rig(self) -> RigParams:
        """The rig to build a controller for, to drive this env: its force limit is the action's.

        A controller built on it saturates where the env saturates, so as a policy
        (:class:`~cartseesaw.envs.policies.ControllerPolicy`) it gives ``simulate``'s episode.
        """
        return with_overrides(self.base_rig(), {"force_limit": float(self.force_limit)})


def make_settings(settings: Mapping[str, Any]) -> EnvSettings:
    """:class:`EnvSettings` from keyword settings, refusing an unknown name in one line."""
    names = [f.name for f in dataclasses.fields(EnvSettings)]
    for key in settings:
        if key not in names:
            raise field_error(key, settings[key], f"an env setting; valid: {', '.join(names)}")
    return EnvSettings(**settings)


def _number(name: str, value: Any, lo: float = 0.0, *, open_lo: bool = True) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < lo or (open_lo and value == lo):
        bound = "" if lo == -math.inf else f" {'>' if open_lo else '>='} {lo:g}"
        raise field_error(name, value, f"a finite number{bound}")
    return float(value)


def _count(name: str, value: Any, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise field_error(name, value, "an integer >= 1")
    if hi is not None and value > hi:
        raise field_error(name, value, f"an integer from 1 to {hi}")
    return int(value)


def _choice(name: str, value: Any, options: Sequence[str]) -> str:
    if value not in options:
        raise field_error(name, value, f"one of {', '.join(options)}")
    return str(value)


@dataclass(frozen=True, eq=False)
class RigPool:
    """The rigs resets draw from: the nominal one, or a domain-randomised pool, as table rows."""

    models: list[RigModel]
    pp: np.ndarray
    pa: np.ndarray
    ps: np.ndarray
    pw: np.ndarray
    x_rest: np.ndarray
    """Full state of each rig at rest at the origin (pneumatic chambers pressurised)."""
    act0: list[np.ndarray]
    values: dict[str, np.ndarray]
    """The drawn parameter values of the pool, (pool,) per varied name [SI]."""


def build_pool(spec: EnvSettings, timing: Timing) -> RigPool:
    """The rig pool of ``spec``: one rig, or ``randomize_pool`` drawn by the ``--vary`` rules."""
    rig = spec.base_rig()
    texts = [spec.randomize] if isinstance(spec.randomize, str) else list(spec.randomize)
    if not all(isinstance(t, str) for t in texts):
        raise field_error("randomize", spec.randomize, "NAME=SPREAD strings, e.g. cart_mass=10%")
    variations = [parse_variation(text, rig) for text in texts]
    size = _count("randomize_pool", spec.randomize_pool) if variations else 1
    values = draw_values(variations, rig, size, int(spec.randomize_seed)) if variations else {}
    rigs = [with_overrides(rig, {k: float(v[j]) for k, v in values.items()}) for j in range(size)]
    models = [build_model(r) for r in rigs]
    pw = [actuation_vector(m, timing, spec.force_limit) for m in models]
    return RigPool(
        models=models,
        pp=np.stack([m.pp for m in models]),
        pa=np.stack([m.pa for m in models]),
        ps=np.stack([m.ps for m in models]),
        pw=np.stack(pw),
        x_rest=np.stack([m.initial_state(np.zeros(4)) for m in models]),
        act0=[initial_actuation(w) for w in pw],
        values=values,
    )


class EnvCore:
    """N environments' tables, their resets and their step (see the module docstring).

    Parameters
    ----------
    num_envs : int
        Number of environments.
    spec : EnvSettings
        What they run.
    """

    def __init__(self, num_envs: int, spec: EnvSettings) -> None:
        n = self.num_envs = _count("num_envs", num_envs)
        self.settings = spec
        _choice("task", spec.task, TASKS)
        _choice("observation", spec.observation, OBS_MODES)
        _choice("action", spec.action, ACTIONS)
        _number("setpoint", spec.setpoint, -math.inf)
        if not isinstance(spec.previous_action, bool):
            raise field_error("previous_action", spec.previous_action, "true or false")
        self.timing = timing = spec.timing()
        dt = timing.dt
        self.repeat = _count("action_repeat", spec.action_repeat, NOISE_PAGE)
        duration = _number("duration", spec.duration)
        self.n_samples = max(1, round(duration / dt))
        limit = _number("force_limit", spec.force_limit)
        angle = _number("angle_limit_deg", spec.angle_limit_deg) * DEG
        if angle > MAX_ABS_ANGLE:
            raise field_error("angle_limit_deg", spec.angle_limit_deg, "an angle in (0, 90] deg")
        try:
            q = np.asarray(spec.reward_q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            q = np.zeros(0)
        if q.size != 4 or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise field_error("reward_q", spec.reward_q, "4 finite weights >= 0")
        self.pool = pool = build_pool(spec, timing)
        self.pneumatic = bool(pool.models[0].is_pneumatic)
        if spec.action == "valves" and not self.pneumatic:
            raise field_error(
                "action", "valves", "'force' on a rig without valves (ideal actuator)"
            )
        self.half_stroke = float(max(m.rig.seesaw.half_stroke for m in pool.models))
        r_bound = 2.0 * self.half_stroke
        rd_bound = _number("r_dot_bound", spec.r_dot_bound)
        th_bound = math.pi
        thd_bound = _number("theta_dot_bound", spec.theta_dot_bound)
        self.init_r = _number("init_r", spec.init_r, open_lo=False)
        self.init_theta = _number("init_theta_deg", spec.init_theta_deg, open_lo=False) * DEG
        if self.init_r >= min(m.rig.seesaw.half_stroke for m in pool.models):
            raise field_error("init_r", spec.init_r, "a start range inside the stroke [m]")
        if self.init_theta >= angle:
            raise field_error("init_theta_deg", spec.init_theta_deg, "less than angle_limit_deg")
        self.use_noise = uses_noise(pool.ps)
        self.use_p_noise = self.pneumatic and bool(pool.models[0].rig.sensors.pressure_sensors)
        self.action_size = 2 if spec.action == "valves" else 1
        v_max = pool.models[0].rig.pneumatic.valve_voltage_max

        cfg = np.zeros(ENV.size)
        cfg[ENV.dt] = dt
        cfg[ENV.n_sub] = timing.n_sub
        cfg[ENV.repeat] = self.repeat
        cfg[ENV.n_samples] = self.n_samples
        cfg[ENV.angle_limit] = angle
        cfg[ENV.valves] = 1.0 if spec.action == "valves" else 0.0
        cfg[ENV.v_max] = v_max
        cfg[ENV.obs_mode] = OBS_MODES.index(spec.observation)
        cfg[ENV.prev_action] = 1.0 if spec.previous_action else 0.0
        cfg[ENV.q : ENV.q + 4] = q
        cfg[ENV.r_weight] = _number("reward_r", spec.reward_r, open_lo=False)
        cfg[ENV.penalty] = _number("termination_penalty", spec.termination_penalty, open_lo=False)
        cfg[ENV.use_noise] = 1.0 if self.use_noise else 0.0
        cfg[ENV.use_p_noise] = 1.0 if self.use_p_noise else 0.0
        cfg[ENV.bound : ENV.bound + 4] = (r_bound, rd_bound, th_bound, thd_bound)
        kernel = _choice("kernel", spec.kernel, KERNELS)
        why = lanes_unsupported(pool.models, spec.task) if kernel != "exact" else ""
        if kernel == "fast" and why:
            raise field_error(
                "kernel", "fast", "'exact' or 'auto' here", hint=f"the fast kernel: {why}"
            )
        self.kernel = "exact" if kernel == "exact" or why else "fast"
        lanes = LANES_PNEUMATIC if self.pneumatic else 1.0
        cfg[ENV.lanes] = lanes if self.kernel == "fast" else 0.0
        cfg[ENV.measured] = 1.0 if spec.observation != "state" else 0.0
        cfg[ENV.delayed] = 1.0 if timing.delay_steps else 0.0
        cfg[ENV.fixed_ref] = 1.0 if spec.task != "track" else 0.0
        cfg[ENV.chunk] = LANE_CHUNK
        self.cfg = cfg
        self.limit = limit

        # Observation layout and box: the signals, the set point (r*, θ*), the previous action.
        signals = (
            (r_bound, th_bound) if spec.observation == "sensors" else cfg[ENV.bound : ENV.bound + 4]
        )
        high = [*signals, self.half_stroke, MAX_ABS_ANGLE] + [1.0] * (
            self.action_size if spec.previous_action else 0
        )
        self.obs_high = np.array(high, dtype=float)
        self.obs_size = self.obs_high.size

        if spec.task == "track":
            hold = _number("setpoint_hold", spec.setpoint_hold)
            self.n_ref = max(1, math.ceil(duration / hold))
            rng_r = _number("setpoint_range", spec.setpoint_range)
            if rng_r >= self.half_stroke:
                raise field_error("setpoint_range", rng_r, "a range inside the stroke [m]")
        else:
            self.n_ref = 1
            self._fixed_rows = [
                reference_schedule(SetPoint(float(spec.setpoint)), m, np.zeros(1))[1]
                for m in pool.models
            ]
        if spec.task == "load":
            _number("load_torque", spec.load_torque, open_lo=False)
        n_dist = 2 if spec.task == "load" else 1

        nx = pool.x_rest.shape[1]
        na = max(a.size for a in pool.act0)
        self.x = np.zeros((n, nx))
        self.act = np.zeros((n, na))
        self.x_hat = np.zeros((n, 4))
        self.y = np.zeros((n, N_MEAS))
        self.prev = np.zeros((n, self.action_size))
        self.k = np.zeros(n, dtype=np.int64)
        self.ri = np.zeros(n, dtype=np.int64)
        self.pool_row = np.zeros(n, dtype=np.int64)
        self.pp = np.zeros((n, pool.pp.shape[1]))
        self.pa = np.zeros((n, pool.pa.shape[1]))
        self.ps = np.zeros((n, pool.ps.shape[1]))
        self.pw = np.zeros((n, pool.pw.shape[1]))
        for table, rows in ((self.pp, pool.pp), (self.pa, pool.pa), (self.ps, pool.ps),
                            (self.pw, pool.pw)):  # fmt: skip
            table[:] = rows[0]
        self.ref_t = np.zeros((n, self.n_ref))
        self.ref_rows = np.zeros((n, self.n_ref, REF_COLS))
        self.dist_t = np.zeros((n, n_dist))
        self.dist_v = np.zeros((n, n_dist, 2))
        ring = 2 * NOISE_PAGE
        self.noise = np.zeros((n, ring if self.use_noise else 1, N_NOISE))
        self.p_noise = np.zeros((n, ring if self.use_p_noise else 1, 2))
        self.page = np.zeros(n, dtype=np.int64)
        self.noise_seed = np.zeros(n, dtype=np.int64)
        self._noise_rng: list[Any] = [None] * n
        self._p_noise_rng: list[Any] = [None] * n
        self.obs = np.zeros((n, self.obs_size))
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        if spec.threads is not None and not isinstance(spec.threads, bool):
            raise field_error("threads", spec.threads, "true, false or None (the kernel's default)")
        if spec.threads is None:  # the ideal lane kernel's step is too cheap to pay for a launch
            self.parallel = (self.kernel == "exact" or self.pneumatic) and n >= PARALLEL_FROM
        else:
            self.parallel = spec.threads and n > 1
        self._tables = (self.pp, self.pa, self.ps, self.pw)
        self._sched = (self.ref_t, self.ref_rows, self.dist_t, self.dist_v)
        self._out = (self.obs, self.reward, self.terminated, self.truncated)

    # Resets ------------------------------------------------------------------------------

    def reset_env(self, i: int, rng: np.random.Generator, x0: Any = None) -> None:
        """Start environment ``i`` afresh, every random choice drawn from ``rng``.

        ``x0`` [r, ṙ, θ, θ̇] (SI) fixes the starting state; otherwise it is drawn.
        """
        spec, pool = self.settings, self.pool
        p = int(rng.integers(len(pool.models))) if len(pool.models) > 1 else 0
        model = pool.models[p]
        if x0 is None:
            u = rng.uniform(-1.0, 1.0, 2)
            x_mech = np.array([u[0] * self.init_r, 0.0, u[1] * self.init_theta, 0.0])
        else:
            x_mech = check_initial_state(x0, model.rig.seesaw.half_stroke)
        seed = int(rng.integers(2**62))
        if len(pool.models) > 1:  # (one rig: every row is already it, since __init__)
            self.pool_row[i] = p
            self.pp[i], self.pa[i], self.ps[i], self.pw[i] = (
                pool.pp[p],
                pool.pa[p],
                pool.ps[p],
                pool.pw[p],
            )
        self.x[i] = pool.x_rest[p]
        self.x[i, :4] = x_mech
        if spec.task == "track":
            hold = spec.setpoint_hold
            r = rng.uniform(-spec.setpoint_range, spec.setpoint_range, self.n_ref)
            points = tuple((j * hold, float(r[j])) for j in range(self.n_ref))
            self.ref_t[i], self.ref_rows[i] = reference_schedule(
                SetPointSequence(points), model, np.zeros(1)
            )
        else:
            self.ref_rows[i] = self._fixed_rows[p]
        if spec.task == "load":
            start = rng.uniform(1.0, max(1.0, 0.5 * spec.duration))
            value = spec.load_torque * rng.uniform(0.5, 1.0) * (1.0 if rng.random() < 0.5 else -1.0)
            pulse = Pulse(channel="load_torque", start=float(start), value=float(value))
            times, values = Disturbance((pulse,)).schedule()
            self.dist_t[i], self.dist_v[i] = times, values
        self.noise_seed[i] = seed
        if self.use_noise:
            self._noise_rng[i] = np.random.default_rng(seed)
            self.noise[i, :NOISE_PAGE] = self._noise_rng[i].standard_normal((NOISE_PAGE, N_NOISE))
        if self.use_p_noise:
            self._p_noise_rng[i] = np.random.default_rng([seed, 1])
            self.p_noise[i, :NOISE_PAGE] = self._p_noise_rng[i].standard_normal((NOISE_PAGE, 2))
        self.page[i] = 0
        reset_obs(
            i, self.x, pool.act0[p], self.act, self.x_hat, self.y, self.prev, self.k, self.ri,
            self.ps, self.noise, self.ref_t, self.ref_rows, self.cfg, self.obs,
        )  # fmt: skip
        self.reward[i] = 0.0
        self.terminated[i] = False
        self.truncated[i] = False

    def episode_info(self, i: int) -> dict[str, Any]:
        """What a reset drew for environment ``i`` (to rerun the episode with ``simulate``)."""
        p = int(self.pool_row[i])
        info: dict[str, Any] = {"noise_seed": int(self.noise_seed[i]), "rig_index": p}
        for name, values in self.pool.values.items():
            info[name] = float(values[p])
        return info

    # Steps -------------------------------------------------------------------------------

    def _refill(self) -> None:
        need = np.flatnonzero((self.k + self.repeat) // NOISE_PAGE > self.page)
        for i in need:
            page = int(self.page[i]) + 1
            half = (page % 2) * NOISE_PAGE
            if self.use_noise:
                draw = self._noise_rng[i].standard_normal((NOISE_PAGE, N_NOISE))
                self.noise[i, half : half + NOISE_PAGE] = draw
            if self.use_p_noise:
                draw = self._p_noise_rng[i].standard_normal((NOISE_PAGE, 2))
                self.p_noise[i, half : half + NOISE_PAGE] = draw
            self.page[i] = page

    def step(self, actions: np.ndarray) -> int:
        """Step every environment with ``actions`` (N, action_size); results in the out tables.

        Returns how many environments' episodes ended (terminated or truncated).
        """
        if self.use_noise or self.use_p_noise:
            self._refill()
        return step_all(
            self.parallel, actions, self.x, self.act, self.x_hat, self.y, self.prev, self.k,
            self.ri, self.pool_row, self._tables, self.noise, self.p_noise, self._sched, self.cfg,
            self._out,
        )  # fmt: skip

    def fresh_outputs(self, keep: bool = False) -> None:
        """Give the step new output tables, so arrays handed out before are never written again.

        ``keep`` copies the current contents (before resets write into them); otherwise the
        tables are left uninitialised, for a step, which writes every row.
        """
        make = np.copy if keep else np.empty_like
        self.obs, self.reward = make(self.obs), make(self.reward)
        self.terminated, self.truncated = make(self.terminated), make(self.truncated)
        self._out = (self.obs, self.reward, self.terminated, self.truncated)

    def time(self, i: int) -> float:
        """Simulated time of environment ``i`` [s]."""
        return float(self.k[i]) * self.timing.dt
