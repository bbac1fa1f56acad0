from pathlib import Path

import pytest

from cartseesaw.io.config import dump_scenario, load_scenario
from cartseesaw.scenario import run_scenario, scenario_from_dict

EXAMPLES = sorted((Path(__file__).parents[2] / "examples").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_scenarios_load_run_and_round_trip(path):
    import tomllib

    scenario = load_scenario(path)
    result = run_scenario(scenario.replace(duration=1.0))
    assert result.ok
    again = scenario_from_dict(tomllib.loads(dump_scenario(scenario)))
    assert again == scenario


def test_there_are_examples():
    assert EXAMPLES
