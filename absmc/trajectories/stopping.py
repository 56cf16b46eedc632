"""A smooth stop to rest after a trajectory's last point (docs/design.md §11.3).

A trajectory that ends moving would, held at its last point, step q̇_d (and q̈_d) there:
a torque step of tens of N·m in one control period. :func:`stopped` appends the
minimum-jerk stop instead: from the end state (θ_N, θ̇_N, θ̈_N) to rest, every joint in the
same time T_s, chosen so that the stop's own deceleration and jerk stay within given limits.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import ConfigurationError
from absmc.trajectories.base import JointChart, TrajectoryReference, check_duration

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot

#: Default deceleration limit of the stop [rad/s² or m/s²] (the command line's move limit).
STOP_MAX_ACCELERATION = 2.0
#: Default jerk limit of the stop [rad/s³ or m/s³].
STOP_MAX_JERK = 20.0
#: Shortest stop [s] (50 control periods at 1 kHz), however slow the end.
STOP_MIN_DURATION = 0.05
#: An end with |θ̇_N| and |θ̈_N| at most this [rad/s, rad/s² or m/s, m/s²] is at rest.
REST_TOL = 1e-9


def stop_profile(tau: np.ndarray, v0: np.ndarray, a0: np.ndarray, duration: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset x, velocity and acceleration of the minimum-jerk stop at τ = t / T_s ∈ [0, 1].

    The quartic of docs/design.md eq. 11.5, from velocity v0 and acceleration a0 to rest:

    .. math::  x = v_0 T (τ − τ^3 + τ^4/2) + a_0 T^2 (τ^2/2 − 2τ^3/3 + τ^4/4)

    .. math::  \\dot x = v_0 (1 − τ)^2 (1 + 2τ) + a_0 T τ (1 − τ)^2,\\quad
               \\ddot x = −6 (v_0/T) τ (1 − τ) + a_0 (1 − τ)(1 − 3τ)

    so x(0) = 0, ẋ(0) = v0, ẍ(0) = a0, ẋ(1) = ẍ(1) = 0, and it comes to rest at
    x(1) = v0 T/2 + a0 T²/12.

    Args:
        tau: τ (N,).
        v0: θ̇_N (nv,) [rad/s or m/s].
        a0: θ̈_N (nv,) [rad/s² or m/s²].
        duration: T_s [s].

    Returns:
        x (N, nv) [rad or m], ẋ (N, nv), ẍ (N, nv).
    """
    tau = np.asarray(tau, dtype=float)[:, None]
    u, T = 1.0 - tau, duration
    x = (v0 * T * tau * (1.0 + tau * tau * (-1.0 + 0.5 * tau))
         + a0 * T * T * tau * tau * (0.5 + tau * (-2.0 / 3.0 + 0.25 * tau)))
    v = v0 * u * u * (1.0 + 2.0 * tau) + a0 * T * tau * u * u
    a = -6.0 * (v0 / T) * tau * u + a0 * u * (1.0 - 3.0 * tau)
    return x, v, a


def stop_duration(v0, a0, max_acceleration: float = STOP_MAX_ACCELERATION,
                  max_jerk: float = STOP_MAX_JERK,
                  min_duration: float = STOP_MIN_DURATION) -> float:
    """The stop time T_s [s] of docs/design.md eq. 11.6, common to all joints.

    The stop from velocity v0 alone has peak deceleration 1.5|v0|/T and peak jerk 6|v0|/T²;
    T_s is the least T ≥ ``min_duration`` that keeps both within the limits, shortened
    (not below ``min_duration``) to 3|v0|/|a0| for a joint already decelerating
    (a0 v0 < 0), so that no joint reverses. An end acceleration a0 adds at most |a0| to
    the acceleration and 4|a0|/T to the jerk: it is the trajectory's own, and
    :func:`absmc.feasibility.check` judges the torque it needs.

    Args:
        v0: θ̇_N (nv,) [rad/s or m/s].
        a0: θ̈_N (nv,) [rad/s² or m/s²].
        max_acceleration: [rad/s² or m/s²], > 0.
        max_jerk: [rad/s³ or m/s³], > 0.
        min_duration: [s], > 0.

    Raises:
        ConfigurationError: A limit or ``min_duration`` is not a finite number > 0.
    """
    amax = check_duration(max_acceleration, "max_acceleration")
    jmax = check_duration(max_jerk, "max_jerk")
    least = check_duration(min_duration, "min_duration")
    v0, a0 = np.asarray(v0, dtype=float), np.asarray(a0, dtype=float)
    speed = np.abs(v0)
    within = max(np.sqrt(6.0 * speed / jmax).max(initial=0.0),
                 (1.5 * speed / amax).max(initial=0.0))
    braking = v0 * a0 < 0
    no_reversal = (3.0 * speed[braking] / np.abs(a0[braking])).min(initial=math.inf)
    return float(max(least, min(within, no_reversal)))


