"""The nonlinear disturbance observer (NDO) for n joints (paper §3.1, docs/design.md §3).

Its discrete form is a contraction for every ε > 0.

Continuous time (paper eq. 4–7, generalised with X the n×n lower-triangular matrix of
ones):

.. math::

    φ(q̇) = ε X q̇, \\quad L(q) = ε X M^{-1}(q), \\quad
    ż = −L z + L (C q̇ + G − τ − φ(q̇)), \\quad \\hat d = z + φ(q̇),

so that for constant d the error D = d − d̂ obeys Ḋ = −L D.

Discrete time. Forward Euler of ż is stable only while the spectral radius of I − hL
stays below one, which caps ε at a few tens on the UR5 at 1 kHz. This module uses the
momentum form of docs/design.md §3.3 instead. With p = M q̇ and Ṁ = C + Cᵀ the plant gives
ṗ = τ + d + Cᵀ q̇ − G, so over one period

.. math::

    y_k = (p_{k+1} − p_k)/h − τ_k − C_k^T q̇_k + G_k

is a one-step estimate of d, and

.. math::

    \\hat d_{k+1} = \\hat d_k + K_k (y_k − \\hat d_k), \\qquad
    K_k = (I + h L_k)^{-1} h L_k = I − M_k (M_k + h ε X)^{-1}.

The error map is (I + h L_k)⁻¹ = M_k (M_k + hεX)⁻¹: with f = (M + hεX)⁻¹ D_k,
D_kᵀ M⁻¹ D_k − D_{k+1}ᵀ M⁻¹ D_{k+1} = hε fᵀ(I + 11ᵀ)f + h²ε² fᵀXᵀM⁻¹Xf > 0, a
contraction in the M⁻¹-weighted norm for every ε > 0 at each frozen M. It tends to the
paper's NDO as h → 0 and lags one period, which is what a real controller sees.

Time-varying M: with V = Dᵀ M⁻¹ D, V̇ = −wᵀ(ε(I + 11ᵀ) + Ṁ)w (w = M⁻¹ D), so
ε > sup ‖Ṁ‖₂ guarantees exponential convergence. :meth:`mdot_norm_sup` tracks
‖Ṁ‖₂ = ‖C + Cᵀ‖₂ along the run and :meth:`check_condition` warns when ε is below it.
"""

from __future__ import annotations

import math
import warnings

import numba as nb
import numpy as np

from absmc.compiled import pieces
from absmc.compiled.layout import (
    D_OBS,
    FS_HAS_PREV,
    M_SYM,
    TAU_PREV,
    Buffers,
    chain_parents,
    lower_triangular_ones,
    store_tree,
)
from absmc.compiled.linalg import (
    JIT,
    _may_exceed,
    _symmetric_eig_extremes,
    _tree_factor,
    _tree_matvec,
    _tree_solve,
)
from absmc.errors import ConfigurationError, GainsError, NonFiniteError
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms

# NDO rows ``ov`` (O_ROWS, nv) (:class:`NDOState`): d̂, p_{k−1}, β_{k−1} = C_{k−1}ᵀ q̇_{k−1}
# − G_{k−1}, the kinematic tree (int64 parents: the controller's once attached, else a
# chain), the row g of the factors of M_{k−1} + hεX, then scratch (p_k, two temporaries, and
# this sample's d̂ and β before they are committed).
O_DHAT, O_PPREV, O_BPREV, O_PARENT, O_G, O_P, O_R, O_X, O_DNEW, O_BNEW = range(10)
O_ROWS = O_BNEW + 1
# NDO matrices ``om`` (OM_MATS, nv, nv): the factors of M_{k−1} + hεX (docs/design.md §8.6),
# then scratch of the eigenvalue checks (C + Cᵀ, and the work of a test or of Jacobi).
OM_FACTOR, OM_A, OM_Z = range(3)
OM_MATS = OM_Z + 1
# NDO scalars ``os``: h [s]; samples taken; whether a previous sample exists; sup ‖Ṁ‖₂ and
# sup λmax(M) so far; the check period in samples; hε [kg·m²]; the eigenvalue problems
# solved (the checks at which a sup rose, docs/design.md §3.4).
OS_DT, OS_COUNT, OS_HAS_PREV, OS_MDOT_SUP, OS_MMAX_SUP, OS_EVERY, OS_HEPS, OS_SOLVED = range(8)
OS_SIZE = OS_SOLVED + 1


