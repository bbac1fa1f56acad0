"""``cartseesaw equilibrium``, ``linearize``, ``modes`` and ``info``: the model, no simulation."""

from __future__ import annotations

import argparse
import math

from ._common import add_command, fmt_deg, fmt_mm, print_json

UNDAMPED_REAL_PART = 1e-9
"""An eigenvalue with a real part below this [1/s] is not unstable (round-off of a zero)."""
ZERO_REAL_PART = 1e-12
"""A real part below this [1/s] is printed as 0."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands."""
    p = add_command(
        sub,
        "equilibrium",
        "equilibrium angle and holding force for a cart position",
        "  cartseesaw equilibrium --r 0.1\n  cartseesaw equilibrium --r -0.05 --json\n",
    )
    _model_args(p)
    p.set_defaults(func=run_equilibrium)

    p = add_command(
        sub,
        "linearize",
        "A and B of the linearisation at an equilibrium",
        "  cartseesaw linearize --r 0\n  cartseesaw linearize --r 0.1 --json\n",
    )
    _model_args(p)
    p.set_defaults(func=run_linearize)

    p = add_command(
        sub,
        "modes",
        "eigenvalues, frequencies, damping and mode shapes of the linearisation",
        "  cartseesaw modes --r 0\n  cartseesaw modes --r 0.1 --json\n",
    )
    _model_args(p)
    p.set_defaults(func=run_modes)

    p = add_command(
        sub,
        "info",
        "parameters with units and sources, presets and controllers",
        "  cartseesaw info\n  cartseesaw info --rig paper --json\n",
    )
    p.add_argument("--rig", default="paper", metavar="PRESET", help="rig preset")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=run_info)


def _model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--r", type=float, required=True, metavar="R", help="cart position r* [m]")
    p.add_argument("--rig", default="paper", metavar="PRESET", help="rig preset")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter override (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print JSON (SI units)")


def _plant(args: argparse.Namespace):
    from ..params import preset, with_overrides
    from ..plant import CartSeesawPlant
    from ._common import parse_assignment

    overrides = dict(parse_assignment(t, "--param") for t in args.param)
    return CartSeesawPlant(with_overrides(preset(args.rig), overrides).seesaw)


def _check_r(plant, r: float) -> None:
    from ..errors import field_error

    half = plant.params.half_stroke
    if not math.isfinite(r):
        raise field_error("--r", r, "a finite cart position [m]")
    if abs(r) > half:
        raise field_error("--r", r, f"|r| <= {half:g} m (the stroke)", hint="--r takes metres")


def run_equilibrium(args: argparse.Namespace) -> int:
    """Print the equilibrium."""
    plant = _plant(args)
    _check_r(plant, args.r)
    eq = plant.equilibrium(args.r)
    if args.json:
        print_json({"r": eq.r, "theta": eq.theta, "tau": eq.tau})
        return 0
    print(
        f"cart at r = {fmt_mm(eq.r)}: seesaw angle theta* = {fmt_deg(eq.theta)}, "
        f"holding force tau* = {eq.tau:+.4f} N"
    )
    return 0


def run_linearize(args: argparse.Namespace) -> int:
    """Print A, B and the eigenvalues."""
    import numpy as np

    from ..plant import is_controllable, is_observable

    plant = _plant(args)
    _check_r(plant, args.r)
    a, b = plant.linearize(args.r)
    ev = plant.eigenvalues(args.r)
    if args.json:
        print_json(
            {
                "r": args.r,
                "A": a.tolist(),
                "B": b.tolist(),
                "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
            }
        )
        return 0
    np.set_printoptions(precision=5, suppress=True, linewidth=100)
    print(f"linearisation at r* = {fmt_mm(args.r)} (state [r, r_dot, theta, theta_dot], SI):")
    print("A =")
    print(a)
    print("B =", b)
    print("open-loop eigenvalues [1/s]:")
    for e in ev:
        unstable = e.real > UNDAMPED_REAL_PART
        kind = "unstable" if unstable else "oscillatory" if abs(e.imag) > 0 else "stable"
        freq = f", {abs(e.imag) / (2 * math.pi):.3f} Hz" if abs(e.imag) > 0 else ""
        re_part = 0.0 if abs(e.real) < ZERO_REAL_PART else e.real  # no "-0.0000" if undamped
        print(f"  {re_part:+.4f} {e.imag:+.4f}j   ({kind}{freq})")
    c_r, c_th = np.array([[1.0, 0, 0, 0]]), np.array([[0, 0, 1.0, 0]])
    print(
        f"controllable: {is_controllable(a, b)}; observable from r: {is_observable(a, c_r)}, "
        f"from theta: {is_observable(a, c_th)}"
    )
    return 0


def run_modes(args: argparse.Namespace) -> int:
    """Print the modal analysis in display units (mm, deg, Hz)."""
    from ..modal import modal_analysis

    plant = _plant(args)
    _check_r(plant, args.r)
    result = modal_analysis(plant, args.r)
    if args.json:
        print_json(result.to_dict())
        return 0
    print(
        f"modes at r* = {fmt_mm(result.r_star)} (theta* = {fmt_deg(result.theta_star)}, "
        f"tau* = {result.tau_star:+.4f} N)"
    )
    print("  eigenvalue [1/s]        kind         f [Hz]  zeta     shape: theta per r, phase")
    for mode in result.modes:
        ev = mode.eigenvalue
        re_part = 0.0 if abs(ev.real) < 1e-9 else ev.real  # no "-0.0000" for undamped modes
        zeta = 0.0 if abs(re_part) == 0.0 else mode.damping
        print(
            f"  {re_part:+8.4f} {ev.imag:+9.4f}j   {mode.kind:<11}  {mode.frequency_hz:6.3f}  "
            f"{zeta:+.4f}  {mode.theta_per_r:+.4f} deg/mm at {mode.theta_phase_deg:+6.1f} deg"
        )
    print("(shape: seesaw amplitude per 1 mm of cart amplitude; phase 180 deg = opposite sense)")
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Print the parameter table."""
    from ..controllers.registry import controller_names, controller_spec
    from ..controllers.user import FORM
    from ..estimators import estimator_names
    from ..params import parameter_table, preset, preset_names

    rig = preset(args.rig)
    rows = parameter_table(rig)
    if args.json:
        print_json(
            {
                "preset": rig.name,
                "parameters": rows,
                "presets": preset_names(),
                "controllers": controller_names(),
                "estimators": estimator_names(),
            }
        )
        return 0
    print(f"rig preset '{rig.name}' (presets: {', '.join(preset_names())})")
    group = None
    for row in rows:
        if row["group"] != group:
            group = row["group"]
            print(f"\n[{group}]")
        value = row["value"]
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        mark = "  (assumed)" if row["assumed"] else ""
        print(f"  {row['name']:<24} {text:>12} {row['unit']:<11} {row['source']}{mark}")
    print("\ncontrollers:")
    for name in controller_names():
        print(f"  {name:<22} {controller_spec(name).summary}")
    print(f"  {FORM:<22} your own class in a Python file (docs/controllers.md)")
    print(f"\nestimators: {', '.join(estimator_names())}")
    return 0
