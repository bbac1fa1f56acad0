"""Controllers and estimators on the pneumatic rig against the ideal rig (issue 4 numbers).

    PYTHONPATH=src python3 benchmarks/pneumatic_controllers.py

Prints Markdown tables, recorded in docs/pneumatic.md: (1) every paper and improved controller on
both rigs for a 0 -> 50 mm step (30 s, Kalman estimator on the pneumatic rig, ideal on the ideal
rig); (2) the velocity error of the Kalman filter against the filtered differentiator on the same
pneumatic run.
"""

from __future__ import annotations

import math

import numpy as np

from cartseesaw.analysis.metrics import compute_metrics
from cartseesaw.controllers import StateFeedback, make_controller
from cartseesaw.estimators import make_estimator
from cartseesaw.experiments.pneumatic import PNEUMATIC_RETUNED
from cartseesaw.params import preset
from cartseesaw.sim import build_model, simulate
from cartseesaw.trajectories import SetPoint, SetPointSequence

PNEUMATIC_RETUNE = {c.name: dict(c.settings) for c in PNEUMATIC_RETUNED}
"""Settings retuned for the pneumatic rig (cartseesaw.experiments.pneumatic)."""

CONTROLLERS = ["paper-lqr", "paper-supervisory", "lqr-ff", "supervisory-smooth", "pid"]


def step_table() -> None:
    print(
        "| rig | controller | steady-state error r [mm] | θ [deg] | overshoot [%] | "
        "settling 2 % [s] | IAE r [m·s] | supervisor switches |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for rig_name in ("paper", "pneumatic"):
        rig = preset(rig_name)
        model = build_model(rig)
        est = "kalman" if rig_name == "pneumatic" else "ideal"
        runs = [(c, {}) for c in CONTROLLERS]
        if rig_name == "pneumatic":
            runs += [(f"{c} (retuned)", s) for c, s in PNEUMATIC_RETUNE.items()]
        for label, settings in runs:
            name = label.split(" ")[0]
            res = simulate(
                model,
                make_controller(name, rig, settings),
                reference=SetPoint(0.05),
                duration=30.0,
                estimator=make_estimator(est, model, 1e-3),
            )
            m = compute_metrics(res)
            sw = m.get("switch_count", "")
            print(
                f"| {rig_name} | {label} | {1e3 * m['steady_state_error_r']:+.2f} | "
                f"{math.degrees(m['steady_state_error_theta']):+.3f} | {m['overshoot_r']:.1f} | "
                f"{m['settling_time_r']:.2f} | {m['iae_r']:.4f} | {sw} |"
            )


def estimator_table() -> None:
    rig = preset("pneumatic")
    model = build_model(rig)
    ref = SetPointSequence(((0.0, 0.0), (3.0, 0.06), (6.0, -0.04)))
    print("| estimator | RMS error r_dot [mm/s] | RMS error θ_dot [deg/s] | RMS error r [mm] |")
    print("|---|---|---|---|")
    for name in ("differentiator", "kalman"):
        res = simulate(
            model,
            StateFeedback([6.73, 2.23, -0.38, -0.16], feedforward=True),
            x0=[0.05, 0, 0, 0],
            reference=ref,
            duration=9.0,
            estimator=make_estimator(name, model, 1e-3),
        )
        err = res.estimates - res.states
        rms = np.sqrt(np.mean(err**2, axis=0))
        print(f"| {name} | {1e3 * rms[1]:.2f} | {math.degrees(rms[3]):.3f} | {1e3 * rms[0]:.3f} |")


if __name__ == "__main__":
    step_table()
    print()
    estimator_table()
