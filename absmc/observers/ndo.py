"""The nonlinear disturbance observer (NDO) for n joints (paper §3.1, SPEC §3).

Its discrete form is a contraction for every ε > 0.

Continuous time (paper eq. 4–7, generalised with X the n×n lower-triangular matrix of
ones):

.. math::

    φ(q̇) = ε X q̇, \\quad L(q) = ε X M^{-1}(q), \\quad
    ż = −L z + L (C q̇ + G − τ − φ(q̇)), \\quad \\hat d = z + φ(q̇),

so that for constant d the error D = d − d̂ obeys Ḋ = −L D.

Discrete time. Forward Euler of ż is stable only while the spectral radius of I − hL
stays below one, which caps ε at a few tens on the UR5 at 1 kHz. This module uses the
momentum form of SPEC §3 instead. With p = M q̇ and Ṁ = C + Cᵀ the plant gives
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

import warnings

import numpy as np

from absmc.errors import ConfigurationError, GainsError
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms


class ObserverConditionWarning(UserWarning):
    """ε was below sup ‖Ṁ‖₂ along a run: the NDO's convergence is not guaranteed."""


def lower_triangular_ones(n: int) -> np.ndarray:
    """X: the n×n lower-triangular matrix of ones (paper eq. 5 for n = 2)."""
    return np.tril(np.ones((n, n)))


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
    """The paper's NDO for n joints in the contracting discrete form of SPEC §3.

    Args:
        eps: Observer gain ε > 0 in [kg·m²/s].
        dt: Control period h in [s].
        mdot_check_every: Evaluate ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ every this many updates (its
            eigenvalue costs more than the observer itself); 0 to never.
    """

    def __init__(self, eps: float, dt: float, *, mdot_check_every: int = 10):
        if not (np.isfinite(eps) and eps > 0):
            raise GainsError(f"observer gain eps = {eps!r} must be a finite number > 0")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        self.eps = float(eps)
        self.dt = float(dt)
        self.mdot_check_every = int(mdot_check_every)
        self.d_hat = np.zeros(0)

    def reset(self, nv: int) -> None:
        """Forget the past: d̂ = 0, no previous sample."""
        self._X = lower_triangular_ones(nv)
        self._hepsX = self.dt * self.eps * self._X
        self.d_hat = np.zeros(nv)
        self._p_prev: np.ndarray | None = None
        self._beta_prev: np.ndarray | None = None  # C_kᵀ q̇_k − G_k
        self._K_prev: np.ndarray | None = None
        self._count = 0
        self.mdot_norm_sup = 0.0
        self.m_max_sup = 0.0

    def gain(self, M: np.ndarray) -> np.ndarray:
        """K = (I + h L)⁻¹ h L = I − M (M + h ε X)⁻¹ at inertia M."""
        n = M.shape[0]
        # M (M + hεX)⁻¹ = ((M + hεX)ᵀ⁻¹ Mᵀ)ᵀ: one solve, no explicit inverse.
        return np.eye(n) - np.linalg.solve((M + self._hepsX).T, M.T).T

    def update(self, v: np.ndarray, terms: DynamicsTerms, tau_prev: np.ndarray | None
               ) -> np.ndarray:
        """Take sample k, return d̂_k: the estimate of d over the period that just ended."""
        p = terms.M @ v
        if self._p_prev is not None and tau_prev is not None:
            y = (p - self._p_prev) / self.dt - tau_prev - self._beta_prev
            self.d_hat = self.d_hat + self._K_prev @ (y - self.d_hat)
        self._p_prev = p
        self._beta_prev = terms.C.T @ v - terms.G
        self._K_prev = self.gain(terms.M)
        if self.mdot_check_every and self._count % self.mdot_check_every == 0:
            mdot = terms.C + terms.C.T
            self.mdot_norm_sup = max(self.mdot_norm_sup, float(np.max(np.abs(
                np.linalg.eigvalsh(mdot)))))
            self.m_max_sup = max(self.m_max_sup, float(np.linalg.eigvalsh(terms.M)[-1]))
        self._count += 1
        return self.d_hat

    def check_condition(self) -> bool:
        """Warn (ObserverConditionWarning) if ε ≤ sup ‖Ṁ‖₂ seen so far; return whether it held."""
        ok = self.eps > self.mdot_norm_sup
        if not ok:
            warnings.warn(
                f"NDO gain eps = {self.eps:g} is below sup ||dM/dt|| = {self.mdot_norm_sup:.3g} "
                "seen on this run: convergence of the disturbance estimate is not "
                "guaranteed (SPEC §3); raise eps",
                ObserverConditionWarning,
                stacklevel=2,
            )
        return ok
