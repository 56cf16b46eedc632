"""Conventional SMC with a boundary layer (``smc_boundary``, docs/design.md §12.4).

The paper's first method (:mod:`absmc.controllers.smc`) with sgn(s) replaced by sat(s/ρ)
(Slotine 1984; Slotine & Li 1991, §7.2.2, eq. (7.31)): τ = M (q̈_d − λ ż1 − K sat(s/ρ)) +
C q̇ + G, K = δγ. The fair version of the paper's sgn baseline: the same law and gains as
``smc`` (the shared :class:`absmc.Gains`, ρ = 0.8 rad/s as ``ndo_absmc``'s layer), without
the chattering sgn(s) causes at a 1 kHz sample rate.

References:
    J.-J. E. Slotine, "Sliding controller design for non-linear systems", Int. J. Control
    40(2), 1984, pp. 421–434; J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*,
    Prentice Hall 1991, §7.2.
"""

from __future__ import annotations

from absmc.controllers.registry import register
from absmc.controllers.smc import SAT, SMC


@register
class SMCBoundary(SMC):
    """Conventional SMC with sat(s/ρ) switching (module docstring)."""

    name = "smc_boundary"
    label = "SMC with boundary layer"
    tuned_gains = ("c1", "k1", "gamma", "delta", "rho")  # no η, no observer's ε

    def _configure(self, law_state) -> None:
        """The law's scalar: sat(s/ρ) switching."""
        law_state.s[SAT] = 1.0
