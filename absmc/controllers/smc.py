"""Conventional sliding mode control: the paper's first method (docs/design.md §4, ``smc``)."""

from __future__ import annotations

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.frame import model_torque
from absmc.compiled.layout import DZ1, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register

# Rows (ROWS, nv): the gains, s, then scratch: the acceleration command u, M u, C q̇, this
# step's s before it is committed. No matrices. Scalars: sat(s/ρ) (1) or sgn(s) (0).
C1, K1, GAMMA, DELTA, RHO, S, U, MU, NLE, S_NEW = range(10)
ROWS, MATS = S_NEW + 1, 0
SAT = 0
SIZE = SAT + 1
#: The row of each gain of :class:`absmc.Gains` the law uses.
GAIN_ROWS = {"c1": C1, "k1": K1, "gamma": GAMMA, "delta": DELTA, "rho": RHO}


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = M (q̈_d − λ ż1 − K σ(s)) + C q̇ + G (− d̂ with an observer) into τ_new; 1 if finite.

    σ(s) = sgn(s), or sat(s/ρ) with the scalar SAT (``smc_boundary``).
    """
    n = w.shape[1]
    z1, dz1, s_new, u = fw[Z1], fw[DZ1], w[S_NEW], w[U]
    sat = s[SAT] != 0.0
    for i in range(n):
        lam = w[C1, i] + w[K1, i]
        s_new[i] = dz1[i] + lam * z1[i]
        sigma = min(max(s_new[i] / w[RHO, i], -1.0), 1.0) if sat else np.sign(s_new[i])
        u[i] = a_d[i] - lam * dz1[i] - w[DELTA, i] * w[GAMMA, i] * sigma
    return 1 if model_torque(u, v, C, G, fw, fm, fs, w[MU], w[NLE]) else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Commit this step's s."""
    for i in range(w.shape[1]):
        w[S, i] = w[S_NEW, i]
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
    rows=ROWS, mats=MATS, size=SIZE, gain_rows=GAIN_ROWS, named={"s": S})


@register
class SMC(CompiledController):
    """Computed-torque sliding mode control with a constant-rate reaching law.

    .. math::

        s = ż_1 + λ z_1, \\quad λ = c_1 + k_1, \\qquad
        τ = M (q̈_d − λ ż_1 − K\\,\\mathrm{sgn}(s)) + C q̇ + G, \\quad K = δ γ.

    The surface and the switching gain are the ones ABSMC uses, so the three methods of
    the paper's comparison share their gains (docs/design.md §4). The law runs compiled
    (its stages above); an observer given to it is subtracted, d̂ from its estimate.
    """

    name = "smc"
    label = "conventional SMC"
    tuned_gains = ("c1", "k1", "gamma", "delta")  # sgn(s): no ρ; no η, no observer's ε
    compiled_law = COMPILED
