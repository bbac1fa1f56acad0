"""The convergence rule that gives each rig preset its RK4 sub-steps per sample (issue 11).

Rule: on the rig's reference drive, run every candidate n_sub and n_sub = 64 (the reference).
A candidate converges when its sampled trajectory stays within :func:`tolerance` of the
reference (position, angle and, on the pneumatic rig, both chamber pressures) and its
stress drive stays finite. The rig's n_sub is the smallest converged candidate from which on
every larger candidate converges too (so one lucky cancellation cannot pick it). The values
it picks are :data:`cartseesaw.timing.N_SUB_RIGID` and :data:`cartseesaw.timing.N_SUB_STIFF`;
``tests/unit/test_substeps.py`` checks that the rule still picks them, and
``benchmarks/bench_pneumatic.py`` prints the table recorded in docs/pneumatic.md.

Reference drives, open loop so that the error is the integrator's alone (a closed loop's
switching logic, dead bands and ADC turn a 1e-12 difference into a different switching
instant, and its trajectories differ at first order in n_sub whatever the integrator does):

- pneumatic actuator: valve voltages 5 ± sin(2π·2 t) V, transducer at 5 V, for 1 s: the spools
  cross the dead band both ways and the cart reaches 1.1 m/s;
- ideal actuator: a force of 0.1 sin(2π·2 t) N for 1 s.

Stress drive (pneumatic): both valves fully open one way for 0.4 s (the cart hits the end stop
at 6 m/s and a chamber empties to its dead volume), then the other way, then centred, 1.5 s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..disturbances import Disturbance
from .model import RigModel, advance, build_model

REFERENCE_N_SUB = 64
"""The sub-steps of the reference trajectory (15.6 µs at 1 ms)."""
CANDIDATES = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 48)
"""n_sub values the rule tries."""
DT = 1e-3
"""Sample period of the drives [s] (the default period)."""
POSITION_TOL_FLOOR = 1e-9
"""Tightest position tolerance [m] (and angle [rad]): the ideal rig's RK4 reaches 1e-12."""
NOISE_FRACTION = 0.01
"""With noisy sensors the tolerance is this fraction of the sensor's noise σ: an integration
error 100x below what the controller can see changes nothing it does."""
PRESSURE_TOL = 1.0
"""Chamber pressure tolerance [Pa] (of ~5e5; 0.2 mN of cylinder force)."""


def tolerance(model: RigModel) -> dict[str, float]:
    """The rule's tolerances for a rig: position [m], angle [rad], chamber pressure [Pa].

    1e-9 m and 1e-9 rad, or 1 % of the sensor noise σ where that is larger (the ``pneumatic``
    preset: 2e-7 m, 2e-7 rad); 1 Pa.
    """
    sensors = model.rig.sensors
    return {
        "r": max(POSITION_TOL_FLOOR, NOISE_FRACTION * sensors.position_noise_std),
        "theta": max(POSITION_TOL_FLOOR, NOISE_FRACTION * sensors.angle_noise_std),
        "p": PRESSURE_TOL,
    }


def _input(model: RigModel, t: float) -> np.ndarray:
    s = math.sin(2 * math.pi * 2 * t)
    if model.is_pneumatic:
        return np.array([5.0 + s, 5.0 - s, 5.0])
    return np.array([0.1 * s])


def _stress_input(t: float) -> np.ndarray:
    if t < 0.4:
        return np.array([10.0, 0.0, 10.0])
    if t < 0.8:
        return np.array([0.0, 10.0, 10.0])
    return np.array([5.0, 5.0, 10.0])


def drive(model: RigModel, n_sub: int, duration: float = 1.0, stress: bool = False) -> np.ndarray:
    """Full states (every sample) of the open-loop reference (or stress) drive at ``n_sub``."""
    x = model.initial_state(np.zeros(4))
    times, values = Disturbance().schedule()
    n = int(round(duration / DT))
    xs = np.empty((n + 1, x.size))
    xs[0] = x
    for k in range(n):
        t = k * DT
        u = _stress_input(t) if stress else _input(model, t)
        x = advance(x, u, t, DT, n_sub, model.pp, model.pa, times, values)
        xs[k + 1] = x
    return xs


def error_table(rig: Any, candidates: Sequence[int] = CANDIDATES) -> list[dict[str, Any]]:
    """For each candidate: the largest errors against n_sub = 64 and whether it converges.

    Rows have ``n_sub``, ``r``, ``theta``, ``p`` (max |error| [m], [rad], [Pa]; ``inf`` when the
    drive diverges), ``stress_finite`` and ``within`` (all errors within :func:`tolerance`).
    """
    model = rig if isinstance(rig, RigModel) else build_model(rig)
    tol = tolerance(model)
    ref = drive(model, REFERENCE_N_SUB)
    rows = []
    for n_sub in candidates:
        xs = drive(model, n_sub)
        finite = bool(np.all(np.isfinite(xs)))
        err = {"r": math.inf, "theta": math.inf, "p": math.inf}
        if finite:
            err["r"] = float(np.max(np.abs(xs[:, 0] - ref[:, 0])))
            err["theta"] = float(np.max(np.abs(xs[:, 2] - ref[:, 2])))
            err["p"] = (
                float(np.max(np.abs(xs[:, 4:6] - ref[:, 4:6]))) if model.is_pneumatic else 0.0
            )
        stress = True
        if model.is_pneumatic and finite:
            stress = bool(np.all(np.isfinite(drive(model, n_sub, 1.5, stress=True))))
        within = finite and stress and all(err[k] <= tol[k] for k in tol)
        rows.append({"n_sub": n_sub, **err, "stress_finite": stress, "within": within})
    return rows


def converged_n_sub(rows: Sequence[dict[str, Any]]) -> int:
    """The rule's n_sub: the smallest candidate from which on every candidate converges."""
    pick = REFERENCE_N_SUB
    for row in sorted(rows, key=lambda r: -r["n_sub"]):
        if not row["within"]:
            break
        pick = row["n_sub"]
    return pick
