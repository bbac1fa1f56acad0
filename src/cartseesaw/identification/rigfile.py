"""Fitted rig presets: ``fitted.toml``, read by every command's ``--rig-file``.

The file names a base preset and flat parameter overrides (SI), the same two things a scenario
holds, so it resolves through the one path every command already uses
(:func:`cartseesaw.params.with_overrides`)::

    preset = "pneumatic"

    [params]
    cart_mass = 0.3981
    valve_dead_band = 0.0879

    [provenance]        # what made it; not read back into the rig
    runs = ["runs/chirp", "runs/prbs"]
    ...

Run folders written with ``--rig-file`` record the resolved preset and parameters in their
``scenario.toml``, so they reproduce without the file.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import field_error
from ..params import RigParams, preset, with_overrides

RIG_FILE_KEYS = ("preset", "params", "provenance")


def read_rig_file(path: str | Path) -> tuple[str, dict[str, Any]]:
    """The (base preset name, parameter overrides) of a rig file, both validated."""
    from ..io.config import read_toml

    data = read_toml(path, "--rig-file")
    unknown = sorted(set(data) - set(RIG_FILE_KEYS))
    if unknown:
        raise field_error(f"{path}: {unknown[0]}", data[unknown[0]], f"one of {RIG_FILE_KEYS}")
    name = data.get("preset")
    if not isinstance(name, str):
        raise field_error(f"{path}: preset", name, "the name of a base preset, e.g. 'pneumatic'")
    params = data.get("params", {})
    if not isinstance(params, Mapping):
        raise field_error(f"{path}: params", params, "a table of NAME = VALUE")
    try:
        with_overrides(preset(name), params)
    except ValueError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    return name, dict(params)


def load_rig_file(path: str | Path) -> RigParams:
    """The rig a rig file describes."""
    name, params = read_rig_file(path)
    return with_overrides(preset(name), params)


def rig_file_text(base: str, params: Mapping[str, Any], provenance: Mapping[str, Any]) -> str:
    """The TOML text of a rig file."""
    import tomli_w

    header = (
        "# A rig preset fitted by 'cartseesaw identify'. Use it with --rig-file on simulate,\n"
        "# run, lab, montecarlo and design. SI units; see docs/identification.md.\n"
    )
    body = {"preset": base, "params": dict(params), "provenance": dict(provenance)}
    return header + tomli_w.dumps(body)
