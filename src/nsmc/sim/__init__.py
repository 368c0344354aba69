"""The sampled-data simulator."""

from .options import SimOptions
from .result import BatchResult, LoopState, SimulationError, SimulationResult
from .simulator import engine_for, run_samples, simulate, simulate_batch

__all__ = ["BatchResult", "LoopState", "SimOptions", "SimulationError", "SimulationResult",
           "engine_for", "run_samples", "simulate", "simulate_batch"]
