"""Adaptive backstepping sliding mode control, with or without the NDO.

Paper §3.2–3.3, docs/design.md §2: the paper's second method (``absmc``) and its proposed
one (``ndo_absmc``). The law's compiled stages and its layout are here; the observer and
the safety layer are composed with it (docs/design.md §8.1).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import (
    D_OBS,
    DELTA_TAU,
    DZ1,
    FS_DT,
    FS_LIMITED,
    FS_OBSERVED,
    M_SYM,
    PARENT,
    TAU_NEW,
    Z1,
)
from absmc.compiled.linalg import JIT, _tree_factor, _tree_matvec, _tree_solve
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.errors import ConfigurationError
from absmc.gains import Gains
from absmc.observers.base import DisturbanceObserver
from absmc.observers.ndo import NonlinearDisturbanceObserver
from absmc.robot import Robot
from absmc.safety import Safety

# Rows (ROWS, nv): the gains, D̂, s, ξ (the part of s the safety layer caused, which the
# adaptive law does not integrate, docs/design.md §8.5), then scratch: the acceleration
# command u, one temporary, C q̇, this step's s and D̂ before they are committed, and the
# row g of M's factors (zero: M has no hεX term). Matrices: M's factors (docs/design.md
# §8.6). Scalars: sat (1) or sgn (0) switching.
C1, K1, GAMMA, DELTA, ETA, RHO, D_HAT, S, XI, U, TMP, NLE, S_NEW, D_NEW, M_G = range(15)
ROWS = M_G + 1
M_FACTOR = 0
MATS = M_FACTOR + 1
SAT = 0
SIZE = SAT + 1
#: The row of each gain of :class:`absmc.Gains`.
GAIN_ROWS = {"c1": C1, "k1": K1, "gamma": GAMMA, "delta": DELTA, "eta": ETA, "rho": RHO}


@nb.njit(**JIT)
def _sigma(s, rho, sat):
    """The switching function σ(s): sat(s/ρ) (``sat``) or sgn(s) (docs/design.md §2)."""
    if sat:
        return min(max(s / rho, -1.0), 1.0)
    return np.sign(s)


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """The law of docs/design.md §2: τ into the frame's τ_new, s and D̂ into scratch.

    τ = C q̇ + G − D̂ + M u (− d̂, the frame's observer estimate, when there is one), and
    D̂_new = D̂ + h η M⁻¹ (s − ξ) (forward Euler of dD̂/dt = η M⁻ᵀ (s − ξ); M = Mᵀ; ξ = 0
    unless a safety layer changed τ, docs/design.md §8.5). Returns 1 when τ and D̂_new are
    finite (then :func:`law_commit` commits them).
    """
    n = w.shape[1]
    M = fm[M_SYM]
    parent = fw[PARENT].view(np.int64)
    sat, observed = s[SAT] != 0.0, fs[FS_OBSERVED] != 0.0
    z1, dz1, u, s_new = fw[Z1], fw[DZ1], w[U], w[S_NEW]
    for i in range(n):
        c1, k1, gamma = w[C1, i], w[K1, i], w[GAMMA, i]
        z2 = dz1[i] + c1 * z1[i]
        s_new[i] = k1 * z1[i] + z2
        u[i] = (-k1 * (z2 - c1 * z1[i]) + a_d[i] - c1 * dz1[i] - gamma * s_new[i]
                - w[DELTA, i] * gamma * _sigma(s_new[i], w[RHO, i], sat))
    nle, mu, tau = w[NLE], w[TMP], fw[TAU_NEW]
    _tree_matvec(C, parent, v, nle, False)
    _tree_matvec(M, parent, u, mu, False)
    for i in range(n):
        tau[i] = (nle[i] + G[i]) - w[D_HAT, i] + mu[i]
        if observed:
            tau[i] = tau[i] - fw[D_OBS, i]
    x = w[TMP]  # M⁻¹ (s − ξ) from M = LᵀDL (§8.6); not finite unless M is SPD
    for i in range(n):
        u[i] = s_new[i] - w[XI, i]  # u is used (in M u) and free
    _tree_factor(M, parent, 0.0, m[M_FACTOR], w[M_G])
    _tree_solve(m[M_FACTOR], parent, w[M_G], u, x)
    dt = fs[FS_DT]
    D_new = w[D_NEW]
    ok = True
    for i in range(n):
        D_new[i] = w[D_HAT, i] + dt * w[ETA, i] * x[i]
        ok = ok and math.isfinite(tau[i]) and math.isfinite(D_new[i])
    return 1 if ok else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Commit this step's s and D̂ (the frame commits τ)."""
    for i in range(w.shape[1]):
        w[S, i] = w[S_NEW, i]
        w[D_HAT, i] = w[D_NEW, i]
    return 0


@pieces.piece
def hedge(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """ξ_{k+1}: the part of s that the layer's Δτ = τ_sent − τ_law caused (§8.5).

    ξ̇ = −γ ξ − δγ [σ(s) − σ(s − ξ)] + M⁻¹ Δτ by forward Euler at h, Δτ from the frame, M⁻¹
    from the law's LᵀDL factors of this step. The adaptive law integrates s − ξ, whose
    dynamics are the unconstrained loop's, so D̂ neither winds up nor stalls.
    """
    n = w.shape[1]
    x = w[TMP]
    limited = fs[FS_LIMITED] != 0.0
    if limited:
        _tree_solve(m[M_FACTOR], fw[PARENT].view(np.int64), w[M_G], fw[DELTA_TAU], x)
    sat, dt = s[SAT] != 0.0, fs[FS_DT]
    for i in range(n):
        xi = w[XI, i]
        push = x[i] if limited else 0.0
        if xi == 0.0 and push == 0.0:
            continue
        s_i, rho, gamma = w[S, i], w[RHO, i], w[GAMMA, i]
        switch = _sigma(s_i, rho, sat) - _sigma(s_i - xi, rho, sat)
        w[XI, i] = xi + dt * (-gamma * xi - w[DELTA, i] * gamma * switch + push)
    return 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


def _law_commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law_commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS,
                                    SIZE))


