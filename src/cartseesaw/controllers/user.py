"""Controllers written by users, in plain Python, named ``PATH.py:ClassName``.

A user writes a class with the controller contract (``docs/controllers.md``) in a file of their own:

- ``initial_state()``: the controller state at t = 0 (any value; ``None`` is fine);
- ``step(state, measurement, reference, t) -> (force, state)``: the force command [N] and the
  next state; ``measurement`` is ``[r, r_dot, theta, theta_dot]`` (SI, an array the caller reuses:
  copy it to keep it), ``reference`` is ``[r*, r_dot*, theta*, theta_dot*, tau*]``;
- optional: ``name`` (str), ``log_names`` (tuple of str) with ``log_values(state)`` (one float
  each), ``describe()`` (a dict of settings).

The constructor takes no argument, or one: the rig (:class:`cartseesaw.params.RigParams`), for a
controller that designs itself from the rig's parameters.

Such a controller runs on the interpreted (Python) engine, which calls the same plant and sensor
kernels as the compiled one. Every problem (the file, the class, the contract, the constructor, a
``step`` that raises or returns a non-finite force) is a :class:`ParameterError` naming the field
``controller``, the reference given and what was expected. This module reads the file and does no
other I/O.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError, field_error
from ..params import RigParams
from .base import AbstractController

FORM = "PATH.py:ClassName"
"""How a user controller is named on the command line and in a scenario's ``[controller]``."""
REQUIRED = ("initial_state", "step")
"""Methods a user controller must have."""


def is_user_reference(name: str) -> bool:
    """Whether a controller name refers to a file (``PATH.py:ClassName``), not to the registry.

    Examples
    --------
    >>> is_user_reference("examples/custom_controller.py:SaturatedStateFeedback")
    True
    >>> is_user_reference("lqr-ff")
    False
    """
    return ":" in name or name.endswith(".py")


def _fail(reference: str, expected: str, hint: str = "") -> ParameterError:
    return field_error("controller", reference, expected, hint)


