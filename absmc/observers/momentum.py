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

import numpy as np

from absmc.errors import ConfigurationError, GainsError
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms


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

    def __init__(self, K_O, dt: float):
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
        K = self._K = np.broadcast_to(self.K_O, (nv,)).astype(float)
        #: e^{−h K_O} per joint: the error map of one period (nv,).
        self.decay = np.exp(-self.dt * K)
        #: The estimate r_k = d̂_k (nv,) in [N·m], updated in place.
        self.d_hat = np.zeros(nv)
        self._p_prev = np.zeros(nv)  # p_{k−1} = M_{k−1} q̇_{k−1}
        self._beta_prev = np.zeros(nv)  # C_{k−1}ᵀ q̇_{k−1} − G_{k−1}
        self._has_prev = False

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
        self._has_prev = False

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
        p = terms.M @ v
        if self._has_prev and tau_prev is not None:
            y = (p - self._p_prev) / self.dt - np.asarray(tau_prev, dtype=float) - self._beta_prev
            self.d_hat *= self.decay
            self.d_hat += (1.0 - self.decay) * y
        self._p_prev[:] = p
        self._beta_prev[:] = terms.C.T @ v - terms.G
        self._has_prev = True
        return self.d_hat.copy()
