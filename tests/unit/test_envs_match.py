"""An episode with a controller as the policy is ``simulate`` with that controller (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

pytest.importorskip("gymnasium", reason="the gym extra is not installed")

from gymnasium.vector import AutoresetMode  # noqa: E402

from cartseesaw import SetPoint, make_controller, simulate, with_overrides  # noqa: E402
from cartseesaw.disturbances import Disturbance, Pulse  # noqa: E402
from cartseesaw.envs import CartSeesawVectorEnv  # noqa: E402
from cartseesaw.envs.kernel import ACT, ENV, N_INPUTS_MAX, WIRE  # noqa: E402
from cartseesaw.envs.kernel_pneumatic import LANES_PNEUMATIC  # noqa: E402
from cartseesaw.envs.policies import ControllerPolicy, evaluate  # noqa: E402
from cartseesaw.params import preset  # noqa: E402
from cartseesaw.timing import Timing  # noqa: E402
from tests.tolerances import (  # noqa: E402
    ENV_FAST_ATOL,
    ENV_SIMULATE_ATOL,
)

X0 = [0.08, 0.0, 0.02, 0.0]


def _episode(env, policy, x0):
    obs, info = env.reset(seed=7, options={"x0": x0})
    xs = [env._core.x[0].copy()]
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        xs.append(env._core.x[0].copy())
        if term[0] or trunc[0]:
            return np.array(xs), info


@pytest.mark.parametrize(
    ("rig_name", "controller", "observation", "task", "kernel"),
    [
        ("paper", "lqr", "state", "stabilise", "exact"),
        ("paper", "supervisory-smooth", "state", "load", "exact"),
        ("pneumatic", "supervisory-smooth", "estimate", "stabilise", "exact"),
        ("pneumatic", "supervisory-smooth", "estimate", "stabilise", "fast"),
        ("paper", "lqr", "estimate", "stabilise", "fast"),
        ("paper", "supervisory-smooth", "state", "load", "fast"),
    ],
)
def test_episode_matches_simulate(rig_name, controller, observation, task, kernel):
    rig = with_overrides(preset(rig_name), {"force_limit": 10.0})  # the env's action scale
    ctl = make_controller(controller, rig)
    env = CartSeesawVectorEnv(1, rig=rig, duration=1.5, observation=observation, task=task,
                              setpoint=0.03, load_torque=0.2, kernel=kernel)  # fmt: skip
    xs, info = _episode(env, ControllerPolicy(ctl, env), X0)
    disturbance = None
    if task == "load":
        start, value = env._core.dist_t[0, 1], env._core.dist_v[0, 1, 0]
        disturbance = Disturbance((Pulse(channel="load_torque", start=start, value=value),))
    res = simulate(rig, ctl, x0=X0, reference=SetPoint(0.03), duration=1.5,
                   disturbance=disturbance, seed=int(info["noise_seed"][0]),
                   timing=Timing().for_rig(rig))  # the env's n_sub is the rig's  # fmt: skip
    assert res.status == "ok" and xs.shape[0] == res.states.shape[0] == 1501
    atol = ENV_SIMULATE_ATOL if kernel == "exact" else ENV_FAST_ATOL
    assert_allclose(xs[:, :4], res.states[:, :4], rtol=0, atol=atol)


def test_valve_action_is_the_force_path_past_the_adapter():
    rig = preset("pneumatic")
    ctl = make_controller("lqr", rig)
    force_env = CartSeesawVectorEnv(1, rig="pneumatic", duration=0.3, observation="estimate")
    valve_env = CartSeesawVectorEnv(1, rig="pneumatic", duration=0.3, observation="estimate",
                                    action="valves")  # fmt: skip
    obs, _ = force_env.reset(seed=1, options={"x0": X0})
    valve_env.reset(seed=1, options={"x0": X0})
    policy = ControllerPolicy(ctl, force_env)
    core = force_env._core
    tube = int(core.pw[0, WIRE.tube])
    v_max = rig.pneumatic.valve_voltage_max
    for _ in range(299):
        obs, *_ = force_env.step(policy(obs))
        # the adapter's newest voltages entered the delay line's last-written row
        row = ACT.line + ((int(core.act[0, ACT.slot]) - 1) % tube) * N_INPUTS_MAX
        volts = core.act[0, row : row + 2]
        valve_env.step((2.0 * volts / v_max - 1.0).reshape(1, 2))
    assert_allclose(valve_env._core.x, core.x, rtol=1e-12, atol=0)


def test_lqr_return_is_minus_its_own_cost_and_beats_doing_nothing():
    rig = with_overrides(preset("paper"), {"force_limit": 10.0})
    env = CartSeesawVectorEnv(8, duration=3.0)
    lqr = ControllerPolicy(make_controller("lqr", rig), env)
    got = evaluate(env, lqr, seed=0, restart=lqr.restart)
    idle = evaluate(env, lambda obs: np.zeros((8, 1)), seed=0)
    assert not got["terminated"].any() and np.all(got["steps"] == 3000)
    assert np.all(got["return"] > idle["return"])
    assert np.all(got["return"] < 0)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"task": "track", "action_repeat": 3, "observation": "sensors", "previous_action": True},
        {"task": "load", "load_torque": 0.3, "delay_steps": 1, "n_sub": 2},
        {"observation": "estimate", "overrides": {"position_noise_std": 1e-4}, "n_sub": 1,
         "randomize": ["cart_mass=20%"], "randomize_pool": 5},
    ],
)  # fmt: skip
def test_fast_kernel_agrees_with_exact_to_round_off(kw):
    # 70 envs: one full lane block and a partial one; actions up to ±1 make some fall over, and
    # 1 s episodes end by the time limit, so resets and frozen lanes are covered too
    exact = CartSeesawVectorEnv(70, duration=1.0, kernel="exact", **kw)
    fast = CartSeesawVectorEnv(70, duration=1.0, **kw)
    assert fast._core.kernel == "fast"
    assert_allclose(fast.reset(seed=3)[0], exact.reset(seed=3)[0], rtol=0, atol=0)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (1100, 70, 1))
    ended = 0
    for a in actions:
        got, want = fast.step(a), exact.step(a)
        assert_allclose(got[0], want[0], rtol=0, atol=ENV_FAST_ATOL)
        assert_allclose(got[1], want[1], rtol=0, atol=ENV_FAST_ATOL)
        assert np.array_equal(got[2], want[2]) and np.array_equal(got[3], want[3])
        ended += int(got[2].sum())
    assert ended > 0  # some episodes terminated early


@pytest.mark.parametrize(
    "kw",
    [
        {"force_limit": 60.0},
        {"task": "track", "action_repeat": 3, "observation": "sensors", "previous_action": True,
         "force_limit": 60.0},
        {"action": "valves", "observation": "estimate", "delay_steps": 1},
    ],
)  # fmt: skip
def test_pneumatic_lane_path_equals_exact_bit_for_bit(kw):
    # 70 envs: two full blocks of PNEUMATIC_LANES and a partial one; 0.4 s episodes end by the
    # time limit inside an action repeat of 3, and actions up to ±60 N make some fall over, so
    # resets and lanes that end before their block are covered. (At the rig's n_sub: at fewer
    # sub-steps the stiff bristles and end stops make RK4 unstable, and the two paths diverge.)
    exact = CartSeesawVectorEnv(70, rig="pneumatic", duration=0.4, kernel="exact", **kw)
    fast = CartSeesawVectorEnv(70, rig="pneumatic", duration=0.4, **kw)
    assert fast._core.kernel == "fast" and fast._core.cfg[ENV.lanes] == LANES_PNEUMATIC
    assert_allclose(fast.reset(seed=3)[0], exact.reset(seed=3)[0], rtol=0, atol=0)
    size = fast._core.action_size
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (1100, 70, size))
    ended = truncated = 0
    for a in actions:
        got, want = fast.step(a), exact.step(a)
        assert np.array_equal(got[0], want[0])
        assert np.array_equal(got[1], want[1])
        assert np.array_equal(got[2], want[2]) and np.array_equal(got[3], want[3])
        ended += int(got[2].sum())
        truncated += int(got[3].sum())
    assert truncated > 0
    if kw.get("force_limit"):
        assert ended > 0  # some episodes terminated early


def test_pneumatic_lane_path_covers_one_rig_without_load_schedules():
    from cartseesaw.errors import ParameterError

    no_friction = {f"{part}_{kind}_friction": 0.0 for part in ("seal", "pivot")
                   for kind in ("coulomb", "static")} | {"seal_viscous_friction": 0.0}  # fmt: skip
    for kw in ({"task": "load"}, {"randomize": ["cart_mass=10%"]}, {"overrides": no_friction}):
        assert CartSeesawVectorEnv(2, rig="pneumatic", **kw)._core.kernel == "exact"
        with pytest.raises(ParameterError, match="kernel"):
            CartSeesawVectorEnv(2, rig="pneumatic", kernel="fast", **kw)


@pytest.mark.parametrize("rig", ["paper", "pneumatic"])
def test_threads_give_the_serial_result_bit_for_bit(rig):
    n, steps = (600, 300) if rig == "paper" else (600, 60)
    kw = {"rig": rig, "duration": 0.5 if rig == "paper" else 0.04, "task": "track",
          "action_repeat": 2}  # fmt: skip
    serial = CartSeesawVectorEnv(n, threads=False, **kw)
    threaded = CartSeesawVectorEnv(n, threads=True, **kw)
    assert threaded._core.parallel and not serial._core.parallel
    serial.reset(seed=1)
    threaded.reset(seed=1)
    for a in np.random.default_rng(1).uniform(-1.0, 1.0, (steps, n, 1)):
        got, want = threaded.step(a), serial.step(a)
        for g, w in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(g, w)


def test_fast_kernel_refuses_what_it_does_not_run_and_auto_falls_back():
    from cartseesaw.errors import ParameterError

    with pytest.raises(ParameterError, match="kernel"):
        friction = {"seal_static_friction": 0.2, "seal_coulomb_friction": 0.1}
        CartSeesawVectorEnv(2, overrides=friction, kernel="fast")
    assert CartSeesawVectorEnv(2, rig="pneumatic")._core.kernel == "fast"
    assert CartSeesawVectorEnv(2)._core.kernel == "fast"
    assert CartSeesawVectorEnv(2, kernel="exact")._core.kernel == "exact"


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_arrays_handed_out_are_never_written_again(mode):
    # the vector env returns the kernel's own output tables (no copies): each step gets fresh
    # ones, and resets (autoreset or reset_mask) write into new tables too
    env = CartSeesawVectorEnv(3, duration=0.003, autoreset_mode=mode)
    obs0, _ = env.reset(seed=0)
    kept = [(obs0, obs0.copy())]
    a = np.full((3, 1), 0.5)
    for _ in range(7):
        if mode == AutoresetMode.DISABLED and env._pending:
            obs, _ = env.reset(options={"reset_mask": env._autoreset.copy()})
            kept.append((obs, obs.copy()))
            continue
        out = env.step(a)
        kept += [(x, x.copy()) for x in out[:4]]
    for array, copy in kept:
        assert np.array_equal(array, copy)
