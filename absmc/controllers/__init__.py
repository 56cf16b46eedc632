"""The three controllers of the paper's comparison, behind one interface."""

from __future__ import annotations

from absmc.controllers.adaptive_backstepping import ABSMC, NDOABSMC, AdaptiveBacksteppingSMC
from absmc.controllers.base import Controller
from absmc.controllers.smc import SMC
from absmc.errors import ConfigurationError
from absmc.gains import Gains
from absmc.robot import Robot
from absmc.safety import Safety

#: Controller classes by their short name, in the paper's order.
CONTROLLERS: dict[str, type[Controller]] = {"smc": SMC, "absmc": ABSMC, "ndo_absmc": NDOABSMC}


def make_controller(name: str, robot: Robot, gains: Gains | None = None,
                    dt: float = 1e-3, safety: Safety | None = None) -> Controller:
    """A controller by its short name: ``"smc"``, ``"absmc"`` or ``"ndo_absmc"``.

    ``safety``: the safety layer (:class:`absmc.Safety`) between the law and the actuators.
    """
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}"
        ) from None
    return cls(robot, gains, dt, safety=safety)


__all__ = ["ABSMC", "CONTROLLERS", "NDOABSMC", "SMC", "AdaptiveBacksteppingSMC", "Controller",
           "make_controller"]
