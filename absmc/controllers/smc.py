"""Conventional sliding mode control: the paper's first method (SPEC §4, ``smc``)."""

from __future__ import annotations

import numpy as np

from absmc.controllers.base import CompiledController
from absmc.robot import DynamicsTerms


class SMC(CompiledController):
    """Computed-torque sliding mode control with a constant-rate reaching law.

    .. math::

        s = ż_1 + λ z_1, \\quad λ = c_1 + k_1, \\qquad
        τ = M (q̈_d − λ ż_1 − K\\,\\mathrm{sgn}(s)) + C q̇ + G, \\quad K = δ γ.

    The surface and the switching gain are the ones ABSMC uses, so the three methods of
    the paper's comparison share their gains (SPEC §4). The law is compiled
    (:mod:`absmc.controllers._kernels`).
    """

    name = "smc"

    def _reset_state(self) -> None:
        pass

    def estimate_buffers(self):
        """No observer and no adaptive estimate (on the compiled path)."""
        return None if self._run is None else (None, None)

    def _kernel_and_state(self) -> tuple:
        M, C, G = self.robot.dynamics_views()
        return self._k.smc_step, (M, C, G, self._w, self._wm, self._cs, *self._no_observer())

    def _law(self, z1, dz1, a_d, v, terms: DynamicsTerms) -> np.ndarray:
        self._load_terms(z1, dz1, terms)
        self._k.smc_law(v, a_d, terms.C, terms.G, self._w, self._wm, self._cs)
        return self._w[self._k.TAU].copy()
