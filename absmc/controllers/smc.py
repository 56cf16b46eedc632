"""Conventional sliding mode control: the paper's first method (SPEC §4, ``smc``)."""

from __future__ import annotations

import numpy as np

from absmc.controllers.base import Controller
from absmc.robot import DynamicsTerms


class SMC(Controller):
    """Computed-torque sliding mode control with a constant-rate reaching law.

    .. math::

        s = ż_1 + λ z_1, \\quad λ = c_1 + k_1, \\qquad
        τ = M (q̈_d − λ ż_1 − K\\,\\mathrm{sgn}(s)) + C q̇ + G, \\quad K = δ γ.

    The surface and the switching gain are the ones ABSMC uses, so the three methods of
    the paper's comparison share their gains (SPEC §4).
    """

    name = "smc"

    def _reset_state(self) -> None:
        pass

    def _law(self, z1, dz1, a_d, v, terms: DynamicsTerms) -> np.ndarray:
        g = self._g
        lam = g["c1"] + g["k1"]
        s = dz1 + lam * z1
        self.s = s
        K = g["delta"] * g["gamma"]
        return terms.M @ (a_d - lam * dz1 - K * np.sign(s)) + terms.nle
