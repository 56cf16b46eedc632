"""Plants: what the closed loop steps under a held torque (docs/design.md §9).

:class:`MujocoPlant` (``absmc.plants.mujoco``) needs the optional ``mujoco`` package; it is
imported on first use of the name, never by ``import absmc``.
"""

from absmc.plants.base import Plant
from absmc.plants.pinocchio import PinocchioPlant

__all__ = ["MujocoPlant", "PinocchioPlant", "Plant"]


def __getattr__(name: str):
    if name == "MujocoPlant":
        from absmc.plants.mujoco import MujocoPlant

        return MujocoPlant
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
