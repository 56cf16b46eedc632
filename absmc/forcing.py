"""The plant's disturbance over a simulation, with its time-only part sampled ahead.

A disturbance is evaluated at every RK4 stage: 4 × substeps times per control period.
The terms that depend on t alone (:attr:`Disturbance.time_only`: sinusoids, the smooth
random signal, constants, steps) are sampled here for a block of periods at once,
vectorised, at exactly the stage times the integrator uses (sinusoids by angle addition over
the grid of periods, :func:`absmc.disturbances.sines_on_grid`). Viscous friction (d = −k q̇)
is added in a compiled loop; only other terms that depend on the state are called at each
stage (docs/design.md §9).
"""

from __future__ import annotations

import math

import numpy as np

from absmc.disturbances import Disturbance, SumOfDisturbances, ViscousFriction
from absmc.errors import DivergenceError, ShapeError

#: Control periods sampled ahead at a time when the run's length is not known (or is longer
#: than :data:`WHOLE_RUN`).
BLOCK = 1000
#: Runs up to this many periods are sampled ahead whole, at the first period (a paced loop
#: then never stalls on a block).
WHOLE_RUN = 100_000


class Forcing:
    """d(t, q, q̇) at the samples and the RK4 stage times of a run.

    The stage times of period k, substep i are t_i, t_i + h_s/2 and t_i + h_s with
    t_i = t_k + i h_s (h_s = h / substeps) and t_k = k h, as
    :class:`absmc.plants.PinocchioPlant` uses them.

    Args:
        disturbance: The plant's disturbance.
        h: Control period in [s].
        substeps: RK4 steps per control period.
        joint_names: Names of the velocity coordinates (nv,), for errors.
        periods: The run's length in periods, when known: nothing past sample ``periods``
            is sampled ahead.
    """

    def __init__(self, disturbance: Disturbance, h: float, substeps: int,
                 joint_names: tuple[str, ...], periods: int | None = None):
        terms = (disturbance.terms if isinstance(disturbance, SumOfDisturbances)
                 else (disturbance,))
        nv = len(joint_names)
        self.timed = [d for d in terms if getattr(d, "time_only", False)]
        viscous = [d for d in terms if type(d) is ViscousFriction]  # a subclass may not be linear
        #: Σ k (nv,) of the viscous friction terms d = −k q̇ [N·m·s/rad].
        self.viscous = sum((np.broadcast_to(d.coefficient, (nv,)) for d in viscous),
                           np.zeros(nv))
        state = [d for d in terms if not getattr(d, "time_only", False) and d not in viscous]
        #: The other terms that depend on the state, or ``None``.
        self.state = (None if not state else state[0] if len(state) == 1
                      else SumOfDisturbances(*state))
        from absmc.compiled import kernels

        self._add = kernels.entry_point(kernels.add_forcing)
        self._zero = np.zeros(nv)
        self.h = h
        self.end = None if periods is None else int(periods) + 1
        self.hs = h / int(substeps)
        self.substeps = int(substeps)
        self.joint_names = joint_names
        self._first = 0
        self._block: np.ndarray | None = None

    def period(self, k: int) -> np.ndarray | None:
        """The time-only part at period k's stage times, (substeps, 3, nv); ``None`` if none."""
        if not self.timed:
            return None
        first, block = self.block(k)
        return block[k - first]

    def block(self, k: int) -> tuple[int, np.ndarray]:
        """The sampled block that holds period k: its first period and its time-only part.

        The part is (periods, substeps, 3, nv), C-contiguous, for periods first, first + 1, …
        (a compiled loop reads a run's periods from it, absmc/plants/pinocchio_loop.py). Only
        with a time-only term (:attr:`timed`).
        """
        if self._block is None or not 0 <= k - self._first < len(self._block):
            self._sample_block(k)
        return self._first, self._block

    @staticmethod
    def substep_mean(stages: np.ndarray) -> np.ndarray:
        """Simpson's mean (d(t) + 4 d(t + h_s/2) + d(t + h_s)) / 6 over a substep's stages.

        Args:
            stages: The time-only part at a substep's three stage times, axis −2 of length 3
                (a row of :meth:`period`, or many of them).
        """
        return (stages[..., 0, :] + 4.0 * stages[..., 1, :] + stages[..., 2, :]) / 6.0

    def run_ahead(self, periods: int) -> tuple[np.ndarray, np.ndarray]:
        """The time-only part of a whole run: at the samples, and held over each substep.

        Returns:
            d_t at samples 0…``periods`` (periods + 1, nv), and its :meth:`substep_mean`
            over each substep of periods 0…periods − 1 (periods, substeps, nv); zeros
            without a time-only term.
        """
        nv = len(self.joint_names)
        at = np.zeros((periods + 1, nv))
        mean = np.zeros((periods, self.substeps, nv))
        k = 0
        while self.timed and k <= periods:
            self.period(k)
            block = self._block[k - self._first:][:periods + 1 - k]
            n = len(block)
            at[k:k + n] = block[:, 0, 0]
            m = min(n, periods - k)
            mean[k:k + m] = self.substep_mean(block[:m])
            k += n
        return at, mean

    def at_sample(self, k: int, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """D at sample k (time t [s], state q, q̇): what the plant gets at the period's start.

        Raises:
            ShapeError: A state-dependent term does not return nv values.
            DivergenceError: d is not finite (names the time and joint).
        """
        timed = self.period(k)
        d = np.empty(len(self.joint_names))
        self._add(self._zero, self._zero if timed is None else timed[0, 0], self.viscous,
                  np.ascontiguousarray(v, dtype=float), d)
        if self.state is not None:
            other = np.asarray(self.state(t, q, v), dtype=float)
            if other.shape != d.shape:
                raise ShapeError(f"disturbance returned shape {other.shape} but the robot has "
                                 f"nv={d.size}")
            d += other
        # d·d is finite whenever d is (short of overflow, which the full check clears)
        if not math.isfinite(d.dot(d)) and not np.all(np.isfinite(d)):
            joint = int(np.flatnonzero(~np.isfinite(d))[0])
            raise DivergenceError(t, self.joint_names[joint], "disturbance is not finite")
        return d

    def load(self, out: np.ndarray, tau: np.ndarray, d_time: np.ndarray | None, t: float,
             q: np.ndarray, v: np.ndarray) -> None:
        """Out = τ + d(t, q, q̇) at an RK4 stage; ``d_time`` is the time-only part there."""
        self._add(tau, self._zero if d_time is None else d_time, self.viscous, v, out)
        if self.state is not None:
            out += self.state(t, q, v)

    def _sample_block(self, k: int) -> None:
        nv = len(self.joint_names)
        block = self.end if self.end is not None and self.end <= WHOLE_RUN else BLOCK
        end = k + block if self.end is None else min(k + block, self.end)
        t_k = self.h * np.arange(k, end)
        hs = self.hs
        t_i = t_k[:, None] + (np.arange(self.substeps) * hs)[None, :]
        stage_times = np.stack([t_i, t_i + 0.5 * hs, t_i + hs], axis=2).ravel()
        # the stages' offsets in a period, for terms that sample a grid of periods at once
        offsets = ((np.arange(self.substeps) * hs)[:, None]
                   + np.array([0.0, 0.5 * hs, hs])[None, :]).ravel()
        d = np.zeros((stage_times.size, nv))
        for term in self.timed:
            try:
                if hasattr(term, "sample_grid"):
                    part = term.sample_grid(self.h, k, len(t_k), offsets, nv).reshape(d.shape)
                else:
                    part = np.asarray(term.sample(stage_times, nv), dtype=float)
            except ValueError as exc:  # e.g. per-joint values of another length
                raise ShapeError(f"{type(term).__name__} cannot give the robot's nv={nv} "
                                 f"values per sample: {exc}") from None
            if part.shape != d.shape:
                raise ShapeError(f"{type(term).__name__}.sample returned shape {part.shape}, "
                                 f"expected {d.shape}")
            d += part
        bad = ~np.isfinite(d)
        if bad.any():
            row, joint = np.argwhere(bad)[0]
            raise DivergenceError(float(stage_times[row]), self.joint_names[joint],
                                  "disturbance is not finite")
        self._block = d.reshape(len(t_k), self.substeps, 3, nv)
        self._first = k
