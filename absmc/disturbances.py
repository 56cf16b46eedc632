"""Disturbances d(t, q, q̇) acting on the plant: M q̈ + C q̇ + G = τ + d (docs/design.md §1, §5).

Each is a small object called as ``d(t, q, v)`` that returns an (nv,) array in [N·m];
``+`` composes them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import ConfigurationError, NonFiniteError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


def _finite(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"disturbance {name} = {value!r} must be finite")
    return arr


class Disturbance(ABC):
    """A joint-space disturbance d(t, q, q̇) in [N·m]."""

    #: Whether d depends on t alone (not on q, q̇); then :meth:`sample` gives it ahead.
    time_only: bool = False

    @abstractmethod
    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """D at time t [s] and state (q, q̇): an array shaped like v."""

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """D at each of ``times`` [s] (N,) as an (N, nv) array, for a time-only disturbance.

        One call per time here; the time-only disturbances of this module vectorise it.
        The simulator samples ahead this way (docs/design.md §8).
        """
        if not self.time_only:
            raise ConfigurationError(f"{type(self).__name__} depends on the state: call it")
        v = np.zeros(nv)
        return np.array([self(t, None, v) for t in np.asarray(times, dtype=float).tolist()]
                        ).reshape(len(times), nv)

    def __add__(self, other: Disturbance) -> Disturbance:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return SumOfDisturbances(self, other)


class SumOfDisturbances(Disturbance):
    """d = d_1 + d_2 + ..."""

    def __init__(self, *terms: Disturbance) -> None:
        self.terms: tuple[Disturbance, ...] = ()
        for term in terms:
            self.terms += term.terms if isinstance(term, SumOfDisturbances) else (term,)

    @property
    def time_only(self) -> bool:
        """Whether every term depends on t alone."""
        return all(term.time_only for term in self.terms)

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """Sum of the terms' samples."""
        out = np.zeros((len(times), nv))
        for term in self.terms:
            out += term.sample(times, nv)
        return out

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Sum of the terms."""
        if not self.terms:
            return np.zeros(np.shape(v))
        out = self.terms[0](t, q, v)
        for term in self.terms[1:]:
            out = out + term(t, q, v)
        return out


class ViscousFriction(Disturbance):
    """d = −k q̇ (paper §4: k = diag(1.5, 1.5)), k scalar or (nv,) in [N·m·s/rad]."""

    def __init__(self, coefficient: ArrayLike) -> None:
        self.coefficient = _finite("coefficient", coefficient)
        self._minus_k = -self.coefficient

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """−k q̇."""
        return self._minus_k * v


class SinusoidDisturbance(Disturbance):
    """d = a sin(ω t + φ): a [N·m], ω [rad/s], φ [rad]; each scalar or (nv,)."""

    time_only = True

    def __init__(self, amplitude: ArrayLike, omega: ArrayLike, phase: ArrayLike = 0.0) -> None:
        self.amplitude = _finite("amplitude", amplitude)
        self.omega = _finite("omega", omega)
        self.phase = _finite("phase", phase)

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """A sin(ω t + φ) at each time, vectorised."""
        arg = self.omega * np.asarray(times, dtype=float)[:, None] + self.phase
        return np.broadcast_to(self.amplitude * np.sin(arg), (len(times), nv)).copy()

    def sample_grid(self, step: float, k0: int, n: int, offsets: np.ndarray,
                    nv: int) -> np.ndarray:
        """A sin(ω t + φ) at t = k·step + δ_m, k0 ≤ k < k0 + n (:func:`sines_on_grid`)."""
        return sines_on_grid(self.amplitude, self.omega, self.phase, step, k0, n, offsets, nv)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A sin(ω t + φ)."""
        value = self.amplitude * np.sin(self.omega * t + self.phase)
        return value if value.shape == np.shape(v) else np.broadcast_to(value, np.shape(v)).copy()


def sines_on_grid(amplitudes: ArrayLike, omegas: ArrayLike, phases: ArrayLike, step: float,
                  k0: int, n: int, offsets: np.ndarray, nv: int) -> np.ndarray:
    """Σ_i a_i sin(ω_i t + φ_i) per joint at t = k·step + δ_m, k0 ≤ k < k0 + n: (n, m, nv).

    The times of a simulation's stages lie on such a grid (k the period, δ the stage's
    offset in it). By angle addition, sin(ω t + φ) = Im(e^{i(ω t_a + φ)} e^{iω(t − t_a)}) with
    t_a = GRID_ANCHOR·⌊k / GRID_ANCHOR⌋·step the anchor below k: one phasor per anchor and
    one per distance from it, their products summed over the terms. Equal to the direct
    evaluation to about 1e-14 of a (tests/test_forcing.py), for a hundredth of its sines;
    the anchors are fixed in time, so a value does not depend on k0 or n.

    Args:
        amplitudes: a (terms, nv) [N·m], or a scalar or (nv,) for one term.
        omegas: ω, as ``amplitudes`` [rad/s].
        phases: φ, as ``amplitudes`` [rad].
        step: The grid's spacing [s] (the control period).
        k0: The first grid index.
        n: The number of grid indices.
        offsets: δ (m,) [s].
        nv: Number of joints.
    """
    rows = [np.asarray(x, dtype=float) for x in (amplitudes, omegas, phases)]
    a, w, phi = np.broadcast_arrays(*(x if x.ndim == 2 else np.broadcast_to(x, (nv,))[None, :]
                                      for x in rows))
    first, last = k0 // GRID_ANCHOR, (k0 + n - 1) // GRID_ANCHOR
    t_anchor = (GRID_ANCHOR * step) * np.arange(first, last + 1)
    # A[q, i, j] = a e^{i(ω t_q + φ)}; B[r, m, i, j] = e^{iω(r·step + δ_m)}
    A = a * np.exp(1j * (w * t_anchor[:, None, None] + phi))
    shift = (step * np.arange(GRID_ANCHOR))[:, None] + np.asarray(offsets, dtype=float)[None, :]
    B = np.exp(1j * w * shift[:, :, None, None])
    # Im(A B) summed over the terms: per joint, [Re A | Im A] @ [Im B ; Re B] (real BLAS)
    left = np.ascontiguousarray(np.concatenate([A.real, A.imag], axis=1).transpose(2, 0, 1))
    right = np.concatenate([B.imag, B.real], axis=2)  # (r, m, 2 terms, nv)
    right = np.ascontiguousarray(right.reshape(-1, right.shape[2], nv).transpose(2, 1, 0))
    out = np.matmul(left, right).transpose(1, 2, 0)  # (anchors, r·m, nv)
    skip = k0 - first * GRID_ANCHOR
    return out.reshape(-1, shift.shape[1], nv)[skip:skip + n]


