"""absmc: adaptive backstepping sliding mode control with a disturbance observer.

Yang, Li & Tan (SPIE 12506, 2022), for any URDF arm, on Pinocchio.
"""

from absmc import loop
from absmc.bench import BenchResult, bench  # likewise: absmc.bench is the function
from absmc.controllers import (
    ABSMC,
    CONTROLLERS,
    NDOABSMC,
    SMC,
    AdaptiveBacksteppingSMC,
    Controller,
    make_controller,
    register,
)
from absmc.disturbances import (
    ConstantDisturbance,
    Disturbance,
    SinusoidDisturbance,
    SmoothRandomDisturbance,
    StepDisturbance,
    ViscousFriction,
    paper_disturbance,
)
from absmc.errors import (
    AbsmcError,
    ConcurrentCallError,
    ConfigurationError,
    ControllerStateError,
    DivergenceError,
    GainsError,
    NonFiniteError,
    NonFiniteTorqueError,
    OutputError,
    PlantError,
    ReferenceLimitError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
)
from absmc.gains import Gains
from absmc.gains_file import read_gains_file, write_gains_file
from absmc.observers import (
    DisturbanceObserver,
    MomentumObserver,
    NonlinearDisturbanceObserver,
    ObserverConditionWarning,
)
from absmc.references import FunctionReference, Reference, SinusoidReference, paper_reference
from absmc.robot import DynamicsTerms, Robot, load_robot
from absmc.safety import Safety, SafetyFault
from absmc.simulate import SimulationResult, simulate
from absmc.tune import TuneResult, tune  # absmc.tune is the function; its modules: absmc.tune.*

__version__ = "0.1.0"

__all__ = [
    "ABSMC",
    "CONTROLLERS",
    "NDOABSMC",
    "SMC",
    "AbsmcError",
    "AdaptiveBacksteppingSMC",
    "BenchResult",
    "ConcurrentCallError",
    "ConfigurationError",
    "ConstantDisturbance",
    "Controller",
    "ControllerStateError",
    "Disturbance",
    "DisturbanceObserver",
    "DivergenceError",
    "DynamicsTerms",
    "FunctionReference",
    "Gains",
    "GainsError",
    "MomentumObserver",
    "NonFiniteError",
    "NonFiniteTorqueError",
    "NonlinearDisturbanceObserver",
    "ObserverConditionWarning",
    "OutputError",
    "PlantError",
    "Reference",
    "ReferenceLimitError",
    "Robot",
    "RobotModelError",
    "Safety",
    "SafetyFault",
    "ShapeError",
    "SimulationResult",
    "SinusoidDisturbance",
    "SinusoidReference",
    "SmoothRandomDisturbance",
    "StepDisturbance",
    "TuneResult",
    "UnknownRobotError",
    "ViscousFriction",
    "bench",
    "load_robot",
    "loop",
    "make_controller",
    "paper_disturbance",
    "paper_reference",
    "read_gains_file",
    "register",
    "simulate",
    "tune",
    "write_gains_file",
]
