"""The safety layer's compiled state and what it reports (docs/design.md §8.5).

Its buffers (:class:`~absmc.compiled.layout.Buffers`): rows ``sv`` (SV_ROWS, nv), no
matrices, scalars ``ss``; the kernels are :mod:`absmc.safety.kernels`.
"""

from __future__ import annotations

import numpy as np

from absmc.compiled.layout import Buffers

# Safety rows ``sv`` (SV_ROWS, nv): effort limits [N·m] (inf: none), the largest change of τ
# in one period [N·m] (rate limit × h; inf: none), position limits per velocity coordinate
# and the guard's margin [rad] (±inf where a joint has none), the velocity guard [rad/s],
# the fault's damping gain [N·m·s/rad], the τ sent last, G at the last good measurement,
# and the interventions counted per joint: saturated, rate-limited, position-guarded, held.
(SV_EFFORT, SV_STEP, SV_LOWER, SV_UPPER, SV_MARGIN, SV_VMAX, SV_DAMPING, SV_LAST, SV_GRAV,
 SV_N_SAT, SV_N_RATE, SV_N_POS, SV_N_HOLD) = range(13)
SV_ROWS = SV_N_HOLD + 1
SV_MATS = 0
# Safety scalars ``ss``: whether the layer is on; the fault (0 none, else a FAULT_* cause),
# its joint and its sample; the sample count; the measurements held in a row, and how many
# may be. (The τ sent last exists from reset on: the torque the arm holds, §8.5.)
SS_ON, SS_FAULT, SS_FAULT_JOINT, SS_FAULT_SAMPLE, SS_COUNT, SS_HELD, SS_HOLD_MAX = range(7)
SS_SIZE = SS_HOLD_MAX + 1
#: Fault causes in ``ss[SS_FAULT]``.
FAULT_NONE, FAULT_POSITION, FAULT_VELOCITY, FAULT_MEASUREMENT, FAULT_LATE = range(5)
#: The interventions' counter rows, in the order of :data:`absmc.safety.INTERVENTIONS`.
COUNTER_ROWS = (SV_N_SAT, SV_N_RATE, SV_N_POS, SV_N_HOLD)


class SafetyState(Buffers):
    """The safety layer's compiled state for ``nv`` joints: ``sv`` rows, ``ss`` scalars.

    Off (every limit infinite, ``ss[SS_ON] = 0``) until :meth:`configure`.
    """

    def __init__(self, nv: int):
        super().__init__(nv, SV_ROWS, SV_MATS, SS_SIZE, "safety")
        self.sv[[SV_EFFORT, SV_STEP, SV_UPPER, SV_VMAX]] = np.inf
        self.sv[SV_LOWER] = -np.inf

    @property
    def sv(self) -> np.ndarray:
        """The rows (SV_ROWS, nv)."""
        return self.w

    @property
    def ss(self) -> np.ndarray:
        """The scalars (SS_SIZE,)."""
        return self.s

    def configure(self, *, effort, step, lower, upper, margin, vmax, damping,
                  hold_max: int) -> None:
        """Switch the layer on with these per-joint limits (nv,) (see the row comments)."""
        for row, values in ((SV_EFFORT, effort), (SV_STEP, step), (SV_LOWER, lower),
                            (SV_UPPER, upper), (SV_MARGIN, margin), (SV_VMAX, vmax),
                            (SV_DAMPING, damping)):
            self.sv[row] = values
        self.ss[SS_HOLD_MAX] = hold_max
        self.ss[SS_ON] = 1.0

    def reset(self, tau_start=None) -> None:
        """Start a run: no fault, counters at zero, the arm holding ``tau_start``.

        Args:
            tau_start: The torque (nv,) [N·m] the arm holds at the start, the one the rate
                limit starts from (docs/design.md §8.5), clipped to the effort limits; 0
                when ``None``.
        """
        self.sv[[SV_GRAV, *COUNTER_ROWS]] = 0.0
        start = 0.0 if tau_start is None else tau_start
        self.sv[SV_LAST] = np.clip(start, -self.sv[SV_EFFORT], self.sv[SV_EFFORT])
        self.ss[[SS_FAULT, SS_FAULT_JOINT, SS_FAULT_SAMPLE, SS_COUNT, SS_HELD]] = 0.0

    @property
    def on(self) -> bool:
        """Whether the layer is configured."""
        return bool(self.ss[SS_ON])

    def hold(self, bad_joint: int) -> bool:
        """Count a held measurement; fault (at ``bad_joint``) past ``hold_max`` in a row.

        Returns:
            Whether the layer is in its fault state (then the caller sends the fault
            torque, :func:`absmc.safety.kernels.safe_torque`; else the τ sent last).
        """
        sv, ss = self.sv, self.ss
        ss[SS_HELD] += 1.0
        sv[SV_N_HOLD] += 1.0
        if ss[SS_FAULT] == 0.0 and ss[SS_HELD] > ss[SS_HOLD_MAX]:
            ss[SS_FAULT], ss[SS_FAULT_JOINT] = FAULT_MEASUREMENT, bad_joint
            ss[SS_FAULT_SAMPLE] = ss[SS_COUNT]
        ss[SS_COUNT] += 1.0
        return ss[SS_FAULT] != 0.0

    @property
    def last(self) -> np.ndarray:
        """The τ sent last (nv,) [N·m] (a view)."""
        return self.sv[SV_LAST]

    def fault_at(self) -> tuple[int, int, int] | None:
        """(cause code, joint index, sample) of the fault since reset, or ``None``."""
        ss = self.ss
        if ss[SS_FAULT] == 0.0:
            return None
        return int(ss[SS_FAULT]), int(ss[SS_FAULT_JOINT]), int(ss[SS_FAULT_SAMPLE])

    def counts(self) -> tuple[np.ndarray, ...]:
        """The interventions per joint (nv,) of each kind of :data:`COUNTER_ROWS`."""
        return tuple(self.sv[row] for row in COUNTER_ROWS)
