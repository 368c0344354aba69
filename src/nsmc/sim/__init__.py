"""The sampled-data simulator."""

from .options import SimOptions
from .result import BatchResult, LoopState, SimulationError, SimulationResult
from .simulator import simulate, simulate_batch

__all__ = ["BatchResult", "LoopState", "SimOptions", "SimulationError", "SimulationResult",
           "simulate", "simulate_batch"]
