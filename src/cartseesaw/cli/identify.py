"""``cartseesaw excite`` (identification experiments) and ``cartseesaw identify`` (the fit)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from ._common import add_command, add_scenario_args, parse_assignment, parse_floats, print_json

EXCITE_EXAMPLES = """  cartseesaw excite chirp --rig pneumatic --estimator kalman --out runs/chirp
  cartseesaw excite prbs --rig pneumatic --estimator kalman --amplitude 0.5 --out runs/prbs
  cartseesaw excite static --levels-mm -80,-40,0,40,80 --hold 4 --out runs/static
  cartseesaw excite pulse --controller paper-lqr --amplitude 1 --length 10 --out runs/ring
  cartseesaw excite chirp --on virtual-process --preset pneumatic --estimator kalman --out runs/live
  cartseesaw excite homing --rig pneumatic --estimator kalman --out runs/home
"""
IDENTIFY_EXAMPLES = """  cartseesaw identify runs/home --out runs/calibrated
  cartseesaw identify runs/home runs/chirp runs/prbs \\
      --fit cart_mass,seesaw_inertia,spring_stiffness --validate runs/held-out --out runs/fit
  cartseesaw identify runs/* --fit valve_sonic_conductance,valve_dead_band \\
      --rig-file fitted.toml --out runs/fit2
"""
SIGNALS = ("chirp", "prbs", "pulse", "staircase", "static", "homing")
RUNTIMES = ("sim", "virtual", "virtual-process", "nidaq")
DEFAULT_LEVELS_MM = "-80,-40,0,40,80"
"""Set points of a staircase or static test [mm]."""
HOMING_OVERTRAVEL = 0.005
"""A live homing run's soft stroke limit lies this far beyond the stops (and the largest
sensor offset) [m]: the stop's deflection under the press is a few hundredths of a mm."""
STATIC_SETTLE_FRACTION = 0.5
"""Static test: the first half of each hold is left to settle; θ and r are averaged over the
rest."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands."""
    p = add_command(
        sub,
        "excite",
        "an identification experiment: a stabilising controller plus an excitation",
        EXCITE_EXAMPLES,
    )
    p.add_argument("signal", choices=SIGNALS, help="the excitation")
    add_scenario_args(p, duration=True, preset_flags=("--rig", "--preset"))
    p.add_argument("--amplitude", type=float, default=0.3, help="added force amplitude [N]")
    p.add_argument("--start", type=float, default=1.0, help="excitation start [s]")
    p.add_argument("--length", type=float, default=20.0, help="excitation length [s]")
    p.add_argument("--f-start", type=float, default=0.1, help="chirp start frequency [Hz]")
    p.add_argument("--f-stop", type=float, default=10.0, help="chirp stop frequency [Hz]")
    p.add_argument("--bit-time", type=float, default=0.05, help="PRBS bit / pulse width [s]")
    p.add_argument("--excitation-seed", type=int, default=1, help="PRBS seed")
    p.add_argument(
        "--levels-mm",
        metavar="R1,R2,...",
        help="cart set points [mm], each held --hold s (staircase and static: default "
        f"{DEFAULT_LEVELS_MM}; with chirp, prbs or pulse the excitation rides on them)",
    )
    p.add_argument("--hold", type=float, default=4.0, help="staircase / static: hold time [s]")
    p.add_argument(
        "--margin-mm",
        type=float,
        help="homing: the slow move stops this far short of each stop [mm] (default: the plan's)",
    )
    p.add_argument(
        "--press-force",
        type=float,
        help="homing: force pressing the cart against each stop [N] (default: the plan's)",
    )
    p.add_argument(
        "--on",
        dest="runtime",
        choices=RUNTIMES,
        default="sim",
        help="the simulated rig, or a live rig through the real-time runner",
    )
    p.add_argument("--rig-config", metavar="FILE", help="live rig TOML (with --on nidaq)")
    p.add_argument("--out", metavar="DIR", help="write the run folder here")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.set_defaults(func=run_excite)

    q = add_command(
        sub,
        "identify",
        "fit rig parameters to recorded runs (grey-box, multiple shooting); write fitted.toml",
        IDENTIFY_EXAMPLES,
    )
    q.add_argument("runs", nargs="+", metavar="RUN", help="run folders to fit")
    q.add_argument(
        "--fit",
        default="",
        metavar="NAME,...",
        help="parameters to fit (optional when a homing run gives the sensor zeros)",
    )
    q.add_argument("--out", required=True, metavar="DIR", help="folder for fitted.toml and report")
    q.add_argument("--validate", nargs="+", default=[], metavar="RUN", help="held-out runs")
    q.add_argument("--preset", metavar="PRESET", help="starting rig (default: the runs' preset)")
    q.add_argument("--rig-file", metavar="FILE", help="starting rig from a rig preset file")
    q.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="fix a parameter of the starting rig (repeatable)",
    )
    q.add_argument("--segment", type=float, default=1.0, help="multiple-shooting segment [s]")
    q.add_argument("--max-nfev", type=int, default=40, help="most function evaluations")
    q.add_argument("--n-sub", type=int, metavar="N", help="RK4 sub-steps (default: the runs')")
    q.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.set_defaults(func=run_identify)


def _excite_scenario(args: argparse.Namespace) -> Any:
    from ..errors import field_error
    from ..trajectories import SetPointSequence
    from ..units import MM

    signal = args.signal
    if signal == "homing":
        return _homing_scenario(args)
    base = scenario_from_args_excite(args)
    kind = signal if signal in ("chirp", "prbs", "pulse") else "none"
    reference = base.reference
    duration = args.duration
    levels_text = args.levels_mm
    if levels_text is None and signal in ("staircase", "static"):
        levels_text = DEFAULT_LEVELS_MM
    if levels_text is not None:
        levels = parse_floats(levels_text, "--levels-mm")
        if not args.hold > 0:
            raise field_error("--hold", args.hold, "a hold time > 0 [s]")
        reference = SetPointSequence(tuple((i * args.hold, v * MM) for i, v in enumerate(levels)))
    if signal in ("staircase", "static"):
        duration = duration or len(levels) * args.hold
    else:
        duration = duration or args.start + args.length + 1.0
    settings = {
        "base": base.controller if base.controller != "none" else "lqr",
        "base_settings": dict(base.controller_settings) if base.controller != "none" else {},
        "signal": kind,
        "amplitude": args.amplitude,
        "start": args.start,
        "length": args.length,
        "f_start": args.f_start,
        "f_stop": args.f_stop,
        "bit_time": args.bit_time,
        "seed": args.excitation_seed,
    }
    return base.replace(
        controller="excited",
        controller_settings=settings,
        reference=reference,
        duration=float(duration),
        description=base.description or f"cartseesaw excite {signal}",
    )


def _homing_scenario(args: argparse.Namespace) -> Any:
    """The homing run of the scenario flags (base controller default: the plan's, mpc)."""
    from ..controllers.excitation import HOMING_DEFAULTS
    from ..experiments.pneumatic import homing_scenario
    from ._common import scenario_from_args

    if not args.controller:
        args.controller = HOMING_DEFAULTS["base"]
    base = scenario_from_args(args)
    plan = {}
    if args.margin_mm is not None:
        plan["margin"] = args.margin_mm * 1e-3
    if args.press_force is not None:
        plan["press_force"] = args.press_force
    home = homing_scenario(
        base.preset,
        estimator=base.estimator,
        base=base.controller,
        base_settings=dict(base.controller_settings),
        params=dict(base.params),
        seed=base.seed,
        **plan,
    )
    return home.replace(timing=base.timing, description=base.description or home.description)


def scenario_from_args_excite(args: argparse.Namespace) -> Any:
    """The scenario flags, with the base controller defaulting to ``lqr``."""
    from ._common import scenario_from_args

    if not args.controller:
        args.controller = "lqr"
    return scenario_from_args(args)


def static_analysis(result: Any, scenario: Any, hold: float) -> list[dict[str, float]]:
    """Static test: mean r and θ over the settled part of each hold, and k/M from each.

    At rest, M g r cos θ + k θ = 0 (docs/model.md, without the pivot offset), so
    k/M = −g r cos θ / θ [m/s² per rad].
    """
    import numpy as np

    g = scenario.rig().seesaw.gravity
    rows = []
    for t_i, _ in scenario.reference.points:
        sel = (result.time >= t_i + STATIC_SETTLE_FRACTION * hold) & (result.time < t_i + hold)
        if not sel.any():
            continue
        r = float(np.mean(result.measurements[sel, 0]))
        th = float(np.mean(result.measurements[sel, 1]))
        ratio = -g * r * math.cos(th) / th if abs(th) > 1e-6 else math.nan
        rows.append({"t": float(t_i), "r": r, "theta": th, "k_over_m": ratio})
    return rows


def static_slope(rows: list[dict[str, float]], gravity: float) -> float:
    """k/M from the slope of θ against r over the holds (small angles): k/M = −g / (dθ/dr).

    The intercept absorbs the sensors' offsets, which bias each hold's own ratio.
    """
    import numpy as np

    if len(rows) < 2:
        return math.nan
    r = np.array([row["r"] for row in rows])
    th = np.array([row["theta"] for row in rows])
    if np.ptp(r) == 0.0:
        return math.nan
    slope = np.polyfit(r, th, 1)[0]
    return float(-gravity / slope) if slope else math.nan


def run_excite(args: argparse.Namespace) -> int:
    """Run an identification experiment and write its run folder."""
    import json

    from ..analysis.metrics import compute_metrics
    from ..errors import field_error
    from ..io.config import dump_scenario
    from ..io.runfolder import prepare_out_dir, run_meta, write_run, write_run_folder
    from ..scenario import run_scenario

    scenario = _excite_scenario(args)
    if args.runtime != "sim":
        return _excite_live(args, scenario)
    if args.out:
        prepare_out_dir(args.out, args.overwrite)
    start = time.perf_counter()
    result = run_scenario(scenario)
    wall = time.perf_counter() - start
    metrics = compute_metrics(result)
    static = static_analysis(result, scenario, args.hold) if args.signal == "static" else []
    home, home_error = None, None
    if args.signal == "homing" and result.status == "ok":
        from ..errors import ParameterError
        from ..identification.homing import homing_estimate

        try:
            home = homing_estimate(result.time, result.measurements, scenario, args.out or "run")
        except ParameterError as exc:  # the recording is still written, then the error shown
            home_error = exc
    if args.out:

        def write(d: Path) -> None:
            write_run(d, result, metrics, dump_scenario(scenario), run_meta(scenario.seed, wall))
            if home is not None:
                from ..controllers.excitation import homing_plan
                from ..identification.report import homing_figure

                (d / "homing.json").write_text(json.dumps(home.as_dict(), indent=2) + "\n")
                plan = homing_plan(scenario.rig(), dict(scenario.controller_settings))
                homing_figure(d, result.time, result.measurements, plan, home)
            if static:
                ratio = static_slope(static, scenario.rig().seesaw.gravity)
                text = json.dumps({"holds": static, "k_over_m_slope": ratio}, indent=2)
                (d / "static.json").write_text(text + "\n")

        write_run_folder(args.out, write, overwrite=args.overwrite)
    if result.status != "ok":
        raise field_error(
            "excite", result.status, "a run that stays on the rig (lower --amplitude)"
        )
    if home_error is not None:
        raise home_error
    if args.json:
        homing = home.as_dict() if home is not None else None
        print_json({"status": result.status, "out": args.out, "static": static, "homing": homing})
        return 0
    print(
        f"excite {args.signal} on rig '{scenario.preset}' with "
        f"{scenario.controller_settings['base']}, {scenario.duration:g} s: {result.status};"
        f" r range "
        f"{result.states[:, 0].min() * 1e3:+.1f}..{result.states[:, 0].max() * 1e3:+.1f} mm, "
        f"peak force {metrics['peak_force']:.3f} N"
    )
    for row in static:
        print(
            f"  hold r {row['r'] * 1e3:+7.2f} mm  theta {math.degrees(row['theta']):+.4f} deg"
            f"  k/M {row['k_over_m']:.2f} m/s^2/rad"
        )
    if static:
        ratio = static_slope(static, scenario.rig().seesaw.gravity)
        print(f"  k/M from the slope of theta against r: {ratio:.3f} m/s^2/rad")
    if home is not None:
        print(f"  homing: {home.line()}")
        print(
            f"  use: --param position_zero_mm={home.position_offset * 1e3:.4f} "
            f"--param angle_zero_deg={math.degrees(home.angle_offset):.5f}, or "
            f"'cartseesaw identify {args.out or 'RUN'} --out DIR' for a fitted.toml"
        )
    print(f"  run folder: {args.out}" if args.out else "  (no --out given: nothing written)")
    return 0


def _excite_live(args: argparse.Namespace, scenario: Any) -> int:
    from ..errors import field_error
    from ..rig.config import load_rig_config
    from ..rig.session import LiveSession
    from .run import report

    config = load_rig_config(args.rig_config) if args.rig_config else None
    if args.runtime == "nidaq" and (config is None or config.nidaq is None):
        raise field_error("--rig-config", args.rig_config, "a rig TOML with a [nidaq] table")
    if args.signal == "homing":
        config = _homing_config(config, scenario)
    out = args.out or f"runs/excite-{time.strftime('%Y%m%d-%H%M%S')}"
    session = LiveSession(
        scenario, rig=args.runtime, config=config, faults=[], out=out, overwrite=args.overwrite
    )
    outcome = session.run()
    args.rig_kind = args.runtime
    code = report(args, scenario, outcome, session.out)
    if args.signal == "homing" and code == 0:
        import json

        from ..identification.data import load_run
        from ..identification.homing import homing_of_run

        home = homing_of_run(load_run(session.out))
        (Path(session.out) / "homing.json").write_text(json.dumps(home.as_dict(), indent=2) + "\n")
        print(f"  homing: {home.line()}")
    return code


def _homing_config(config: Any, scenario: Any) -> Any:
    """The live rig's configuration for a homing run, which rests against the end stops.

    The soft stroke limit moves to the stops plus the largest sensor offset and
    :data:`HOMING_OVERTRAVEL` (the runner checks the measured r), and the frozen-sensor check is
    off (a cart pressed against a stop reads one ADC count for seconds). The watchdog, the angle
    and supply limits and the e-stop stay as configured.
    """
    import dataclasses

    from ..params import OFFSET_BOUND_POSITION
    from ..rig.config import RigConfig

    config = config or RigConfig()
    stroke = scenario.rig().seesaw.half_stroke + OFFSET_BOUND_POSITION + HOMING_OVERTRAVEL
    return dataclasses.replace(
        config,
        limits=dataclasses.replace(config.limits, stroke=stroke),
        runner=dataclasses.replace(config.runner, stuck_samples=0),
    )


def run_identify(args: argparse.Namespace) -> int:
    """Fit, then write fitted.toml and the report."""
    import datetime
    import json

    from .. import __version__
    from ..errors import field_error
    from ..identification.data import load_run
    from ..identification.fit import OFFSETS, identify, validate_run
    from ..identification.homing import combine, homing_of_run, is_homing
    from ..identification.report import report_dict, report_markdown, write_figures
    from ..identification.rigfile import read_rig_file, rig_file_text
    from ..io.runfolder import prepare_out_dir, run_meta, write_run_folder
    from ..params import preset, with_overrides

    names = [n.strip() for n in args.fit.split(",") if n.strip()]
    loaded = [load_run(p) for p in args.runs]
    runs = [r for r in loaded if not is_homing(r.scenario)]
    homes = [r for r in loaded if is_homing(r.scenario)]
    held = [load_run(p) for p in args.validate]
    home = combine([homing_of_run(r) for r in homes]) if homes else None
    if home is not None:  # the closed form gives the offsets; the dynamic fit keeps them fixed
        names = [n for n in names if n not in OFFSETS]
    if not names and home is None:
        raise field_error("--fit", args.fit, "parameter names to fit, or a homing run")
    if names and not runs:
        raise field_error(
            "RUN", ", ".join(args.runs), f"a run that excites {', '.join(names)} (not homing)"
        )
    if args.rig_file and args.preset:
        raise field_error("--rig-file", args.rig_file, "either --rig-file or --preset")
    if args.rig_file:
        base_name, overrides = read_rig_file(args.rig_file)
    else:
        base_name, overrides = args.preset or loaded[0].scenario.preset, {}
    for text in args.param:
        key, value = parse_assignment(text, "--param")
        overrides[key] = value
    if home is not None:
        overrides |= {
            "position_offset_error": home.position_offset,
            "angle_offset_error": home.angle_offset,
            **home.zeros(),
        }
    start_rig = with_overrides(preset(base_name), overrides)
    out = prepare_out_dir(args.out, args.overwrite)  # refuse early, before minutes of fitting
    if not names:
        return _write_calibration(args, out, base_name, overrides, home, start_rig)
    t0 = time.perf_counter()
    fit = identify(
        runs, start_rig, names, segment_time=args.segment, max_nfev=args.max_nfev, n_sub=args.n_sub
    )
    fitted = {**overrides, **{n: float(v) for n, v in zip(fit.names, fit.estimate, strict=True)}}
    from ..identification.fit import LINKED

    for name, partner in LINKED.items():
        if name in fit.names and partner not in fit.names:
            fitted[partner] = float(getattr(fit.rig.friction, partner))
    validation = [{**validate_run(r, start_rig, fitted), "run": r} for r in held]
    wall = time.perf_counter() - t0
    data = report_dict(fit, validation)
    data["wall_time_s"] = wall
    if home is not None:
        data["homing"] = home.as_dict()
    provenance = {
        "homing_runs": list(home.runs) if home is not None else [],
        "runs": [r.path for r in runs],
        "validation_runs": [r.path for r in held],
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cartseesaw": __version__,
        "fitted": names,
        "standard_errors": {n: float(e) for n, e in zip(fit.names, fit.std_error, strict=True)},
        "fit_percent_r": [float(v) for v in fit.fit_percent["r"]],
        "fit_percent_theta": [float(v) for v in fit.fit_percent["theta"]],
        "validation_fit_percent_r": [float(v["r"]) for v in validation],
        "validation_fit_percent_theta": [float(v["theta"]) for v in validation],
        "unidentified": list(fit.unidentified),
    }

    def write(d: Path) -> None:
        (d / "fitted.toml").write_text(rig_file_text(base_name, fitted, provenance))
        figures = write_figures(d, fit, validation)
        (d / "report.json").write_text(json.dumps(data, indent=2) + "\n")
        (d / "report.md").write_text(report_markdown(data, figures))
        meta = run_meta(None, wall, {"command": "identify"})
        (d / "meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")

    write_run_folder(out, write, overwrite=args.overwrite)
    for name in fit.unidentified:
        print(
            f"cartseesaw: warning: {name} is not identified by these runs (see report.md)",
            file=sys.stderr,
        )
    if args.json:
        print_json(data)
        return 0
    print(f"identified {len(names)} parameters from {len(runs)} runs in {wall:.1f} s:")
    for p in data["parameters"]:
        flag = "" if p["identified"] else "   NOT IDENTIFIED"
        print(
            f"  {p['name']:26s} {p['estimate']:.6g} ± {p['std_error']:.2g} {p['unit']}"
            f"  (start {p['start']:.6g}){flag}"
        )
    for v in validation:
        print(f"  held out {v['path']}: fit r {v['r']:.1f} %, theta {v['theta']:.1f} %")
    if home is not None:
        print(f"  sensor zeros from homing: {home.line()}")
    print(f"  wrote {out / 'fitted.toml'}, report.md, report.json, compare.png, residuals.png")
    return 0


def _write_calibration(
    args: argparse.Namespace,
    out: Path,
    base_name: str,
    overrides: dict[str, Any],
    home: Any,
    rig: Any,
) -> int:
    """``identify`` with homing runs only: ``fitted.toml`` with the sensor zeros, and a report."""
    import datetime
    import json

    from .. import __version__
    from ..identification.rigfile import rig_file_text
    from ..io.runfolder import run_meta, write_run_folder

    counts = home.counts(rig.sensors)
    data = {"homing": home.as_dict(), "offset_counts": {"position": counts[0], "angle": counts[1]}}
    provenance = {
        "homing_runs": list(home.runs),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cartseesaw": __version__,
        "position_zero_se": home.position_se,
        "angle_zero_se": home.angle_se,
    }
    lines = [
        "# Sensor calibration from homing",
        "",
        f'Homing runs: {", ".join(home.runs)} (docs/identification.md, "Homing").',
        "",
        "| sensor | offset | standard error | ADC counts |",
        "|---|---|---|---|",
        f"| position | {home.position_offset * 1e3:+.4f} mm | {home.position_se * 1e3:.4f} mm"
        f" | {counts[0]:+.2f} |",
        f"| angle | {math.degrees(home.angle_offset):+.5f} deg |"
        f" {math.degrees(home.angle_se):.5f} deg | {counts[1]:+.2f} |",
        "",
        f"Stop deflection: {home.deflection * 1e3:+.4f} mm (a check of the position gain).",
    ]

    def write(d: Path) -> None:
        (d / "fitted.toml").write_text(rig_file_text(base_name, overrides, provenance))
        (d / "report.json").write_text(json.dumps(data, indent=2) + "\n")
        (d / "report.md").write_text("\n".join(lines) + "\n")
        meta = run_meta(None, 0.0, {"command": "identify"})
        (d / "meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")

    write_run_folder(out, write, overwrite=args.overwrite)
    if args.json:
        print_json(data)
        return 0
    print(f"calibrated the sensors from {len(home.runs)} homing run(s): {home.line()}")
    print(f"  wrote {out / 'fitted.toml'} (position_zero, angle_zero) and report.md")
    return 0
