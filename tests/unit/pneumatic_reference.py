"""Reference runs of the pneumatic state-step (issue 11), and the file that pins them.

``tests/unit/data/pneumatic_step_reference.json`` holds these runs as computed by the code before
the state-step was optimised (commit 3bd6395), written by::

    PYTHONPATH=src python3 -m tests.unit.pneumatic_reference

(run at that commit). ``test_pneumatic_step.py`` checks that today's code stays within the named
tolerances of it. Do not regenerate it to make a failing test pass: a difference is a change of
the rig's results.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

REFERENCE_FILE = Path(__file__).parent / "data" / "pneumatic_step_reference.json"
OPEN_LOOP_DURATION = 1.0
"""Open-loop drive of the pneumatic rig [s]: the spools cross the dead band both ways."""
EVERY = 40
"""Keep every 40th sample (40 ms) of each run."""


def open_loop_run(n_sub: int = 10, duration: float = OPEN_LOOP_DURATION) -> np.ndarray:
    """States (every sample) of the pneumatic preset under valve voltages 5 ± sin(2π·2 t) V."""
    from cartseesaw.disturbances import Disturbance
    from cartseesaw.params import PNEUMATIC
    from cartseesaw.sim import build_model
    from cartseesaw.sim.model import advance

    model = build_model(PNEUMATIC)
    x = model.initial_state(np.zeros(4))
    times, values = Disturbance().schedule()
    n = int(round(duration / 1e-3))
    xs = np.empty((n + 1, x.size))
    xs[0] = x
    for k in range(n):
        s = math.sin(2 * math.pi * 2 * k * 1e-3)
        u = np.array([5.0 + s, 5.0 - s, 5.0])
        x = advance(x, u, k * 1e-3, 1e-3, n_sub, model.pp, model.pa, times, values)
        xs[k + 1] = x
    return xs


def _load_pulse():
    from cartseesaw.disturbances import Disturbance, Pulse

    return Disturbance((Pulse(channel="load_torque", start=0.8, value=0.02, duration=0.3),))


def closed_loop_run(plant: str = "nonlinear") -> np.ndarray:
    """States of a compiled closed loop: the pneumatic rig with ideal sensors, a load pulse.

    Ideal sensors keep the run free of ADC rounding, which would turn a difference in the last
    bit of a state into a whole ADC count. ``plant = "linear"`` runs the paper rig's linearised
    plant instead (the other rig that takes ``advance_into``).
    """
    from cartseesaw.controllers import make_controller
    from cartseesaw.params import PAPER, PNEUMATIC, SensorParams
    from cartseesaw.sim import Timing, build_model, simulate

    rig = PAPER if plant == "linear" else dataclasses.replace(PNEUMATIC, sensors=SensorParams())
    model = build_model(rig, plant)
    res = simulate(
        model,
        make_controller("paper-supervisory", rig),
        x0=[0.05, 0.0, 0.0, 0.0],
        duration=2.0,
        timing=Timing(n_sub=10),
        disturbance=_load_pulse(),
        engine="compiled",
    )
    return np.hstack([res.states, res.actuator_states]) if res.actuator_states.size else res.states


def runs() -> dict[str, np.ndarray]:
    """The reference runs, every :data:`EVERY`-th sample."""
    return {
        "open_loop": open_loop_run()[::EVERY],
        "closed_loop": closed_loop_run()[::EVERY],
        "linear_plant": closed_loop_run("linear")[::EVERY],
    }


def load() -> dict[str, np.ndarray]:
    """The pinned runs from :data:`REFERENCE_FILE`."""
    data = json.loads(REFERENCE_FILE.read_text())
    return {k: np.array(v) for k, v in data.items()}


if __name__ == "__main__":
    REFERENCE_FILE.write_text(
        json.dumps({k: v.tolist() for k, v in runs().items()}, separators=(",", ":")) + "\n"
    )
    print(f"wrote {REFERENCE_FILE}")
