"""The super-twisting algorithm on the linear surface (``super_twisting``, design.md §12.5).

A second-order sliding mode: s = ż1 + λ z1, and the model's equivalent control with the
generalised super-twisting term ν (Moreno & Osorio's STA with a linear term):

.. math::

    s = ż_1 + λ z_1, \\qquad
    τ = M (q̈_d − λ ż_1 + ν) + C q̇ + G \\;(− \\hat d \\text{ with an observer}),

    ν = −k_1 |s|^{1/2} \\mathrm{sgn}(s) − k_3 s + w, \\qquad ẇ = −k_2 \\mathrm{sgn}(s),

per joint; w is integrated by forward Euler at the control period h, w_{k+1} = w_k −
h k2 sgn(s_k), committed with the step. With the model exact each joint's ṡ = ν: s and ṡ
reach zero in finite time, and on s = 0 the error decays as ż1 = −λ z1. A lumped
perturbation ṡ = ν + ϱ with |ϱ̇| ≤ L is rejected with a continuous ν (w integrates the
switching): no chattering of the torque's switching part, as with sgn(s).

Rule (:meth:`SuperTwistingGains.for_robot`, docs/design.md §12.5): λ = c1 + k1 = 10 1/s and
k3 = γ = 8 1/s, the ABSMC rule's poles (ṡ = −k3 s near s = 0); L = δγ = 8 rad/s², the ABSMC
rule's switching gain, and k1 = 1.5 √L, k2 = 1.1 L: Levant's choice λ = 1.5 C^{1/2}, α =
1.1 C for a bound C on the second derivative (Levant 1998, the gains of his robust
exact differentiator, whose core is this algorithm). ν multiplies M, so no gain meets the inertia.

References:
    A. Levant, "Sliding order and sliding accuracy in sliding mode control", Int. J.
    Control 58(6), 1993, pp. 1247–1263 (the super-twisting algorithm).
    A. Levant, "Robust exact differentiation via sliding mode technique", Automatica
    34(3), 1998, pp. 379–384 (the gains 1.5 √C, 1.1 C).
    J. A. Moreno and M. Osorio, "A Lyapunov approach to second-order sliding mode
    controllers and observers", Proc. 47th IEEE CDC, 2008, pp. 2856–2861 (the linear term
    k3 s); "Strict Lyapunov functions for the super-twisting algorithm", IEEE Trans.
    Autom. Control 57(4), 2012, pp. 1035–1040.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.frame import model_torque
from absmc.compiled.layout import DZ1, FS_DT, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.gains import Gains, LawGains

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


@dataclass(frozen=True)
class SuperTwistingGains(LawGains):
    """λ [1/s], k1 [rad^½/s^{3/2}], k2 [rad/s²], k3 [1/s]; one number or one per joint, > 0."""

    DOCS: ClassVar[dict[str, str]] = {
        "lam": "sliding-surface slope λ (s = ż1 + λ z1) [1/s]",
        "k1": "super-twisting gain k1 of −k1 |s|^½ sgn(s) [rad^½/s^{3/2}]",
        "k2": "super-twisting integral gain k2 of ẇ = −k2 sgn(s) [rad/s²]",
        "k3": "linear gain k3 of −k3 s [1/s]",
    }

    lam: float | tuple[float, ...] = 10.0
    k1: float | tuple[float, ...] = 1.5 * math.sqrt(8.0)
    k2: float | tuple[float, ...] = 1.1 * 8.0
    k3: float | tuple[float, ...] = 8.0

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> SuperTwistingGains:
        """λ = c1 + k1, k3 = γ; k1 = 1.5 √L, k2 = 1.1 L with L = δγ (module docstring, §12.5).

        The ABSMC rule's λ = 10 1/s, γ = 8 1/s and switching gain δγ = 8 rad/s² of
        :meth:`absmc.Gains.paper`; ν multiplies M, so the robot does not enter.
        """
        paper = Gains.paper()
        bound = paper.delta * paper.gamma
        values = {"lam": paper.lam, "k1": 1.5 * math.sqrt(bound), "k2": 1.1 * bound,
                  "k3": paper.gamma}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, s, w, then scratch: the acceleration command u, M u, C q̇,
# this step's s and w_{k+1} before they are committed. No matrices, no scalars.
LAM, K1, K2, K3, S, W, U, MU, NLE, S_NEW, W_NEW = range(11)
ROWS, MATS, SIZE = W_NEW + 1, 0, 0


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = M (q̈_d − λ ż1 + ν) + C q̇ + G (− d̂) into τ_new, s and w_{k+1} into scratch.

    ν = −k1 |s|^½ sgn s − k3 s + w_k, w_{k+1} = w_k − h k2 sgn s. Returns 1 when τ and
    w_{k+1} are finite (then :func:`law_commit` commits s and w).
    """
    n = w.shape[1]
    z1, dz1, u, s_new, w_new = fw[Z1], fw[DZ1], w[U], w[S_NEW], w[W_NEW]
    dt = fs[FS_DT]
    for i in range(n):
        lam = w[LAM, i]
        si = dz1[i] + lam * z1[i]
        sg = np.sign(si)
        s_new[i] = si
        nu = -w[K1, i] * math.sqrt(abs(si)) * sg - w[K3, i] * si + w[W, i]
        u[i] = a_d[i] - lam * dz1[i] + nu
        w_new[i] = w[W, i] - dt * w[K2, i] * sg
    return 1 if model_torque(u, v, C, G, fw, fm, fs, w[MU], w[NLE]) else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Commit this step's s and w_{k+1}."""
    for i in range(w.shape[1]):
        w[S, i] = w[S_NEW, i]
        w[W, i] = w[W_NEW, i]
    return 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


def _law_commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law_commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS,
                                    SIZE))


#: The law's compiled form: its stages and layout.
COMPILED = CompiledLaw(
    stages={"law": pieces.Piece.of(law, _law_raw),
            "law_commit": pieces.Piece.of(law_commit, _law_commit_raw)},
    rows=ROWS, mats=MATS, size=SIZE,
    gain_rows={"lam": LAM, "k1": K1, "k2": K2, "k3": K3}, named={"s": S})


@register
class SuperTwisting(CompiledController):
    """Super-twisting SMC on s = ż1 + λ z1 (module docstring); ``observer=`` subtracts d̂."""

    name = "super_twisting"
    label = "super-twisting SMC"
    gains_class = SuperTwistingGains
    compiled_law = COMPILED