class StoppedReference(TrajectoryReference):
    """A trajectory followed to its end, then brought smoothly to rest (docs/design.md §11.3).

    With t_N the trajectory's duration, (q_N, θ̇_N, θ̈_N) its state there and x the stop of
    :func:`stop_profile` over T_s = :func:`stop_duration`,

    .. math::  q_d(t) = q_N ⊕ x\\left(\\frac{t − t_N}{T_s}\\right),\\qquad t_N < t ≤ t_N + T_s

    and the trajectory itself up to t_N. q_d, q̇_d and q̈_d are continuous at t_N and at the
    end, :attr:`duration` = t_N + T_s, after which it holds its rest point :attr:`q_end`.

    Args:
        reference: The trajectory (a finite ``duration``).
        robot: The robot; ``None``: plain vectors.
        max_acceleration: Deceleration limit of the stop [rad/s² or m/s²].
        max_jerk: Jerk limit of the stop [rad/s³ or m/s³].
        min_duration: Shortest stop [s].

    Attributes:
        end_time: t_N [s].
        end_position, end_velocity, end_acceleration: q_N (nq,), θ̇_N and θ̈_N (nv,).
        stop_time: T_s [s].
        q_end: The rest point q_N ⊕ x(1) (nq,).

    Raises:
        ConfigurationError: The trajectory has no finite duration, or a bad limit.
    """

    def __init__(self, reference: TrajectoryReference, robot: Robot | None = None, *,
                 max_acceleration: float = STOP_MAX_ACCELERATION,
                 max_jerk: float = STOP_MAX_JERK, min_duration: float = STOP_MIN_DURATION
                 ) -> None:
        end = float(getattr(reference, "duration", math.inf))
        if not math.isfinite(end):
            raise ConfigurationError("a stop needs a trajectory with a finite duration")
        self.reference, self.robot = reference, robot
        self.nq, self.nv = reference.nq, reference.nv
        self.chart = JointChart.of(robot, self.nv)
        q, v, a = reference.sample(np.array([end]), self.nq, self.nv)
        self.end_position, self.end_velocity, self.end_acceleration = q[0], v[0], a[0]
        self.end_time = end
        self.stop_time = stop_duration(self.end_velocity, self.end_acceleration,
                                       max_acceleration, max_jerk, min_duration)
        self.duration = end + self.stop_time
        x, _, _ = self._profile(np.ones(1))
        self.q_end = self.chart.integrate(self.end_position[None], x)[0]

    def _profile(self, tau: np.ndarray):
        """x, ẋ, ẍ (N, nv) of the stop at τ (N,)."""
        return stop_profile(tau, self.end_velocity, self.end_acceleration, self.stop_time)

    def sample(self, times: ArrayLike, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s], vectorised: q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv).

        Raises:
            ShapeError: nq, nv are not the reference's, or ``times`` is not 1-D.
            NonFiniteError: A time is NaN or infinite.
        """
        t = self._times(times, nq, nv)
        q, v, a = (np.array(x, dtype=float) for x in
                   self.reference.sample(np.minimum(t, self.end_time), nq, nv))
        stopping = t > self.end_time
        tau = np.minimum((t[stopping] - self.end_time) / self.stop_time, 1.0)
        x, xd, xdd = self._profile(tau)
        q[stopping] = self.chart.integrate(np.tile(self.end_position, (len(x), 1)), x)
        v[stopping], a[stopping] = xd, xdd
        rest = t >= self.duration
        q[rest], v[rest], a[rest] = self.q_end, 0.0, 0.0
        return q, v, a


def stopped(reference: TrajectoryReference, robot: Robot | None = None, *,
            max_acceleration: float = STOP_MAX_ACCELERATION, max_jerk: float = STOP_MAX_JERK,
            min_duration: float = STOP_MIN_DURATION) -> TrajectoryReference:
    """``reference`` with a smooth stop to rest appended, if it ends moving.

    See :class:`StoppedReference` (docs/design.md §11.3).

    Returns:
        ``reference`` itself when it ends at rest (|θ̇_N|, |θ̈_N| ≤ :data:`REST_TOL`), else
        the :class:`StoppedReference`.

    Raises:
        ConfigurationError: The trajectory has no finite duration, or a bad limit.
    """
    stop = StoppedReference(reference, robot, max_acceleration=max_acceleration,
                            max_jerk=max_jerk, min_duration=min_duration)
    moving = np.concatenate([stop.end_velocity, stop.end_acceleration])
    return reference if np.abs(moving).max(initial=0.0) <= REST_TOL else stop
