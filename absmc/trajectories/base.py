"""Joint coordinates and the base class of the trajectory references.

A trajectory is planned in *joint coordinates* θ ∈ ℝⁿᵛ, one per degree of freedom: the
angle of a revolute or continuous joint in [rad], the travel of a prismatic one in [m].
:class:`JointChart` maps them to Pinocchio's configurations q (nq,), where a continuous
joint stores (cos θ, sin θ) (docs/design.md §1), and back, unwrapping a continuous joint
so that consecutive points differ by less than π: the short way round, as ``pin.difference``
measures it. Every arm joint has one degree of freedom; spherical, planar or free-flyer
joints are not supported.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import ConfigurationError, NonFiniteError, ShapeError
from absmc.references import Reference

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike

    from absmc.robot import Robot

#: Joints whose configuration is (cos θ, sin θ) and whose tangent is dθ.
CIRCLE_JOINTS = frozenset({"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
                           "JointModelRevoluteUnboundedUnaligned"})
#: Joints whose configuration is θ itself (bounded revolute, prismatic).
LINE_JOINTS = frozenset({"JointModelRX", "JointModelRY", "JointModelRZ",
                         "JointModelRevoluteUnaligned", "JointModelPX", "JointModelPY",
                         "JointModelPZ", "JointModelPrismaticUnaligned"})
#: Of :data:`LINE_JOINTS`, those whose coordinate is a length in [m].
PRISMATIC_JOINTS = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ",
                              "JointModelPrismaticUnaligned"})


class JointChart:
    """Joint coordinates θ (nv,) ↔ configurations q (nq,), vectorised over rows.

    Args:
        nv: Number of joints (one degree of freedom each).
        q_index: Index in q of each joint's first coordinate (nv,).
        circle: Whether each joint is continuous, q = (cos θ, sin θ) (nv,).
        names: Joint names (nv,), for messages.
        prismatic: Whether each joint is prismatic (units m, m/s, N) (nv,).
    """

    def __init__(self, nv: int, q_index: ArrayLike, circle: ArrayLike, names: Iterable[str],
                 prismatic: ArrayLike) -> None:
        self.nv = int(nv)
        self.q_index = np.asarray(q_index, dtype=int)
        self.circle = np.asarray(circle, dtype=bool)
        self.names = tuple(names)
        self.prismatic = np.asarray(prismatic, dtype=bool)
        self.nq = self.nv + int(self.circle.sum())
        self._line_q = self.q_index[~self.circle]
        self._cos_q = self.q_index[self.circle]

    @classmethod
    def of(cls, robot: Robot | None, n: int | None = None) -> JointChart:
        """The chart of ``robot``'s controlled joints, or of ℝⁿ when ``robot`` is ``None``.

        Raises:
            ConfigurationError: A joint has more than one degree of freedom.
        """
        if robot is None:
            return cls(n, np.arange(n), np.zeros(n, bool), [f"joint {i + 1}" for i in range(n)],
                       np.zeros(n, bool))
        model = robot.model
        q_index, circle, names, prismatic = [], [], [], []
        for i in range(1, model.njoints):
            joint, kind = model.joints[i], model.joints[i].shortname()
            if joint.nv == 0:
                continue
            if kind not in CIRCLE_JOINTS | LINE_JOINTS:
                raise ConfigurationError(
                    f"joint {model.names[i]!r} is a {kind}: trajectories support joints of "
                    "one degree of freedom (revolute, continuous, prismatic) only")
            q_index.append(joint.idx_q)
            circle.append(kind in CIRCLE_JOINTS)
            names.append(model.names[i])
            prismatic.append(kind in PRISMATIC_JOINTS)
        return cls(len(names), q_index, circle, names, prismatic)

    def configs(self, theta: np.ndarray) -> np.ndarray:
        """Configurations q (N, nq) of joint coordinates θ (N, nv)."""
        theta = np.asarray(theta, dtype=float)
        q = np.empty(theta.shape[:-1] + (self.nq,))
        q[..., self._line_q] = theta[..., ~self.circle]
        q[..., self._cos_q] = np.cos(theta[..., self.circle])
        q[..., self._cos_q + 1] = np.sin(theta[..., self.circle])
        return q

    def angles(self, q: np.ndarray) -> np.ndarray:
        """Joint coordinates θ (N, nv) of configurations q (N, nq); continuous in (−π, π]."""
        q = np.asarray(q, dtype=float)
        theta = np.empty(q.shape[:-1] + (self.nv,))
        theta[..., ~self.circle] = q[..., self._line_q]
        theta[..., self.circle] = np.arctan2(q[..., self._cos_q + 1], q[..., self._cos_q])
        return theta

    def path_angles(self, q: np.ndarray) -> np.ndarray:
        """Joint coordinates θ (N, nv) along a path of configurations q (N, nq), unwrapped.

        A continuous joint starts at its angle in (−π, π] and then moves by
        q_k ⊖ q_{k−1} = atan2(c₀s₁ − s₀c₁, c₀c₁ + s₀s₁), Pinocchio's ``difference``:
        less than π in magnitude (exactly π goes the positive way), the short way round.
        """
        q = np.asarray(q, dtype=float)
        theta = self.angles(q)
        c, s = q[:, self._cos_q], q[:, self._cos_q + 1]
        steps = np.arctan2(c[:-1] * s[1:] - s[:-1] * c[1:], c[:-1] * c[1:] + s[:-1] * s[1:])
        theta[1:, self.circle] = theta[0, self.circle] + np.cumsum(steps, axis=0)
        return theta

    def integrate(self, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """The configurations q ⊕ dθ (N, nq), row by row: ``pin.integrate``, vectorised."""
        q = np.asarray(q, dtype=float)
        out = q.copy()
        out[..., self._line_q] += dtheta[..., ~self.circle]
        c, s = q[..., self._cos_q], q[..., self._cos_q + 1]
        cw, sw = np.cos(dtheta[..., self.circle]), np.sin(dtheta[..., self.circle])
        out[..., self._cos_q] = c * cw - s * sw
        out[..., self._cos_q + 1] = s * cw + c * sw
        return out

    def unit(self, j: int, derivative: int = 0) -> str:
        """Unit of joint j's coordinate (0), its derivatives (1–3) or its effort (−1)."""
        if derivative < 0:
            return "N" if self.prismatic[j] else "N·m"
        base = "m" if self.prismatic[j] else "rad"
        return base + ("", "/s", "/s²", "/s³")[derivative]


