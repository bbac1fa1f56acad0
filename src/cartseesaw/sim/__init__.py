"""The sampled-data engine."""

from ..timing import Timing as Timing
from .batch import BatchResult as BatchResult
from .batch import simulate_batch as simulate_batch
from .model import RigModel as RigModel
from .model import build_model as build_model
from .result import SimResult as SimResult
from .sampled_data import simulate as simulate

__all__ = [
    "BatchResult",
    "RigModel",
    "SimResult",
    "Timing",
    "build_model",
    "simulate",
    "simulate_batch",
]
