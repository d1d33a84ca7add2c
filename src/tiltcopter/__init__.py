"""tiltcopter: model, simulate, control and analyse multirotors with tilting rotors."""

from .control.trim import TrimResult, trim
from .engine import ExitStatus, SimulationResult, simulate
from .integrate import RotorInputs, Trajectory, integrate, rk4_step
from .model.kinematics import rotor_wrench
from .model.rigid_body import make_state
from .vehicle import Arm, Body, DescriptionError, Joint, Rotor, Vehicle, presets

__all__ = [
    "Vehicle", "Body", "Arm", "Joint", "Rotor", "DescriptionError", "presets",
    "rotor_wrench", "make_state", "simulate", "SimulationResult", "ExitStatus", "integrate", "rk4_step", "RotorInputs", "Trajectory",
    "trim", "TrimResult",
]
__version__ = "0.1.0"
