"""The Gymnasium environments: API, determinism, autoreset modes, spaces, rewards, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

gym = pytest.importorskip("gymnasium", reason="the gym extra is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402

from cartseesaw.envs import ENV_IDS, CartSeesawEnv, CartSeesawVectorEnv  # noqa: E402
from cartseesaw.errors import ParameterError  # noqa: E402
from tests.tolerances import ENV_REWARD_RTOL  # noqa: E402


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id)  # pytest turns any warning into an error
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize(
    "settings",
    [
        {"randomize": ["cart_mass=10%"], "task": "track", "observation": "sensors"},
        {"rig": "pneumatic", "action": "valves", "previous_action": True, "task": "load"},
    ],
)
def test_check_env_passes_for_other_settings(settings):
    env = gym.make("cartseesaw/CartSeesaw-v0", **settings)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("rig", ["paper", "pneumatic"])
def test_same_seed_same_episode_bit_for_bit(rig):
    def episode():
        env = CartSeesawEnv(rig=rig, observation="estimate", duration=0.4)
        obs, info = env.reset(seed=11)
        actions = np.random.default_rng(5).uniform(-0.3, 0.3, (400, 1))
        rows = [obs]
        for a in actions:
            obs, reward, term, trunc, _ = env.step(a)
            rows.append(np.append(obs, reward))
            if term or trunc:
                break
        return rows, info

    (a, ia), (b, ib) = episode(), episode()
    assert ia == ib
    assert len(a) == len(b) > 300  # past the first noise page (256 samples)
    for ra, rb in zip(a, b, strict=True):
        assert_array_equal(ra, rb)


def test_vector_env_i_is_the_single_env_with_seed_plus_i():
    n, seed = 3, 40
    venv = gym.make_vec(
        "cartseesaw/CartSeesawPneumatic-v0", num_envs=n, vectorization_mode="vector_entry_point",
        observation="estimate", duration=0.3,
    )  # fmt: skip
    assert isinstance(venv.unwrapped, CartSeesawVectorEnv)
    obs_v, _ = venv.reset(seed=seed)
    kw = {"rig": "pneumatic", "observation": "estimate", "duration": 0.3}
    singles = [CartSeesawEnv(**kw) for _ in range(n)]
    obs_s = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert_array_equal(obs_v, np.stack(obs_s))
    actions = np.random.default_rng(1).uniform(-0.2, 0.2, (299, n, 1))
    for a in actions:
        obs_v, rew_v, *_ = venv.step(a)
        outs = [e.step(a[i]) for i, e in enumerate(singles)]
        assert_array_equal(obs_v, np.stack([o[0] for o in outs]))
        assert_array_equal(rew_v, [o[1] for o in outs])


def _short(mode, n=2, **kw):
    return CartSeesawVectorEnv(n, autoreset_mode=mode, duration=0.005, **kw)


def test_next_step_autoreset():
    env = _short(AutoresetMode.NEXT_STEP)
    env.reset(seed=0)
    zero = np.zeros((2, 1))
    for _ in range(4):
        _, _, term, trunc, _ = env.step(zero)
        assert not (term.any() or trunc.any())
    _, reward, term, trunc, _ = env.step(zero)
    assert trunc.all() and not term.any()
    obs, reward, term, trunc, _ = env.step(zero)  # the reset step: obs of a new episode
    assert_array_equal(reward, 0.0)
    assert not (term.any() or trunc.any())
    assert_array_equal(env._core.k, 0)
    assert_array_equal(obs, env._core.obs)


def test_same_step_autoreset_gives_final_obs():
    env = _short(AutoresetMode.SAME_STEP)
    env.reset(seed=0)
    for _ in range(4):
        env.step(np.zeros((2, 1)))
    obs, _, _, trunc, info = env.step(np.zeros((2, 1)))
    assert trunc.all()
    assert info["_final_obs"].all()
    assert info["final_obs"][0].shape == obs[0].shape
    assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is the next episode's first
    assert_array_equal(env._core.k, 0)


def test_disabled_autoreset_and_reset_mask():
    env = _short(AutoresetMode.DISABLED)
    obs0, _ = env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros((2, 1)))
    with pytest.raises(gym.error.ResetNeeded, match="reset_mask"):
        env.step(np.zeros((2, 1)))
    x_before = env._core.x[1].copy()
    obs, _ = env.reset(seed=[0, None], options={"reset_mask": np.array([True, False])})
    assert_array_equal(obs[0], obs0[0])  # env 0 restarted with its seed
    assert_array_equal(env._core.x[1], x_before)  # env 1 untouched
    assert env._core.k[0] == 0 and env._core.k[1] == 5


def test_spaces_are_normalised_and_finite():
    for kw in ({}, {"rig": "pneumatic", "action": "valves", "previous_action": True},
               {"observation": "sensors"}):  # fmt: skip
        env = CartSeesawEnv(**kw)
        assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
        assert np.all(np.isfinite(env.observation_space.high))
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
    assert CartSeesawEnv(rig="pneumatic", action="valves").action_space.shape == (2,)
    assert CartSeesawEnv(observation="sensors").observation_space.shape == (4,)
    assert CartSeesawEnv().observation_space.shape == (6,)
    assert CartSeesawEnv(previous_action=True).observation_space.shape == (7,)


def test_reward_is_the_quadratic_cost_and_falling_terminates():
    env = CartSeesawEnv(action_repeat=3)
    env.reset(seed=2)
    core = env._core
    q, r_w = np.array([100.0, 1.0, 10.0, 100.0]), 1.0
    dt, limit = core.timing.dt, core.limit
    ref = core.ref_rows[0, 0]
    for _ in range(40):
        x = core.x[0, :4].copy()
        _, reward, term, trunc, _ = env.step(np.array([1.0]))  # full push: the cart runs away
        if term:
            break
        xs = [x]
        # The 3 held samples: only the first state is known here, so rebuild them with the env.
        sub = CartSeesawEnv(action_repeat=1)
        sub.reset(options={"x0": x})
        cost = 0.0
        for _ in range(3):
            xk = sub._core.x[0, :4].copy()
            cost += dt * (np.sum(q * (xk - ref[:4]) ** 2) + r_w * (limit - ref[4]) ** 2)
            sub.step(np.array([1.0]))
            xs.append(xk)
        assert_allclose(reward, -cost, rtol=ENV_REWARD_RTOL)
    assert term and not trunc
    assert reward < -core.settings.termination_penalty
    assert abs(core.x[0, 0]) >= core.pp[0, 4] or abs(core.x[0, 2]) >= np.radians(30)


def test_domain_randomisation_draws_rows_of_the_pool():
    kw = {"randomize": ["cart_mass=20%", "spring_stiffness=normal:5%"], "randomize_pool": 8}
    env = CartSeesawVectorEnv(16, **kw)
    env.reset(seed=0)
    masses = env._core.pp[:, 0]  # SEESAW.cart_mass
    assert np.unique(masses).size > 1
    assert np.all(np.abs(masses / 0.368 - 1) <= 0.2 + 1e-12)
    again = CartSeesawVectorEnv(16, **kw)
    again.reset(seed=0)
    assert_array_equal(again._core.pp, env._core.pp)
    info = CartSeesawEnv(**kw).reset(seed=3)[1]
    assert set(info) >= {"cart_mass", "spring_stiffness", "noise_seed"}


def test_tasks_move_the_reference_or_load_the_seesaw():
    env = CartSeesawVectorEnv(2, task="track", setpoint_hold=0.01, duration=0.05)
    obs, _ = env.reset(seed=0)
    first = obs[:, 4].copy()
    for _ in range(12):
        obs, *_ = env.step(np.zeros((2, 1)))
    assert np.all(obs[:, 4] != first)  # r* moved on after 10 ms
    env = CartSeesawVectorEnv(2, task="load", duration=10.0)
    env.reset(seed=0)
    times, values = env._core.dist_t, env._core.dist_v
    assert np.all(times[:, 1] >= 1.0) and np.all(times[:, 1] <= 5.0)
    assert np.all(np.abs(values[:, 1, 0]) >= 0.05) and np.all(values[:, 0] == 0.0)


def test_rgb_array_draws_the_rig_to_scale():
    env = CartSeesawEnv(render_mode="rgb_array")
    env.reset(options={"x0": [-0.1, 0.0, 0.0, 0.0]})
    left = env.render()
    env.reset(options={"x0": [0.1, 0.0, 0.0, 0.0]})
    right = env.render()
    assert left.shape == (240, 480, 3) and left.dtype == np.uint8
    blue = np.array([31, 119, 180])  # the cart's colour (tab:blue)
    cols_l = np.flatnonzero((np.abs(left.astype(int) - blue).sum(axis=2) < 30).any(axis=0))
    cols_r = np.flatnonzero((np.abs(right.astype(int) - blue).sum(axis=2) < 30).any(axis=0))
    assert cols_l.mean() < 200 < 280 < cols_r.mean()  # mirror images about the pivot (x = 240)
    assert abs((240 - cols_l.mean()) - (cols_r.mean() - 240)) < 3
    venv = CartSeesawVectorEnv(3, render_mode="rgb_array")
    venv.reset(seed=0)
    images = venv.render()
    assert len(images) == 3 and all(im.shape == (240, 480, 3) for im in images)


def test_human_mode_without_a_display_is_one_line(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ParameterError, match="no display") as err:
        CartSeesawEnv(render_mode="human")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"task": "balance"}, "task"),
        ({"action": "valves"}, "action"),
        ({"force_limit": float("inf")}, "force_limit"),
        ({"randomize": ["cart_mas=10%"]}, "--vary"),
        ({"observation": "pixels"}, "observation"),
        ({"angle_limit_deg": 120.0}, "angle_limit_deg"),
        ({"action_repeat": 0}, "action_repeat"),
    ],
)
def test_bad_settings_name_the_field(kwargs, field):
    with pytest.raises(ParameterError, match=field) as err:
        CartSeesawEnv(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_actions_are_refused():
    env = CartSeesawVectorEnv(3)
    env.reset(seed=0)
    with pytest.raises(ParameterError, match="actions"):
        env.step(np.zeros((2, 1)))
    with pytest.raises(ParameterError, match="actions"):
        env.step(np.full((3, 1), np.nan))
    single = CartSeesawEnv()
    with pytest.raises(gym.error.ResetNeeded):
        single.step(np.zeros(1))


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_equals_gymnasiums_sync_vector_env(mode):
    """The compiled vector env and SyncVectorEnv over the single env agree, resets included."""
    kw = {"rig": "pneumatic", "duration": 0.02, "observation": "estimate"}  # 20-step episodes
    ours = gym.make_vec(
        "cartseesaw/CartSeesaw-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **kw,
    )
    sync = gym.make_vec("cartseesaw/CartSeesaw-v0", num_envs=3, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kw)  # fmt: skip
    a, _ = ours.reset(seed=9)
    b, _ = sync.reset(seed=9)
    assert_array_equal(a, b)
    actions = np.random.default_rng(0).uniform(-1, 1, (45, 3, 1))
    for act in actions:
        ra, rb = ours.step(act), sync.step(act)
        for got, want in zip(ra[:4], rb[:4], strict=True):
            assert_array_equal(got, want)
        if mode == AutoresetMode.SAME_STEP and rb[4].get("_final_obs", np.zeros(3)).any():
            assert_array_equal(ra[4]["_final_obs"], rb[4]["_final_obs"])
            for i in np.flatnonzero(rb[4]["_final_obs"]):
                assert_array_equal(ra[4]["final_obs"][i], rb[4]["final_obs"][i])
