"""On the real rig only: ``pytest --run-hardware`` with CARTSEESAW_RIG_CONFIG=path/to/rig.toml.

The cart must be free to move and the supply on. The test reads the sensors, holds a zero force
for one second under the runner and checks that the rig ends in its safe state.
"""

import os

import numpy as np
import pytest

from cartseesaw.controllers.registry import make_controller
from cartseesaw.rig import Runner
from cartseesaw.rig.config import load_rig_config
from cartseesaw.rig.nidaq import NidaqRig
from cartseesaw.scenario import scenario_from_dict

pytestmark = pytest.mark.hardware


@pytest.fixture
def rig_config():
    path = os.environ.get("CARTSEESAW_RIG_CONFIG")
    if not path:
        pytest.fail("set CARTSEESAW_RIG_CONFIG to the rig TOML file")
    return load_rig_config(path)


def test_read_write_and_safe_state_on_the_real_rig(rig_config):
    with NidaqRig(rig_config.nidaq) as rig:
        rig.start(0.0)
        reading = rig.read()
        assert np.all(np.isfinite(reading.y))
        assert abs(reading.y[0]) <= rig_config.limits.stroke
        rig.write(0.0)
        rig.safe_state()


def test_runner_one_second_zero_force_on_the_real_rig(rig_config):
    from cartseesaw.estimators import estimator_names, make_estimator

    names = [n for n in estimator_names() if n != "ideal"]
    if not names:
        pytest.skip("no estimator registered: the real rig needs one")
    scenario = scenario_from_dict({"sim": {"duration": 1.0}})
    rig_params = scenario.rig()
    from cartseesaw.sim.model import build_model

    estimator = make_estimator(names[0], build_model(rig_params), rig_config.runner.dt)
    with NidaqRig(rig_config.nidaq) as rig:
        runner = Runner(
            rig,
            make_controller("none", rig_params),
            rig_params=rig_params,
            duration=1.0,
            settings=rig_config.runner,
            limits=rig_config.limits,
            estimator=estimator,
        )
        outcome = runner.run()
    assert outcome.ok, outcome.status
    assert outcome.timing["samples"] >= 900
