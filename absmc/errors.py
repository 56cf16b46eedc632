"""The absmc error hierarchy.

Every error absmc raises on bad input derives from :class:`AbsmcError`, so a caller
can catch one type; the command line turns any of them into a one-line message and a
non-zero exit.
"""

from __future__ import annotations


class AbsmcError(Exception):
    """Base class of every error absmc raises on purpose."""


class RobotModelError(AbsmcError):
    """A robot model cannot be built.

    Missing, unreadable or malformed URDF, no movable joint, unsupported structure.
    """


class UnknownRobotError(RobotModelError):
    """A robot name that is neither shipped with absmc nor in example-robot-data."""

    def __init__(self, name: str, suggestions: list[str]) -> None:
        self.name = name
        self.suggestions = suggestions
        hint = f"; did you mean {', '.join(suggestions)}?" if suggestions else ""
        super().__init__(
            f"unknown robot {name!r}: not 'paper', not an example-robot-data name and "
            f"not a path to a .urdf file{hint}"
        )


class ShapeError(AbsmcError, ValueError):
    """An array has the wrong shape for the robot it is used with."""


class NonFiniteError(AbsmcError, ValueError):
    """A state, reference, gain or torque holds NaN or infinity."""


class NonFiniteTorqueError(NonFiniteError):
    """A control step's torque (or estimate) is not finite; the controller is as it was.

    Raised instead of returning the torque: the controller's state is the one before the
    call, so the next call with a sane measurement goes on as if this one never happened.

    Attributes:
        joint: The first joint whose result is not finite.
    """

    def __init__(self, joint: str, controller: str) -> None:
        self.joint = joint
        super().__init__(f"{controller}: the control step's result for joint {joint!r} is not "
                         "finite at this measurement (an overflow: is the measured state "
                         "physical?); the controller's state is as it was before the call")


class GainsError(AbsmcError, ValueError):
    """Controller or observer gains break a condition of the design (docs/design.md §2, §3)."""


class ConfigurationError(AbsmcError, ValueError):
    """A run is set up inconsistently (time step, duration, options)."""


class ControllerStateError(AbsmcError, RuntimeError):
    """A controller is used before :meth:`~absmc.Controller.reset`, or from two calls at once."""


class ConcurrentCallError(ControllerStateError):
    """A controller was called while a call of it was still running.

    From another thread, or from inside its own law: a controller's state advances one
    period per call, so two calls at once would corrupt it. Use one controller per thread.
    """


class DivergenceError(AbsmcError, RuntimeError):
    """A closed-loop simulation left the bounded, finite region.

    Attributes:
        time: Simulation time of the first bad sample in [s].
        joint: Name of the first joint whose state is bad.
    """

    def __init__(self, time: float, joint: str, what: str) -> None:
        self.time = time
        self.joint = joint
        super().__init__(f"simulation diverged at t = {time:.4f} s on joint {joint!r}: {what}")


class PlantError(AbsmcError, RuntimeError):
    """The plant's simulator stopped with an error of its own (MuJoCo's, say).

    Attributes:
        time: Simulation time of the period it stopped in, in [s].
    """

    def __init__(self, time: float, what: str) -> None:
        self.time = time
        super().__init__(f"the plant's simulator stopped at t = {time:.4f} s: {what}")


class ReferenceLimitError(AbsmcError, ValueError):
    """A reference leaves a joint's position limits."""

    def __init__(self, joint: str, value: float, lower: float, upper: float) -> None:
        self.joint, self.value, self.lower, self.upper = joint, value, lower, upper
        super().__init__(
            f"reference for joint {joint!r} reaches {value:.4g}, outside its limits "
            f"[{lower:.4g}, {upper:.4g}]"
        )


class OutputError(AbsmcError, OSError):
    """An output folder or file cannot be written."""
