"""Named controllers, so scenarios, the CLI and the web lab can ask for one by name.

A factory takes the rig and the controller's settings (a dict of SI values from the scenario's
``[controller]`` table) and returns a controller. Unknown settings are errors, never ignored.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import field_error
from ..params import RigParams
from .base import AbstractController
from .basic import ConstantForce, StateFeedback, ZeroForce
from .user import is_user_reference, make_user_controller, user_summary

Factory = Callable[..., AbstractController]


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: its factory, its accepted settings with defaults, a summary."""

    name: str
    factory: Factory
    settings: Mapping[str, Any]
    summary: str


_REGISTRY: dict[str, ControllerSpec] = {}
_USER: dict[str, ControllerSpec] = {}
"""Specs of user controllers (``PATH.py:ClassName``) met so far; never listed as registered."""
_UNLISTED: set[str] = set()
_ON_DEMAND: dict[str, str] = {
    "excited": "cartseesaw.controllers.excitation",
    "homing": "cartseesaw.controllers.excitation",
}
"""Controllers that wrap another controller (plain Python, no compiled twin of their own), found
by name when a scenario asks for them and not listed among the controller families."""


def register_controller(
    name: str, factory: Factory, settings: Mapping[str, Any], summary: str, listed: bool = True
) -> None:
    """Register ``factory(rig, **settings)`` under ``name`` with its default settings.

    ``listed=False`` keeps a wrapper out of :func:`controller_names` (the families every engine
    runs); it is still found by name.
    """
    _REGISTRY[name] = ControllerSpec(name, factory, dict(settings), summary)
    if not listed:
        _UNLISTED.add(name)


def controller_names() -> list[str]:
    """Registered controller families, in registration order (wrappers not included)."""
    _load_builtin()
    return [n for n in _REGISTRY if n not in _UNLISTED]


def controller_spec(name: str) -> ControllerSpec:
    """The registered spec for ``name``; an unknown name lists the valid ones.

    A name of the form ``PATH.py:ClassName`` is a controller written by a user
    (:mod:`cartseesaw.controllers.user`): its file is imported once, and it takes no settings.
    """
    _load_builtin()
    if name not in _REGISTRY and name in _ON_DEMAND:
        import importlib

        importlib.import_module(_ON_DEMAND[name])
    if name not in _REGISTRY and is_user_reference(name):
        if name not in _USER:
            _USER[name] = ControllerSpec(
                name, lambda rig: make_user_controller(name, rig), {}, user_summary(name)
            )
        return _USER[name]
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, _REGISTRY, n=1)
        hint = f"did you mean '{close[0]}'?" if close else ""
        raise field_error("controller", name, f"one of {', '.join(_REGISTRY)}", hint)
    return _REGISTRY[name]


def make_controller(
    name: str, rig: RigParams, settings: Mapping[str, Any] | None = None
) -> AbstractController:
    """Build the controller ``name`` for ``rig`` with ``settings`` over its defaults."""
    spec = controller_spec(name)
    settings = dict(settings or {})
    unknown = sorted(set(settings) - set(spec.settings))
    if unknown:
        valid = ", ".join(spec.settings) or "none"
        raise field_error(
            f"controller.{unknown[0]}",
            settings[unknown[0]],
            f"a setting of '{name}'; valid settings: {valid}",
        )
    merged = {**spec.settings, **settings}
    return spec.factory(rig, **merged)


_BUILTIN_MODULES: list[str] = [
    "cartseesaw.controllers.lqr",
    "cartseesaw.controllers.placement",
    "cartseesaw.controllers.supervisory",
    "cartseesaw.controllers.pid",
    "cartseesaw.controllers.mpc",
]
"""Modules that register more controllers when first needed (filled by later layers)."""


def _load_builtin() -> None:
    import importlib

    for module in _BUILTIN_MODULES:
        importlib.import_module(module)


register_controller("none", lambda rig: ZeroForce(), {}, "zero force: the open-loop plant")
register_controller(
    "constant", lambda rig, force: ConstantForce(force), {"force": 0.0}, "a constant force [N]"
)
register_controller(
    "state-feedback",
    lambda rig, gains, feedforward: StateFeedback(gains, feedforward),
    {"gains": [6.73, 2.23, -0.38, -0.16], "feedforward": False},
    "u = -K (x - x*) with given gains, optionally + tau* feed-forward",
)
