"""``cartseesaw envs``: list, check and evaluate the Gymnasium environments (docs/gym.md)."""

from __future__ import annotations

import argparse
import time
from typing import Any

from ..errors import DependencyNotInstalled, field_error
from ._common import add_command, parse_assignment, print_json

EXAMPLES = """  cartseesaw envs list
  cartseesaw envs check
  cartseesaw envs evaluate cartseesaw/CartSeesaw-v0 --policy lqr --episodes 16
  cartseesaw envs evaluate cartseesaw/CartSeesawPneumatic-v0 --policy supervisory-smooth \\
      --set task='"track"' --set duration=5 --episodes 8 --json
"""
POLICIES_EXTRA = ("zero",)
"""Policies besides the registered controllers: ``zero`` (no force)."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``envs`` and its actions."""
    p = add_command(sub, "envs", "the Gymnasium environments: list, check, evaluate", EXAMPLES)
    actions = p.add_subparsers(dest="envs_action", metavar="ACTION")
    actions.add_parser("list", help="the registered environment ids").set_defaults(func=_list)
    c = actions.add_parser("check", help="gymnasium's check_env on each id (or one)")
    c.add_argument("env_id", nargs="?", help="one id (default: all)")
    c.set_defaults(func=_check)
    e = actions.add_parser(
        "evaluate", help="episodes of a controller as the policy on the vector env"
    )
    e.add_argument("env_id", help="e.g. cartseesaw/CartSeesaw-v0")
    e.add_argument("--policy", default="lqr", help="a controller name, or zero")
    e.add_argument("--episodes", type=int, default=8, help="episodes, side by side")
    e.add_argument("--seed", type=int, default=0, help="seed of the episodes")
    e.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an env setting (docs/gym.md), TOML value, e.g. --set duration=5",
    )
    e.add_argument("--json", action="store_true", help="print the result as JSON")
    e.set_defaults(func=_evaluate)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _envs() -> Any:
    try:
        import cartseesaw.envs as envs
    except ImportError as exc:
        raise DependencyNotInstalled(
            "the Gymnasium environments need gymnasium: pip install 'cartseesaw[gym]'"
        ) from exc
    return envs


def _env_id(envs: Any, env_id: str) -> str:
    if env_id not in envs.ENV_IDS:
        raise field_error("env_id", env_id, f"one of {', '.join(envs.ENV_IDS)}")
    return env_id


def _list(args: argparse.Namespace) -> int:
    envs = _envs()
    for env_id, kwargs in envs.ENV_IDS.items():
        print(f"{env_id}  (rig={kwargs['rig']})")
    return 0


def _check(args: argparse.Namespace) -> int:
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    envs = _envs()
    ids = [_env_id(envs, args.env_id)] if args.env_id else list(envs.ENV_IDS)
    for env_id in ids:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = gym.make(env_id)
            check_env(env.unwrapped)
            env.close()
        if caught:
            print(f"{env_id}: check_env passed with {len(caught)} warning(s): {caught[0].message}")
            return 1
        print(f"{env_id}: check_env passed, no warnings")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    envs = _envs()
    from ..controllers.registry import make_controller
    from ..envs.policies import ControllerPolicy, evaluate

    env_id = _env_id(envs, args.env_id)
    if isinstance(args.episodes, bool) or args.episodes < 1:
        raise field_error("--episodes", args.episodes, "an integer >= 1")
    settings = {**envs.ENV_IDS[env_id]}
    for text in args.settings:
        key, value = parse_assignment(text, "--set")
        settings[key] = value
    env = envs.CartSeesawVectorEnv(args.episodes, **settings)
    core = env._core
    if args.policy == "zero":
        policy, restart = (lambda obs: np.zeros((args.episodes, core.action_size))), None
    else:
        ctl = ControllerPolicy(make_controller(args.policy, core.settings.controller_rig()), env)
        policy, restart = ctl, ctl.restart
    start = time.perf_counter()
    out = evaluate(env, policy, seed=args.seed, restart=restart)
    seconds = time.perf_counter() - start
    result = {
        "env_id": env_id,
        "policy": args.policy,
        "episodes": args.episodes,
        "seed": args.seed,
        "mean_return": float(out["return"].mean()),
        "median_return": float(np.median(out["return"])),
        "min_return": float(out["return"].min()),
        "terminated_percent": float(100 * out["terminated"].mean()),
        "mean_steps": float(out["steps"].mean()),
        "seconds": seconds,
    }
    if args.json:
        print_json(result)
        return 0
    print(
        f"{env_id}, policy {args.policy}, {args.episodes} episodes (seed {args.seed}): "
        f"mean return {result['mean_return']:.4g}, median {result['median_return']:.4g}, "
        f"worst {result['min_return']:.4g}; {result['terminated_percent']:.0f} % ended early; "
        f"{result['mean_steps']:.0f} steps on average; {seconds:.2f} s"
    )
    return 0
