"""Control: six PIDs, wrench allocation for tilting rotors, and trim."""

from .allocation import (
    Allocation,
    ConstrainedAllocator,
    ExactAllocator,
    PaperAllocator,
    RotorGeometry,
    make_allocator,
)
from .config import (AllocationConfig, AllocationMethod, ControllerConfig, DisturbanceConfig, EstimatorConfig, FaultConfig,
                     PIDGains, TrimConfig)
from .controller import Controller, ControllerState, Reference
from .estimator import DelayEstimator
from .pid import attitude_error, initial_state, pid_step
from .trim import TrimResult, trim

__all__ = [
    "Allocation", "ConstrainedAllocator", "ExactAllocator", "PaperAllocator", "RotorGeometry",
    "make_allocator", "AllocationConfig", "AllocationMethod", "ControllerConfig", "PIDGains",
    "TrimConfig", "attitude_error", "initial_state", "pid_step", "Controller", "ControllerState",
    "Reference", "TrimResult", "trim", "EstimatorConfig", "DisturbanceConfig", "DelayEstimator",
    "FaultConfig",
]
