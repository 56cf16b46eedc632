"""The controllers, behind one interface; each registers by its short name (``registry``).

The classes register as they are imported: the paper's three in its order, then the
baselines of docs/design.md §12 in the order of its sections.
"""

from __future__ import annotations

from absmc.controllers.base import CompiledController, Controller
from absmc.controllers.registry import CONTROLLERS, controller_label, make_controller, register

# isort: off
from absmc.controllers.smc import SMC
from absmc.controllers.adaptive_backstepping import ABSMC, NDOABSMC, AdaptiveBacksteppingSMC
from absmc.controllers.pd_gravity import PDGravity, PDGravityGains
from absmc.controllers.computed_torque import ComputedTorque, ComputedTorqueGains
from absmc.controllers.computed_torque_mo import ComputedTorqueMO, ComputedTorqueMOGains
from absmc.controllers.computed_torque_ndo import ComputedTorqueNDO, ComputedTorqueNDOGains
from absmc.controllers.smc_boundary import SMCBoundary
from absmc.controllers.super_twisting import SuperTwisting, SuperTwistingGains
from absmc.controllers.nftsmc import NFTSMC, NFTSMCGains
from absmc.controllers.tde import TDE, TDEGains
from absmc.controllers.adrc import ADRC, ADRCGains
from absmc.controllers.slotine_li import SlotineLi, SlotineLiGains
# isort: on

__all__ = ["ABSMC", "ADRC", "CONTROLLERS", "NDOABSMC", "NFTSMC", "SMC", "TDE", "ADRCGains",
           "AdaptiveBacksteppingSMC", "CompiledController", "ComputedTorque",
           "ComputedTorqueGains", "ComputedTorqueMO", "ComputedTorqueMOGains", "ComputedTorqueNDO",
           "ComputedTorqueNDOGains", "Controller", "NFTSMCGains", "PDGravity", "PDGravityGains",
           "SMCBoundary", "SlotineLi", "SlotineLiGains", "SuperTwisting", "SuperTwistingGains",
           "TDEGains", "controller_label", "make_controller", "register"]
