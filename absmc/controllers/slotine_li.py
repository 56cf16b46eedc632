"""Slotine–Li adaptive control (``slotine_li``, docs/design.md §12.9).

Slotine & Li (1987), "On the adaptive control of robot manipulators", Int. J. Robotics
Research 6(3), eq. (9)–(11); Slotine & Li (1991), *Applied Nonlinear Control*, §9.2:

    q̇_r = q̇_d − Λ z1,  q̈_r = q̈_d − Λ ż1,  s = q̇ − q̇_r = ż1 + Λ z1,
    τ = Y(q, q̇, q̇_r, q̈_r) θ̂ − K_D s (+ armature ∘ q̈_r),  dθ̂/dt = −Γ Yᵀ s,

with Y θ = M q̈_r + C(q, q̇) q̇_r + G linear in the inertial parameters θ (ten per body,
Pinocchio's ``Inertia.toDynamicParameters``), C of Christoffel symbols (Ṁ − 2C skew), from
Pinocchio's joint-torque regressor (``computeJointTorqueRegressor``) by polarization:
Y = Y_R(q, 0, q̈_r) + ¼ [Y_R(q, q̇ + q̇_r, 0) − Y_R(q, q̇ − q̇_r, 0)]. The C++ step (or the
bindings) evaluates it after the ``prepare`` stage has written q̇_r, q̈_r. θ̂ starts at the
model's parameters (:attr:`SlotineLi.theta_hat` reports it); the adaptive law is forward
Euler at h. This file is the whole law (docs/design.md §10.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numba as nb
import numpy as np

from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import D_OBS, DZ1, FS_DT, FS_OBSERVED, TAU_NEW, Z1
from absmc.compiled.linalg import JIT
from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.gains import Gains, LawGains
from absmc.robot import Robot
from absmc.safety import Safety

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: Γ_j = γ_θ (|θ₀,j| + floor)²: each parameter adapts relative to its nominal size.
THETA_FLOOR = 0.01


@dataclass(frozen=True)
class SlotineLiGains(LawGains):
    """Λ [1/s], K_D [N·m·s/rad] per joint; γ_θ, the adaptation gain's scale (one number)."""

    DOCS: ClassVar[dict[str, str]] = {
        "lam": "surface slope Λ of s = ż1 + Λ z1 [1/s]",
        "kd": "damping K_D of τ = Y θ̂ − K_D s [N·m·s/rad]",
        "gamma_theta": "adaptation scale γ_θ of Γ = γ_θ diag(|θ₀| + 0.01)² [1/(N·m·rad)]"}
    SCALARS: ClassVar[tuple[str, ...]] = ("gamma_theta",)
    #: γ_θ is not derived (§12.9): searched over six decades about 1, not two.
    SEARCH: ClassVar[dict[str, float]] = {"gamma_theta": 1000.0}

    lam: float | tuple[float, ...] = 10.0
    kd: float | tuple[float, ...] = 8.0
    gamma_theta: float = 1.0

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> SlotineLiGains:
        """Λ = λ, K_D = γ M_ii at ``q`` (home by default), γ_θ = 1 (§12.9).

        With θ̂ = θ: M ṡ + (C + K_D) s = 0 and s = ż1 + Λ z1, poles λ and γ per joint (M ≈
        diag M_ii), the ABSMC rule's. γ_θ is not derived: one untuned value.
        """
        m = np.diag(robot.mass_matrix(robot.q_home if q is None else q))
        base = Gains.paper()
        values = {"lam": base.lam, "kd": tuple(float(x) for x in base.gamma * m),
                  "gamma_theta": 1.0}
        values.update(overrides)
        return cls(**values)


# Rows (ROWS, nv): the gains, s, the armature (known, not adapted), q̇_r and q̈_r (the
# regressor's velocities, written by ``prepare``), this step's s before it is committed.
# Matrices: one flat store of Yᵀ (P × nv: Y column-major, P = 10 bodies), θ̂, θ̂ of this
# step before it is committed, Γ (P each). Scalars: P, the number of matrices.
LAM, KD, S, ARM, V_R, A_R, S_NEW = range(7)
ROWS = S_NEW + 1
LS_P, LS_MATS = range(2)
SIZE = LS_MATS + 1


