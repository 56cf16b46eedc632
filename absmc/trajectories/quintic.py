"""Minimum-jerk point-to-point moves: the quintic with rest at both ends."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from absmc.trajectories.base import CurveReference, JointChart, check_duration, config_check

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ), ds/dτ, d²s/dτ² of the minimum-jerk profile at τ ∈ [0, 1].

    .. math::  s = 10τ^3 − 15τ^4 + 6τ^5,\\quad s' = 30τ^2(1 − τ)^2,\\quad
               s'' = 60τ(1 − τ)(1 − 2τ)

    s(0) = 0, s(1) = 1 and s', s'' vanish at both ends.
    """
    tau = np.asarray(tau, dtype=float)
    s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


class QuinticMove(CurveReference):
    """A minimum-jerk move from q0 to q1 in a given time, at rest at both ends.

    With Δ = q1 ⊖ q0 (the short way round for a continuous joint) and τ = t / T,

    .. math::  q_d(t) = q_0 ⊕ s(τ) Δ,\\quad \\dot q_d = Δ\\, s'(τ) / T,\\quad
               \\ddot q_d = Δ\\, s''(τ) / T^2

    with s of :func:`minimum_jerk`. Hence q_d(0) = q0, q_d(T) = q1 and q̇_d, q̈_d are 0
    at both ends; the peaks are |q̇_d| = 1.875 |Δ| / T at τ = ½ and
    |q̈_d| = (10/√3) |Δ| / T² ≈ 5.774 |Δ| / T² at τ = ½ ∓ √3/6. The move holds q1 after T.

    Args:
        q0: Start configuration (nq,).
        q1: End configuration (nq,).
        duration: T in [s], > 0.
        robot: The robot (continuous joints, nq ≠ nv); ``None``: q0, q1 are plain vectors.

    Raises:
        ShapeError: q0 or q1 has the wrong size.
        NonFiniteError: q0 or q1 is not finite.
        ConfigurationError: ``duration`` is not a finite number > 0, or the robot has a
            joint of more than one degree of freedom.
    """

    def __init__(self, q0: ArrayLike, q1: ArrayLike, duration: float,
                 robot: Robot | None = None) -> None:
        self.robot = robot
        self.duration = check_duration(duration)
        self.chart = JointChart.of(robot, np.size(q0))
        check = config_check(robot, self.chart.nq)
        self.q_start = check(q0, "q0").copy()
        self.q_end = check(q1, "q1").copy()
        theta = self.chart.path_angles(np.stack([self.q_start, self.q_end]))
        self._theta0, self.delta = theta[0], theta[1] - theta[0]

    def _evaluate(self, t):
        """θ, θ̇, θ̈ (N, nv) of the move at t (N,) in [0, T]."""
        s, ds, dds = minimum_jerk(t / self.duration)
        theta = self._theta0 + s[:, None] * self.delta
        return (theta, ds[:, None] * (self.delta / self.duration),
                dds[:, None] * (self.delta / self.duration**2))

