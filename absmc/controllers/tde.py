"""Time-delay estimation control (``tde``, docs/design.md §12.7).

Hsia & Gao (1990), Youcef-Toumi & Ito (1990): the arm M(q) q̈ + H(q, q̇) = τ is written
with a constant diagonal inertia M̄ as M̄ q̈ + Ĥ = τ, where the lumped rest
Ĥ = (M − M̄) q̈ + H is estimated from the last period (its "time delay"),

    Ĥ_k = τ_{k−1} − M̄ â_k,                                         (12.7.1)
    τ_k = M̄ (q̈_d − K_d ż1 − K_p z1) + Ĥ_k,                         (12.7.2)

with τ_{k−1} the torque applied over the last period (the frame's τ_{k−1}: the one the
safety layer sent, or the caller's applied one) and â_k the joint acceleration from the
measured velocities, a_k = (q̇_k − q̇_{k−1})/h, through a first-order low pass of cutoff
ω_f discretised exactly for a piecewise-constant input (ZOH),

    â_k = â_{k−1} + (1 − e^{−ω_f h}) (a_k − â_{k−1}).                 (12.7.3)

M̄ is the law's only model: no M(q), C or G is used. With the estimate exact
(Ĥ_k = H_k) each joint obeys z̈1 + K_d ż1 + K_p z1 = 0. The estimation loop (12.7.1)
without the filter is τ_k = (I − M̄ M⁻¹) τ_{k−1} + …, stable when the spectral radius of
I − M(q)⁻¹ M̄ is below 1, i.e. 0 ≺ M̄ ≺ 2 M(q) (its norm in the inertia metric: the
classic TDE condition ‖I − M⁻¹ M̄‖ < 1). The filter relaxes it (per eigenvalue r of
M⁻¹ M̄ the loop with (12.7.3) is stable for 0 < r < 4/c − 2, c = 1 − e^{−ω_f h}: 40 at
ω_f = 100 rad/s, h = 1 ms); the default rule keeps the unfiltered condition.

Start: at the first step there is no τ_{k−1}, so Ĥ = 0; while there is a τ_{k−1} but no
q̇_{k−1} (the caller gave an applied torque at the first step), â = 0; the filter starts
at its first input a_1 (no lag at the start), and filters from the next sample on.

The law estimates the whole disturbance itself, so it takes no observer.

References:
    T. C. Hsia and L. S. Gao, "Robot manipulator control using decentralized linear
    time-invariant time-delayed joint controllers", Proc. IEEE ICRA 1990, pp. 2070–2075
    (the decentralised time-delayed joint law).
    K. Youcef-Toumi and O. Ito, "A time delay controller for systems with unknown
    dynamics", J. Dyn. Syst. Meas. Control 112(1), 1990, pp. 133–142 (the estimate
    Ĥ(t) ≈ H(t − L) from the delayed torque and acceleration).
    (Equation numbers of the papers not checked here; (12.7.n) are docs/design.md's.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import DZ1, FS_DT, FS_HAS_PREV, TAU_NEW, TAU_PREV, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.gains import Gains, LawGains
from absmc.robot import Robot
from absmc.safety import Safety

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: The cutoff of the acceleration filter in units of λ = 10 1/s (§12.7): ω_f = 10 λ.
OMEGA_F_PER_LAMBDA = 10.0


def inertia_scale(robot, q=None) -> float:
    """α: the largest 2⁻ʲ (j = 0…30) with α diag M(q) ≺ 2 M(q), at home by default.

    That is ρ(I − M(q)⁻¹ M̄) < 1 for M̄ = α diag M(q): the TDE loop (12.7.1) contracts at
    that pose (module docstring). On the UR5 and on the paper's arm it is 1/8 (§12.7).
    """
    M = robot.mass_matrix(robot.q_home if q is None else q)
    D = np.diag(np.diag(M))
    top = float(np.max(np.linalg.eigvals(np.linalg.solve(M, D)).real))
    alpha = 1.0
    for _ in range(30):
        if alpha * top < 2.0:
            break
        alpha *= 0.5
    return alpha


@dataclass(frozen=True)
class TDEGains(LawGains):
    """K_p [1/s²], K_d [1/s], M̄ [kg·m²], ω_f [rad/s]: one number or one per joint, > 0."""

    DOCS: ClassVar[dict[str, str]] = {
        "kp": "proportional gain K_p of q̈_d − K_p z1 [1/s²]",
        "kd": "derivative gain K_d of q̈_d − K_d ż1 [1/s]",
        "m_bar": "constant diagonal inertia M̄_ii of the time-delay estimate [kg·m²]",
        "omega_f": "cutoff ω_f of the acceleration estimate's low pass [rad/s]"}

    kp: float | tuple[float, ...] = 80.0
    kd: float | tuple[float, ...] = 18.0
    m_bar: float | tuple[float, ...] = 1.0
    omega_f: float | tuple[float, ...] = 100.0

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> TDEGains:
        """K_p = λγ, K_d = λ + γ, M̄ = α diag M(q), ω_f = 10 λ, q home by default (§12.7).

        α is :func:`inertia_scale`: the largest power of 1/2 with M̄ ≺ 2 M(q).
        """
        lam, gamma = Gains.paper().lam, Gains.paper().gamma
        m = np.diag(robot.mass_matrix(robot.q_home if q is None else q))
        alpha = inertia_scale(robot, q)
        values = {"kp": lam * gamma, "kd": lam + gamma,
                  "m_bar": tuple(float(x) for x in alpha * m),
                  "omega_f": OMEGA_F_PER_LAMBDA * lam}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, then state: q̇_{k−1}, â_{k−1}; scratch: â_k.
KP, KD, M_BAR, OMEGA_F, V_PREV, A_HAT, A_NEW = range(7)
ROWS, MATS = A_NEW + 1, 0
# Scalars: the periods committed since reset, capped at 2 (0: no q̇_{k−1}; 1: no â_{k−1}).
SEEN = 0
SIZE = SEEN + 1


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = M̄ (q̈_d − K_d ż1 − K_p z1) + τ_{k−1} − M̄ â (12.7.1–3); â_k into scratch."""
    dt, seen, has_prev = fs[FS_DT], s[SEEN], fs[FS_HAS_PREV] != 0.0
    ok = True
    for i in range(w.shape[1]):
        a = 0.0
        if seen >= 1.0:
            a = (v[i] - w[V_PREV, i]) / dt
            if seen >= 2.0:
                a = w[A_HAT, i] + (1.0 - math.exp(-w[OMEGA_F, i] * dt)) * (a - w[A_HAT, i])
        w[A_NEW, i] = a
        h = fw[TAU_PREV, i] - w[M_BAR, i] * a if has_prev else 0.0
        t = w[M_BAR, i] * (a_d[i] - w[KD, i] * fw[DZ1, i] - w[KP, i] * fw[Z1, i]) + h
        fw[TAU_NEW, i] = t
        ok = ok and math.isfinite(t) and math.isfinite(a)
    return 1 if ok else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Keep q̇_k and â_k for the next period."""
    for i in range(w.shape[1]):
        w[V_PREV, i] = v[i]
        w[A_HAT, i] = w[A_NEW, i]
    s[SEEN] = min(s[SEEN] + 1.0, 2.0)
    return 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


def _law_commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return law_commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS,
                                    SIZE))


#: The law's compiled form: its stages and layout.
COMPILED = CompiledLaw(stages={"law": pieces.Piece.of(law, _law_raw),
                               "law_commit": pieces.Piece.of(law_commit, _law_commit_raw)},
                       rows=ROWS, mats=MATS, size=SIZE,
                       gain_rows={"kp": KP, "kd": KD, "m_bar": M_BAR, "omega_f": OMEGA_F},
                       named={})


@register
class TDE(CompiledController):
    """Time-delay estimation control (module docstring); it takes no observer."""

    name = "tde"
    label = "time-delay estimation"
    gains_class = TDEGains
    compiled_law = COMPILED

    def __init__(self, robot: Robot, gains: TDEGains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None) -> None:
        super().__init__(robot, gains, dt, observer=None, safety=safety)
