"""Deployment: a controller taken out of the simulator.

:mod:`.export_c` writes a controller as plain C99 (``nsmc export-c``) and loads the
compiled export back through ctypes (:func:`load_compiled`), step for step the same
as the Python step.
"""

from .export_c import CompiledController, CompilerNotFound, export_c, load_compiled

__all__ = ["CompiledController", "CompilerNotFound", "export_c", "load_compiled"]
