import pytest


def pytest_addoption(parser):
    parser.addoption(
        "--run-hardware",
        action="store_true",
        default=False,
        help="run the tests marked 'hardware' (they need a real NI-DAQmx rig)",
    )


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-hardware"):
        return
    skip = pytest.mark.skip(reason="needs a real NI-DAQmx rig: pass --run-hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
