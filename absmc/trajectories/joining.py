"""Joining a trajectory from the measured state: no step in q_d, q̇_d or q̈_d at t = 0.

docs/design.md §11.2.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from absmc.references import Reference
from absmc.trajectories.base import JointChart, TrajectoryReference, check_duration

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


def blend_profile(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """The quintic Hermite bases H0, H1, H2 at τ ∈ [0, 1] and their first two derivatives.

    .. math::  H_0 = 1 − 10τ^3 + 15τ^4 − 6τ^5,\\quad H_1 = τ (1 − τ)^3 (1 + 3τ),\\quad
               H_2 = \\tfrac12 τ^2 (1 − τ)^3

    (docs/design.md eq. 11.3). H0(0) = 1, H1'(0) = 1, H2''(0) = 1; every other value and
    first and second derivative at 0, and all of them at 1, are 0.

    Returns:
        H0, H0', H0'', H1, H1', H1'', H2, H2', H2'' (derivatives with respect to τ).
    """
    tau = np.asarray(tau, dtype=float)
    t2, u = tau * tau, 1.0 - tau
    return (1.0 - t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau)),
            -30.0 * t2 * u**2,
            -60.0 * tau * u * (1.0 - 2.0 * tau),
            tau * (1.0 + t2 * (-6.0 + tau * (8.0 - 3.0 * tau))),
            1.0 + t2 * (-18.0 + tau * (32.0 - 15.0 * tau)),
            tau * (-36.0 + tau * (96.0 - 60.0 * tau)),
            0.5 * t2 * u**3,
            tau * u**2 * (1.0 - 2.5 * tau),
            u * (1.0 + tau * (-8.0 + 10.0 * tau)))


class JoinedReference(TrajectoryReference):
    """A reference that starts at the measured state and blends into another one.

    With r(t) the trajectory, T the blend time, w₀ = q_m ⊖ q_r(0), w₁ = q̇_m − q̇_r(0) and
    w₂ = q̈_m − q̈_r(0) (docs/design.md §11.2, eq. 11.4),

    .. math::  q_d(t) = q_r(t) ⊕ w(t),\\qquad
               w(t) = w_0 H_0(t/T) + T w_1 H_1(t/T) + T^2 w_2 H_2(t/T)

    for 0 ≤ t < T (:func:`blend_profile`) and q_d = q_r after T. So q_d(0) = q_m,
    q̇_d(0) = q̇_m, q̈_d(0) = q̈_m (the torque the reference needs at t = 0 is the one the
    arm holds), and q_d, q̇_d, q̈_d are continuous at T. After :attr:`duration` (the
    trajectory's, or T if longer) it holds its last point; a reference without a
    ``duration`` never ends.

    Args:
        reference: The trajectory r.
        q_measured: q_m (nq,), where the arm is.
        v_measured: q̇_m (nv,) [rad/s or m/s].
        robot: The robot.
        blend: T [s], > 0.
        a_measured: q̈_m (nv,) [rad/s² or m/s²]; ``None``: 0 (an arm at rest, or moving
            at constant velocity).

    Raises:
        ShapeError: q_m, q̇_m, q̈_m or the trajectory's samples have the wrong size.
        NonFiniteError: q_m, q̇_m or q̈_m is not finite.
        ConfigurationError: ``blend`` is not a finite number > 0.
    """

    def __init__(self, reference: Reference, q_measured: ArrayLike, v_measured: ArrayLike,
                 robot: Robot, blend: float = 0.5, a_measured: ArrayLike | None = None) -> None:
        self.reference = reference
        self.robot = robot
        self.chart = JointChart.of(robot)
        self.nq, self.nv = robot.nq, robot.nv
        self.blend = check_duration(blend, "blend")
        self.duration = max(float(getattr(reference, "duration", math.inf)), self.blend)
        self.q_measured = robot.check_q(q_measured, "q_measured").copy()
        self.v_measured = robot.check_v(v_measured, "v_measured").copy()
        self.a_measured = (np.zeros(self.nv) if a_measured is None
                           else robot.check_v(a_measured, "a_measured").copy())
        q0, v0, a0 = reference.sample(np.zeros(1), self.nq, self.nv)
        self.w0 = robot.difference(q0[0], self.q_measured)
        self.w1 = self.v_measured - v0[0]
        self.w2 = self.a_measured - a0[0]

    def sample(self, times: ArrayLike, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s], vectorised: q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv).

        Times before 0 give q_m at rest (q̇_d = q̈_d = 0).

        Raises:
            ShapeError: nq, nv are not the reference's, or ``times`` is not 1-D.
            NonFiniteError: A time is NaN or infinite.
        """
        t = self._times(times, nq, nv)
        q, v, a = self.reference.sample(np.clip(t, 0.0, self.duration), nq, nv)
        v, a = np.array(v, dtype=float), np.array(a, dtype=float)
        held = t > self.duration
        v[held] = 0.0
        a[held] = 0.0
        inside = t < self.blend
        T = self.blend
        h0, dh0, ddh0, h1, dh1, ddh1, h2, dh2, ddh2 = (
            x[:, None] for x in blend_profile(t[inside] / T))
        q = np.array(q, dtype=float)
        q[inside] = self.chart.integrate(q[inside], self.w0 * h0 + T * self.w1 * h1
                                         + T**2 * self.w2 * h2)
        v[inside] += self.w0 * dh0 / T + self.w1 * dh1 + T * self.w2 * dh2
        a[inside] += self.w0 * ddh0 / T**2 + self.w1 * ddh1 / T + self.w2 * ddh2
        q[t <= 0.0] = self.q_measured
        v[t == 0.0] = self.v_measured
        a[t == 0.0] = self.a_measured
        before = t < 0.0
        v[before] = 0.0
        a[before] = 0.0
        return q, v, a


def joined(reference: Reference, q_measured: ArrayLike, v_measured: ArrayLike, robot: Robot,
           blend: float = 0.5, a_measured: ArrayLike | None = None) -> JoinedReference:
    """``reference`` started from the measured state: see :class:`JoinedReference`.

    The blend matches q_m, q̇_m and q̈_m (docs/design.md §11.2).

    Args:
        reference: The trajectory to join.
        q_measured: Where the arm is (nq,).
        v_measured: Its velocity (nv,) [rad/s or m/s].
        robot: The robot.
        blend: Blend time T [s] over which q_d goes from q_m onto the trajectory.
        a_measured: Its acceleration (nv,) [rad/s² or m/s²]; ``None``: 0.
    """
    return JoinedReference(reference, q_measured, v_measured, robot, blend, a_measured)
