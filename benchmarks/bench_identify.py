"""Identification floor (issue 15): fit 6 parameters from 3 x 20 s at 1 kHz; predict a 4th run.

    PYTHONPATH=src python3 benchmarks/bench_identify.py [--seed 0] [--n-sub N] [--duration 20]
    PYTHONPATH=src python3 benchmarks/bench_identify.py --homing 10 [--seed 0]

Synthetic recordings on the pneumatic rig (sensor noise, 12-bit ADC, LuGre friction), made with
cart mass, seesaw inertia, spring stiffness, valve conductance, dead band and Coulomb friction
each moved by 5-15 % (sign and size drawn from the seed): a chirp, a PRBS and a plain staircase,
each on a set-point staircase under LQR with the Kalman filter. The fit starts from the nominal
preset. Prints the wall and CPU time of the fit, each parameter's error against the truth, and
the NRMSE fit of a held-out 20 s closed-loop run simulated on the fitted rig. Results go in
docs/benchmarks.md.

``--homing N`` measures the sensor-offset floor instead: N homing runs on the pneumatic rig,
each with both offsets drawn uniformly within the parameters' bounds, and the error of the
closed-form estimate against the truth in ADC counts (docs/identification.md, "Homing").
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

FITTED = (
    "cart_mass",
    "seesaw_inertia",
    "spring_stiffness",
    "valve_sonic_conductance",
    "valve_dead_band",
    "seal_coulomb_friction",
)
RECORDING = {"pressure_sensors": True}
"""The identification runs measure the chamber pressures for the force adapter's inner loop, so
a valve that differs from the adapter's belief still opens (docs/identification.md)."""


LEVELS = ("0,30,-30,15,-15", "0,-40,40,-20,20", "0,20,-20,40,-40")
"""Set-point staircases [mm] the excitation rides on: the LQR then commands more than the seal's
breakaway force, which a small excitation alone would not (chosen by the seed)."""


def moved_parameters(seed: int, names=FITTED) -> dict[str, float]:
    """Each parameter moved by 5-15 % from the pneumatic preset, sign and size from ``seed``."""
    from cartseesaw.params import PNEUMATIC, parameter_table

    rng = np.random.default_rng(seed)
    nominal = {row["name"]: row["value"] for row in parameter_table(PNEUMATIC)}
    out = {}
    for name in names:
        factor = 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.15)
        out[name] = float(nominal[name] * factor)
        if name == "seal_coulomb_friction":
            out["seal_static_friction"] = float(nominal["seal_static_friction"] * factor)
    return out


def record(out: Path, signal: str, truth: dict, duration: float, seed: int, amplitude=0.8):
    """One excite run folder, through the CLI as a user makes it."""
    from cartseesaw.cli import main

    params = [
        f"{k}={str(v).lower() if isinstance(v, bool) else repr(v)}"
        for k, v in {**truth, **RECORDING}.items()
    ]
    argv = ["excite", signal, "--rig", "pneumatic", "--estimator", "kalman", "--seed", str(seed)]
    argv += ["--amplitude", str(amplitude), "--start", "0.5", "--length", str(duration)]
    argv += ["--duration", str(duration), "--excitation-seed", str(seed + 1), "--out", str(out)]
    levels = LEVELS[seed % len(LEVELS)]
    argv += [f"--levels-mm={levels}", "--hold", str(duration / 5)]
    for p in params:
        argv += ["--param", p]
    code = main(argv)
    if code != 0:
        raise SystemExit(f"recording {signal} failed with exit code {code}")
    return out