class NDOState(Buffers):
    """The NDO's compiled state for ``nv`` joints: rows ``ov``, matrices ``om``, scalars ``os``.

    Its tree is a chain (M dense) until :meth:`use_tree` gives the controller's.

    Args:
        nv: Number of joints.
        dt: Control period h in [s].
        eps: Observer gain ε in [kg·m²/s].
        check_every: Evaluate ‖Ṁ‖₂ and λmax(M) every this many samples; 0 for never.
    """

    def __init__(self, nv: int, dt: float, eps: float, check_every: int):
        super().__init__(nv, O_ROWS, OM_MATS, OS_SIZE, "NDO")
        self._dt, self._heps, self._every = dt, dt * eps, check_every
        self.reset()

    ov = property(lambda self: self.w, doc="The rows (O_ROWS, nv).")
    om = property(lambda self: self.m, doc="The matrices (OM_MATS, nv, nv).")
    os = property(lambda self: self.s, doc="The scalars (OS_SIZE,).")

    def reset(self) -> None:
        """Forget the past in place: d̂ = 0, no previous sample, no sup seen yet, a chain."""
        self.ov[:] = 0.0
        store_tree(self.ov[O_PARENT], chain_parents(self.nv))
        self.om[:] = 0.0
        self.os[:] = 0.0
        self.os[OS_DT] = self._dt
        self.os[OS_HEPS] = self._heps
        self.os[OS_EVERY] = self._every

    @property
    def parents(self) -> np.ndarray:
        """The kinematic tree (nv,) M and C are read on (an int64 view; a chain: dense)."""
        return self.ov[O_PARENT].view(np.int64)

    def forget_previous(self) -> None:
        """No previous sample: the next update keeps d̂ and only takes its sample."""
        self.os[OS_HAS_PREV] = 0.0

    def use_tree(self, parents: np.ndarray) -> None:
        """Take M and C with the sparsity of this kinematic tree (:func:`tree_parents`).

        Until the next :meth:`reset`; only for the matrices of a robot of that tree (a
        standalone observer keeps the chain, which fits any M).
        """
        store_tree(self.ov[O_PARENT], parents)

    @property
    def d_hat(self) -> np.ndarray:
        """d̂ (nv,) in [N·m]: a view the update writes in place."""
        return self.ov[O_DHAT]

    @property
    def mdot_sup(self) -> float:
        """The largest ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ over the checked samples since reset."""
        return float(self.os[OS_MDOT_SUP])

    @property
    def m_max_sup(self) -> float:
        """The largest λmax(M) in [kg·m²] over the checked samples since reset."""
        return float(self.os[OS_MMAX_SUP])

    @property
    def eigenproblems_solved(self) -> int:
        """How many checks since reset solved an eigenvalue problem (a sup rose)."""
        return int(self.os[OS_SOLVED])



@nb.njit(**JIT)
def _eig_checks(M, C, parent, ov, om, os):
    """Raise the sups of ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ and λmax(M) with this sample's values.

    An eigenvalue problem (Jacobi rotations) is solved only when :func:`_may_exceed` says
    the value may exceed its sup (docs/design.md §3.4): for λmax(M), and for λmax(±(C + Cᵀ));
    ``os[OS_SOLVED]`` counts them.
    """
    n = M.shape[0]
    A, Z, g = om[OM_A], om[OM_Z], ov[O_R]
    if _may_exceed(M, 0.5, parent, os[OS_MMAX_SUP], Z, g):
        _, m_max = _symmetric_eig_extremes(M, Z)
        os[OS_MMAX_SUP] = max(os[OS_MMAX_SUP], m_max)
        os[OS_SOLVED] += 1.0
    sup = os[OS_MDOT_SUP]
    if (_may_exceed(C, 1.0, parent, sup, Z, g)
            or _may_exceed(C, -1.0, parent, sup, Z, g)):
        for i in range(n):
            for j in range(n):
                A[i, j] = C[i, j] + C[j, i]
        mdot_norm, _ = _symmetric_eig_extremes(A, Z)
        os[OS_MDOT_SUP] = max(sup, mdot_norm)
        os[OS_SOLVED] += 1.0


