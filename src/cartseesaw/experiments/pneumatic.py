"""The paper's experiments on the realistic rig: each spec moved to the ``pneumatic`` preset.

:func:`on_rig` turns a shipped experiment into its twin on another rig preset (by default the
``pneumatic`` rig with the Kalman filter, since that rig measures only r and θ) and adds the
controllers retuned for that rig (:data:`PNEUMATIC_RETUNED`). :func:`replay_estimators` runs
several estimators over the measurements and applied forces of one finished run, so their
errors are compared on exactly the same data. :func:`homing_scenario` is the homing run that
calibrates the sensors' zeros (docs/identification.md, "Homing"); ``reproduce --rig pneumatic``
runs it first, as a real rig does at power-up, and passes the zeros to :func:`on_rig`. Nothing
here writes a file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..controllers.excitation import HOMING_DEFAULTS, homing_plan
from ..errors import field_error
from ..estimators import make_estimator
from ..scenario import Scenario
from ..sim.model import build_model
from ..trajectories import TransferSequence
from . import ControllerEntry, ExperimentSpec, load_experiment

PNEUMATIC_RETUNED: tuple[ControllerEntry, ...] = (
    ControllerEntry(
        "supervisory-smooth",
        "supervisory-smooth-retuned",
        {"k_i": 10.0, "hold_time": 1.0, "blend_time": 1.0},
    ),
)
"""Improved controllers retuned for the pneumatic rig (docs/pneumatic.md): a grid over
k_I ∈ {5, 10, 20} and hold = blend time ∈ {0.5, 1, 2} s on fig9, fig10 and fig11 with the Kalman
filter; the fastest-settling setting that beats both paper controllers on overshoot, settling and
steady-state error in all three."""
PNEUMATIC_ADDED: tuple[ControllerEntry, ...] = (ControllerEntry("mpc", "mpc", {}),)
"""Controllers every experiment also runs on the realistic rig: ``mpc``, whose disturbance
observer turns seal friction and valve dead band into a force bias it compensates (docs/mpc.md,
"The pneumatic rig")."""
RIG_ESTIMATOR = "kalman"
"""Estimator of the realistic rig: it measures only r and θ."""


def on_rig(
    spec: ExperimentSpec | str,
    preset: str = "pneumatic",
    estimator: str = RIG_ESTIMATOR,
    extra: Sequence[ControllerEntry] = PNEUMATIC_RETUNED,
    always: Sequence[ControllerEntry] = PNEUMATIC_ADDED,
    calibration: Mapping[str, float] | None = None,
) -> ExperimentSpec:
    """The experiment ``spec`` moved to the rig ``preset`` and the estimator ``estimator``.

    The ``extra`` controllers are appended when the spec already runs a controller of that name,
    the ``always`` ones whenever the spec has no controller of that label. ``calibration``
    (``position_zero``, ``angle_zero`` from a homing run) is applied to the rig's sensors.
    """
    if isinstance(spec, str):
        spec = load_experiment(spec)
    cal = dict(calibration or {})
    scenario = spec.scenario.replace(
        preset=preset,
        estimator=estimator,
        params={**spec.scenario.params, **cal},
        description=f"{spec.scenario.description} [{preset} rig]",
    )
    names = {c.name for c in spec.controllers}
    labels = {c.label for c in spec.controllers}
    added = tuple(c for c in extra if c.name in names and c.label not in labels)
    added += tuple(c for c in always if c.label not in labels)
    header = (
        f"# Run on the '{preset}' rig by `cartseesaw reproduce --rig {preset}`: the scenario "
        f'below with\n# preset = "{preset}" and estimator = "{estimator}"'
        + "".join(f"; plus controller {c.label} = {c.name} {dict(c.settings)}" for c in added)
        + "".join(f";\n# sensors calibrated by a homing run: {k} = {v!r}" for k, v in cal.items())
        + ".\n\n"
    )
    return dataclasses.replace(
        spec,
        title=f"{spec.title} ({preset} rig)",
        scenario=scenario,
        controllers=spec.controllers + added,
        source=header + spec.source,
    )


def replay_estimators(
    result: Any, names: Sequence[str] = ("differentiator", "kalman")
) -> dict[str, dict[str, float]]:
    """RMS estimation errors of each estimator replayed over one run's measurements.

    Every estimator sees the same measurement sequence and the same applied-force input (on the
    pneumatic rig the force adapter's model force, the best knowledge of the applied force; on
    the ideal rig the force itself), so the errors compare the estimators and nothing else.

    Returns
    -------
    dict
        Per estimator: ``r``, ``r_dot``, ``theta``, ``theta_dot`` RMS errors (SI).
    """
    model = build_model(result.params)
    u = result.controller_log.get("force_model", result.force)
    valid = np.all(np.isfinite(result.states), axis=1)
    n = int(np.argmin(valid)) if not valid.all() else len(valid)
    out = {}
    for name in names:
        est = make_estimator(name, model, result.dt)
        if est is None:  # 'ideal' has nothing to replay: it is the true state
            raise field_error("estimator", name, "an estimator to replay, not 'ideal'")
        state = est.initial_state(result.states[0])
        xs = np.empty((n, 4))
        u_prev = 0.0
        for k in range(n):
            xs[k], state = est.step(state, result.measurements[k], u_prev, result.time[k])
            u_prev = float(u[k])
        err = xs - result.states[:n]
        rms = np.sqrt(np.mean(err**2, axis=0))
        out[name] = dict(zip(("r", "r_dot", "theta", "theta_dot"), map(float, rms), strict=True))
    return out


def homing_scenario(
    preset: str = "pneumatic",
    *,
    estimator: str = RIG_ESTIMATOR,
    base: str = "mpc",
    base_settings: Mapping[str, Any] | None = None,
    params: Mapping[str, Any] | None = None,
    seed: int = 0,
    **plan: float,
) -> Scenario:
    """The homing run on ``preset``: the ``homing`` controller over ``base``, and its reference.

    ``plan`` overrides :data:`~cartseesaw.controllers.excitation.HOMING_DEFAULTS` (margin [m],
    times [s], press force [N]); the reference is the plan's transfer sequence and the duration
    the plan's, so the controller's press windows and the reference are one schedule.
    """
    settings = {**HOMING_DEFAULTS, "base": base, "base_settings": dict(base_settings or {})}
    settings.update(plan)
    scenario = Scenario(
        description=f"homing: press against each end stop, read the sensor zeros [{preset} rig]",
        preset=preset,
        params=dict(params or {}),
        controller="homing",
        controller_settings=settings,
        estimator=estimator,
        seed=seed,
    )
    sequence = homing_plan(scenario.rig(), settings)
    return scenario.replace(
        reference=TransferSequence(sequence.points(), sequence.move), duration=sequence.duration
    )
