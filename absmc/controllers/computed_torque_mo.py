"""Computed torque with the momentum observer (``computed_torque_mo``, docs/design.md §12.3).

The law of :mod:`absmc.controllers.computed_torque` with the generalised momentum
observer's estimate subtracted, τ = M (q̈_d − K_d ż1 − K_p z1) + C q̇ + G − r (De Luca &
Mattone 2003; disturbance compensation as in Haddadin, De Luca & Albu-Schäffer 2017, §V).
The observer's gain by the rule of §12: K_O = ω_o = 10 1/s, the rate the NDO's rule gives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from absmc.controllers.computed_torque import ComputedTorque, ComputedTorqueGains
from absmc.controllers.registry import register
from absmc.gains import OMEGA_OBSERVER
from absmc.observers.momentum import MomentumObserver
from absmc.robot import Robot
from absmc.safety import Safety


@dataclass(frozen=True)
class ComputedTorqueMOGains(ComputedTorqueGains):
    """K_p [1/s²], K_d [1/s] and the observer's K_O [1/s]."""

    DOCS: ClassVar[dict[str, str]] = {**ComputedTorqueGains.DOCS,
                                      "k_o": "momentum observer gain K_O [1/s]"}

    k_o: float | tuple[float, ...] = OMEGA_OBSERVER

    @classmethod
    def _rule(cls, robot, q=None) -> dict:
        """Computed torque's rule and K_O = ω_o = 10 1/s (§12.3)."""
        return {**super()._rule(robot, q), "k_o": OMEGA_OBSERVER}


@register
class ComputedTorqueMO(ComputedTorque):
    """Computed torque − the momentum observer's estimate (module docstring)."""

    name = "computed_torque_mo"
    label = "computed torque + momentum observer"
    gains_class = ComputedTorqueMOGains

    def __init__(self, robot: Robot, gains: ComputedTorqueMOGains | None = None,
                 dt: float = 1e-3, *, safety: Safety | None = None) -> None:
        gains = gains if gains is not None else ComputedTorqueMOGains.for_robot(robot)
        super().__init__(robot, gains, dt, observer=MomentumObserver(gains.k_o, dt),
                         safety=safety)
