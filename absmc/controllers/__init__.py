"""The controllers, behind one interface; each registers by its short name (``registry``)."""

from __future__ import annotations

# The classes register as they are imported: the paper's order, SMC first.
from absmc.controllers.smc import SMC

# isort: split
from absmc.controllers.adaptive_backstepping import ABSMC, NDOABSMC, AdaptiveBacksteppingSMC

# isort: split
from absmc.controllers.base import CompiledController, Controller
from absmc.controllers.pd_gravity import PDGravity, PDGravityGains
from absmc.controllers.registry import CONTROLLERS, controller_label, make_controller, register

__all__ = ["ABSMC", "CONTROLLERS", "NDOABSMC", "SMC", "AdaptiveBacksteppingSMC",
           "CompiledController", "Controller", "PDGravity", "PDGravityGains", "controller_label",
           "make_controller", "register"]
