"""The optimised pneumatic state-step gives the results of the code before it (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from cartseesaw.pneumatics import PNEUMATIC_STATE_NAMES
from cartseesaw.signals import STATE_NAMES

from ..tolerances import STEP_REFERENCE_ATOL
from . import pneumatic_reference


@pytest.fixture(scope="module")
def pinned():
    return pneumatic_reference.load()


def _atol(ncols: int) -> np.ndarray:
    names = (*STATE_NAMES, *PNEUMATIC_STATE_NAMES, "z_seal", "z_pivot")[:ncols]
    return np.array([STEP_REFERENCE_ATOL[n] for n in names])


@pytest.mark.parametrize("name", ["open_loop", "closed_loop", "linear_plant"])
def test_state_step_matches_the_code_before_issue_11(pinned, name):
    now = {
        "open_loop": lambda: pneumatic_reference.open_loop_run(),
        "closed_loop": lambda: pneumatic_reference.closed_loop_run(),
        "linear_plant": lambda: pneumatic_reference.closed_loop_run("linear"),
    }[name]()[:: pneumatic_reference.EVERY]
    ref = pinned[name]
    assert now.shape == ref.shape
    err = np.abs(now - ref)
    atol = _atol(ref.shape[1])
    worst = np.max(err / atol, axis=0)
    assert np.all(worst <= 1.0), dict(zip(range(ref.shape[1]), worst.round(3), strict=True))
    # The runs move: the pinned trajectory is no flat line the check would pass trivially.
    assert np.ptp(ref[:, 0]) > 1e-3
