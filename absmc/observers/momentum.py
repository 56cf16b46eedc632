"""The generalised momentum observer (GMO) for n joints (docs/design.md §3, "Alternative observer").

An alternative to the paper's NDO behind the same :class:`DisturbanceObserver` interface:
no M⁻¹, no ε > sup ‖Ṁ‖ condition and a decoupled, pose-independent error dynamics.

Continuous time (De Luca & Mattone 2003; Haddadin, De Luca & Albu-Schäffer 2017). With
the generalised momentum p = M(q) q̇ and Ṁ = C + Cᵀ the plant M q̈ + C q̇ + G = τ + d gives
ṗ = τ + d + Cᵀ q̇ − G, and the residual

.. math::

    r(t) = K_O \\Big[ p(t) − p(0) − \\int_0^t (τ + C^T q̇ − G + r)\\, ds \\Big]

obeys ṙ = K_O (d − r) with K_O = diag(K_O,i) > 0 [1/s]: each joint's estimate is a
first-order low-pass of its own disturbance with time constant 1/K_O,i, whatever the
pose, so for constant d the error D = d − r decays exactly like e^{−K_O t} per joint.

Discrete time, exact for a disturbance held over each period. The same one-step estimate
of d as the NDO (docs/design.md §3),

.. math::

    y_k = (p_{k+1} − p_k)/h − τ_k − C_k^T q̇_k + G_k,

drives the exact zero-order-hold discretisation of ṙ = K_O (y − r):

.. math::

    r_{k+1} = e^{−h K_O} r_k + (I − e^{−h K_O}) y_k .

Its error map e^{−h K_O} is diagonal with entries in (0, 1) for every K_O > 0 and every
period h: a contraction with no step-size limit (forward Euler, 1 − h K_O, would need
h K_O < 2). As K_O grows, r becomes the raw one-step estimate y, so velocity noise sets
the useful K_O, as ε does for the NDO. Like the NDO's update, the estimate available at
sample k+1 is r_{k+1}, built from y_k: it lags one period, which is what a real
controller sees.

References:
    A. De Luca and R. Mattone, "Actuator failure detection and isolation using
    generalized momenta", IEEE ICRA 2003, pp. 634–639.

    S. Haddadin, A. De Luca and A. Albu-Schäffer, "Robot collisions: a survey on
    detection, isolation, and identification", IEEE Trans. Robotics 33(6), 2017,
    pp. 1292–1312.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from absmc.compiled import pieces
from absmc.compiled.layout import D_OBS, FS_HAS_PREV, M_SYM, PARENT, TAU_PREV, Buffers
from absmc.compiled.linalg import _tree_matvec
from absmc.errors import ConfigurationError, GainsError
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

# Rows (MO_ROWS, nv): d̂ = r_k, p_{k−1}, β_{k−1} = C_{k−1}ᵀ q̇_{k−1} − G_{k−1}, e^{−hK_O}, then
# scratch: p_k, and this sample's d̂ and β before they are committed. Scalars: whether a
# previous sample exists, h [s]. No matrices.
MO_DHAT, MO_PPREV, MO_BPREV, MO_DECAY, MO_P, MO_DNEW, MO_BNEW = range(7)
MO_ROWS, MO_MATS = MO_BNEW + 1, 0
MS_HAS_PREV, MS_DT = range(2)
MS_SIZE = MS_DT + 1


@pieces.piece
def estimate(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, w, m, s):
    """This sample's d̂_k into the frame and scratch (1 when finite; class docstring).

    M and C are read on the tree's pattern (docs/design.md §8.6).
    """
    n = v.shape[0]
    parent = fw[PARENT].view(np.int64)
    p, d_new, beta = w[MO_P], w[MO_DNEW], w[MO_BNEW]
    _tree_matvec(fm[M_SYM], parent, v, p, False)
    ready = s[MS_HAS_PREV] != 0.0 and fs[FS_HAS_PREV] != 0.0
    dt = s[MS_DT]
    for i in range(n):
        d_new[i] = w[MO_DHAT, i]
        if ready:
            y = (p[i] - w[MO_PPREV, i]) / dt - fw[TAU_PREV, i] - w[MO_BPREV, i]
            d_new[i] *= w[MO_DECAY, i]
            d_new[i] += (1.0 - w[MO_DECAY, i]) * y
    _tree_matvec(C, parent, v, beta, True)
    ok = True
    for i in range(n):
        beta[i] -= G[i]
        fw[D_OBS, i] = d_new[i]
        ok = ok and math.isfinite(beta[i]) and math.isfinite(d_new[i]) and math.isfinite(p[i])
    return 1 if ok else 0


@pieces.piece
def commit(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, w, m, s):
    """Commit :func:`estimate`'s d̂_k and keep p_k, β_k for the next sample."""
    for i in range(v.shape[0]):
        w[MO_DHAT, i] = w[MO_DNEW, i]
        w[MO_PPREV, i] = w[MO_P, i]
        w[MO_BPREV, i] = w[MO_BNEW, i]
    s[MS_HAS_PREV] = 1.0
    return 0


def _estimate_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return estimate(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, MO_ROWS, MO_MATS,
                                  MS_SIZE))


def _commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, MO_ROWS, MO_MATS,
                                MS_SIZE))


