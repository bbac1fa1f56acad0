"""Controllers with the explicit-state contract of :mod:`cartseesaw.controllers.base`."""

from .base import AbstractController as AbstractController
from .basic import ConstantForce as ConstantForce
from .basic import StateFeedback as StateFeedback
from .basic import ZeroForce as ZeroForce
from .registry import controller_names as controller_names
from .registry import make_controller as make_controller
from .registry import register_controller as register_controller

__all__ = [
    "AbstractController",
    "ConstantForce",
    "StateFeedback",
    "ZeroForce",
    "controller_names",
    "make_controller",
    "register_controller",
]
