"""``cartseesaw design lqr|place|check|mpc``: state-feedback gains and their closed loop."""

from __future__ import annotations

import argparse
import math

from ._common import add_command, parse_floats

EXAMPLES = """  cartseesaw design lqr --q 100,1,10,100 --r 1
  cartseesaw design lqr --q 100,1,10,100 --r 1 --at 0.06 --discrete --json
  cartseesaw design place --poles -3+3j,-3-3j,-4+10j,-4-10j
  cartseesaw design place --gamma 2088,840,182,14
  cartseesaw design check --gains 6.73,2.23,-0.38,-0.16
  cartseesaw design mpc --set horizon=50 --set moves=12
"""

LQR_EXAMPLES = """  cartseesaw design lqr                                   # the default Q and R
  cartseesaw design lqr --q 27.1,0.108,0,0 --r 1          # the paper's printed gains, nearly
  cartseesaw design lqr --q 100,1,10,100 --r 0.1 --at 0.06  # at r* = 60 mm
  cartseesaw design lqr --discrete --dt 0.001 --json      # DARE on the 1 ms ZOH model
  cartseesaw simulate --controller lqr --q 100,1,10,100 --r 0.1 --x0 0.08,0,0,0  # try it
"""
PLACE_EXAMPLES = """  cartseesaw design place --poles -3+3j,-3-3j,-4+10j,-4-10j
  cartseesaw design place --gamma 2088,840,182,14 --json
"""
CHECK_EXAMPLES = """  cartseesaw design check --gains 6.73,2.23,-0.38,-0.16
  cartseesaw design check --gains 6.73,2.23,-0.38,-0.16 --discrete --at 0.06
"""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``design`` with its three actions."""
    p = add_command(sub, "design", "design or check a state-feedback gain", EXAMPLES)
    dsub = p.add_subparsers(dest="design_command", metavar="ACTION")

    lp = add_command(dsub, "lqr", "LQR gain (CARE, or DARE on the 1 ms ZOH model)", LQR_EXAMPLES)
    lp.add_argument("--q", default="100,1,10,100", metavar="Q1,Q2,Q3,Q4", help="diag(Q)")
    lp.add_argument("--r", default="1", metavar="R", help="input weight R > 0 [1/N^2]")
    _common(lp)
    lp.add_argument("--discrete", action="store_true", help="DARE on the ZOH model at --dt")
    lp.add_argument("--dt", type=float, default=1e-3, metavar="S", help="sample period [s]")
    lp.set_defaults(func=run_lqr)

    pp = add_command(dsub, "place", "pole placement (Eq. 11) from poles or gamma", PLACE_EXAMPLES)
    pp.add_argument(
        "--poles",
        metavar="P1,P2,P3,P4",
        help="desired poles [1/s], complex as -3+3j",
    )
    pp.add_argument(
        "--gamma",
        metavar="G1,G2,G3,G4",
        help="coefficients of λ⁴ + γ4 λ³ + γ3 λ² + γ2 λ + γ1 (Eq. 11)",
    )
    _common(pp)
    pp.set_defaults(func=run_place)

    cp = add_command(dsub, "check", "closed-loop poles of a given gain", CHECK_EXAMPLES)
    cp.add_argument(
        "--gains",
        required=True,
        metavar="K1,K2,K3,K4",
        help="K in SI units",
    )
    _common(cp)
    cp.add_argument("--discrete", action="store_true", help="on the ZOH model at --dt")
    cp.add_argument("--dt", type=float, default=1e-3, metavar="S", help="sample period [s]")
    cp.set_defaults(func=run_check)

    from .design_mpc import register as register_mpc

    register_mpc(dsub, _common)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--at", type=float, default=0.0, metavar="R_STAR", help="operating point r* [m]")
    p.add_argument("--rig", default="paper", metavar="PRESET", help="rig preset")
    p.add_argument("--rig-file", metavar="FILE", help="a rig preset file (e.g. fitted.toml)")
    p.add_argument("--json", action="store_true", help="print JSON")


def _rig(args: argparse.Namespace):
    from ..params import preset

    if getattr(args, "rig_file", None):
        from ..identification.rigfile import load_rig_file

        return load_rig_file(args.rig_file)
    return preset(args.rig)


def _parse_poles(text: str) -> list[complex]:
    from ..errors import field_error

    out = []
    for item in text.replace(" ", "").split(","):
        try:
            c = complex(item.replace("i", "j"))
        except ValueError:
            raise field_error("--poles", text, "comma-separated poles like -3+3j,-3-3j") from None
        if not (math.isfinite(c.real) and math.isfinite(c.imag)):
            raise field_error("--poles", text, "finite poles")
        out.append(c)
    return out


def _report(design, args: argparse.Namespace, what: str) -> int:
    from ._common import print_json

    if args.json:
        print_json(design.to_dict())
        return 0
    domain = f"z-plane, ZOH at dt = {design.dt:g} s" if design.discrete else "s-plane [1/s]"
    print(f"{what} at r* = {design.r_star * 1e3:+.2f} mm")
    print("  K = [" + ", ".join(f"{v:.6g}" for v in design.K) + "]  (N/m, N·s/m, N/rad, N·s/rad)")
    print(f"  closed-loop poles ({domain}):")
    for p, s, z in zip(
        design.closed_loop_poles, design.continuous_poles, design.damping, strict=True
    ):
        extra = f", |z| = {abs(p):.6f}" if design.discrete else ""
        freq = abs(s.imag) / (2 * math.pi)
        print(f"    {p.real:+.5g} {p.imag:+.5g}j   ζ = {z:.4f}, {freq:.3f} Hz{extra}")
    if design.riccati is not None:
        print(f"  Riccati residual {design.riccati_residual:.2e}")
    print(f"  closed loop: {'stable' if design.stable else 'UNSTABLE'}")
    return 0


def run_lqr(args: argparse.Namespace) -> int:
    """Design an LQR."""
    from ..controllers.lqr import design_lqr
    from ..errors import ParameterError
    from ._validate import check_lqr_weights, lqr_weights_error

    q = parse_floats(args.q, "--q", 4)
    r = parse_floats(args.r, "--r", 1)[0]
    check_lqr_weights(q, r, args.r)
    try:
        design = design_lqr(_rig(args), q, r, r_star=args.at, discrete=args.discrete, dt=args.dt)
    except ParameterError as exc:
        raise lqr_weights_error(exc, args.q, args.r) from None
    return _report(design, args, "LQR" + (" (discrete)" if args.discrete else ""))


def run_place(args: argparse.Namespace) -> int:
    """Place the poles."""
    from ..controllers.placement import design_place
    from ..errors import field_error

    if bool(args.poles) == bool(args.gamma):
        raise field_error("--poles", args.poles, "either --poles or --gamma")
    if args.poles:
        design = design_place(_rig(args), _parse_poles(args.poles), r_star=args.at)
    else:
        design = design_place(
            _rig(args), gamma=parse_floats(args.gamma, "--gamma", 4), r_star=args.at
        )
    return _report(design, args, "pole placement")


def run_check(args: argparse.Namespace) -> int:
    """Analyse a gain; an unstable one is an error (exit 2) after the analysis is shown."""
    from ..controllers.lqr import analyze_gains, require_stable

    gains = parse_floats(args.gains, "--gains", 4)
    design = analyze_gains(_rig(args), gains, r_star=args.at, discrete=args.discrete, dt=args.dt)
    _report(design, args, "given gains")
    require_stable(design, "--gains")
    return 0
