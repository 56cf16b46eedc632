"""Computed torque: inverse-dynamics PD with feedforward (``computed_torque``, design.md §12.2).

τ = M (q̈_d − K_d ż1 − K_p z1) + C q̇ + G, with an observer's estimate subtracted when one
is given (``computed_torque_mo``, ``computed_torque_ndo``). With the model exact each joint's
error obeys z̈1 + K_d ż1 + K_p z1 = 0. This file is the whole law: its gains and their rule,
its layout, its compiled stage and its class (docs/design.md §10.1).

Reference:
    J. J. Craig, *Introduction to Robotics: Mechanics and Control*, 3rd ed., Pearson 2005,
    §10.6, eq. (10.48) (the computed-torque, or inverse-dynamics, control law); B.
    Siciliano et al., *Robotics: Modelling, Planning and Control*, Springer 2009, §8.5.2,
    eq. (8.57)–(8.58).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.frame import model_torque
from absmc.compiled.layout import DZ1, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.gains import Gains, LawGains

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


@dataclass(frozen=True)
class ComputedTorqueGains(LawGains):
    """K_p [1/s²] and K_d [1/s], one number or one per joint, each > 0."""

    DOCS: ClassVar[dict[str, str]] = {"kp": "proportional gain K_p of q̈_d − K_p z1 [1/s²]",
                                      "kd": "derivative gain K_d of q̈_d − K_d ż1 [1/s]"}

    kp: float | tuple[float, ...] = 80.0
    kd: float | tuple[float, ...] = 18.0

    @classmethod
    def _rule(cls, robot, q=None) -> dict:
        """K_p = λγ, K_d = λ + γ with λ = c1 + k1 = 10 1/s, γ = 8 1/s (§12): z̈ + 18 ż + 80 z."""
        lam, gamma = Gains.paper().lam, Gains.paper().gamma
        return {"kp": lam * gamma, "kd": lam + gamma}

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> ComputedTorqueGains:
        """The rule of §12: the ABSMC rule's nominal error dynamics (M multiplies the rates)."""
        values = cls._rule(robot, q)
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, then scratch: the acceleration command u, M u, C q̇.
KP, KD, U, MU, NLE = range(5)
ROWS, MATS, SIZE = NLE + 1, 0, 0


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = M (q̈_d − K_d ż1 − K_p z1) + C q̇ + G (− d̂ with an observer) into τ_new; 1 if finite."""
    u = w[U]
    for i in range(w.shape[1]):
        u[i] = a_d[i] - w[KD, i] * fw[DZ1, i] - w[KP, i] * fw[Z1, i]
    return 1 if model_torque(u, v, C, G, fw, fm, fs, w[MU], w[NLE]) else 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


#: The law's compiled form: its stage and layout.
COMPILED = CompiledLaw(stages={"law": pieces.Piece.of(law, _law_raw)}, rows=ROWS, mats=MATS,
                       size=SIZE, gain_rows={"kp": KP, "kd": KD}, named={})


@register
class ComputedTorque(CompiledController):
    """Computed torque (module docstring); ``observer=`` subtracts its estimate."""

    name = "computed_torque"
    label = "computed torque"
    gains_class = ComputedTorqueGains
    compiled_law = COMPILED
