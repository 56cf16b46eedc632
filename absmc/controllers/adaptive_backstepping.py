"""Adaptive backstepping sliding mode control, with or without the NDO.

Paper §3.2–3.3, SPEC §2: the paper's second method (``absmc``) and its proposed one
(``ndo_absmc``).
"""

from __future__ import annotations

import numpy as np

from absmc.controllers.base import Controller
from absmc.errors import ConfigurationError
from absmc.gains import Gains
from absmc.observers.base import DisturbanceObserver
from absmc.observers.ndo import NonlinearDisturbanceObserver
from absmc.robot import DynamicsTerms, Robot


def sat(x: np.ndarray) -> np.ndarray:
    """Per-joint saturation (paper eq. 16 with s/ρ): x for |x| < 1, sign(x) otherwise."""
    return np.clip(x, -1.0, 1.0)


class AdaptiveBacksteppingSMC(Controller):
    """Backstepping sliding mode control with an adaptive estimate D̂ (SPEC §2).

    .. math::

        z_1 = q ⊖ q_d, \\quad z_2 = ż_1 + c_1 z_1, \\quad s = k_1 z_1 + z_2,

        τ_{BS} = C q̇ + G − \\hat D + M [−k_1 (z_2 − c_1 z_1) + q̈_d − c_1 ż_1 − γ s
                 − δ γ\\, σ(s)],

        τ = τ_{BS} − \\hat d, \\qquad \\dot{\\hat D} = η M^{-T} s,

    with σ(s) = sat(s/ρ) (paper eq. 17) or sgn(s) (eq. 15), and d̂ from an observer or 0.
    The adaptive law is integrated by forward Euler at the control period.

    Args:
        robot: The controller's model.
        gains: Shared gains.
        dt: Control period h in [s].
        switching: ``"sat"`` (boundary layer of width ρ) or ``"sgn"``.
        observer: A disturbance observer, or ``None`` (then D̂ estimates all of d).
    """

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 switching: str = "sat", observer: DisturbanceObserver | None = None):
        super().__init__(robot, gains, dt)
        if switching not in ("sat", "sgn"):
            raise ConfigurationError(f"switching must be 'sat' or 'sgn', got {switching!r}")
        self.switching = switching
        self.observer = observer

    def _reset_state(self) -> None:
        self._D_hat = np.zeros(self.robot.nv)
        if self.observer is not None:
            self.observer.reset(self.robot.nv)

    def _law(self, z1, dz1, a_d, v, terms: DynamicsTerms) -> np.ndarray:
        g = self._g
        c1, k1, gamma = g["c1"], g["k1"], g["gamma"]
        z2 = dz1 + c1 * z1
        s = k1 * z1 + z2
        self.s = s
        sigma = sat(s / g["rho"]) if self.switching == "sat" else np.sign(s)
        u = -k1 * (z2 - c1 * z1) + a_d - c1 * dz1 - gamma * s - g["delta"] * gamma * sigma
        tau = terms.nle - self._D_hat + terms.M @ u
        if self.observer is not None:
            tau = tau - self.observer.update(v, terms, self._tau_prev)
        self._D_hat = self._D_hat + self.dt * g["eta"] * (terms.Minv.T @ s)
        return tau

    @property
    def d_hat(self) -> np.ndarray | None:
        """The observer's estimate d̂ (nv,) in [N·m], or ``None`` without an observer."""
        return None if self.observer is None else self.observer.d_hat.copy()

    @property
    def D_hat(self) -> np.ndarray:
        """The adaptive estimate D̂ (nv,) in [N·m] used at the next step."""
        return self._D_hat.copy()


class ABSMC(AdaptiveBacksteppingSMC):
    """Adaptive backstepping SMC with sgn(s) and no observer: the paper's second method."""

    name = "absmc"

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3):
        super().__init__(robot, gains, dt, switching="sgn", observer=None)


class NDOABSMC(AdaptiveBacksteppingSMC):
    """The paper's method: NDO + adaptive backstepping SMC with a sat boundary layer.

    Args:
        robot: The controller's model.
        gains: Shared gains; ``gains.eps`` is the NDO's ε.
        dt: Control period h in [s].
        observer: Another observer instead of the NDO (same interface), optional.
    """

    name = "ndo_absmc"

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 observer: DisturbanceObserver | None = None):
        gains = gains if gains is not None else Gains.paper()
        if observer is None:
            observer = NonlinearDisturbanceObserver(gains.eps, dt)
        super().__init__(robot, gains, dt, switching="sat", observer=observer)
