"""nsmc: neuro sliding mode control of robot manipulators."""

# first: numba's cache falls back to a private folder before any kernel is defined
from . import compiled as compiled  # noqa: F401

__version__ = "0.1.0"
