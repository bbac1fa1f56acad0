"""cartseesaw: the pneumatic cart-seesaw, modelled, controlled and simulated.

The core (parameters, physics, controllers, the sampled-data engine) does no I/O and imports no
optional dependency. See ``README.md`` and ``docs/``.
"""

import importlib
from typing import Any

# First, before any jitted module: numba's cache folder is keyed on these sources.
from ._numba_cache import NUMBA_CACHE_FOLDER as NUMBA_CACHE_FOLDER

_EXPORTS = {
    "AbstractController": "controllers",
    "StateFeedback": "controllers",
    "make_controller": "controllers",
    "Disturbance": "disturbances",
    "Pulse": "disturbances",
    "CartSeesawError": "errors",
    "ParameterError": "errors",
    "RigParams": "params",
    "SeesawParams": "params",
    "preset": "params",
    "with_overrides": "params",
    "CartSeesawPlant": "plant",
    "Scenario": "scenario",
    "run_scenario": "scenario",
    "scenario_from_dict": "scenario",
    "SimResult": "sim",
    "Timing": "sim",
    "simulate": "sim",
    "SetPoint": "trajectories",
    "SetPointSequence": "trajectories",
}
"""Public name -> the submodule that defines it. They are imported on first use (PEP 562), so
``import cartseesaw`` (and ``cartseesaw --help``) does not load NumPy, SciPy or numba."""


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'cartseesaw' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__version__ = "0.1.0"

__all__ = [
    "AbstractController",
    "CartSeesawError",
    "CartSeesawPlant",
    "Disturbance",
    "ParameterError",
    "Pulse",
    "RigParams",
    "Scenario",
    "SeesawParams",
    "SetPoint",
    "SetPointSequence",
    "SimResult",
    "StateFeedback",
    "Timing",
    "__version__",
    "make_controller",
    "preset",
    "run_scenario",
    "scenario_from_dict",
    "simulate",
    "with_overrides",
]
