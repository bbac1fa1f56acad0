"""The Gymnasium environments: :class:`CartSeesawEnv` and :class:`CartSeesawVectorEnv`.

Both are thin shells around :class:`~cartseesaw.envs.core.EnvCore`, whose step is one compiled
call for all environments (:mod:`cartseesaw.envs.kernel`, and on the pneumatic rig
:mod:`cartseesaw.envs.kernel_pneumatic`). docs/gym.md has a worked example.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import field_error
from .core import EnvCore, make_settings
from .render import RigDrawing, check_render_mode, render_modes

RENDER_FPS = 50


def _spaces(core: EnvCore) -> tuple[spaces.Box, spaces.Box]:
    act = spaces.Box(-1.0, 1.0, (core.action_size,), dtype=np.float64)
    obs = spaces.Box(-core.obs_high, core.obs_high, dtype=np.float64)
    return act, obs


class CartSeesawEnv(gym.Env[np.ndarray, np.ndarray]):
    """The cart-seesaw as a Gymnasium environment (``cartseesaw/CartSeesaw-v0``).

    ## Description
    The cart-seesaw of the paper: a cart driven along a beam that pivots on a torsion spring
    (docs/model.md). The goal is to hold the cart at a set point with the seesaw at its
    equilibrium angle θ*(r*), or to track set points, or to hold against a load-torque step.
    Each step is the sampled-data loop ``cartseesaw simulate`` runs (measure → estimate →
    saturate → actuator → RK4 over the sample), so a controller used as the policy gives the
    episode ``simulate`` gives.

    ## Action Space
    ``Box(-1, 1, (1,), float64)``: the force command, ±1 is ±``force_limit`` (default 10 N).
    ``action="valves"`` (pneumatic rig only): ``Box(-1, 1, (2,))``, valve A and valve B voltages,
    −1 … 1 is 0 … ``valve_voltage_max`` (10 V), past the force adapter.

    ## Observation Space
    ``Box(float64)`` with finite bounds; for ``observation="state"`` (default) or ``"estimate"``:

    =====  ==========================================  =====  ============================
    index  observation                                 unit   bound
    =====  ==========================================  =====  ============================
    0      cart position r                             m      ±2 × half stroke (±0.24 m)
    1      cart velocity ṙ                             m/s    ±``r_dot_bound`` (5)
    2      seesaw angle θ                              rad    ±π (±180°)
    3      seesaw rate θ̇                               rad/s  ±``theta_dot_bound`` (10)
    4      set point r*                                m      ±half stroke
    5      equilibrium angle θ*(r*)                    rad    ±π/2 (±90°)
    6…     previous action (``previous_action=True``)  1      ±1
    =====  ==========================================  =====  ============================

    ``"state"`` is the true state; ``"estimate"`` the measured positions (noise, offsets, ADC)
    with true velocities, what ``simulate``'s default estimator hands a controller;
    ``"sensors"`` keeps only the two readings [r, θ] before the set point.

    ## Rewards
    r_k = −Σ over the step's samples of dt·[(x − x*)ᵀ Q (x − x*) + R (F − τ*)²], with x* the
    reference [r*, 0, θ*, 0], F the force on the cart [N] and τ* the holding force; Q and R are
    the LQR's defaults (diag(100, 1, 10, 100), 1), so an LQR episode's return is minus its own
    cost. An early termination also subtracts ``termination_penalty`` (100).

    ## Starting State
    At rest with r uniform in ±``init_r`` (0.03 m) and θ in ±``init_theta_deg`` (2°), or
    ``reset(options={"x0": [r, ṙ, θ, θ̇]})``; the pneumatic chambers start pressurised and
    balanced. With ``randomize``, each reset takes one rig of the drawn pool.

    ## Episode End
    Terminated: ``|θ| ≥ angle_limit_deg`` (30°), the cart reaches an end stop (``|r| ≥`` half
    stroke), the state leaves the observation box (the observation is clipped to it) or is not
    finite. Truncated: the time limit ``duration`` (10 s).

    ## Arguments
    Every field of :class:`~cartseesaw.envs.core.EnvSettings`: ``rig`` (``"paper"`` or
    ``"pneumatic"``), ``overrides``, ``randomize`` (``montecarlo --vary`` syntax),
    ``task`` (``"stabilise"``, ``"track"``, ``"load"``), ``duration``, ``dt``, ``n_sub``,
    ``action_repeat``, ``observation``, ``previous_action``, ``action``, ``force_limit``, the
    reward weights and the limits, ``kernel`` (``"auto"``: the lane kernel on the ideal rig, the
    lane path on the pneumatic rig where it runs) and ``threads``; plus ``render_mode``
    (``"rgb_array"``, ``"human"``).

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": render_modes(), "render_fps": RENDER_FPS}

    def __init__(self, render_mode: str | None = None, **settings: Any) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.settings = make_settings(settings)
        self._core = EnvCore(1, self.settings)
        self.action_space, self.observation_space = _spaces(self._core)
        self.render_mode = render_mode
        self._na = self._core.action_size
        self._a = np.zeros((1, self._na))
        self._drawing: RigDrawing | None = None
        self._ready = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"x0": [r, ṙ, θ, θ̇]}`` fixes the starting state."""
        super().reset(seed=seed)
        x0 = (options or {}).get("x0")
        self._core.reset_env(0, self.np_random, x0)
        self._ready = True
        if self.render_mode == "human":
            self.render()
        return self._core.obs[0].copy(), self._core.episode_info(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance ``action_repeat`` samples with ``action`` held."""
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = self._a
        a[0] = action
        if not np.isfinite(a).all():
            raise field_error("action", action, "finite numbers in [-1, 1]")
        core = self._core
        core.step(a)
        if self.render_mode == "human":
            self.render()
        return (
            core.obs[0].copy(),
            float(core.reward[0]),
            bool(core.terminated[0]),
            bool(core.truncated[0]),
            {},
        )

    def render(self) -> np.ndarray | None:
        """An RGB image of the rig to scale (``rgb_array``), or a window frame (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        core = self._core
        if self._drawing is None:
            self._drawing = RigDrawing(core.half_stroke)
        r_star = float(core.ref_rows[0, core.ri[0], 0])
        image = self._drawing.draw(core.x[0], r_star, core.time(0))
        if self.render_mode == "human":
            self._drawing.show(image, RENDER_FPS)
            return None
        return image

    def close(self) -> None:
        """Close any window."""
        if self._drawing is not None:
            self._drawing.close()
            self._drawing = None


class CartSeesawVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """N cart-seesaws stepped in one compiled call, the vector env of both ids.

    ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` makes it.
    Environment i equals :class:`CartSeesawEnv` reset with seed ``seed + i``: the spaces
    (batched), rewards, starting states and episode ends are that class's. ``autoreset_mode``
    is ``AutoresetMode.NEXT_STEP`` (default), ``SAME_STEP`` (``final_obs`` in the infos) or
    ``DISABLED`` (reset ended envs with ``reset(options={"reset_mask": mask})``). Arguments:
    ``num_envs``, ``autoreset_mode``, ``render_mode`` (``"rgb_array"``) and every field of
    :class:`~cartseesaw.envs.core.EnvSettings`.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **settings: Any,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"])
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            names = ", ".join(m.name for m in AutoresetMode)
            raise field_error("autoreset_mode", autoreset_mode, f"one of {names}") from None
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.settings = make_settings(settings)
        self._core = EnvCore(num_envs, self.settings)
        self.num_envs = self._core.num_envs
        self.render_mode = render_mode
        self.single_action_space, self.single_observation_space = _spaces(self._core)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._ready = np.zeros(self.num_envs, dtype=np.bool_)
        self._all_ready = False
        self._pending = 0
        self._drawing: RigDrawing | None = None

    def _rng(self, i: int) -> np.random.Generator:
        rng = self._rngs[i]
        if rng is None:
            rng = self._rngs[i] = seeding.np_random()[0]
        return rng

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all environments, or those of ``options["reset_mask"]``.

        ``seed``: an int gives environment i the seed ``seed + i``; a list gives one per
        environment (None keeps that one's generator). ``options["x0"]``: starting states,
        (4,) for all or (N, 4).
        """
        n = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            raise field_error("reset_mask", mask, f"a numpy bool array of shape ({n},)")
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise field_error("seed", f"{len(seeds)} seeds", f"{n} seeds, one per env")
        x0 = options.pop("x0", None)
        if options:
            raise field_error("options", sorted(options), "reset_mask and x0 only")
        x0_rows = None if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (n, 4))
        core = self._core
        core.fresh_outputs(keep=True)  # the arrays returned before stay as they were
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            core.reset_env(int(i), self._rng(int(i)), None if x0_rows is None else x0_rows[i])
        self._autoreset[mask] = False
        self._pending = int(np.count_nonzero(self._autoreset))
        self._ready[mask] = True
        self._all_ready = bool(self._ready.all())
        info = {"noise_seed": core.noise_seed.copy(), "_noise_seed": mask.copy()}
        return core.obs.copy(), info

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every environment once (one compiled call), then autoreset as the mode says.

        The arrays returned are the step's own (the kernel writes a fresh set each step, so no
        copy is made and none is written again).
        """
        core = self._core
        n, na = self.num_envs, core.action_size
        a = actions
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous):
            a = np.ascontiguousarray(a, dtype=np.float64)
        if a.shape != (n, na):
            if a.shape == (n,) and na == 1:
                a = a.reshape(n, 1)
            else:
                raise field_error("actions", f"shape {a.shape}", f"shape ({n}, {na})")
        total = float(a.sum())
        if total - total != 0.0 and not np.isfinite(a).all():  # inf or NaN in the sum
            raise field_error("actions", "non-finite values", "finite numbers in [-1, 1]")
        if not self._all_ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._pending:
            raise gym.error.ResetNeeded(
                f"environments {np.flatnonzero(self._autoreset)[:5].tolist()} ended: reset them "
                'with reset(options={"reset_mask": mask}) (autoreset_mode DISABLED)'
            )
        core.fresh_outputs()
        ended = core.step(a)
        if mode == AutoresetMode.NEXT_STEP:
            if self._pending:
                for i in np.flatnonzero(self._autoreset):
                    core.reset_env(int(i), self._rng(int(i)))
            self._mark_ended(ended)
        elif mode == AutoresetMode.SAME_STEP and ended:
            done = core.terminated | core.truncated
            final = np.full(n, None, dtype=object)
            rew, term, trunc = core.reward.copy(), core.terminated.copy(), core.truncated.copy()
            for i in np.flatnonzero(done):
                final[i] = core.obs[i].copy()
                core.reset_env(int(i), self._rng(int(i)))
            infos = {"final_obs": final, "_final_obs": done, "final_info": {},
                     "_final_info": done}  # fmt: skip
            return core.obs, rew, term, trunc, infos
        elif mode == AutoresetMode.DISABLED:
            self._mark_ended(ended)
        return core.obs, core.reward, core.terminated, core.truncated, {}

    def _mark_ended(self, ended: int) -> None:
        # which environments ended this step (the kernel counted them: none, no array work)
        if ended:
            self._autoreset = self._core.terminated | self._core.truncated
            self._pending = int(np.count_nonzero(self._autoreset))
        elif self._pending:
            self._autoreset[:] = False
            self._pending = 0

    def render(self) -> tuple[np.ndarray, ...] | None:
        """RGB images of every environment's rig, to scale."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        core = self._core
        if self._drawing is None:
            self._drawing = RigDrawing(core.half_stroke)
        return tuple(
            self._drawing.draw(core.x[i], float(core.ref_rows[i, core.ri[i], 0]), core.time(i))
            for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release but the drawing."""
        self._drawing = None
