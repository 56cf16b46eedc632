"""Time-optimal jerk-limited moves through waypoints, computed by ruckig.

ruckig's Community version (the PyPI package) computes offline, for all joints at once and
time-synchronised, the time-optimal move from one state to one target state under per-joint
velocity, acceleration and jerk limits. Intermediate waypoints in one calculation
(``InputParameter.intermediate_positions``) need Ruckig Pro or its cloud API, so
:class:`RuckigMove` chains one rest-to-rest segment per pair of consecutive waypoints: the
arm stops at every waypoint (q̇ = q̈ = 0 there). Each segment is a sequence of phases of
constant jerk, evaluated here in closed form.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import ConfigurationError
from absmc.trajectories.base import CurveReference, JointChart, check_configs, check_duration

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


def _limit(value, chart: JointChart, what: str, derivative: int) -> np.ndarray:
    """A per-joint limit (nv,) > 0 and finite from a scalar or a vector."""
    nv = chart.nv
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (nv,)).copy()
    except ValueError:
        raise ConfigurationError(f"{what} must be a scalar or have nv={nv} entries") from None
    bad = ~(np.isfinite(arr) & (arr > 0))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ConfigurationError(f"{what} of joint {chart.names[j]!r} is {float(arr[j])!r}: a "
                                 f"limit must be a finite number > 0 "
                                 f"[{chart.unit(j, derivative)}]")
    return arr


class RuckigMove(CurveReference):
    """Time-optimal, jerk-limited moves through waypoints, at rest at each one (ruckig).

    Segment k goes from waypoint k to waypoint k + 1, starting and ending at rest, in the
    shortest time with |θ̇_i| ≤ v_max,i, |θ̈_i| ≤ a_max,i and |dθ̈_i/dt| ≤ j_max,i for every
    joint i, all joints arriving together; each segment's duration is a whole number of
    control periods ``dt``, so every waypoint is reached at a control sample. Continuous
    joints move the short way (less than π) between consecutive waypoints. The move holds
    the last waypoint after :attr:`duration`.

    Args:
        waypoints: Configurations (K, nq), K ≥ 2; the first is the start.
        robot: The robot.
        max_velocity: v_max [rad/s or m/s], scalar or (nv,); the URDF's velocity limits
            by default.
        max_acceleration: a_max [rad/s² or m/s²], scalar or (nv,).
        max_jerk: j_max [rad/s³ or m/s³], scalar or (nv,).
        dt: Control period [s] to which segment durations are rounded up.

    Attributes:
        arrival_times: Time [s] at which each waypoint is reached (K,).
        max_velocity, max_acceleration, max_jerk: The limits used (nv,).

    Raises:
        ShapeError: ``waypoints`` is not (K ≥ 2, nq).
        NonFiniteError: A waypoint is not finite.
        ConfigurationError: A limit is not a finite number > 0 (a URDF without a velocity
            limit needs ``max_velocity``), ``dt`` is not > 0, or ruckig finds no move.
    """

    def __init__(self, waypoints: ArrayLike, robot: Robot, *,
                 max_velocity: ArrayLike | None = None, max_acceleration: ArrayLike,
                 max_jerk: ArrayLike, dt: float = 1e-3) -> None:
        from ruckig import (
            DurationDiscretization,
            InputParameter,
            Result,
            Ruckig,
            RuckigError,
            Trajectory,
        )

        self.robot = robot
        self.chart = JointChart.of(robot)
        nv = self.chart.nv
        points = check_configs(waypoints, self.chart.nq, "waypoints")
        self.q_start, self.q_end = points[0].copy(), points[-1].copy()
        dt = check_duration(dt, "dt")
        if max_velocity is None:
            self.max_velocity = _limit(robot.velocity_limit, self.chart, "the URDF's velocity "
                                       "limit (give max_velocity)", 1)
        else:
            self.max_velocity = _limit(max_velocity, self.chart, "max_velocity", 1)
        self.max_acceleration = _limit(max_acceleration, self.chart, "max_acceleration", 2)
        self.max_jerk = _limit(max_jerk, self.chart, "max_jerk", 3)
        theta = self.chart.path_angles(points)

        otg = Ruckig(nv, dt)
        starts, tables = [], ([], [], [], [])  # per segment, (nv, 8) each
        start = 0.0
        arrivals = [0.0]
        for k in range(len(theta) - 1):
            inp = InputParameter(nv)
            inp.current_position, inp.target_position = theta[k].tolist(), theta[k + 1].tolist()
            inp.current_velocity = inp.current_acceleration = [0.0] * nv
            inp.target_velocity = inp.target_acceleration = [0.0] * nv
            inp.max_velocity = self.max_velocity.tolist()
            inp.max_acceleration = self.max_acceleration.tolist()
            inp.max_jerk = self.max_jerk.tolist()
            inp.duration_discretization = DurationDiscretization.Discrete
            traj = Trajectory(nv)
            try:
                result = otg.calculate(inp, traj)
            except RuckigError as exc:
                raise ConfigurationError(f"ruckig cannot plan segment {k} (waypoint {k} to "
                                         f"{k + 1}): {exc}".strip()) from None
            if result not in (Result.Working, Result.Finished):
                raise ConfigurationError(f"ruckig cannot plan segment {k} (waypoint {k} to "
                                         f"{k + 1}): {result}")
            # Each joint's 7 phases of constant jerk, then its final state at rest.
            profiles = traj.profiles[0]
            starts.append(start + np.array([np.concatenate([[0.0], np.cumsum(p.t)])
                                            for p in profiles]))
            for table, name in zip(tables[:3], ("p", "v", "a"), strict=True):
                table.append(np.array([getattr(p, name) for p in profiles]))
            tables[3].append(np.array([[*p.j, 0.0] for p in profiles]))
            start += traj.duration
            arrivals.append(start)
        self.arrival_times = np.array(arrivals)
        self.duration = float(start)
        #: Per joint, the start time of each phase and θ, θ̇, θ̈, jerk at it (nv, 8 (K − 1)).
        self._t0 = np.concatenate(starts, axis=1)
        self._p, self._v, self._a, self._j = (np.concatenate(x, axis=1) for x in tables)

    def _phases(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per joint, the phase index of each time and the time into it, both (nv, N)."""
        idx = np.empty((self.nv, t.size), dtype=int)
        for i in range(self.nv):
            idx[i] = np.searchsorted(self._t0[i], t, side="right") - 1
        idx = np.clip(idx, 0, self._t0.shape[1] - 1)
        return idx, t[None, :] - np.take_along_axis(self._t0, idx, axis=1)

    def _evaluate(self, t):
        """θ, θ̇, θ̈ (N, nv) at t (N,): p + v τ + a τ²/2 + j τ³/6 in the current phase."""
        idx, tau = self._phases(t)
        p, v, a, j = (np.take_along_axis(x, idx, axis=1) for x in
                      (self._p, self._v, self._a, self._j))
        theta = p + tau * (v + tau * (a / 2 + tau * j / 6))
        vel = v + tau * (a + tau * j / 2)
        acc = a + tau * j
        return theta.T, vel.T, acc.T

    def jerk(self, times: ArrayLike) -> np.ndarray:
        """dθ̈/dt (N, nv) at ``times`` [s] (0 outside the move), in [rad/s³ or m/s³]."""
        t = self._times(times, self.nq, self.nv)
        idx, _ = self._phases(np.clip(t, 0.0, self.duration))
        out = np.take_along_axis(self._j, idx, axis=1).T.copy()
        out[(t < 0.0) | (t >= self.duration)] = 0.0
        return out