@nb.njit(**JIT)
def _ndo_estimate(v, M, C, G, tau_prev, has_tau, ov, om, os):
    """This sample's NDO estimate, not yet committed (docs/design.md §3.3, momentum form).

    p_k = M_k q̇_k; y = (p_k − p_{k−1})/h − τ_{k−1} − β_{k−1}; with r = y − d̂,
    d̂_k = d̂ + K_{k−1} r = d̂ + r − M_{k−1} x = d̂ + hεX x with x = (M_{k−1} + hεX)⁻¹ r (from
    the kept factors, docs/design.md §8.6), into ``ov[O_DNEW]``, and β_k = C_kᵀ q̇_k − G_k
    into ``ov[O_BNEW]``; only scratch rows are written. Returns whether they are finite.
    """
    n = v.shape[0]
    dt = os[OS_DT]
    parent = ov[O_PARENT].view(np.int64)
    d_hat, p, r, x, d_new = ov[O_DHAT], ov[O_P], ov[O_R], ov[O_X], ov[O_DNEW]
    _tree_matvec(M, parent, v, p, False)
    if os[OS_HAS_PREV] != 0.0 and has_tau:
        p_prev, beta_prev = ov[O_PPREV], ov[O_BPREV]
        for i in range(n):
            y = (p[i] - p_prev[i]) / dt - tau_prev[i] - beta_prev[i]
            r[i] = y - d_hat[i]
        _tree_solve(om[OM_FACTOR], parent, ov[O_G], r, x)
        heps = os[OS_HEPS]
        acc = 0.0
        for i in range(n):  # hε (X x)_i = hε Σ_{m≤i} x_m
            acc += x[i]
            d_new[i] = d_hat[i] + heps * acc
    else:
        for i in range(n):
            d_new[i] = d_hat[i]
    beta = ov[O_BNEW]
    _tree_matvec(C, parent, v, beta, True)
    ok = True
    for i in range(n):
        beta[i] -= G[i]
        ok = ok and math.isfinite(beta[i]) and math.isfinite(d_new[i]) and math.isfinite(p[i])
    return ok


@nb.njit(**JIT)
def _ndo_commit(M, C, ov, om, os):
    """Commit :func:`_ndo_estimate`'s d̂_k, and keep this sample for the next.

    p_k, β_k and the factors of M_k + hεX are kept; ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ and λmax(M) are
    checked every ``os[OS_EVERY]`` samples.
    """
    n = M.shape[0]
    parent = ov[O_PARENT].view(np.int64)
    for i in range(n):
        ov[O_DHAT, i] = ov[O_DNEW, i]
        ov[O_PPREV, i] = ov[O_P, i]
        ov[O_BPREV, i] = ov[O_BNEW, i]
    _tree_factor(M, parent, os[OS_HEPS], om[OM_FACTOR], ov[O_G])
    every = int(os[OS_EVERY])
    count = int(os[OS_COUNT])
    if every > 0 and count % every == 0:
        _eig_checks(M, C, parent, ov, om, os)
    os[OS_COUNT] = count + 1
    os[OS_HAS_PREV] = 1.0


@nb.njit(**JIT)
def ndo_update(v, M, C, G, tau_prev, has_tau, ov, om, os):
    """One NDO update for a standalone observer: d̂_k (a view of ``ov``), or ``None``.

    ``None``, leaving the observer as it was, when the sample's estimate is not finite.
    """
    if not _ndo_estimate(v, M, C, G, tau_prev, has_tau, ov, om, os):
        return None
    _ndo_commit(M, C, ov, om, os)
    return ov[O_DHAT]



@pieces.piece
def estimate(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, ov, om, os):
    """The step's stage: :func:`_ndo_estimate` into the frame's d̂ (1 when finite)."""
    ok = _ndo_estimate(v, fm[M_SYM], C, G, fw[TAU_PREV], fs[FS_HAS_PREV] != 0.0, ov, om, os)
    for i in range(v.shape[0]):
        fw[D_OBS, i] = ov[O_DNEW, i]
    return 1 if ok else 0


@pieces.piece
def commit(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, ov, om, os):
    """The step's stage: :func:`_ndo_commit`."""
    _ndo_commit(fm[M_SYM], C, ov, om, os)
    return 0


def _estimate_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return estimate(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, O_ROWS, OM_MATS,
                                  OS_SIZE))


def _commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, O_ROWS, OM_MATS,
                                OS_SIZE))


#: The NDO's stages in a compiled step.
STAGES = {"estimate": pieces.Piece.of(estimate, _estimate_raw),
          "observer_commit": pieces.Piece.of(commit, _commit_raw)}


class ObserverConditionWarning(UserWarning):
    """ε was below sup ‖Ṁ‖₂ along a run: the NDO's convergence is not guaranteed."""


def convergence_rate_bound(eps: float, mdot_sup: float, m_max: float) -> float:
    """Guaranteed exponential rate of ‖D‖ in [1/s] for a constant disturbance.

    From V = Dᵀ M⁻¹ D: V̇ ≤ −(ε − sup‖Ṁ‖) ‖w‖² ≤ −(ε − sup‖Ṁ‖)/λmax(M) · V, so ‖D‖
    decays at least like exp(−r t) with r = (ε − sup‖Ṁ‖) / (2 λmax(M)). Zero when
    ε ≤ sup‖Ṁ‖ (no guarantee).

    Args:
        eps: Observer gain ε.
        mdot_sup: sup ‖Ṁ‖₂ along the motion.
        m_max: sup λmax(M) along the motion in [kg·m²].
    """
    return max(eps - mdot_sup, 0.0) / (2.0 * m_max)


