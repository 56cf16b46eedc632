"""Timed waypoints: a C² spline through (t_i, q_i), its end conditions (docs/design.md §11.1)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import ConfigurationError, NonFiniteError, ShapeError
from absmc.trajectories.base import CurveReference, JointChart, check_configs

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot

#: scipy's end conditions that :class:`SplineReference` offers (docs/design.md §11.1); the
#: first is the default: derivatives from the data, nothing forced at the ends.
BOUNDARY_CONDITIONS = ("not-a-knot", "natural", "clamped")


class SplineReference(CurveReference):
    """A C² spline in joint coordinates through timed waypoints (t_i, q_i).

    The waypoints are taken to joint coordinates θ_i, continuous joints unwrapped so that
    consecutive waypoints differ by less than π (θ_i = θ_{i−1} + q_i ⊖ q_{i−1}, the short
    way round); q_d(t) is the configuration of θ(t).

    Without derivatives θ(t) is scipy's cubic spline (``CubicSpline``): C², through every
    waypoint, with end conditions (docs/design.md §11.1) ``"not-a-knot"`` (the default:
    θ⃛ continuous at t_1 and t_{N−1}, so the end derivatives follow the data),
    ``"natural"`` (θ̈ = 0 at t_0 and t_N) or ``"clamped"`` (θ̇ = 0 there: for data that
    really starts and ends at rest). With velocities and accelerations at the waypoints it
    is the piecewise quintic that matches θ, θ̇, θ̈ at each of them (scipy's
    ``BPoly.from_derivatives``), C² as well. Before t_0 the reference holds q_0, after t_N
    it holds q_N (q̇_d = q̈_d = 0; unless the ends are at rest q̇_d or q̈_d steps there:
    :func:`~absmc.trajectories.stopped` appends a smooth stop).

    Args:
        times: t_i [s], strictly increasing (N ≥ 2).
        positions: q_i (N, nq).
        robot: The robot (continuous joints, nq ≠ nv); ``None``: plain vectors.
        bc_type: ``"not-a-knot"``, ``"natural"`` or ``"clamped"`` (without derivatives
            only).
        velocities: θ̇_i (N, nv) [rad/s or m/s], with ``accelerations``; optional.
        accelerations: θ̈_i (N, nv) [rad/s² or m/s²], with ``velocities``; optional.

    Raises:
        ShapeError: Arrays of the wrong shape.
        NonFiniteError: A NaN or infinity.
        ConfigurationError: Times not strictly increasing, an unknown ``bc_type``, or only
            one of velocities and accelerations.
    """

    def __init__(self, times: ArrayLike, positions: ArrayLike, robot: Robot | None = None,
                 bc_type: str = "not-a-knot", *, velocities: ArrayLike | None = None,
                 accelerations: ArrayLike | None = None) -> None:
        from scipy.interpolate import BPoly, CubicSpline

        self.robot = robot
        positions = np.asarray(positions, dtype=float)
        self.chart = JointChart.of(robot, positions.shape[-1] if positions.ndim == 2 else 0)
        positions = check_configs(positions, self.chart.nq, "positions")
        self.times = _check_times(times, len(positions))
        if bc_type not in BOUNDARY_CONDITIONS:
            raise ConfigurationError(f"bc_type = {bc_type!r}: expected one of "
                                     f"{', '.join(BOUNDARY_CONDITIONS)}")
        if (velocities is None) != (accelerations is None):
            raise ConfigurationError("give both velocities and accelerations, or neither")
        self.bc_type = bc_type
        self.positions = positions.copy()
        self.q_start, self.q_end = positions[0].copy(), positions[-1].copy()
        self.start_time, self.duration = float(self.times[0]), float(self.times[-1])
        theta = self.chart.path_angles(positions)
        if velocities is None:
            self._spline = CubicSpline(self.times, theta, axis=0, bc_type=bc_type)
        else:
            v, a = (_check_rows(x, theta.shape, name) for x, name in
                    ((velocities, "velocities"), (accelerations, "accelerations")))
            self._spline = BPoly.from_derivatives(self.times, np.stack([theta, v, a], axis=1))
        self._d1, self._d2 = self._spline.derivative(1), self._spline.derivative(2)

    def _evaluate(self, t):
        """θ, θ̇, θ̈ (N, nv) of the spline at t (N,) in [t_0, t_N]."""
        return self._spline(t), self._d1(t), self._d2(t)


def _check_times(times, n: int) -> np.ndarray:
    """``times`` as n finite, strictly increasing floats [s]."""
    t = np.asarray(times, dtype=float)
    if t.shape != (n,):
        raise ShapeError(f"times.shape={t.shape} but there are {n} waypoints")
    if not np.all(np.isfinite(t)):
        raise NonFiniteError("waypoint times must be finite")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ConfigurationError(f"waypoint times must increase: times[{k}] = {t[k]:g} s "
                                 f"after times[{k - 1}] = {t[k - 1]:g} s")
    return t


def _check_rows(x, shape: tuple[int, int], what: str) -> np.ndarray:
    """``x`` as a finite float array of ``shape``."""
    arr = np.asarray(x, dtype=float)
    if arr.shape != shape:
        raise ShapeError(f"{what}.shape={arr.shape}: expected {shape} (waypoints, nv)")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{what} must be finite")
    return arr
