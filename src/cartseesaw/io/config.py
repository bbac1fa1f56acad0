"""Reading and writing scenario TOML files."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from ..errors import ParameterError, ScenarioError
from ..scenario import Scenario, scenario_from_dict


def read_toml(
    path: str | Path,
    field: str = "scenario",
    error: type[ParameterError] = ScenarioError,
    hint: str = "",
) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a one-line error naming ``field``.

    ``error`` is the exception class raised (a :class:`ParameterError`); ``hint`` is appended
    to the message of a file that is not valid TOML.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error(f"{field}: got {str(path)!r}, expected an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{field}: cannot read {str(path)!r}: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        extra = f" ({hint})" if hint else ""
        raise error(f"{field}: {str(path)!r} is not valid TOML: {exc}{extra}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file."""
    data = read_toml(path)
    try:
        return scenario_from_dict(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as TOML text (SI units)."""
    data = scenario.to_dict()
    header = "# cartseesaw scenario, resolved; every value in SI units.\n"
    return header + tomli_w.dumps(_drop_none(data))


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value
