"""Joining a trajectory from the measured state: no step in q_d at t = 0."""

from __future__ import annotations

import math

import numpy as np

from absmc.references import Reference
from absmc.trajectories.base import JointChart, TrajectoryReference, check_duration


def blend_profile(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """The quintic Hermite bases H0, H1 at τ ∈ [0, 1] and their first two derivatives.

    .. math::  H_0 = 1 − 10τ^3 + 15τ^4 − 6τ^5,\\qquad H_1 = τ − 6τ^3 + 8τ^4 − 3τ^5

    H0(0) = 1, H1'(0) = 1, every other value and first and second derivative at 0 and 1
    is 0.

    Returns:
        H0, H0', H0'', H1, H1', H1'' (derivatives with respect to τ).
    """
    tau = np.asarray(tau, dtype=float)
    t2 = tau * tau
    return (1.0 - t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau)),
            -30.0 * t2 * (1.0 - tau) ** 2,
            -60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
            tau * (1.0 + t2 * (-6.0 + tau * (8.0 - 3.0 * tau))),
            1.0 + t2 * (-18.0 + tau * (32.0 - 15.0 * tau)),
            tau * (-36.0 + tau * (96.0 - 60.0 * tau)))


class JoinedReference(TrajectoryReference):
    """A reference that starts at the measured state and blends into another one.

    With r(t) the trajectory, T the blend time, w₀ = q_m ⊖ q_r(0) and w₁ = q̇_m − q̇_r(0),

    .. math::  q_d(t) = q_r(t) ⊕ w(t),\\qquad w(t) = w_0 H_0(t/T) + T w_1 H_1(t/T)

    for 0 ≤ t < T (:func:`blend_profile`) and q_d = q_r after T. So q_d(0) = q_m,
    q̇_d(0) = q̇_m, q̈_d(0) = q̈_r(0), and q_d, q̇_d, q̈_d are continuous at T. After
    :attr:`duration` (the trajectory's, or T if longer) it holds its last point; a
    reference without a ``duration`` never ends.

    Args:
        reference: The trajectory r.
        q_measured: q_m (nq,), where the arm is.
        v_measured: q̇_m (nv,) [rad/s or m/s].
        robot: The robot.
        blend: T [s], > 0.

    Raises:
        ShapeError: q_m, q̇_m or the trajectory's samples have the wrong size.
        NonFiniteError: q_m or q̇_m is not finite.
        ConfigurationError: ``blend`` is not a finite number > 0.
    """

    def __init__(self, reference: Reference, q_measured, v_measured, robot, blend: float = 0.5):
        self.reference = reference
        self.robot = robot
        self.chart = JointChart.of(robot)
        self.nq, self.nv = robot.nq, robot.nv
        self.blend = check_duration(blend, "blend")
        self.duration = max(float(getattr(reference, "duration", math.inf)), self.blend)
        self.q_measured = robot.check_q(q_measured, "q_measured").copy()
        self.v_measured = robot.check_v(v_measured, "v_measured").copy()
        q0, v0, _ = reference.sample(np.zeros(1), self.nq, self.nv)
        self.w0 = robot.difference(q0[0], self.q_measured)
        self.w1 = self.v_measured - v0[0]

    def sample(self, times, nq: int, nv: int):
        """The samples at ``times`` [s], vectorised: q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv).

        Times before 0 give q_m at rest.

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
        h0, dh0, ddh0, h1, dh1, ddh1 = (x[:, None] for x in blend_profile(t[inside] / T))
        q = np.array(q, dtype=float)
        q[inside] = self.chart.integrate(q[inside], self.w0 * h0 + T * self.w1 * h1)
        v[inside] += self.w0 * dh0 / T + self.w1 * dh1
        a[inside] += self.w0 * ddh0 / T**2 + self.w1 * ddh1 / T
        q[t <= 0.0] = self.q_measured
        v[t == 0.0] = self.v_measured
        before = t < 0.0
        v[before] = 0.0
        a[before] = 0.0
        return q, v, a


def joined(reference: Reference, q_measured, v_measured, robot, blend: float = 0.5
           ) -> JoinedReference:
    """``reference`` started from the measured state (q_m, q̇_m): see :class:`JoinedReference`.

    Args:
        reference: The trajectory to join.
        q_measured: Where the arm is (nq,).
        v_measured: Its velocity (nv,) [rad/s or m/s].
        robot: The robot.
        blend: Blend time T [s] over which q_d goes from q_m onto the trajectory.
    """
    return JoinedReference(reference, q_measured, v_measured, robot, blend)
