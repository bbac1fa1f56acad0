"""Controllers with the explicit-state contract of :mod:`cartseesaw.controllers.base`.

Registered by name (``cartseesaw info`` lists them): ``paper-lqr``, ``paper-supervisory``,
``lqr``, ``lqr-ff``, ``supervisory-smooth``, ``pid``, ``place`` and the minimal ``none``,
``constant`` and ``state-feedback``. See ``docs/controllers.md``.
"""

from .base import AbstractController as AbstractController
from .basic import ConstantForce as ConstantForce
from .basic import StateFeedback as StateFeedback
from .basic import ZeroForce as ZeroForce
from .lqr import PAPER_GAINS as PAPER_GAINS
from .lqr import FeedbackDesign as FeedbackDesign
from .lqr import LinearFeedback as LinearFeedback
from .lqr import analyze_gains as analyze_gains
from .lqr import design_lqr as design_lqr
from .pid import PositionPID as PositionPID
from .placement import design_place as design_place
from .registry import controller_names as controller_names
from .registry import make_controller as make_controller
from .registry import register_controller as register_controller
from .supervisory import PaperSupervisory as PaperSupervisory
from .supervisory import SmoothSupervisory as SmoothSupervisory

__all__ = [
    "PAPER_GAINS",
    "AbstractController",
    "ConstantForce",
    "FeedbackDesign",
    "LinearFeedback",
    "PaperSupervisory",
    "PositionPID",
    "SmoothSupervisory",
    "StateFeedback",
    "ZeroForce",
    "analyze_gains",
    "controller_names",
    "design_lqr",
    "design_place",
    "make_controller",
    "register_controller",
]
