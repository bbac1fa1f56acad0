"""Shared CLI pieces: the scenario override flags, output folders and human formatting."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from ..errors import field_error


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Show defaults and keep the examples' line breaks."""


def add_command(sub: Any, name: str, help_text: str, examples: str) -> argparse.ArgumentParser:
    """Add a subcommand parser with its examples in the epilog."""
    return sub.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog="examples:\n" + examples,
        formatter_class=HelpFormatter,
    )


def parse_floats(text: str, field: str, count: int | None = None) -> list[float]:
    """Parse 'a,b,c' into floats, with a one-line error naming the flag."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise field_error(field, text, "comma-separated numbers") from None
    if count is not None and len(values) != count:
        raise field_error(field, text, f"{count} comma-separated numbers")
    if not all(math.isfinite(v) for v in values):
        raise field_error(field, text, "finite numbers")
    return values


def parse_assignment(text: str, field: str) -> tuple[str, Any]:
    """Parse KEY=VALUE; VALUE is read as TOML (numbers, true/false, [lists], "strings")."""
    import tomllib

    if "=" not in text:
        raise field_error(field, text, "KEY=VALUE")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


def add_scenario_args(
    p: argparse.ArgumentParser, *, duration: bool = True, preset_flags: tuple[str, ...] = ("--rig",)
) -> None:
    """The flags every simulating command shares; they override the scenario file.

    ``preset_flags`` names the rig-preset flag: ``--rig`` for ``simulate``; ``run`` uses
    ``--preset``, because there ``--rig`` picks the runtime rig (virtual, nidaq, ...).
    """
    p.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO.toml",
        help="scenario file; without it the 'paper' preset is used",
    )
    p.add_argument("--controller", metavar="NAME", help="controller name (see 'cartseesaw info')")
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a controller setting, SI (repeatable), e.g. --set force=0.5",
    )
    p.add_argument(
        "--q", metavar="Q1,Q2,Q3,Q4", help="LQR state weights diag(Q) (LQR-based controllers)"
    )
    p.add_argument("--r", metavar="R", help="LQR input weight R > 0 (LQR-based controllers)")
    p.add_argument(
        "--x0", metavar="R,RDOT,THETA,THETADOT", help="initial state [m, m/s, rad, rad/s]"
    )
    p.add_argument("--setpoint", type=float, metavar="R", help="cart set point [m]")
    p.add_argument("--setpoint-mm", type=float, metavar="R_MM", help="cart set point [mm]")
    p.add_argument(*preset_flags, dest="preset", metavar="PRESET", help="rig preset (e.g. paper)")
    p.add_argument(
        "--rig-file",
        metavar="FILE",
        help="a rig preset file (e.g. fitted.toml from 'cartseesaw identify'): its preset and "
        "parameters, under the scenario's and --param overrides",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a rig parameter override, SI or with a unit suffix (repeatable)",
    )
    p.add_argument("--plant", choices=["nonlinear", "linear"], help="plant model")
    p.add_argument(
        "--estimator",
        metavar="NAME",
        help="state estimator: ideal, differentiator, kalman (see 'cartseesaw info')",
    )
    if duration:
        p.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    p.add_argument("--dt", type=float, metavar="S", help="sample period [s]")
    p.add_argument("--n-sub", type=int, metavar="N", help="RK4 sub-steps per sample")
    p.add_argument("--delay", type=int, choices=[0, 1], help="computation delay [samples]")
    p.add_argument("--seed", type=int, metavar="S", help="noise seed")


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The scenario file (or the default) with the flags applied, validated."""
    from ..io.config import read_toml
    from ..scenario import scenario_from_dict

    data: dict[str, Any] = read_toml(args.scenario) if args.scenario else {}
    prefix = f"{args.scenario}: " if args.scenario else ""
    rig_file = getattr(args, "rig_file", None)
    if rig_file:
        from ..identification.rigfile import read_rig_file

        if args.preset:
            raise field_error("--rig-file", rig_file, "either a rig file or a preset flag")
        base, params = read_rig_file(rig_file)
        data["preset"] = base
        data["params"] = {**params, **data.get("params", {})}
    if args.preset:
        data["preset"] = args.preset
    if args.plant:
        data["plant"] = args.plant
    if getattr(args, "estimator", None):
        data["estimator"] = {"name": args.estimator}
    for text in args.param:
        key, value = parse_assignment(text, "--param")
        data.setdefault("params", {})[key] = value
    q = getattr(args, "q", None)
    r = getattr(args, "r", None)
    if args.controller or args.settings or q is not None or r is not None:
        ctl = dict(data.get("controller", {}))
        if args.controller and args.controller != ctl.get("name"):
            ctl = {"name": args.controller}
        ctl.setdefault("name", "none")
        for text in args.settings:
            key, value = parse_assignment(text, "--set")
            ctl[key] = value
        if q is not None or r is not None:
            from ..controllers.registry import controller_names, controller_spec

            if "q" not in controller_spec(ctl["name"]).settings:
                lqr_based = [n for n in controller_names() if "q" in controller_spec(n).settings]
                raise field_error(
                    "--q" if q is not None else "--r",
                    q if q is not None else r,
                    f"a controller with LQR weights ({', '.join(lqr_based)}), not '{ctl['name']}'",
                )
        if q is not None:
            ctl["q"] = parse_floats(q, "--q", 4)
        if r is not None:
            ctl["r"] = parse_floats(r, "--r", 1)[0]
        data["controller"] = ctl
    if args.x0:
        x0 = parse_floats(args.x0, "--x0", 4)
        data["initial"] = dict(zip(("r", "r_dot", "theta", "theta_dot"), x0, strict=True))
    if args.setpoint is not None and args.setpoint_mm is not None:
        raise field_error("--setpoint", args.setpoint, "either --setpoint or --setpoint-mm")
    if args.setpoint is not None:
        data["reference"] = {"setpoint": args.setpoint}
    if args.setpoint_mm is not None:
        data["reference"] = {"setpoint_mm": args.setpoint_mm}
    sim = dict(data.get("sim", {}))
    for flag, key in (
        ("duration", "duration"),
        ("dt", "dt"),
        ("n_sub", "n_sub"),
        ("delay", "delay_steps"),
        ("seed", "seed"),
    ):
        value = getattr(args, flag, None)
        if value is not None:
            sim[key] = value
    if sim:
        data["sim"] = sim
    from ..errors import ScenarioError

    try:
        return scenario_from_dict(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{prefix}{exc}") from None


def print_json(obj: Any) -> None:
    """Print JSON (non-finite floats as null) on stdout."""
    from ..analysis.metrics import json_safe

    json.dump(json_safe(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def fmt_mm(value: float) -> str:
    """A length in mm for people."""
    return f"{value * 1e3:+.2f} mm"


def fmt_deg(value: float) -> str:
    """An angle in degrees for people."""
    return f"{math.degrees(value):+.3f} deg"
