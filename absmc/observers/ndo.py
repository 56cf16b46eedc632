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

import warnings

import numpy as np

from absmc.compiled.layout import ObserverState, lower_triangular_ones
from absmc.errors import ConfigurationError, GainsError, NonFiniteError
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms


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

    Its update runs compiled (:func:`absmc.compiled.kernels.ndo_update`), inside the
    controller's step when the controller runs compiled; there it takes M and C with the
    sparsity of the robot's kinematic tree (docs/design.md §8.6). Standalone, M and C may
    be any (dense) matrices.

    Args:
        eps: Observer gain ε > 0 in [kg·m²/s].
        dt: Control period h in [s].
        mdot_check_every: Evaluate ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ every this many updates (its
            eigenvalue costs more than the observer itself); 0 to never.
    """

    runs_compiled = True

    def __init__(self, eps: float, dt: float, *, mdot_check_every: int = 10):
        if not (np.isfinite(eps) and eps > 0):
            raise GainsError(f"observer gain eps = {eps!r} must be a finite number > 0")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        self.eps = float(eps)
        self.dt = float(dt)
        self.mdot_check_every = int(mdot_check_every)
        self.state = ObserverState(0, self.dt, self.eps, self.mdot_check_every)
        self.reset(0)

    def reset(self, nv: int) -> None:
        """Forget the past: d̂ = 0, no previous sample (in place when nv is unchanged)."""
        if nv != self.state.nv:
            self.state = ObserverState(nv, self.dt, self.eps, self.mdot_check_every)
        else:
            self.state.reset()
        self._X = lower_triangular_ones(nv)
        self._no_tau = np.zeros(nv)

    def skip_sample(self) -> None:
        """No sample this period: the next update keeps d̂ and only takes its sample."""
        self.state.forget_previous()

    @property
    def kernel_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ov, om, os): the buffers the compiled update reads and writes (``state.args``)."""
        return self.state.args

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
        from absmc.compiled import kernels  # numba, on first use

        has_tau = tau_prev is not None
        d_hat = kernels.ndo_update(np.asarray(v, dtype=float), terms.M, terms.C, terms.G,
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
