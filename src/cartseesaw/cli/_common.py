"""Shared CLI pieces: the scenario override flags, output folders and human formatting."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from ..errors import field_error
from ..timing import N_SUB_RIGID, N_SUB_STIFF


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Show real defaults and keep the examples' line breaks.

    A default is shown only when it means something: not for flags (``False``), empty lists, or
    ``None`` (an option that falls back to the scenario's value, whose default its help names),
    and not when the help already says it.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        hidden = default is None or default is False or default is argparse.SUPPRESS
        if "default" in text or hidden or (isinstance(default, list) and not default):
            return text
        return f"{text} (default: %(default)s)"


SCENARIO_DEFAULTS: dict[str, Any] = {
    "controller": "none",
    "setpoint": 0.0,
    "preset": "paper",
    "plant": "nonlinear",
    "estimator": "ideal",
    "duration": 10.0,
    "dt": 0.001,
    "n_sub": 1,
    "delay": 0,
    "seed": 0,
}
"""What a scenario flag falls back to without a scenario file (``Scenario()``, checked by a
test), shown in ``--help``; a scenario file's own values come first. ``n_sub`` is the ``paper``
rig's; ``--help`` names each rig's."""


def _dflt(key: str) -> str:
    return (
        f"(default: the scenario's, else {SCENARIO_DEFAULTS[key]:g})"
        if isinstance(SCENARIO_DEFAULTS[key], float)
        else f"(default: the scenario's, else {SCENARIO_DEFAULTS[key]})"
    )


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

    ``preset_flags`` names the rig-preset flag: ``--rig`` in every command (``run`` also takes
    its old spelling ``--preset``; what runs the rig there is ``--backend``).
    """
    p.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO.toml",
        help="scenario file; without it the 'paper' preset is used",
    )
    p.add_argument(
        "--controller",
        metavar="NAME",
        help=(
            "controller name (see 'cartseesaw info'), or PATH.py:ClassName for your own class "
            f"{_dflt('controller')}"
        ),
    )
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
    p.add_argument(
        "--setpoint", type=float, metavar="R", help=f"cart set point [m] {_dflt('setpoint')}"
    )
    p.add_argument("--setpoint-mm", type=float, metavar="R_MM", help="cart set point [mm]")
    p.add_argument(
        *preset_flags,
        dest="preset",
        metavar="PRESET",
        help=f"rig preset: paper or pneumatic {_dflt('preset')}",
    )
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
    p.add_argument("--plant", choices=["nonlinear", "linear"], help=f"plant model {_dflt('plant')}")
    p.add_argument(
        "--estimator",
        metavar="NAME",
        help="state estimator: ideal, differentiator, kalman (see 'cartseesaw info') "
        + _dflt("estimator"),
    )
    if duration:
        p.add_argument(
            "--duration", type=float, metavar="S", help=f"simulated time [s] {_dflt('duration')}"
        )
    p.add_argument("--dt", type=float, metavar="S", help=f"sample period [s] {_dflt('dt')}")
    p.add_argument(
        "--n-sub",
        type=int,
        metavar="N",
        help="RK4 sub-steps per sample, at most 1000 (default: the scenario's, else the rig's: "
        f"{N_SUB_RIGID} ideal, {N_SUB_STIFF} pneumatic or with friction)",
    )
    p.add_argument(
        "--delay",
        type=int,
        choices=[0, 1],
        help=f"computation delay [samples] {_dflt('delay')}",
    )
    p.add_argument("--seed", type=int, metavar="S", help=f"noise seed {_dflt('seed')}")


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
        controller = dict(data.get("controller", {}))
        if args.controller and args.controller != controller.get("name"):
            controller = {"name": args.controller}
        controller.setdefault("name", "none")
        for text in args.settings:
            key, value = parse_assignment(text, "--set")
            controller[key] = value
        if q is not None or r is not None:
            from ..controllers.registry import controller_names, controller_spec

            if "q" not in controller_spec(controller["name"]).settings:
                lqr_based = [n for n in controller_names() if "q" in controller_spec(n).settings]
                raise field_error(
                    "--q" if q is not None else "--r",
                    q if q is not None else r,
                    f"a controller with LQR weights ({', '.join(lqr_based)}), "
                    f"not '{controller['name']}'",
                )
        if q is not None:
            controller["q"] = parse_floats(q, "--q", 4)
        if r is not None:
            controller["r"] = parse_floats(r, "--r", 1)[0]
            q_now = controller.get("q", controller_spec(controller["name"]).settings["q"])
            if isinstance(q_now, list | tuple) and all(isinstance(v, int | float) for v in q_now):
                from ._validate import check_lqr_weights

                check_lqr_weights([float(v) for v in q_now], controller["r"], r)
        data["controller"] = controller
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
    from ..errors import ParameterError, ScenarioError

    try:
        return scenario_from_dict(data)
    except ParameterError as exc:
        if q is not None or r is not None:
            from ._validate import lqr_weights_error

            flagged = lqr_weights_error(exc, q, r)
            if flagged is not exc:
                raise flagged from None
        if isinstance(exc, ScenarioError):
            raise ScenarioError(f"{prefix}{exc}") from None
        raise


def print_json(obj: Any) -> None:
    """Print JSON (non-finite floats as null) on stdout."""
    from ..plain import plain

    json.dump(plain(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def fmt_mm(value: float) -> str:
    """A length in mm for people."""
    return f"{value * 1e3:+.2f} mm"


def fmt_deg(value: float) -> str:
    """An angle in degrees for people."""
    return f"{math.degrees(value):+.3f} deg"


def step_lines(metrics: dict[str, Any]) -> list[str]:
    """The steady-state error, settling time and overshoot lines of a run's summary.

    They describe a settled step; where the verdict withholds one (a signal that still rings or
    drifts, a run on an end stop or saturated: :mod:`cartseesaw.analysis.verdict`) the line says
    why instead of printing a number averaged over the motion.
    """
    from ..analysis.verdict import withheld

    def value(key: str, fmt: Any) -> str:
        why = withheld(metrics, key)
        if why:
            return f"n/a ({why})"
        v = metrics[key]
        if key.startswith("overshoot") and not math.isfinite(v):
            return "n/a (step below 1 mm)"
        return fmt(v)

    return [
        f"steady-state error r {value('steady_state_error_r', fmt_mm)}, "
        f"theta {value('steady_state_error_theta', fmt_deg)}",
        f"settling time (2 %) r {value('settling_time_r', lambda v: f'{v:.3f} s')}, "
        f"overshoot r {value('overshoot_r', lambda v: f'{v:.1f} %')}, "
        f"peak force {metrics['peak_force']:.3f} N",
    ]
