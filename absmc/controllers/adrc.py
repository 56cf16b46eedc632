"""Linear active disturbance rejection control per joint (``adrc``, docs/design.md §12.8).

Han (2009) and Gao (2003), in error coordinates so that continuous joints work: each joint
is taken as ë = b0 τ + f − q̈_d with e = z1 = q ⊖ q_d, b0 = 1/M̄_ii and f the total
disturbance (everything of M(q)⁻¹ (τ − C q̇ − G) that b0 τ is not, the coupling included),
and M̄ = α diag M(q_home) (:func:`inertia_scale`).
A third-order linear extended state observer (ESO) estimates ẑ1 ≈ e, ẑ2 ≈ ė, ẑ3 ≈ f
from the measured e only (Gao 2003's linear ESO; Han 2009's ESO with linear gains):

    ẑ1' = ẑ2 + β1 (e − ẑ1),
    ẑ2' = ẑ3 + b0 τ − q̈_d + β2 (e − ẑ1),                            (12.8.1)
    ẑ3' = β3 (e − ẑ1),          β1 = 3 ω_o, β2 = 3 ω_o², β3 = ω_o³

(the error dynamics' characteristic polynomial (s + ω_o)³), and the control of Gao
(2003)

    u0 = −k_p ẑ1 − k_d ẑ2,   τ = (u0 + q̈_d − ẑ3) / b0,   k_p = ω_c², k_d = 2 ω_c,   (12.8.2)

so that with ẑ exact each joint obeys ë + 2 ω_c ė + ω_c² e = 0.

Discretisation: forward Euler at the control period h (Han 2009's discrete form),

    ẑ_k = ẑ_{k−1} + h F(ẑ_{k−1}, e_{k−1}, τ_{k−1}, q̈_{d,k−1}),          (12.8.3)

whose error dynamics have the triple pole 1 − h ω_o, stable for 0 < h ω_o < 2. The
update from period k−1 to k is made at period k, with τ_{k−1} the torque applied over the
last period (the frame's τ_{k−1}: the one the safety layer sent, or the caller's applied
one), so a limited torque does not bias f̂. The control at period k uses this prior
estimate ẑ_k (from the measurements up to k−1; e_k enters the next update). Start: at the
first period ẑ = (e_0, 0, 0).

The ESO is the law's own observer, so it takes none.

References:
    Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", Proc.
    American Control Conference 2003, pp. 4989–4996.
    J. Han, "From PID to active disturbance rejection control", IEEE Trans. Ind.
    Electron. 56(3), 2009, pp. 900–906.
    (Equation numbers of the papers not checked here; (12.8.n) are docs/design.md's.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import FS_DT, FS_HAS_PREV, TAU_NEW, TAU_PREV, Z1
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.errors import GainsError
from absmc.gains import Gains, LawGains
from absmc.robot import Robot
from absmc.safety import Safety

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: The ESO's bandwidth in units of the loop's: ω_o = 10 ω_c (§12.8).
OMEGA_O_PER_C = 10.0


def inertia_scale(robot, q=None) -> float:
    """α of M̄ = α diag M(q): the power of 2 nearest 1/√(λ_min λ_max) of M(q)⁻¹ diag M(q).

    It centres the spread of b/b0, the eigenvalues of M⁻¹ M̄, on 1 (in log scale), where
    the per-joint loop (12.8.1–3) is stable for b/b0 in about (0.11, 5.1) at ω_o = 10 ω_c
    and h = 1 ms (§12.8). At home on the UR5 and on the paper's arm it is 1/2.
    """
    M = robot.mass_matrix(robot.q_home if q is None else q)
    e = np.linalg.eigvals(np.linalg.solve(M, np.diag(np.diag(M)))).real
    return float(2.0 ** np.round(-0.5 * np.log2(e.min() * e.max())))


@dataclass(frozen=True)
class ADRCGains(LawGains):
    """ω_c [rad/s], ω_o [rad/s] (≥ ω_c), b0 [1/(kg·m²)]: one number or one per joint, > 0."""

    DOCS: ClassVar[dict[str, str]] = {
        "omega_c": "controller bandwidth ω_c (k_p = ω_c², k_d = 2 ω_c) [rad/s]",
        "omega_o": "observer bandwidth ω_o of the ESO, (s + ω_o)³ [rad/s]",
        "b0": "input gain b0 = 1/M̄_ii of ë = b0 τ + f − q̈_d [1/(kg·m²)]"}

    omega_c: float | tuple[float, ...] = math.sqrt(80.0)
    omega_o: float | tuple[float, ...] = 10.0 * math.sqrt(80.0)
    b0: float | tuple[float, ...] = 1.0

    def check(self) -> None:
        """ω_o ≥ ω_c per joint: the ESO must be at least as fast as the loop it serves."""
        c, o = np.broadcast_arrays(np.atleast_1d(self.omega_c), np.atleast_1d(self.omega_o))
        if np.any(o < c):
            i = int(np.flatnonzero(o < c)[0])
            raise GainsError(f"gain omega_o = {o[i]:.4g} must be ≥ omega_c = {c[i]:.4g} "
                             f"(joint index {i}): the ESO must be faster than the loop")

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> ADRCGains:
        """ω_c = √(λγ), ω_o = 10 ω_c, b0 = 1/(α M_ii) at ``q`` (home by default) (§12.8).

        α is :func:`inertia_scale`.
        """
        lam, gamma = Gains.paper().lam, Gains.paper().gamma
        m = np.diag(robot.mass_matrix(robot.q_home if q is None else q))
        omega_c = math.sqrt(lam * gamma)
        alpha = inertia_scale(robot, q)
        values = {"omega_c": omega_c, "omega_o": OMEGA_O_PER_C * omega_c,
                  "b0": tuple(float(1.0 / (alpha * x)) for x in m)}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, then state: ẑ1, ẑ2, ẑ3 (of the last period), e_{k−1},
# q̈_{d,k−1}; scratch: this period's ẑ1, ẑ2, ẑ3.
OMEGA_C, OMEGA_O, B0, ZH1, ZH2, ZH3, E_PREV, AD_PREV, ZN1, ZN2, ZN3 = range(11)
ROWS, MATS = ZN3 + 1, 0
# Scalars: whether the ESO has a state (0 after reset).
SEEN = 0
SIZE = SEEN + 1


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """The ESO's update (12.8.3) into scratch, then τ from it (12.8.2) into τ_new."""
    dt = fs[FS_DT]
    update = s[SEEN] != 0.0 and fs[FS_HAS_PREV] != 0.0
    ok = True
    for i in range(w.shape[1]):
        if update:
            wo, z1, z2, z3 = w[OMEGA_O, i], w[ZH1, i], w[ZH2, i], w[ZH3, i]
            err = w[E_PREV, i] - z1
            w[ZN1, i] = z1 + dt * (z2 + 3.0 * wo * err)
            w[ZN2, i] = z2 + dt * (z3 + w[B0, i] * fw[TAU_PREV, i] - w[AD_PREV, i]
                                   + 3.0 * wo * wo * err)
            w[ZN3, i] = z3 + dt * (wo * wo * wo * err)
        else:
            w[ZN1, i], w[ZN2, i], w[ZN3, i] = fw[Z1, i], 0.0, 0.0
        wc = w[OMEGA_C, i]
        u0 = -wc * wc * w[ZN1, i] - 2.0 * wc * w[ZN2, i]
        t = (u0 + a_d[i] - w[ZN3, i]) / w[B0, i]
        fw[TAU_NEW, i] = t
        ok = (ok and math.isfinite(t) and math.isfinite(w[ZN1, i]) and math.isfinite(w[ZN2, i])
              and math.isfinite(w[ZN3, i]))
    return 1 if ok else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Commit ẑ_k and keep e_k and q̈_{d,k} for the next update."""
    for i in range(w.shape[1]):
        w[ZH1, i], w[ZH2, i], w[ZH3, i] = w[ZN1, i], w[ZN2, i], w[ZN3, i]
        w[E_PREV, i] = fw[Z1, i]
        w[AD_PREV, i] = a_d[i]
    s[SEEN] = 1.0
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
                       gain_rows={"omega_c": OMEGA_C, "omega_o": OMEGA_O, "b0": B0},
                       named={})


@register
class ADRC(CompiledController):
    """Linear ADRC per joint (module docstring); its ESO is its observer, so it takes none.

    Raises:
        GainsError: h ω_o ≥ 2 for a joint: the forward-Euler ESO (12.8.3) is unstable.
    """

    name = "adrc"
    label = "linear ADRC"
    gains_class = ADRCGains
    compiled_law = COMPILED

    def __init__(self, robot: Robot, gains: ADRCGains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None) -> None:
        super().__init__(robot, gains, dt, observer=None, safety=safety)
        top = float(np.max(self._g["omega_o"]))
        if top * self.dt >= 2.0:
            raise GainsError(f"gain omega_o = {top:.4g} rad/s needs omega_o·dt < 2 for the "
                             f"discrete ESO, got {top * self.dt:.4g} (dt = {self.dt:g} s)")