def homing_accuracy(n: int, seed: int) -> None:
    """Print the homing estimate's error against drawn offsets, in ADC counts, N draws."""
    import math

    from cartseesaw.experiments.pneumatic import homing_scenario
    from cartseesaw.identification.homing import homing_estimate
    from cartseesaw.params import OFFSET_BOUND_ANGLE, OFFSET_BOUND_POSITION
    from cartseesaw.scenario import run_scenario

    rng = np.random.default_rng(seed)
    print("| draw | position offset [mm] | angle offset [deg] | error r [counts] | "
          "error θ [counts] | s.e. r / θ [counts] |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    worst = [0.0, 0.0]
    t0 = time.perf_counter()
    for k in range(n):
        truth = {
            "position_offset_error": float(rng.uniform(-1, 1) * OFFSET_BOUND_POSITION),
            "angle_offset_error": float(rng.uniform(-1, 1) * OFFSET_BOUND_ANGLE),
        }
        scenario = homing_scenario("pneumatic", params=truth, seed=k)
        result = run_scenario(scenario)
        est = homing_estimate(result.time, result.measurements, scenario)
        s = scenario.rig().sensors
        err = (
            (est.position_offset - s.position_offset_error) / s.position_quantum,
            (est.angle_offset - s.angle_offset_error) / s.angle_quantum,
        )
        worst = [max(w, abs(e)) for w, e in zip(worst, err, strict=True)]
        print(
            f"| {k} | {s.position_offset_error * 1e3:+.3f} | "
            f"{math.degrees(s.angle_offset_error):+.4f} | {err[0]:+.3f} | {err[1]:+.3f} | "
            f"{est.position_se / s.position_quantum:.3f} / {est.angle_se / s.angle_quantum:.3f} |"
        )
    print(f"largest error: r {worst[0]:.3f}, theta {worst[1]:.3f} ADC counts (floor 1); "
          f"{n} homing runs in {time.perf_counter() - t0:.0f} s")  # fmt: skip


def main() -> None:
    """Record, fit, predict, print."""
    from cartseesaw.identification.data import load_run
    from cartseesaw.identification.fit import identify, validate_run
    from cartseesaw.params import PNEUMATIC, with_overrides

    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-sub", type=int, default=None)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--max-nfev", type=int, default=40)
    ap.add_argument("--homing", type=int, metavar="N", help="measure homing over N draws instead")
    args = ap.parse_args()
    if args.homing:
        homing_accuracy(args.homing, args.seed)
        return
    truth = moved_parameters(args.seed)
    with TemporaryDirectory() as tmp:
        d = Path(tmp)
        runs = [
            record(d / "chirp", "chirp", truth, args.duration, 10 + args.seed),
            record(d / "prbs", "prbs", truth, args.duration, 20 + args.seed),
            record(d / "stairs", "staircase", truth, args.duration, 30 + args.seed),
        ]
        held = record(d / "held", "prbs", truth, args.duration, 40 + args.seed, 0.5)
        data = [load_run(r) for r in runs]
        start_rig = with_overrides(PNEUMATIC, RECORDING)
        t0, c0 = time.perf_counter(), time.process_time()
        fit = identify(data, start_rig, FITTED, n_sub=args.n_sub, max_nfev=args.max_nfev)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        fitted = {n: float(v) for n, v in zip(fit.names, fit.estimate, strict=True)}
        fitted["seal_static_friction"] = float(fit.rig.friction.seal_static_friction)
        val = validate_run(load_run(held), start_rig, {**RECORDING, **fitted})
    n_sub = args.n_sub or data[0].scenario.timing.n_sub
    print(f"seed {args.seed}, 3 x {args.duration:g} s at 1 kHz, n_sub {n_sub}")
    print(f"fit: wall {wall:.1f} s, CPU {cpu:.1f} s, {fit.nfev} function evaluations")
    print("| parameter | truth | start | estimate | error [%] | ± std. error [%] |")
    print("|---|---|---|---|---|---|")
    for n, s, e, se in zip(fit.names, fit.start, fit.estimate, fit.std_error, strict=True):
        t = truth[n]
        print(
            f"| {n} | {t:.5g} | {s:.5g} | {e:.5g} | {100 * (e / t - 1):+.2f} | "
            f"{100 * se / abs(e):.2f} |"
        )
    print(
        f"held-out 20 s closed-loop run, NRMSE fit: r {val['r']:.1f} %, theta {val['theta']:.1f} %"
    )
    fits = ", ".join(
        f"{r:.1f} / {t:.1f}"
        for r, t in zip(fit.fit_percent["r"], fit.fit_percent["theta"], strict=True)
    )
    print(f"multiple-shooting fit of the fitted runs, r / theta [%]: {fits}")


if __name__ == "__main__":
    main()
