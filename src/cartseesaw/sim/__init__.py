"""The sampled-data engine."""

from .model import RigModel as RigModel
from .model import build_model as build_model
from .result import SimResult as SimResult
from .sampled_data import Timing as Timing
from .sampled_data import simulate as simulate

__all__ = ["RigModel", "SimResult", "Timing", "build_model", "simulate"]
