"""Reference trajectories: q_d(t) with its derivatives q̇_d(t), q̈_d(t)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import NonFiniteError, ShapeError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot


class Reference(ABC):
    """A reference trajectory; ``ref(t)`` gives (q_d (nq,), q̇_d (nv,), q̈_d (nv,))."""

    @abstractmethod
    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference sample at time t in [s]."""

    def sample(self, times: np.ndarray, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s] as arrays q_d (N, nq), q̇_d (N, nv), q̈_d (N, nv).

        One call of the reference per time here; subclasses vectorise where they can.

        Raises:
            ShapeError: A sample does not have nq, nv, nv entries.
        """
        out = (np.empty((len(times), nq)), np.empty((len(times), nv)),
               np.empty((len(times), nv)))
        for k, t in enumerate(np.asarray(times, dtype=float).tolist()):
            for rows, x, name in zip(out, self(t), ("q_d", "v_d", "a_d"), strict=True):
                x = np.asarray(x, dtype=float)
                if x.shape != rows.shape[1:]:
                    raise ShapeError(f"reference {name}.shape={x.shape} at t = {t:g} s but "
                                     f"the robot needs {rows.shape[1:]}")
                rows[k] = x
        return out


class SinusoidReference(Reference):
    """Per-joint sinusoids about a centre configuration.

    .. math::  q_d(t) = q_c ⊕ A \\sin(ω t + φ),\\quad
               \\dot q_d = A ω \\cos(ω t + φ),\\quad \\ddot q_d = −A ω^2 \\sin(ω t + φ)

    Args:
        amplitude: A (nv,) or scalar in [rad] or [m].
        omega: ω, scalar or (nv,), in [rad/s].
        center: q_c (nq,); when ``None``, zeros (then nq = nv = len(amplitude)), or the
            robot's neutral configuration when ``robot`` is given.
        phase: φ, scalar or (nv,), in [rad].
        robot: Needed when nq ≠ nv: q_c ⊕ · is then ``pin.integrate``.
    """

    def __init__(self, amplitude: ArrayLike, omega: ArrayLike, center: ArrayLike | None = None,
                 phase: ArrayLike = 0.0, robot: Robot | None = None) -> None:
        self.amplitude = np.atleast_1d(np.asarray(amplitude, dtype=float))
        n = self.amplitude.size if robot is None else robot.nv
        try:
            self.amplitude = np.broadcast_to(self.amplitude, (n,)).copy()
            self.omega = np.broadcast_to(np.asarray(omega, dtype=float), (n,)).copy()
            self.phase = np.broadcast_to(np.asarray(phase, dtype=float), (n,)).copy()
        except ValueError:
            raise ShapeError(f"amplitude, omega and phase must be scalars or have nv={n} "
                             "entries") from None
        if center is None:
            center = np.zeros(n) if robot is None else robot.neutral()
        self.center = np.asarray(center, dtype=float)
        self.robot = robot
        for name in ("amplitude", "omega", "phase", "center"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise NonFiniteError(f"reference {name} must be finite")
        nq = n if robot is None else robot.nq
        if self.center.shape != (nq,):
            raise ShapeError(f"center.shape={self.center.shape} but the reference has nq={nq}")

    @property
    def velocity_amplitude(self) -> np.ndarray:
        """A ω (nv,) in [rad/s]."""
        return np.abs(self.amplitude * self.omega)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference sample at time t in [s]."""
        arg = self.omega * t + self.phase
        offset = self.amplitude * np.sin(arg)
        q_d = self.center + offset if self.robot is None else self.robot.integrate(
            self.center, offset)
        return q_d, self.amplitude * self.omega * np.cos(arg), -self.amplitude * self.omega**2 * (
            np.sin(arg))


    def sample(self, times: np.ndarray, nq: int, nv: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples at ``times`` [s], vectorised on a vector space.

        The arithmetic is :meth:`__call__`'s, so each row equals that sample bit for bit.
        """
        if self.robot is not None and not self.robot.is_vector_space:
            return super().sample(times, nq, nv)
        if self.center.shape != (nq,) or self.amplitude.shape != (nv,):
            raise ShapeError(f"reference has nq={self.center.size}, nv={self.amplitude.size}; "
                             f"expected nq={nq}, nv={nv}")
        arg = self.omega * np.asarray(times, dtype=float)[:, None] + self.phase
        q_d = self.center + self.amplitude * np.sin(arg)
        return q_d, self.amplitude * self.omega * np.cos(arg), -self.amplitude * self.omega**2 * (
            np.sin(arg))


class FunctionReference(Reference):
    """A user-given q_d(t) with its derivatives, each a callable of t in [s]."""

    def __init__(self, q_d: Callable[[float], np.ndarray], v_d: Callable[[float], np.ndarray],
                 a_d: Callable[[float], np.ndarray]) -> None:
        self._f = (q_d, v_d, a_d)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference sample at time t in [s]."""
        return tuple(np.asarray(f(t), dtype=float) for f in self._f)


def paper_reference() -> SinusoidReference:
    """q_d1 = q_d2 = 0.2 sin(0.35 π t) [rad] (paper §4, docs/design.md §5)."""
    return SinusoidReference(amplitude=[0.2, 0.2], omega=0.35 * np.pi)
