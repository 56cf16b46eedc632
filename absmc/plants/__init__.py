"""Plants: what the closed loop steps under a held torque (docs/design.md §9)."""

from absmc.plants.base import Plant
from absmc.plants.pinocchio import PinocchioPlant

__all__ = ["PinocchioPlant", "Plant"]