def _hedge_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return hedge(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


#: The law's compiled form: its stages and layout.
COMPILED = CompiledLaw(
    stages={"law": pieces.Piece.of(law, _law_raw),
            "law_commit": pieces.Piece.of(law_commit, _law_commit_raw),
            "hedge": pieces.Piece.of(hedge, _hedge_raw)},
    rows=ROWS, mats=MATS, size=SIZE, gain_rows=GAIN_ROWS,
    named={"s": S, "D_hat": D_HAT, "xi": XI})


class AdaptiveBacksteppingSMC(CompiledController):
    """Backstepping sliding mode control with an adaptive estimate D̂ (docs/design.md §2).

    .. math::

        z_1 = q ⊖ q_d, \\quad z_2 = ż_1 + c_1 z_1, \\quad s = k_1 z_1 + z_2,

        τ_{BS} = C q̇ + G − \\hat D + M [−k_1 (z_2 − c_1 z_1) + q̈_d − c_1 ż_1 − γ s
                 − δ γ\\, σ(s)],

        τ = τ_{BS} − \\hat d, \\qquad \\dot{\\hat D} = η M^{-T} s,

    with σ(s) = sat(s/ρ) (paper eq. 17; sat(x) = x for |x| < 1, sign(x) otherwise, per
    joint) or sgn(s) (eq. 15), and d̂ from an observer or 0. The adaptive law is integrated
    by forward Euler at the control period. The law runs compiled (its stages above), with
    any observer that has compiled stages (the NDO, the momentum observer) and the safety
    layer in the same compiled period; an observer without them is called through its
    :meth:`~DisturbanceObserver.update` from Python (the ``"python"`` path).

    Args:
        robot: The controller's model.
        gains: Shared gains.
        dt: Control period h in [s].
        switching: ``"sat"`` (boundary layer of width ρ) or ``"sgn"``.
        observer: A disturbance observer, or ``None`` (then D̂ estimates all of d).
        safety: The safety layer between the law and the actuators, or ``None``.
    """

    compiled_law = COMPILED
    adapts = True

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 switching: str = "sat", observer: DisturbanceObserver | None = None,
                 safety: Safety | None = None) -> None:
        if switching not in ("sat", "sgn"):
            raise ConfigurationError(f"switching must be 'sat' or 'sgn', got {switching!r}")
        self.switching = switching
        super().__init__(robot, gains, dt, observer=observer, safety=safety)

    def _configure(self, law_state) -> None:
        """The law's scalars: sat (1) or sgn (0) switching."""
        law_state.s[SAT] = self.switching == "sat"


@register
class ABSMC(AdaptiveBacksteppingSMC):
    """Adaptive backstepping SMC with sgn(s) and no observer: the paper's second method."""

    name = "absmc"
    label = "adaptive backstepping SMC"
    tuned_gains = ("c1", "k1", "gamma", "delta", "eta")  # sgn(s): no ρ; no observer's ε

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None) -> None:
        super().__init__(robot, gains, dt, switching="sgn", observer=None, safety=safety)


@register
class NDOABSMC(AdaptiveBacksteppingSMC):
    """The paper's method: NDO + adaptive backstepping SMC with a sat boundary layer.

    Args:
        robot: The controller's model.
        gains: Shared gains; ``gains.eps`` is the NDO's ε.
        dt: Control period h in [s].
        observer: Another observer instead of the NDO (same interface), optional.
    """

    name = "ndo_absmc"
    label = "NDO + adaptive backstepping SMC"

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 observer: DisturbanceObserver | None = None, safety: Safety | None = None) -> None:
        gains = gains if gains is not None else Gains.for_robot(robot)
        if observer is None:
            observer = NonlinearDisturbanceObserver(gains.eps, dt)
        super().__init__(robot, gains, dt, switching="sat", observer=observer, safety=safety)