@nb.njit(**JIT)
def _get(m, k):
    n = m.shape[1]
    return m[k // (n * n), (k // n) % n, k % n]


@nb.njit(**JIT)
def _set(m, k, x):
    n = m.shape[1]
    m[k // (n * n), (k // n) % n, k % n] = x


@pieces.piece
def prepare(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """q̇_r, q̈_r and s into their rows (the regressor is evaluated at them next)."""
    for i in range(w.shape[1]):
        lam = w[LAM, i]
        w[V_R, i] = v_d[i] - lam * fw[Z1, i]
        w[A_R, i] = a_d[i] - lam * fw[DZ1, i]
        w[S_NEW, i] = fw[DZ1, i] + lam * fw[Z1, i]
    return 0


@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = Y θ̂ − K_D s (+ armature q̈_r, − d̂) into τ_new; θ̂ − h Γ Yᵀ s into scratch."""
    n, P = w.shape[1], int(s[LS_P])
    theta, theta_new, gamma = P * n, P * n + P, P * n + 2 * P
    observed = fs[FS_OBSERVED] != 0.0
    ok = True
    for i in range(n):
        acc = 0.0
        for j in range(P):
            acc += _get(m, j * n + i) * _get(m, theta + j)
        t = acc - w[KD, i] * w[S_NEW, i] + w[ARM, i] * w[A_R, i]
        if observed:
            t = t - fw[D_OBS, i]
        fw[TAU_NEW, i] = t
        ok = ok and math.isfinite(t)
    dt = fs[FS_DT]
    for j in range(P):
        ys = 0.0
        for i in range(n):
            ys += _get(m, j * n + i) * w[S_NEW, i]
        new = _get(m, theta + j) - dt * _get(m, gamma + j) * ys
        _set(m, theta_new + j, new)
        ok = ok and math.isfinite(new)
    return 1 if ok else 0


@pieces.piece
def law_commit(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """Commit this step's θ̂ and s."""
    n, P = w.shape[1], int(s[LS_P])
    for j in range(P):
        _set(m, P * n + j, _get(m, P * n + P + j))
    for i in range(n):
        w[S, i] = w[S_NEW, i]
    return 0


def _prepare_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    mats = int(nb.carray(o[2], SIZE)[LS_MATS])
    return prepare(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, mats, SIZE))


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    mats = int(nb.carray(o[2], SIZE)[LS_MATS])
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, mats, SIZE))


def _law_commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    mats = int(nb.carray(o[2], SIZE)[LS_MATS])
    return law_commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, mats,
                                    SIZE))


def _regressor_buffers(state):
    """(q̇_r, q̈_r, Yᵀ): the views the regressor reads and writes (CompiledLaw.regressor)."""
    n, P = state.nv, int(state.s[LS_P])
    return state.w[V_R], state.w[A_R], state.m.reshape(-1)[:P * n]


#: The law's compiled form: its stages and layout (its matrices depend on the robot).
COMPILED = CompiledLaw(
    stages={"prepare": pieces.Piece.of(prepare, _prepare_raw),
            "law": pieces.Piece.of(law, _law_raw),
            "law_commit": pieces.Piece.of(law_commit, _law_commit_raw)},
    rows=ROWS, mats=0, size=SIZE, gain_rows={"lam": LAM, "kd": KD}, named={"s": S},
    regressor=_regressor_buffers)


def dynamic_parameters(robot: Robot) -> np.ndarray:
    """θ of the robot's model: ten per body, Pinocchio's order (the regressor's columns)."""
    model = robot.model
    return np.concatenate([model.inertias[i].toDynamicParameters()
                           for i in range(1, model.njoints)])


@register
class SlotineLi(CompiledController):
    """Slotine–Li adaptive control (module docstring)."""

    name = "slotine_li"
    label = "Slotine–Li adaptive"
    gains_class = SlotineLiGains
    compiled_law = COMPILED

    def __init__(self, robot: Robot, gains: SlotineLiGains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None) -> None:
        #: θ of the controller's model (10 per body): θ̂ at reset.
        self.theta0 = dynamic_parameters(robot)
        super().__init__(robot, gains, dt, safety=safety)

    def _law_mats(self) -> int:
        P, n = self.theta0.size, self.robot.nv
        return -(-(P * n + 3 * P) // (n * n))  # Yᵀ, θ̂, θ̂ new, Γ

    def _configure(self, law_state) -> None:
        """P, the matrices, θ̂ = θ₀, Γ and the armature (after each reset)."""
        P, n = self.theta0.size, self.robot.nv
        law_state.s[LS_P], law_state.s[LS_MATS] = P, law_state.m.shape[0]
        flat = law_state.m.reshape(-1)
        flat[P * n:P * n + P] = self.theta0
        flat[P * n + 2 * P:P * n + 3 * P] = (self.gains.gamma_theta
                                             * (np.abs(self.theta0) + THETA_FLOOR) ** 2)
        law_state.w[ARM] = self.robot.model.armature

    @property
    def theta_hat(self) -> np.ndarray:
        """The estimate θ̂ (10 per body, Pinocchio's order) used at the next step."""
        P, n = self.theta0.size, self.robot.nv
        return self.state.law_state.m.reshape(-1)[P * n:P * n + P].copy()
