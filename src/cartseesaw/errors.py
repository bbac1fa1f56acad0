"""Exception hierarchy.

Every error the package raises on purpose derives from :class:`CartSeesawError`, and also from the
matching built-in, so callers can catch either. Messages say what was wrong, what was received,
what was expected and, where it helps, a hint.
"""

from __future__ import annotations


class CartSeesawError(Exception):
    """Root of every error raised on purpose by cartseesaw."""


class ParameterError(CartSeesawError, ValueError):
    """A parameter, scenario key or argument has an invalid value."""


class ScenarioError(ParameterError):
    """A scenario file or dictionary is malformed."""


class SafetyLimitError(CartSeesawError, RuntimeError):
    """A rig left its safe operating envelope."""


class DependencyNotInstalled(CartSeesawError, ImportError):
    """An optional dependency is missing; the message names the install command."""


def field_error(field: str, got: object, expected: str, hint: str = "") -> ParameterError:
    """Build a :class:`ParameterError` in the project's one-line form.

    Parameters
    ----------
    field : str
        Name of the offending field, as the user wrote it.
    got : object
        The value received.
    expected : str
        What would have been accepted.
    hint : str, optional
        How to fix it.

    Returns
    -------
    ParameterError
        The error, ready to raise.

    Examples
    --------
    >>> str(field_error("cart_mass", -1.0, "a finite number > 0 [kg]"))
    'cart_mass: got -1.0, expected a finite number > 0 [kg]'
    """
    message = f"{field}: got {_show(got)}, expected {expected}"
    if hint:
        message += f" ({hint})"
    return ParameterError(message)


def _show(value: object) -> str:
    """A received value as the user would write it: NumPy scalars and arrays as plain numbers.

    Examples
    --------
    >>> import numpy as np
    >>> _show(np.float64(0.5)), _show(np.array([1.0, 2.5])), _show("0.5kg")
    ('0.5', '[1.0, 2.5]', "'0.5kg'")
    >>> _show((np.int64(3), 0.25)), _show((1.5,))
    ('(3, 0.25)', '(1.5,)')
    """
    if hasattr(value, "dtype") and hasattr(value, "tolist"):  # a NumPy scalar or array
        value = value.tolist()
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, tuple):
        return "(" + ", ".join(_show(v) for v in value) + ("," if len(value) == 1 else "") + ")"
    return repr(value)


def require_extra(module: str, extra: str) -> None:
    """Raise :class:`DependencyNotInstalled` naming the install command if ``module`` is missing."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise DependencyNotInstalled(
            f"{module} is not installed; it comes with the '{extra}' extra: "
            f"pip install 'cartseesaw[{extra}]'"
        )


def check_number(
    field: str, value: object, unit: str, *, minimum: float = 0.0, inclusive: bool = False
) -> float:
    """``value`` as a float if it is a finite number above ``minimum`` (or at it, ``inclusive``).

    The one validator of bounded settings; the error names the field, the value and the range.

    Examples
    --------
    >>> check_number("controller.k_i", 2, "N/(m*s)")
    2.0
    >>> check_number("runner.spin", 0.0, "s", inclusive=True)
    0.0
    """
    bound = f"{'>=' if inclusive else '>'} {minimum:g}"
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != value
        or value in (float("inf"), float("-inf"))
    ):
        raise field_error(field, value, f"a finite number {bound} [{unit}]")
    if value < minimum or (value == minimum and not inclusive):
        raise field_error(field, value, f"a finite number {bound} [{unit}]")
    return float(value)