#: Grid points between two anchors of :func:`sines_on_grid`.
GRID_ANCHOR = 64


class ConstantDisturbance(Disturbance):
    """d = d0, scalar or (nv,) in [N·m]."""

    time_only = True

    def __init__(self, value: ArrayLike) -> None:
        self.value = _finite("value", value)

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """D0 at each time."""
        return np.broadcast_to(self.value, (len(times), nv)).astype(float)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """d0."""
        return np.broadcast_to(self.value, np.shape(v)).astype(float)


class StepDisturbance(Disturbance):
    """d = d0 for t ≥ t0, 0 before; d0 scalar or (nv,) in [N·m], t0 in [s]."""

    time_only = True

    def __init__(self, value: ArrayLike, t0: float) -> None:
        self.value = _finite("value", value)
        self.t0 = float(_finite("t0", t0))

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """D0 at the times ≥ t0, 0 before."""
        on = np.asarray(times, dtype=float)[:, None] >= self.t0
        return np.where(on, np.broadcast_to(self.value, (len(times), nv)), 0.0)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """d0 after t0."""
        return np.broadcast_to(self.value if t >= self.t0 else 0.0 * self.value,
                               np.shape(v)).astype(float)


class SmoothRandomDisturbance(Disturbance):
    """A seeded smooth random signal (docs/design.md §5).

    On each joint, the sum of n sinusoids with amplitudes uniform in [a_lo, a_hi]
    [N·m], frequencies uniform in [ω_lo, ω_hi] [rad/s] and phases uniform in [0, 2π).

    Args:
        nv: Number of joints; each draws its own sinusoids.
        seed: Seed of the NumPy generator that draws them.
        n_terms: Number of sinusoids per joint.
        amplitude: (a_lo, a_hi) in [N·m].
        omega: (ω_lo, ω_hi) in [rad/s].
        scale: Per-joint factor (nv,) or scalar on the drawn amplitudes.
    """

    def __init__(self, nv: int, seed: int = 0, n_terms: int = 5,
                 amplitude: tuple[float, float] = (0.0, 0.2),
                 omega: tuple[float, float] = (0.5, 5.0), scale: ArrayLike = 1.0) -> None:
        if nv < 1 or n_terms < 1:
            raise ConfigurationError(f"need nv ≥ 1 and n_terms ≥ 1, got {nv}, {n_terms}")
        amplitude, omega = _finite("amplitude", amplitude), _finite("omega", omega)
        rng = np.random.default_rng(seed)
        self.seed = seed
        self.amplitudes = rng.uniform(*amplitude, size=(n_terms, nv)) * _finite("scale", scale)
        self.omegas = rng.uniform(*omega, size=(n_terms, nv))
        self.phases = rng.uniform(0.0, 2 * np.pi, size=(n_terms, nv))

    time_only = True

    def sample(self, times: np.ndarray, nv: int) -> np.ndarray:
        """Σ a_i sin(ω_i t + φ_i) per joint at each time, vectorised."""
        arg = self.omegas * np.asarray(times, dtype=float)[:, None, None] + self.phases
        return (self.amplitudes * np.sin(arg)).sum(axis=1)

    def sample_grid(self, step: float, k0: int, n: int, offsets: np.ndarray,
                    nv: int) -> np.ndarray:
        """Σ a_i sin(ω_i t + φ_i) at t = k·step + δ_m, k0 ≤ k < k0 + n (:func:`sines_on_grid`)."""
        return sines_on_grid(self.amplitudes, self.omegas, self.phases, step, k0, n, offsets,
                             nv)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Σ a_i sin(ω_i t + φ_i) per joint."""
        return (self.amplitudes * np.sin(self.omegas * t + self.phases)).sum(axis=0)


def paper_disturbance(seed: int = 0, nv: int = 2, scale: ArrayLike = 1.0) -> Disturbance:
    """docs/design.md §5: d = −1.5 q̇ + 2 sin(t) + w(t) on each joint, w seeded smooth random.

    Args:
        seed: Seed of w.
        nv: Number of joints.
        scale: Multiplies the torque amplitudes (2 N·m and w's 0.2 N·m) and the friction;
            scalar or per joint (nv,).
    """
    scale = np.broadcast_to(_finite("scale", scale), (nv,)).copy()
    return (ViscousFriction(1.5 * scale) + SinusoidDisturbance(2.0 * scale, 1.0)
            + SmoothRandomDisturbance(nv, seed, scale=scale))