#: The momentum observer's stages in a compiled step.
STAGES = {"estimate": pieces.Piece.of(estimate, _estimate_raw),
          "observer_commit": pieces.Piece.of(commit, _commit_raw)}


class MomentumObserver(DisturbanceObserver):
    """The generalised momentum observer in its exact discrete form (module docstring).

    Use it instead of the NDO: ``absmc.NDOABSMC(robot, gains, dt,
    observer=MomentumObserver(K_O, dt))``.

    Args:
        K_O: Diagonal observer gain in [1/s]: one number for every joint, or one per
            joint; every entry finite and > 0. Joint i's estimate error decays like
            exp(−K_O,i t).
        dt: Control period h in [s].

    Raises:
        GainsError: ``K_O`` is empty, not a number or a 1-D sequence, or has an entry
            that is not finite and > 0.
        ConfigurationError: ``dt`` is not a finite number > 0.
    """

    runs_compiled = True
    stages = STAGES

    def __init__(self, K_O: ArrayLike, dt: float) -> None:
        try:
            gain = np.asarray(K_O, dtype=float)
        except (TypeError, ValueError):
            raise GainsError(f"momentum observer gain K_O = {K_O!r} must be a number or a "
                             "sequence of numbers [1/s]") from None
        if gain.ndim > 1 or gain.size == 0:
            raise GainsError(f"momentum observer gain K_O must be a number or a 1-D sequence "
                             f"[1/s], got shape {gain.shape}")
        if not np.all(np.isfinite(gain) & (gain > 0)):
            raise GainsError(f"momentum observer gain K_O = {K_O!r} must be finite and > 0 "
                             "[1/s] (every entry)")
        if not (isinstance(dt, (int, float, np.floating, np.integer))
                and np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        #: The gain as given: shape () for one gain on every joint, (n,) per joint [1/s].
        self.K_O = gain
        self.dt = float(dt)
        self._allocate(gain.size if gain.ndim == 1 else 0)

    def _allocate(self, nv: int) -> None:
        self._K = np.broadcast_to(self.K_O, (nv,)).astype(float)
        #: The compiled state (the layout above), which :meth:`update` uses too.
        self.state = Buffers(nv, MO_ROWS, MO_MATS, MS_SIZE, "momentum observer")
        self.state.w[MO_DECAY] = np.exp(-self.dt * self._K)
        self.state.s[MS_DT] = self.dt

    @property
    def decay(self) -> np.ndarray:
        """e^{−h K_O} per joint (nv,): the error map of one period."""
        return self.state.w[MO_DECAY]

    @property
    def d_hat(self) -> np.ndarray:
        """The estimate r_k = d̂_k (nv,) in [N·m] (a view, updated in place)."""
        return self.state.w[MO_DHAT]

    def reset(self, nv: int) -> None:
        """Forget the past: d̂ = 0, no previous sample.

        Args:
            nv: Number of joints (velocity coordinates).

        Raises:
            ConfigurationError: ``K_O`` has one entry per joint but not ``nv`` of them.
        """
        if self.K_O.ndim == 1 and self.K_O.size not in (1, nv):
            raise ConfigurationError(f"momentum observer gain K_O has {self.K_O.size} entries "
                                     f"but the robot has nv = {nv} joints")
        self._allocate(nv)

    def skip_sample(self) -> None:
        """No sample this period: the next update keeps d̂ and only takes its sample."""
        self.state.s[MS_HAS_PREV] = 0.0

    @property
    def gains_per_joint(self) -> np.ndarray:
        """K_O,i per joint (nv,) in [1/s]."""
        return self._K.copy()

    def gain(self) -> np.ndarray:
        """The update's gain I − e^{−h K_O} (nv, nv), diagonal (cf. the NDO's ``gain``)."""
        return np.diag(1.0 - self.decay)

    def update(self, v: np.ndarray, terms: DynamicsTerms, tau_prev: np.ndarray | None
               ) -> np.ndarray:
        """Take sample k, return d̂_k: the estimate of d over the period that just ended.

        With p_k = M_k q̇_k and y_{k−1} = (p_k − p_{k−1})/h − τ_{k−1} − C_{k−1}ᵀ q̇_{k−1} +
        G_{k−1}, d̂_k = e^{−hK_O} d̂_{k−1} + (I − e^{−hK_O}) y_{k−1}; at the first sample (or
        without τ_{k−1}) d̂ stays as it is and only p_k and C_kᵀ q̇_k − G_k are kept.

        Args:
            v: Measured velocity q̇_k (nv,) in [rad/s].
            terms: Dynamics at (q_k, q̇_k); M, C and G are used.
            tau_prev: Torque τ_{k−1} (nv,) in [N·m] applied over the last period, ``None``
                at k = 0.

        Returns:
            A copy of d̂_k (nv,) in [N·m].
        """
        v = np.asarray(v, dtype=float)
        w, s = self.state.w, self.state.s
        p = terms.M @ v
        if s[MS_HAS_PREV] and tau_prev is not None:
            y = (p - w[MO_PPREV]) / self.dt - np.asarray(tau_prev, dtype=float) - w[MO_BPREV]
            self.d_hat[:] *= self.decay
            self.d_hat[:] += (1.0 - self.decay) * y
        w[MO_PPREV] = p
        w[MO_BPREV] = terms.C.T @ v - terms.G
        s[MS_HAS_PREV] = 1.0
        return self.d_hat.copy()
