"""Nonsingular fast terminal sliding mode control (``nftsmc``, docs/design.md §12.6).

Per joint, the nonsingular fast terminal surface (Yang & Yang 2011; Feng, Yu & Man 2002 for
the nonsingular form) and its saturated reaching law:

.. math::

    s = z_1 + α |z_1|^{p_1} \\mathrm{sgn}(z_1) + β |ż_1|^{p_2} \\mathrm{sgn}(ż_1),
    \\qquad 1 < p_2 < 2, \\; p_1 > p_2, \\; α, β > 0,

    ṡ = ż_1 (1 + α p_1 |z_1|^{p_1 − 1}) + β p_2 |ż_1|^{p_2 − 1} (q̈ − q̈_d),

    τ = M \\big(q̈_d − \\tfrac{1}{β p_2} |ż_1|^{2 − p_2} \\mathrm{sgn}(ż_1)
        (1 + α p_1 |z_1|^{p_1 − 1}) − k s − K \\mathrm{sat}(s/φ)\\big) + C q̇ + G
        \\;(− \\hat d \\text{ with an observer}).

With the model exact q̈ − q̈_d is the bracket less q̈_d, and β p2 |ż1|^{p2−1} ·
|ż1|^{2−p2} sgn(ż1) / (β p2) = ż1 cancels the first term of ṡ:

.. math::

    ṡ = −β p_2 |ż_1|^{p_2 − 1} (k s + K \\mathrm{sat}(s/φ)),

which decreases s² wherever ż1 ≠ 0 (on ż1 = 0 with s ≠ 0 the bracket accelerates ż1 away,
Feng et al.'s argument), and on s = 0 the error reaches zero in finite time. Only
positive powers appear: 2 − p2 ∈ (0, 1) and p1 − 1 > 0, so the law is finite at z1 = 0
and ż1 = 0 (the powers of 0 are taken as 0, not computed): the *nonsingular* form.
Feng et al.'s s = z1 + β⁻¹ ż1^{p/q} (odd p > q, 1 < p/q < 2) is the case α = 0; Yang &
Yang add the fast term α |z1|^{p1} sgn(z1), which dominates for large errors.

Rule (:meth:`NFTSMCGains.for_robot`, docs/design.md §12.6): p1 = 2, p2 = 5/3; on the
surface ż1 = −sgn(z1) (|z1| (1 + α|z1|) / β)^{1/p2}, whose rate |ż1/z1| is smallest at
α|z1| = (p2 − 1)/(2 − p2) = 2 (faster below, where 1/p2 < 1, and above, the α term); α
puts that slowest point at |z1| = φ = ρ/λ = 0.08 rad (the boundary layer's width, below),
α = 2/φ = 25 1/rad, and β makes its rate λ = 10 1/s, β = φ^{1−p2} / ((2 − p2) λ^{p2}) =
0.348 s^{5/3}/rad^{2/3}: the surface is nowhere slower than the ABSMC rule's ż1 = −λ z1.
s is in [rad] where the ABSMC rule's is λ s in [rad/s], so its reaching law
−γ s − δγ sat(s/ρ) is here k = λγ = 80 1/s², K = δγ = 8 rad/s², φ = ρ/λ = 0.08 rad. The
bracket multiplies M, so no gain meets the inertia. Inside the boundary layer the
reaching slows as ż1 → 0 (there |ż1| ≈ (β p2 (k + K/φ) |s|)^{1/(2−p2)}), the price of the
continuous sat; the slowest point at φ keeps β, and so this rate, large.

References:
    Y. Feng, X. Yu and Z. Man, "Non-singular terminal sliding mode control of rigid
    manipulators", Automatica 38(12), 2002, pp. 2159–2167.
    L. Yang and J. Yang, "Nonsingular fast terminal sliding-mode control for nonlinear
    dynamical systems", Int. J. Robust Nonlinear Control 21(16), 2011, pp. 1865–1879.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.frame import model_torque
from absmc.compiled.layout import DZ1, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.errors import GainsError
from absmc.gains import Gains, LawGains

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot

#: The rule's powers: p1 = 2, p2 = 5/3 (Feng et al.'s q/p = 5/3).
P1, P2 = 2.0, 5.0 / 3.0


def surface_gains(lam: float, z_star: float, p2: float = P2) -> tuple[float, float]:
    """α, β of the rule (p1 = 2; module docstring): s = 0 at rate ≥ λ, slowest at z*.

    On s = 0 with p1 = 2 the rate r(z) = (z (1 + α z) / β)^{1/p2} / z (z = |z1|) is
    smallest at α z* = (p2 − 1)/(2 − p2); β = z*^{1−p2} (1 + α z*) / λ^{p2} =
    z*^{1−p2} / ((2 − p2) λ^{p2}) makes r(z*) = λ.
    """
    alpha = (p2 - 1.0) / ((2.0 - p2) * z_star)
    beta = z_star ** (1.0 - p2) / ((2.0 - p2) * lam ** p2)
    return alpha, beta


_ALPHA, _BETA = surface_gains(10.0, 0.08)  # the rule of for_robot


@dataclass(frozen=True)
class NFTSMCGains(LawGains):
    """The surface's α, β, p1, p2 and the reaching law's k, K, φ; one number or per joint."""

    DOCS: ClassVar[dict[str, str]] = {
        "alpha": "surface gain α of α |z1|^p1 sgn(z1) [rad^(1−p1)]",
        "beta": "surface gain β of β |ż1|^p2 sgn(ż1) [s^p2/rad^(p2−1)]",
        "p1": "surface power p1 of |z1|^p1, p1 > p2",
        "p2": "surface power p2 of |ż1|^p2, 1 < p2 < 2",
        "k": "linear reaching gain k of −k s [1/s²]",
        "K": "switching gain K of −K sat(s/φ) [rad/s²]",
        "phi": "boundary-layer width φ of sat(s/φ) [rad]",
    }

    #: The powers p1, p2 are the surface's structure (1 < p2 < 2, p1 > p2), not searched.
    SEARCH: ClassVar[dict[str, float]] = {"p1": 1.0, "p2": 1.0}

    alpha: float | tuple[float, ...] = _ALPHA
    beta: float | tuple[float, ...] = _BETA
    p1: float | tuple[float, ...] = P1
    p2: float | tuple[float, ...] = P2
    k: float | tuple[float, ...] = 80.0
    K: float | tuple[float, ...] = 8.0
    phi: float | tuple[float, ...] = 0.08

    def check(self) -> None:
        """1 < p2 < 2 and p1 > p2 per joint (the surface is nonsingular and fast)."""
        p1, p2 = np.atleast_1d(self.p1), np.atleast_1d(self.p2)
        bad = np.flatnonzero((p2 <= 1.0) | (p2 >= 2.0))
        if bad.size:
            i = int(bad[0])
            raise GainsError(f"gain p2 = {self.p2!r} must satisfy 1 < p2 < 2 (joint index {i}): "
                             "|ż1|^(2−p2) and |ż1|^(p2−1) of the law need positive powers")
        p1, p2 = np.broadcast_arrays(p1, p2)
        bad = np.flatnonzero(p1 <= p2)
        if bad.size:
            i = int(bad[0])
            raise GainsError(f"gain p1 = {self.p1!r} must be > p2 = {self.p2!r} (joint index "
                             f"{i}): the fast term α |z1|^p1 of the surface")

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> NFTSMCGains:
        """The rule of the module docstring from the ABSMC rule's λ, γ, δ, ρ (§12.6).

        p1 = 2, p2 = 5/3; α, β put the surface's slowest point, at rate λ = 10 1/s, at
        |z1| = ρ/λ (:func:`surface_gains`);
        k = λγ, K = δγ, φ = ρ/λ (s in rad). The robot does not enter (the law multiplies
        its acceleration by M).
        """
        paper = Gains.paper()
        lam, gamma, delta, rho = paper.lam, paper.gamma, paper.delta, paper.rho
        alpha, beta = surface_gains(lam, rho / lam, P2)
        values = {"alpha": alpha, "beta": beta, "p1": P1, "p2": P2, "k": lam * gamma,
                  "K": delta * gamma, "phi": rho / lam}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, s, then scratch: the acceleration command u, M u, C q̇, this
# step's s before it is committed. No matrices, no scalars.
ALPHA, BETA, PW1, PW2, KLIN, KSW, PHI, S, U, MU, NLE, S_NEW = range(12)
ROWS, MATS, SIZE = S_NEW + 1, 0, 0


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = M (q̈_d − (1/βp2) |ż1|^{2−p2} sgn ż1 (1 + αp1|z1|^{p1−1}) − k s − K sat(s/φ)) + C q̇ + G.

    (− d̂ with an observer) into τ_new, s into scratch; 1 when τ is finite. Powers of 0
    are 0 (every power is positive, module docstring).
    """
    n = w.shape[1]
    z1, dz1, u, s_new = fw[Z1], fw[DZ1], w[U], w[S_NEW]
    for i in range(n):
        alpha, beta, p1, p2 = w[ALPHA, i], w[BETA, i], w[PW1, i], w[PW2, i]
        a, b = abs(z1[i]), abs(dz1[i])
        sz, sv = np.sign(z1[i]), np.sign(dz1[i])
        a_p1 = a ** p1 if a > 0.0 else 0.0
        a_p1m1 = a ** (p1 - 1.0) if a > 0.0 else 0.0
        b_p2 = b ** p2 if b > 0.0 else 0.0
        b_2mp2 = b ** (2.0 - p2) if b > 0.0 else 0.0
        si = z1[i] + alpha * a_p1 * sz + beta * b_p2 * sv
        s_new[i] = si
        sat = min(max(si / w[PHI, i], -1.0), 1.0)
        eq = b_2mp2 * sv * (1.0 + alpha * p1 * a_p1m1) / (beta * p2)
        u[i] = a_d[i] - eq - w[KLIN, i] * si - w[KSW, i] * sat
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
    rows=ROWS, mats=MATS, size=SIZE,
    gain_rows={"alpha": ALPHA, "beta": BETA, "p1": PW1, "p2": PW2, "k": KLIN, "K": KSW,
               "phi": PHI},
    named={"s": S})


@register
class NFTSMC(CompiledController):
    """Nonsingular fast terminal SMC (module docstring); ``observer=`` subtracts d̂."""

    name = "nftsmc"
    label = "nonsingular fast terminal SMC"
    gains_class = NFTSMCGains
    compiled_law = COMPILED
