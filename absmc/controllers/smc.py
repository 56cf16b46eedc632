"""Conventional sliding mode control: the paper's first method (docs/design.md §4, ``smc``)."""

from __future__ import annotations

import numpy as np

from absmc.controllers.base import CompiledController
from absmc.controllers.registry import register
from absmc.robot import DynamicsTerms


@register
class SMC(CompiledController):
    """Computed-torque sliding mode control with a constant-rate reaching law.

    .. math::

        s = ż_1 + λ z_1, \\quad λ = c_1 + k_1, \\qquad
        τ = M (q̈_d − λ ż_1 − K\\,\\mathrm{sgn}(s)) + C q̇ + G, \\quad K = δ γ.

    The surface and the switching gain are the ones ABSMC uses, so the three methods of
    the paper's comparison share their gains (docs/design.md §4). The law is compiled
    (:mod:`absmc.compiled.kernels`).
    """

    name = "smc"
    label = "conventional SMC"
    compiled_law = "smc_step"

    def estimate_buffers(self):
        """No observer and no adaptive estimate (on a compiled path)."""
        return None if self._run is None else (None, None)

    def law(self, z1, dz1, a_d, v, terms: DynamicsTerms) -> np.ndarray:
        """τ of docs/design.md §4 with every term given."""
        from absmc.compiled import kernels

        self._load_terms(z1, dz1, terms)
        w, wm, cs = self.state.args[:3]
        self._committed(kernels.smc_law(v, a_d, terms.C, terms.G, w, wm, cs))
        return self.state.tau.copy()