def _reason(exc: BaseException) -> str:
    """An exception as one line: its type and its message."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load_user_class(reference: str) -> type:
    """Import the file of ``reference`` (``PATH.py:ClassName``) and return the class.

    The file is imported under a module name unique to its absolute path, so two files with the
    same name do not collide, and a file is imported once per process.
    """
    path_text, colon, class_name = reference.rpartition(":")
    if not colon or not path_text or not class_name:
        raise _fail(reference, f"{FORM}: a Python file, a colon, then the class name")
    if not path_text.endswith(".py"):
        raise _fail(reference, f"{FORM}: the file must end in .py")
    if not class_name.isidentifier():
        raise _fail(reference, f"{FORM}, with a Python class name after the colon")
    path = Path(path_text).expanduser().resolve()
    if not path.is_file():
        raise _fail(reference, f"{FORM} naming an existing file", f"no file {path}")
    module_name = "cartseesaw_user_" + hashlib.sha256(str(path).encode()).hexdigest()[:16]
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, path)
        if spec is None or spec.loader is None:
            raise _fail(reference, f"{FORM} naming an importable Python file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module  # dataclasses and pickling look the module up here
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[module_name]
            raise _fail(reference, "a Python file that imports cleanly", _reason(exc)) from None
    cls = getattr(module, class_name, None)
    if not inspect.isclass(cls):
        found = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and _fits(v))
        hint = f"classes with the contract in {path.name}: {', '.join(found)}" if found else ""
        raise _fail(reference, f"a class named {class_name!r} in {path.name}", hint)
    missing = [m for m in REQUIRED if not callable(getattr(cls, m, None))]
    if missing:
        raise _fail(
            reference,
            "a class with methods initial_state() and step(state, measurement, reference, t)",
            f"{class_name} has no {' or '.join(missing)}",
        )
    return cls


def _fits(cls: type) -> bool:
    return all(callable(getattr(cls, m, None)) for m in REQUIRED)


def _takes_rig(cls: type, reference: str) -> bool:
    """Whether the constructor takes the rig (one parameter) or nothing."""
    try:
        params = list(inspect.signature(cls).parameters.values())
    except (TypeError, ValueError):  # a C-level or odd constructor: call it without arguments
        return False
    positional = [
        p
        for p in params
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty
    ]
    required_kw = [p for p in params if p.kind is p.KEYWORD_ONLY and p.default is p.empty]
    if len(positional) > 1 or required_kw:
        raise _fail(
            reference,
            "a class whose constructor takes no argument or one (the rig)",
            f"{cls.__name__}{inspect.signature(cls)}",
        )
    return len(positional) == 1


class UserController(AbstractController):
    """A user's controller object behind the :class:`AbstractController` contract.

    It forwards to the user's object and checks what comes back, so that a mistake in the user's
    code is one line naming the controller, never a traceback from deep in the simulator.
    """

    def __init__(self, reference: str, inner: Any) -> None:
        self.reference = reference
        self.inner = inner
        self.name = str(getattr(inner, "name", None) or reference)
        names = getattr(inner, "log_names", ())
        if isinstance(names, str) or not all(isinstance(n, str) for n in names):
            raise _fail(reference, "log_names as a tuple of strings", f"got {names!r}")
        self.log_names = tuple(names)
        if self.log_names and not callable(getattr(inner, "log_values", None)):
            raise _fail(reference, "a log_values(state) method beside log_names")

    def initial_state(self) -> Any:
        """The user's initial state."""
        try:
            return self.inner.initial_state()
        except Exception as exc:
            raise _fail(self.reference, "initial_state() to return", _reason(exc)) from None

    def step(
        self, state: Any, measurement: np.ndarray, reference: np.ndarray, t: float
    ) -> tuple[float, Any]:
        """Call the user's ``step``; check it returned ``(finite force, state)``."""
        try:
            out = self.inner.step(state, measurement, reference, t)
        except Exception as exc:
            raise _fail(
                self.reference,
                "step(...) to return (force, state)",
                f"at t = {t:g} s: " + _reason(exc),
            ) from None
        if not isinstance(out, tuple) or len(out) != 2:
            raise _fail(
                self.reference,
                "step(...) to return a pair (force, state)",
                f"at t = {t:g} s it returned {_short(out)}",
            )
        force, new_state = out
        try:
            value = float(force)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            raise _fail(
                self.reference,
                "step(...) to return a finite force [N]",
                f"at t = {t:g} s it returned force {_short(force)}",
            )
        return value, new_state

    def log_values(self, state: Any) -> tuple[float, ...]:
        """The user's logged values, one per name."""
        if not self.log_names:
            return ()
        try:
            values = tuple(float(v) for v in self.inner.log_values(state))
        except Exception as exc:
            raise _fail(
                self.reference, "log_values(state) to return numbers", _reason(exc)
            ) from None
        if len(values) != len(self.log_names):
            raise _fail(
                self.reference,
                f"log_values(state) to return {len(self.log_names)} values, one per log_names",
                f"got {len(values)}",
            )
        return values

    def describe(self) -> dict[str, Any]:
        """The reference (so the scenario reruns it) and the user's own description."""
        extra: dict[str, Any] = {}
        if callable(getattr(self.inner, "describe", None)):
            try:
                extra = dict(self.inner.describe())
            except Exception as exc:
                raise _fail(self.reference, "describe() to return a dict", _reason(exc)) from None
        return {**extra, "name": self.reference}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def make_user_controller(reference: str, rig: RigParams) -> UserController:
    """Load ``PATH.py:ClassName``, build it (``ClassName()`` or ``ClassName(rig)``), wrap it."""
    cls = load_user_class(reference)
    takes_rig = _takes_rig(cls, reference)
    try:
        inner = cls(rig) if takes_rig else cls()
    except Exception as exc:
        call = f"{cls.__name__}(rig)" if takes_rig else f"{cls.__name__}()"
        raise _fail(reference, f"{call} to build a controller", _reason(exc)) from None
    return UserController(reference, inner)


def user_summary(reference: str) -> str:
    """The first line of the class docstring, for listings."""
    doc = inspect.getdoc(load_user_class(reference)) or ""
    return doc.splitlines()[0] if doc else f"a user controller from {reference}"
