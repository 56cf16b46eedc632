"""The objective every controller is tuned by, written once (docs/design.md §13.2).

Per trial, on the §6 metrics of the run, per joint j:

    e = max_j RMS z1_j / (0.02 A_j)                (the steady error in settling bands)
    c = mean_j TV_j / ((2/π) ω τ_lim,j)             (the torque's variation rate against
                                                     a full-effort sinusoid at the
                                                     reference's frequency ω)
    J = e + W_CHATTER · c

RMS z1_j and TV_j (Σ|Δτ| per second) are over the steady window, A_j the reference
amplitude, τ_lim,j the effort limit (where a joint has none, the largest torque the
reference needs on the model, :func:`torque_scale`). A trial that diverged, that the
safety layer faulted, or whose torque exceeded an effort limit is infeasible. A
candidate's score is the :data:`PERCENTILE` th percentile of J over its trials when all
are feasible (at most :data:`PENALTY`), else ``PENALTY · (1 + infeasible fraction)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: Weight of the chattering term c against the error term e (docs/design.md §13.2).
W_CHATTER = 0.1
#: The percentile of the trials' costs J that scores a candidate.
PERCENTILE = 90.0
#: Score of an infeasible candidate (× 1 + its infeasible fraction); feasible ones are
#: clipped to it.
PENALTY = 1000.0


@dataclass(frozen=True)
class TrialCost:
    """One trial of one candidate: its cost and the metrics it came from.

    Attributes:
        seed: The trial's seed.
        feasible: Whether the run ended without divergence, fault or torque over a limit.
        cost: J; NaN when the run did not end (it diverged, faulted or was refused); a
            run over a torque limit has its J, and is infeasible all the same.
        error: The error term e (dimensionless); NaN as ``cost``.
        chatter: The chattering term c (dimensionless); NaN as ``cost``.
        rms_error_rad: Steady RMS z1 of the worst joint [rad].
        torque_variation_Nm_per_s: Steady Σ|Δτ| per second of the worst joint [N·m/s].
        max_abs_torque_Nm: Largest |τ| of any joint over the run [N·m].
        torque_limit_violations: Samples with some |τ| above its limit.
        reason: Why it is infeasible; empty when feasible.
        elapsed_s: The run's wall time on its worker [s] (not in :meth:`to_dict`: it is
            the machine's, not the trial's).
    """

    seed: int
    feasible: bool
    cost: float
    error: float
    chatter: float
    rms_error_rad: float = math.nan
    torque_variation_Nm_per_s: float = math.nan
    max_abs_torque_Nm: float = math.nan
    torque_limit_violations: int = 0
    reason: str = ""
    elapsed_s: float = 0.0

    def to_dict(self) -> dict:
        """Plain dict for JSON: NaN as ``None``; without :attr:`elapsed_s`."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items() if k != "elapsed_s"}

    @classmethod
    def infeasible(cls, seed: int, reason: str, violations: int = 0) -> TrialCost:
        """A trial that makes its candidate infeasible, and why."""
        return cls(seed, False, math.nan, math.nan, math.nan,
                   torque_limit_violations=violations, reason=reason)


def torque_scale(robot, setup, effort_limit: np.ndarray, samples: int = 200) -> np.ndarray:
    """τ_lim per joint [N·m]: the effort limit, or where none, the reference's largest torque.

    The latter is max |RNEA(q_d, q̇_d, q̈_d)| on the model over the run's reference (at
    least 1 N·m), the same for every candidate.
    """
    scale = np.asarray(effort_limit, dtype=float).copy()
    free = ~np.isfinite(scale)
    if free.any():
        times = np.linspace(0.0, 1.0, samples) * 2 * math.pi / _omega()
        q, v, a = setup.reference.sample(times, robot.nq, robot.nv)
        need = np.max([np.abs(robot.inverse_dynamics(*x)) for x in zip(q, v, a, strict=True)],
                      axis=0)
        scale[free] = np.maximum(need[free], 1.0)
    return scale


def _omega() -> float:
    """The reference's frequency ω [rad/s] (absmc track's sinusoids)."""
    from absmc.track import OMEGA

    return OMEGA


def trial_cost(seed: int, metrics, setup, tau_scale: np.ndarray, violations: int) -> TrialCost:
    """J of one run from its §6 ``metrics`` (module docstring); over a limit: infeasible.

    Args:
        seed: The trial's seed.
        metrics: The run's :class:`absmc.metrics.Metrics`.
        setup: The run's :class:`absmc.track.TrackSetup` (its amplitudes).
        tau_scale: τ_lim per joint [N·m] (:func:`torque_scale`).
        violations: The run's torque-limit violations; > 0 makes it infeasible.
    """
    from absmc.metrics import SETTLING_FRACTION

    rms = np.asarray(metrics.rms_error_rad, dtype=float)
    tv = np.asarray(metrics.torque_variation_Nm_per_s, dtype=float)
    error = float(np.max(rms / (SETTLING_FRACTION * np.asarray(setup.amplitude))))
    chatter = float(np.mean(tv / (2.0 / math.pi * _omega() * tau_scale)))
    reason = f"{violations} samples with a torque above its effort limit" if violations else ""
    return TrialCost(seed, not violations, error + W_CHATTER * chatter, error, chatter,
                     float(rms.max()), float(tv.max()), float(np.max(metrics.max_abs_torque_Nm)),
                     violations, reason)


def score(costs: list[TrialCost]) -> float:
    """A candidate's score from its trials (module docstring): lower is better."""
    bad = sum(not c.feasible for c in costs)
    if bad or not costs:
        return PENALTY * (1.0 + (bad / len(costs) if costs else 1.0))
    return min(float(np.percentile([c.cost for c in costs], PERCENTILE)), PENALTY)