class NonlinearDisturbanceObserver(DisturbanceObserver):
    """The paper's NDO for n joints in the contracting discrete form of docs/design.md §3.3.

    Its update runs compiled (:func:`ndo_update`; :data:`STAGES` inside a controller's
    compiled step); there it takes M and C with the
    sparsity of the robot's kinematic tree (docs/design.md §8.6). Standalone, M and C may
    be any (dense) matrices.

    Args:
        eps: Observer gain ε > 0 in [kg·m²/s].
        dt: Control period h in [s].
        mdot_check_every: Evaluate ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ every this many updates (its
            eigenvalue costs more than the observer itself); 0 to never.
    """

    runs_compiled = True
    stages = STAGES

    def __init__(self, eps: float, dt: float, *, mdot_check_every: int = 10) -> None:
        if not (np.isfinite(eps) and eps > 0):
            raise GainsError(f"observer gain eps = {eps!r} must be a finite number > 0")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        self.eps = float(eps)
        self.dt = float(dt)
        self.mdot_check_every = int(mdot_check_every)
        self.state = NDOState(0, self.dt, self.eps, self.mdot_check_every)
        self.reset(0)

    def reset(self, nv: int) -> None:
        """Forget the past: d̂ = 0, no previous sample (in place when nv is unchanged)."""
        if nv != self.state.nv:
            self.state = NDOState(nv, self.dt, self.eps, self.mdot_check_every)
        else:
            self.state.reset()
        self._X = lower_triangular_ones(nv)
        self._no_tau = np.zeros(nv)

    def skip_sample(self) -> None:
        """No sample this period: the next update keeps d̂ and only takes its sample."""
        self.state.forget_previous()

    def use_tree(self, parents: np.ndarray) -> None:
        """Inside a compiled step: M and C with this tree's sparsity, until reset."""
        self.state.use_tree(parents)

    @property
    def d_hat(self) -> np.ndarray:
        """The current estimate d̂ (nv,) in [N·m] (a view, updated in place)."""
        return self.state.d_hat

    @property
    def mdot_norm_sup(self) -> float:
        """The largest ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ over the checked samples since reset."""
        return self.state.mdot_sup

    @property
    def m_max_sup(self) -> float:
        """The largest λmax(M) in [kg·m²] over the checked samples since reset."""
        return self.state.m_max_sup

    def gain(self, M: np.ndarray) -> np.ndarray:
        """K = (I + h L)⁻¹ h L = I − M (M + h ε X)⁻¹ at inertia M (the update's gain)."""
        n = M.shape[0]
        # M (M + hεX)⁻¹ = ((M + hεX)ᵀ⁻¹ Mᵀ)ᵀ: one solve, no explicit inverse.
        return np.eye(n) - np.linalg.solve((M + self.dt * self.eps * self._X).T, M.T).T

    def update(self, v: np.ndarray, terms: DynamicsTerms, tau_prev: np.ndarray | None
               ) -> np.ndarray:
        """Take sample k, return d̂_k: the estimate of d over the period that just ended.

        ‖Ṁ‖₂ and λmax(M) are evaluated every ``mdot_check_every`` samples, from the first.
        """
        has_tau = tau_prev is not None
        d_hat = ndo_update(np.asarray(v, dtype=float), terms.M, terms.C, terms.G,
                                   tau_prev if has_tau else self._no_tau, has_tau,
                                   *self.state.args)
        if d_hat is None:
            raise NonFiniteError("NDO: the disturbance estimate is not finite at this sample "
                                 "(an overflow); the observer is as it was")
        return d_hat.copy()

    def diagnostics(self) -> dict:
        """The design condition and sup ‖Ṁ‖₂ since reset (:meth:`check_condition` warns).

        Returns:
            ``observer_condition_held``: whether ε > sup ‖Ṁ‖₂ held on the samples checked;
            ``mdot_norm_sup``: that sup ‖Ṁ‖₂ [kg·m²/s].
        """
        return {"observer_condition_held": self.check_condition(),
                "mdot_norm_sup": self.mdot_norm_sup}

    def check_condition(self) -> bool:
        """Warn (ObserverConditionWarning) if ε ≤ sup ‖Ṁ‖₂ seen so far; return whether it held."""
        ok = self.eps > self.mdot_norm_sup
        if not ok:
            warnings.warn(
                f"NDO gain eps = {self.eps:g} is below sup ||dM/dt|| = {self.mdot_norm_sup:.3g} "
                "seen on this run: convergence of the disturbance estimate is not "
                "guaranteed (docs/design.md §3.4); raise eps",
                ObserverConditionWarning,
                stacklevel=2,
            )
        return ok
