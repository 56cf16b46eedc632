"""Adaptive backstepping sliding mode control, with or without the NDO.

Paper §3.2–3.3, docs/design.md §2: the paper's second method (``absmc``) and its proposed
one (``ndo_absmc``).
"""

from __future__ import annotations

import numpy as np

from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.errors import ConfigurationError
from absmc.gains import Gains
from absmc.observers.base import DisturbanceObserver
from absmc.observers.ndo import NonlinearDisturbanceObserver
from absmc.robot import DynamicsTerms, Robot
from absmc.safety import Safety


class AdaptiveBacksteppingSMC(CompiledController):
    """Backstepping sliding mode control with an adaptive estimate D̂ (docs/design.md §2).

    .. math::

        z_1 = q ⊖ q_d, \\quad z_2 = ż_1 + c_1 z_1, \\quad s = k_1 z_1 + z_2,

        τ_{BS} = C q̇ + G − \\hat D + M [−k_1 (z_2 − c_1 z_1) + q̈_d − c_1 ż_1 − γ s
                 − δ γ\\, σ(s)],

        τ = τ_{BS} − \\hat d, \\qquad \\dot{\\hat D} = η M^{-T} s,

    with σ(s) = sat(s/ρ) (paper eq. 17; sat(x) = x for |x| < 1, sign(x) otherwise, per
    joint) or sgn(s) (eq. 15), and d̂ from an observer or 0. The adaptive law is integrated
    by forward Euler at the control period. The law, and the NDO when it is the observer,
    run compiled (:mod:`absmc.compiled.kernels`); an observer without a compiled update is
    called through its :meth:`~DisturbanceObserver.update` on the ``"python"`` path.

    Args:
        robot: The controller's model.
        gains: Shared gains.
        dt: Control period h in [s].
        switching: ``"sat"`` (boundary layer of width ρ) or ``"sgn"``.
        observer: A disturbance observer, or ``None`` (then D̂ estimates all of d).
        safety: The safety layer between the law and the actuators, or ``None``.
    """

    compiled_law = "absmc_step"
    adapts = True

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 switching: str = "sat", observer: DisturbanceObserver | None = None,
                 safety: Safety | None = None):
        if switching not in ("sat", "sgn"):
            raise ConfigurationError(f"switching must be 'sat' or 'sgn', got {switching!r}")
        super().__init__(robot, gains, dt, sat=switching == "sat", observer=observer,
                         safety=safety)
        self.switching = switching

    def law(self, z1, dz1, a_d, v, terms: DynamicsTerms) -> np.ndarray:
        """τ of docs/design.md §2 with every term given; D̂ advanced by one period."""
        from absmc.compiled import kernels

        self._load_terms(z1, dz1, terms)
        state = self.state
        w, wm, cs, ov, om, os = state.args[:6]  # the law's buffers (not the safety layer's)
        self._committed(kernels.absmc_law(v, a_d, terms.C, terms.G, w, wm, cs, ov, om, os))
        tau = state.tau.copy()
        if self.observer is not None:
            tau -= self.observer.update(v, terms, self.tau_prev)
        return tau

    @property
    def d_hat(self) -> np.ndarray | None:
        """The observer's estimate d̂ (nv,) in [N·m], or ``None`` without an observer."""
        return None if self.observer is None else self.observer.d_hat.copy()

    @property
    def D_hat(self) -> np.ndarray:
        """The adaptive estimate D̂ (nv,) in [N·m] used at the next step."""
        return self.state.D_hat.copy()

    def estimate_buffers(self):
        """d̂ and D̂ in the step's buffers when the whole step runs compiled."""
        if self._run is None:
            return None
        return (None if self.observer is None else self.observer.d_hat), self.state.D_hat


@register
class ABSMC(AdaptiveBacksteppingSMC):
    """Adaptive backstepping SMC with sgn(s) and no observer: the paper's second method."""

    name = "absmc"
    label = "adaptive backstepping SMC"

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None):
        super().__init__(robot, gains, dt, switching="sgn", observer=None, safety=safety)


@register
class NDOABSMC(AdaptiveBacksteppingSMC):
    """The paper's method: NDO + adaptive backstepping SMC with a sat boundary layer.

    Args:
        robot: The controller's model.
        gains: Shared gains; ``gains.eps`` is the NDO's ε.
        dt: Control period h in [s].
        observer: Another observer instead of the NDO (same interface), optional.
    """

    name = "ndo_absmc"
    label = "NDO + adaptive backstepping SMC"

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 observer: DisturbanceObserver | None = None, safety: Safety | None = None):
        gains = gains if gains is not None else Gains.for_robot(robot)
        if observer is None:
            observer = NonlinearDisturbanceObserver(gains.eps, dt)
        super().__init__(robot, gains, dt, switching="sat", observer=observer, safety=safety)
