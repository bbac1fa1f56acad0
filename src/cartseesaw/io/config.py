"""Reading and writing scenario TOML files."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from ..errors import ScenarioError
from ..scenario import Scenario, scenario_from_dict


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a one-line :class:`ScenarioError`."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(
            f"scenario: got {str(path)!r}, expected an existing TOML file"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario: cannot read {str(path)!r}: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario: {str(path)!r} is not valid TOML: {exc}") from None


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
