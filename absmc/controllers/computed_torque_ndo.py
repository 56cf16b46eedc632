"""Computed torque with the NDO (``computed_torque_ndo``, docs/design.md §12.3).

The law of :mod:`absmc.controllers.computed_torque` with the paper's NDO's estimate
subtracted: τ = M (q̈_d − K_d ż1 − K_p z1) + C q̇ + G − d̂. It separates what the NDO buys
from what the adaptive backstepping SMC around it buys. The observer's gain by the NDO's
rule of §7: ε = 2 ω_o λmax(M) at home, ω_o = 10 rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from absmc.controllers.computed_torque import ComputedTorque, ComputedTorqueGains
from absmc.controllers.registry import register
from absmc.gains import Gains
from absmc.observers.ndo import NonlinearDisturbanceObserver
from absmc.robot import Robot
from absmc.safety import Safety


@dataclass(frozen=True)
class ComputedTorqueNDOGains(ComputedTorqueGains):
    """K_p [1/s²], K_d [1/s] and the NDO's ε [kg·m²/s] (one number)."""

    DOCS: ClassVar[dict[str, str]] = {**ComputedTorqueGains.DOCS,
                                      "eps": Gains.DOCS["eps"]}
    SCALARS: ClassVar[tuple[str, ...]] = ("eps",)

    eps: float = 80.0

    @classmethod
    def _rule(cls, robot, q=None) -> dict:
        """Computed torque's rule and the NDO's ε of :meth:`absmc.Gains.for_robot`."""
        return {**super()._rule(robot, q), "eps": Gains.for_robot(robot, q).eps}


@register
class ComputedTorqueNDO(ComputedTorque):
    """Computed torque − the NDO's estimate (module docstring)."""

    name = "computed_torque_ndo"
    label = "computed torque + NDO"
    gains_class = ComputedTorqueNDOGains

    def __init__(self, robot: Robot, gains: ComputedTorqueNDOGains | None = None,
                 dt: float = 1e-3, *, safety: Safety | None = None) -> None:
        gains = gains if gains is not None else ComputedTorqueNDOGains.for_robot(robot)
        super().__init__(robot, gains, dt, observer=NonlinearDisturbanceObserver(gains.eps, dt),
                         safety=safety)