def config_check(robot, nq: int):
    """``robot.check_q``, or the same check of plain vectors of nq entries without a robot."""
    if robot is not None:
        return robot.check_q

    def check(x, what: str) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(x, dtype=float))
        if arr.shape != (nq,):
            raise ShapeError(f"{what}.shape={arr.shape} but the reference has {nq} coordinates")
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(f"{what} must be finite")
        return arr

    return check


def check_configs(positions, nq: int, what: str) -> np.ndarray:
    """``positions`` as a finite float array (K, nq), K ≥ 2.

    Raises:
        ShapeError: Not K ≥ 2 rows of nq numbers.
        NonFiniteError: A NaN or infinity.
    """
    arr = np.asarray(positions, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != nq or len(arr) < 2:
        raise ShapeError(f"{what}.shape={arr.shape}: expected (K, nq={nq}) with K ≥ 2 points")
    if not np.all(np.isfinite(arr)):
        k, i = np.argwhere(~np.isfinite(arr))[0]
        raise NonFiniteError(f"{what}[{k}, {i}] is {arr[k, i]}: points must be finite")
    return arr


class TrajectoryReference(Reference):
    """A reference that ends: it holds its last point after :attr:`duration`.

    Attributes:
        duration: Time [s] after which q_d holds its last point, q̇_d = q̈_d = 0.
        nq, nv: Sizes of the configurations and velocities it gives.
    """

    duration: float
    nq: int
    nv: int

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference sample (q_d (nq,), q̇_d (nv,), q̈_d (nv,)) at time t in [s]."""
        q, v, a = self.sample(np.array([float(t)]), self.nq, self.nv)
        return q[0], v[0], a[0]

    def _times(self, times, nq: int, nv: int) -> np.ndarray:
        """``times`` as a finite float vector, after checking the sizes asked for.

        Raises:
            ShapeError: nq, nv are not the reference's, or ``times`` is not 1-D.
            NonFiniteError: A time is NaN or infinite.
        """
        if (nq, nv) != (self.nq, self.nv):
            raise ShapeError(f"reference has nq={self.nq}, nv={self.nv}; expected nq={nq}, "
                             f"nv={nv}")
        t = np.asarray(times, dtype=float)
        if t.ndim != 1:
            raise ShapeError(f"times.shape={t.shape}: expected a vector of times [s]")
        if not np.all(np.isfinite(t)):
            raise NonFiniteError("sample times must be finite")
        return t

    @abstractmethod
    def sample(self, times: ArrayLike, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s]: q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv)."""


class CurveReference(TrajectoryReference):
    """A curve θ(t) in joint coordinates on [start, duration], held outside it.

    Subclasses set :attr:`chart`, :attr:`start_time`, :attr:`duration`, the end
    configurations :attr:`q_start` and :attr:`q_end`, and implement :meth:`_evaluate`.
    At t ≤ start q_d is ``q_start`` and at t ≥ duration ``q_end``, bit for bit; before
    the start and after the end q̇_d = q̈_d = 0.
    """

    chart: JointChart
    start_time: float = 0.0
    q_start: np.ndarray
    q_end: np.ndarray

    @property
    def nq(self) -> int:
        """Size of q_d."""
        return self.chart.nq

    @property
    def nv(self) -> int:
        """Size of q̇_d and q̈_d."""
        return self.chart.nv

    @abstractmethod
    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """θ, θ̇, θ̈ (N, nv) at times t (N,) within [start, duration]."""

    def sample(self, times: ArrayLike, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s], vectorised: q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv).

        Raises:
            ShapeError: nq, nv are not the reference's, or ``times`` is not 1-D.
            NonFiniteError: A time is NaN or infinite.
        """
        t = self._times(times, nq, nv)
        theta, v, a = self._evaluate(np.clip(t, self.start_time, self.duration))
        q = self.chart.configs(theta)
        q[t <= self.start_time] = self.q_start
        q[t >= self.duration] = self.q_end
        held = (t < self.start_time) | (t > self.duration)
        v[held] = 0.0
        a[held] = 0.0
        return q, v, a


def check_duration(value: float, what: str = "duration") -> float:
    """``value`` as a finite float > 0 [s], or a ConfigurationError."""
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)
            and value > 0):
        raise ConfigurationError(f"{what} = {value!r} must be a finite number > 0 [s]")
    return float(value)


class TrajectoryWarning(UserWarning):
    """A trajectory is taken otherwise than its numbers read.

    Its times shifted to start at 0, or a continuous joint turning the short way where the
    numbers ask for a step of π or more.
    """


#: Most samples of a time grid sized from a duration (:func:`grid_periods`): 2²⁴, 4.7 h at
#: 1 kHz (a run :func:`absmc.simulate` records takes at most 8 GiB: 4.1 h of a 6-joint arm).
MAX_GRID_SAMPLES = 2**24


def grid_periods(duration: float, dt: float) -> int:
    """K = ⌈duration / dt⌉, the periods of a grid t_k = k dt covering [0, duration], checked.

    Every time grid sized from a duration goes through here, so that no duration (a file's
    last time, a user's ``dt``) sizes an array without a bound.

    Args:
        duration: Length to cover [s], finite, ≥ 0.
        dt: Period [s], finite, > 0.

    Raises:
        ConfigurationError: A bad ``duration`` or ``dt``, or more than
            :data:`MAX_GRID_SAMPLES` samples.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigurationError(f"dt = {dt!r} must be a finite number > 0 [s]")
    if not (math.isfinite(duration) and duration >= 0):
        raise ConfigurationError(f"duration = {duration!r} must be a finite number ≥ 0 [s]")
    periods = duration / dt
    if periods >= MAX_GRID_SAMPLES:
        raise ConfigurationError(f"{duration:g} s every {dt:g} s is {periods:.3g} samples, over "
                                 f"the limit of {MAX_GRID_SAMPLES}: sample more coarsely (a "
                                 "larger dt) or a shorter trajectory")
    return int(math.ceil(periods - 1e-9))


def short_way_steps(chart: JointChart, theta: np.ndarray) -> list[tuple[int, int, float, int]]:
    """Where continuous joints are asked to turn by π or more between consecutive rows.

    A continuous joint goes from one point to the next the short way, by the step
    θ_k − θ_{k−1} wrapped into (−π, π] (:meth:`JointChart.path_angles`).

    Args:
        chart: The robot's joints.
        theta: Joint coordinates (N, nv) [rad or m], as a file or a command gives them.

    Returns:
        Per continuous joint asked so at least once: (first row k, joint j, the step it
        takes there [rad], how many rows are asked so), in joint order.
    """
    asked = np.diff(np.asarray(theta, dtype=float)[:, chart.circle], axis=0)
    taken = np.arctan2(np.sin(asked), np.cos(asked))
    off = np.abs(taken - asked) > 1e-9
    found = []
    for i, j in enumerate(np.flatnonzero(chart.circle)):
        rows = np.flatnonzero(off[:, i])
        if rows.size:
            found.append((int(rows[0]) + 1, int(j), float(taken[rows[0], i]), int(rows.size)))
    return found
