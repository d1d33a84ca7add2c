"""The engine: the batched, compiled closed loop (Numba), the optimised twin of the NumPy reference.

``simulate(vehicles, t_final, ...)`` flies one vehicle or a heterogeneous batch and returns a
``SimulationResult``; ``ExitStatus`` says why each vehicle stopped; ``start_flight`` gives a
``Flight`` its caller advances one control period at a time.  The loop is defined by
``tiltcopter.engine.reference`` (NumPy); the kernels and their layout are in
``tiltcopter.engine.kernels`` and ``tiltcopter.engine.batch``; random streams in
``tiltcopter.engine.random``; where they are cached and how to warm them in
``tiltcopter.engine.compiling``.
"""

from . import compiling  # noqa: F401  (first: its cache locator must be in place before a kernel is defined)
from .simulate import (COLUMNS, BodyWrench, ExitStatus, Flight, RotorCommands, SimulationResult, simulate,
                       start_flight)

__all__ = ["simulate", "start_flight", "Flight", "BodyWrench", "RotorCommands", "SimulationResult", "ExitStatus",
           "COLUMNS"]
