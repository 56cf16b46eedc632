"""PD control with gravity compensation (``pd_gravity``, docs/design.md §12.1).

Takegaki & Arimoto (1981): τ = G(q) − K_p z1 − K_d ż1, with an observer's estimate
subtracted when one is given. No model of M or C q̇: on a moving reference it lags, which is
what a baseline without feedforward shows. This file is the whole controller: its gains and
their rule, its layout, its compiled stage and its class (docs/design.md §10.1).

Reference:
    M. Takegaki and S. Arimoto, "A new feedback method for dynamic control of
    manipulators", J. Dyn. Syst. Meas. Control 103(2), 1981, pp. 119–125.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import D_OBS, DZ1, FS_OBSERVED, TAU_NEW, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.gains import Gains, LawGains

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


@dataclass(frozen=True)
class PDGravityGains(LawGains):
    """K_p [N·m/rad] and K_d [N·m·s/rad], one number or one per joint, each > 0."""

    DOCS: ClassVar[dict[str, str]] = {"kp": "proportional gain K_p [N·m/rad]",
                                      "kd": "derivative gain K_d [N·m·s/rad]"}

    kp: float | tuple[float, ...] = 80.0
    kd: float | tuple[float, ...] = 18.0

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> PDGravityGains:
        """K_p = λγ M_ii, K_d = (λ + γ) M_ii with M at ``q`` (home by default) (§12.1).

        λ = c1 + k1 = 10 1/s and γ = 8 1/s are the rule's of :class:`absmc.Gains`: each
        joint's nominal error dynamics (M ≈ diag M_ii) z̈ + (λ + γ) ż + λγ z = 0, the ones
        the ABSMC rule sets, so no method starts with an advantage.
        """
        m = np.diag(robot.mass_matrix(robot.q_home if q is None else q))
        lam, gamma = Gains.paper().lam, Gains.paper().gamma
        values = {"kp": tuple(float(x) for x in lam * gamma * m),
                  "kd": tuple(float(x) for x in (lam + gamma) * m)}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains. No matrices, no scalars.
KP, KD = range(2)
ROWS, MATS, SIZE = KD + 1, 0, 0


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = G − K_p z1 − K_d ż1 (− d̂ with an observer) into τ_new; 1 when finite."""
    observed = fs[FS_OBSERVED] != 0.0
    ok = True
    for i in range(w.shape[1]):
        t = G[i] - w[KP, i] * fw[Z1, i] - w[KD, i] * fw[DZ1, i]
        if observed:
            t = t - fw[D_OBS, i]
        fw[TAU_NEW, i] = t
        ok = ok and math.isfinite(t)
    return 1 if ok else 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


#: The law's compiled form: its stage and layout.
COMPILED = CompiledLaw(stages={"law": pieces.Piece.of(law, _law_raw)}, rows=ROWS, mats=MATS,
                       size=SIZE, gain_rows={"kp": KP, "kd": KD}, named={})


@register
class PDGravity(CompiledController):
    """PD + gravity compensation: τ = G − K_p z1 − K_d ż1 (module docstring)."""

    name = "pd_gravity"
    label = "PD + gravity"
    gains_class = PDGravityGains
    compiled_law = COMPILED
