"""A controller written by a student, in plain Python: run it without touching cartseesaw.

Run it with (each command on one line)::

    cartseesaw simulate --controller examples/custom_controller.py:SaturatedStateFeedback
        --x0 0.05,0,0,0 --duration 5
    cartseesaw simulate --controller examples/custom_controller.py:SaturatedStateFeedback
        --setpoint-mm 40 --duration 5 --out runs/mine

The same ``--controller PATH.py:ClassName`` works in ``cartseesaw run`` (the real-time loop on a
virtual or real rig) and ``cartseesaw experiment run NAME`` (beside the experiment's controllers).

The contract (see docs/controllers.md, "Your own controller"):

- The class is built with no argument, or with one: the rig's parameters (``RigParams``, SI units),
  as here, to read masses, lengths or the actuator's force limit.
- ``initial_state()`` returns the controller's state at t = 0: any value (a float, a tuple, None).
- ``step(state, measurement, reference, t)`` returns ``(force, new_state)``:
  ``measurement`` is the state estimate ``[r, r_dot, theta, theta_dot]`` in m, m/s, rad, rad/s;
  ``reference`` is ``[r*, r_dot*, theta*, theta_dot*, tau*]``, where ``tau*`` is the force [N] that
  holds the cart at the set point (the feed-forward); ``t`` is the sample time [s];
  ``force`` is the command on the cart [N].
  Keep every evolving quantity in ``state``, never on ``self``: the simulator, the real-time
  runner and a replay can then start from any state. ``measurement`` is reused by the caller
  from one sample to the next: copy it if you keep it.
- Optional: ``name``, ``log_names`` with ``log_values(state)`` (extra columns in trace.csv), and
  ``describe()`` (settings written into the run's scenario.toml and meta.json).

Such a controller runs on the interpreted (Python) engine; an exception in ``step`` or a
non-finite force stops the run with one line naming the controller.
"""

import math

import numpy as np

GAINS = np.array([50.1556, 6.15748, 95.8619, 0.817355])
"""State-feedback gains K [N/m, N·s/m, N/rad, N·s/rad]: the LQR gain for Q = diag(100, 1, 10, 100),
R = 1 on the paper rig (``cartseesaw design lqr --q 100,1,10,100 --r 1``)."""
MAX_FORCE = 2.0
"""Saturation of the command [N]: what this student's actuator can push."""


class SaturatedStateFeedback:
    """LQR-like state feedback with tau* feed-forward and a saturation.

    u = clip(tau* - K (x - x*), -F_max, F_max). Its state counts the time spent saturated, to show
    how a controller threads its state: it comes in through ``step`` and goes out again.
    """

    name = "saturated-state-feedback"
    log_names = ("time_saturated", "unsaturated_force")

    def __init__(self, rig):
        # The rig's own limit wins if it is smaller (the paper's ideal rig has none: inf).
        self.max_force = min(MAX_FORCE, rig.actuator.force_limit)

    def initial_state(self):
        """(time spent saturated [s], previous sample time [s] or None, last unsaturated u [N])."""
        return (0.0, None, 0.0)

    def step(self, state, measurement, reference, t):
        """The force [N] for this sample, and the next state."""
        time_saturated, t_prev, _ = state
        error = measurement - reference[:4]
        unsaturated = float(reference[4] - GAINS @ error)
        force = min(max(unsaturated, -self.max_force), self.max_force)
        # Use the step the caller really took (any sample period, real-time jitter).
        h = 0.0 if t_prev is None else t - t_prev
        if force != unsaturated:
            time_saturated += h
        return force, (time_saturated, t, unsaturated)

    def log_values(self, state):
        """One value per name in ``log_names``: the trace.csv columns of the same names."""
        time_saturated, _, unsaturated = state
        return (time_saturated, unsaturated)

    def describe(self):
        """The settings, for the record."""
        return {
            "gains": GAINS.tolist(),
            "max_force": self.max_force if math.isfinite(self.max_force) else None,
        }
