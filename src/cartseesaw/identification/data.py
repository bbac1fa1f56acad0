"""Recorded runs read and checked for identification.

A run folder (from ``simulate``, ``run``, ``excite`` or the web lab) holds ``trace.csv`` and
``scenario.toml``. Identification needs the measurements ``r_meas``, ``theta_meas`` and the
inputs actually applied to the rig: the valve and transducer voltages (after the tube delay) on
the pneumatic rig, the force on the ideal rig. The closed loop's own command is thus an input
of the fit, never noise. A homing run needs only the measurements. Bad data is refused with one
line naming the run and what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import field_error

MIN_DURATION = 2.0
"""Shortest record [s] worth fitting: a couple of periods of the 1.6 Hz seesaw mode and of the
0.5 s cart saddle time constant."""
PERIOD_RTOL = 1e-6
"""Relative spread of the sample intervals accepted as one sample rate (CSV rounding)."""
PNEUMATIC_INPUTS = ("valve_a_volts", "valve_b_volts", "regulator_volts")
IDEAL_INPUTS = ("force",)
MEASUREMENTS = ("r_meas", "theta_meas")
HOMING = "homing"
"""The homing controller's name: its runs are read at rest against the stops
(:mod:`.homing`), so they need only the measurements, on any sample times (a live run may
miss periods)."""


@dataclass(frozen=True)
class RunData:
    """One recorded run, checked: the scenario, the measurements and the applied inputs."""

    path: str
    scenario: Any
    time: np.ndarray
    measurements: np.ndarray
    """(n, 2): r_meas [m], theta_meas [rad]."""
    inputs: np.ndarray
    """(n, nu): the actuator inputs applied over each sample."""
    columns: dict[str, np.ndarray] = field(repr=False)

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return float(self.scenario.timing.dt)

    @property
    def duration(self) -> float:
        """Recorded time [s]."""
        return float(self.time.size * self.dt)


def load_run(path: str | Path, min_duration: float = MIN_DURATION) -> RunData:
    """Read and check a run folder.

    Raises
    ------
    ParameterError
        The folder lacks its files, a needed column is missing or not finite, the sample rate
        is not the scenario's, or the record is shorter than ``min_duration``.
    """
    from ..io.config import load_scenario
    from ..io.runfolder import read_trace

    folder = Path(path)
    trace, scen = folder / "trace.csv", folder / "scenario.toml"
    if not trace.is_file() or not scen.is_file():
        raise field_error("RUN", str(path), "a run folder with trace.csv and scenario.toml")
    scenario = load_scenario(scen)
    try:
        cols = read_trace(trace)
    except ValueError as exc:
        raise field_error(f"{path}: trace.csv", "unreadable rows", f"numbers ({exc})") from None
    pneumatic = scenario.rig().actuator.kind == "pneumatic"
    inputs = PNEUMATIC_INPUTS if pneumatic else IDEAL_INPUTS
    homing = scenario.controller == HOMING  # read at rest: no inputs, any sample times
    if homing:
        inputs = ()
    needed = ("t", *MEASUREMENTS, *inputs)
    missing = [c for c in needed if c not in cols]
    if missing:
        raise field_error(
            f"{path}: trace.csv",
            f"no column {', '.join(missing)}",
            f"the columns {', '.join(needed)} ({'pneumatic' if pneumatic else 'ideal'} rig)",
        )
    for name in needed:
        bad = np.flatnonzero(~np.isfinite(cols[name]))
        if bad.size:
            raise field_error(
                f"{path}: trace.csv column {name}",
                f"{cols[name][bad[0]]} at row {bad[0] + 1}",
                "finite values in every row (cut the record before the fault)",
            )
    time = cols["t"]
    dt = scenario.timing.dt
    if time.size < 2:
        raise field_error(f"{path}: trace.csv", f"{time.size} rows", "a recorded time series")
    steps = np.diff(time)
    if not homing and np.max(np.abs(steps - dt)) > PERIOD_RTOL * dt + 1e-12:
        raise field_error(
            f"{path}: sample period",
            f"{steps.min():.6g}..{steps.max():.6g} s",
            f"a uniform {dt:g} s, the period of its scenario.toml (resample or fix sim.dt)",
        )
    duration = time.size * dt
    if duration < min_duration:
        raise field_error(
            f"{path}: record length", f"{duration:g} s", f"at least {min_duration:g} s"
        )
    return RunData(
        path=str(path),
        scenario=scenario,
        time=time,
        measurements=np.column_stack([cols[n] for n in MEASUREMENTS]),
        inputs=np.column_stack([cols[n] for n in inputs]) if inputs else np.zeros((time.size, 0)),
        columns=cols,
    )
