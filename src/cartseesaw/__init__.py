"""cartseesaw: the pneumatic cart-seesaw, modelled, controlled and simulated.

The core (parameters, physics, controllers, the sampled-data engine) does no I/O and imports no
optional dependency. See ``README.md`` and ``docs/``.
"""

# First, before any jitted module: numba's cache folder is keyed on these sources.
from ._numba_cache import NUMBA_CACHE_FOLDER as NUMBA_CACHE_FOLDER
from .controllers import AbstractController as AbstractController
from .controllers import StateFeedback as StateFeedback
from .controllers import make_controller as make_controller
from .disturbances import Disturbance as Disturbance
from .disturbances import Pulse as Pulse
from .errors import CartSeesawError as CartSeesawError
from .errors import ParameterError as ParameterError
from .params import RigParams as RigParams
from .params import SeesawParams as SeesawParams
from .params import preset as preset
from .params import with_overrides as with_overrides
from .plant import CartSeesawPlant as CartSeesawPlant
from .scenario import Scenario as Scenario
from .scenario import run_scenario as run_scenario
from .scenario import scenario_from_dict as scenario_from_dict
from .sim import SimResult as SimResult
from .sim import Timing as Timing
from .sim import simulate as simulate
from .trajectories import SetPoint as SetPoint
from .trajectories import SetPointSequence as SetPointSequence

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
