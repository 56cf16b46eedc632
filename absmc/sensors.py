"""What the controller measures: sensor noise, encoder quantisation and delay.

The default (:data:`IDEAL`) is the paper's clean case: the controller reads the plant's
exact state at each sample. A :class:`Sensor` adds, in this order, position quantisation
to encoder counts, seeded Gaussian noise on q and q̇, and a delay of whole control periods.
A delay is at most :data:`MAX_DELAY_STEPS` periods, and shorter than the run
(:meth:`Sensor.check_run`): a controller that waits longer than the run never sees a
measurement of it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from absmc.errors import ConfigurationError
from absmc.robot import Robot

#: Longest measurement delay [control periods] (10 s at 1 kHz).
MAX_DELAY_STEPS = 10_000
#: Samples of sensor noise drawn at a time.
NOISE_BLOCK = 1024


def check_seed(seed, name: str = "seed") -> int:
    """``seed`` if it is a seed absmc takes: a whole number ≥ 0 (NumPy's ``default_rng``).

    Raises:
        ConfigurationError: It is not.
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigurationError(f"{name} = {seed!r} must be a whole number ≥ 0")
    return seed


@dataclass(frozen=True)
class Sensor:
    """A joint sensor model; every random draw comes from ``seed``.

    Attributes:
        q_noise_std: Standard deviation of the noise on each position [rad] or [m].
        v_noise_std: Standard deviation of the noise on each velocity [rad/s] or [m/s].
        encoder_counts: Counts per revolution of revolute joints (0: no quantisation);
            positions are rounded to multiples of 2π / counts. Prismatic and continuous
            joints are not quantised.
        delay_steps: Whole control periods between sampling and the controller seeing it,
            at most :data:`MAX_DELAY_STEPS`.
        seed: Seed of the noise, a whole number ≥ 0.
    """

    q_noise_std: float = 0.0
    v_noise_std: float = 0.0
    encoder_counts: int = 0
    delay_steps: int = 0
    seed: int = 0

    def __post_init__(self):
        for name in ("q_noise_std", "v_noise_std"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigurationError(f"sensor {name} = {value!r} must be a finite number ≥ 0")
        if int(self.encoder_counts) != self.encoder_counts or self.encoder_counts < 0:
            raise ConfigurationError(f"encoder_counts = {self.encoder_counts!r} must be a "
                                     "whole number ≥ 0")
        if (int(self.delay_steps) != self.delay_steps
                or not 0 <= self.delay_steps <= MAX_DELAY_STEPS):
            raise ConfigurationError(f"delay_steps = {self.delay_steps!r} must be a whole "
                                     f"number in [0, {MAX_DELAY_STEPS}] [control periods]")
        check_seed(self.seed, "sensor seed")

    def check_run(self, duration: float, dt: float) -> None:
        """Check that the delay is shorter than a run of ``duration`` [s] at period ``dt`` [s].

        Raises:
            ConfigurationError: The run has no more periods than the delay, so the
                controller would see only the first measurement.
        """
        periods = int(round(duration / dt))  # as simulate() counts them
        if self.delay_steps and self.delay_steps >= periods:
            raise ConfigurationError(
                f"delay of {self.delay_steps} control periods is not shorter than the run "
                f"({periods} periods of {dt:g} s): the controller would never see a "
                "measurement after the first")

    @property
    def ideal(self) -> bool:
        """Whether the controller reads the exact state."""
        return not (self.q_noise_std or self.v_noise_std or self.encoder_counts
                    or self.delay_steps)

    def stream(self, robot: Robot) -> SensorStream:
        """A fresh measurement stream for one run on ``robot``."""
        return SensorStream(self, robot)


#: Pinocchio joint types quantised as revolute encoders (one angle coordinate).
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")

#: The paper's clean case.
IDEAL = Sensor()


class SensorStream:
    """The measurements of one run, in order; keeps the noise generator and the delay line.

    The noise is drawn :data:`NOISE_BLOCK` samples at a time, in the order a draw per
    sample would take it (q's nv values, then q̇'s), so a seed gives the same noise
    whatever the block.
    """

    def __init__(self, sensor: Sensor, robot: Robot):
        self.sensor = sensor
        self.robot = robot
        self._rng = np.random.default_rng(sensor.seed)
        self._line: deque = deque()
        m = robot.model
        self._quantised = np.array([m.joints[i].idx_q for i in range(1, m.njoints)
                                    if m.joints[i].shortname() in REVOLUTE], dtype=int)
        widths = (robot.nv if sensor.q_noise_std else 0, robot.nv if sensor.v_noise_std else 0)
        self._q_noise = slice(0, widths[0])
        self._v_noise = slice(widths[0], sum(widths))
        self._scale = np.repeat([sensor.q_noise_std, sensor.v_noise_std], widths)
        self._noise = np.empty((0, self._scale.size))
        self._next = 0
        self._vector_space = robot.is_vector_space

    def measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (q, q̇) the controller sees at this sample, given the plant's true state."""
        s = self.sensor
        q_m = q
        if s.encoder_counts and self._quantised.size:
            res = 2 * np.pi / s.encoder_counts
            q_m = q.copy()
            q_m[self._quantised] = np.round(q_m[self._quantised] / res) * res
        if self._scale.size:
            if self._next == len(self._noise):
                self._noise = self._rng.standard_normal((NOISE_BLOCK, self._scale.size))
                self._noise *= self._scale
                self._next = 0
            noise = self._noise[self._next]
            self._next += 1
            if s.q_noise_std:
                dq = noise[self._q_noise]
                q_m = q_m + dq if self._vector_space else self.robot.integrate(q_m, dq)
            v_m = v + noise[self._v_noise] if s.v_noise_std else v
        else:
            v_m = v
        q_m = q_m.copy() if q_m is q else q_m
        v_m = v_m.copy() if v_m is v else v_m
        if not s.delay_steps:
            return q_m, v_m
        self._line.append((q_m, v_m))
        if len(self._line) > s.delay_steps:
            return self._line.popleft()
        return self._line[0]  # before the line fills: the oldest sample there is
