"""tiltcopter: model, simulate, control and analyse multirotors with tilting rotors.

The public names load on first use (``tiltcopter.simulate`` imports the engine then), so that
the command line answers ``--help`` without importing NumPy, SciPy or Numba.
"""

import sys
import types
from importlib import import_module

_EXPORTS = {
    "Vehicle": ".vehicle", "Body": ".vehicle", "Arm": ".vehicle", "Joint": ".vehicle", "Rotor": ".vehicle",
    "DescriptionError": ".errors", "presets": ".vehicle",
    "TiltcopterError": ".errors", "InputError": ".errors", "OutputError": ".errors", "ResourceError": ".errors",
    "rotor_wrench": ".model.kinematics", "make_state": ".model.rigid_body",
    "simulate": ".engine", "start_flight": ".engine", "Flight": ".engine", "BodyWrench": ".engine", "RotorCommands": ".engine",
    "SimulationResult": ".engine", "ExitStatus": ".engine",
    "integrate": ".integrate", "rk4_step": ".integrate", "RotorInputs": ".integrate", "Trajectory": ".integrate",
    "trim": ".control.trim", "TrimResult": ".control.trim",
}

__all__ = list(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'tiltcopter' has no attribute {name!r}")
    value = getattr(import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)


class _Package(types.ModuleType):
    """``tiltcopter.integrate`` is the function: importing the submodule of that name (which
    sets the package's attribute to the module) leaves the name to the function."""

    def __setattr__(self, name, value):
        if name == "integrate" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
