"""What the controller measures: sensor noise, encoder quantisation and delay.

The default (:data:`IDEAL`) is the paper's clean case: the controller reads the plant's
exact state at each sample. A :class:`Sensor` adds, in this order, position quantisation
to encoder counts, seeded Gaussian noise on q and q̇, and a delay of whole control periods.
A delay is at most :data:`MAX_DELAY_STEPS` periods, and shorter than the run
(:meth:`Sensor.check_run`): a controller that waits longer than the run never sees a
measurement of it.
"""

from __future__ import annotations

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

    def stream(self, robot: Robot, rows: int) -> SensorStream:
        """The measurements of one run of ``rows`` samples on ``robot``."""
        return SensorStream(self, robot, rows)


#: Pinocchio joint types quantised as revolute encoders (one angle coordinate).
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")

#: The paper's clean case.
IDEAL = Sensor()


class SensorStream:
    """The measurements of one run of ``rows`` samples, read from the run's records.

    The measurement of sample k is that of sample j = max(0, k − delay): its recorded
    state, revolute positions rounded to encoder counts, plus row j of the noise (before
    the delay line fills, the controller sees the first sample). The noise of the whole run
    is drawn before it starts, :data:`NOISE_BLOCK` samples at a time in the order a draw per
    sample would take it (q's nv values, then q̇'s), so a seed gives the same noise whatever
    the block, and a sample measures the same in simulate's Python loop and in the compiled
    one (``absmc._native.Loop`` takes these arrays; docs/design.md §8.7).

    Attributes:
        delay: Control periods between a sample and its measurement.
        quantised: Indices in q of the revolute coordinates rounded (int64; empty: none).
        resolution: Their encoder step 2π / counts [rad], one per index.
        q_noise: The noise added to each sample's q (rows, nv) [rad] or [m], or ``None``.
        v_noise: The same for q̇ (rows, nv) [rad/s] or [m/s], or ``None``.
    """

    def __init__(self, sensor: Sensor, robot: Robot, rows: int):
        self.robot = robot
        self.delay = int(sensor.delay_steps)
        m = robot.model
        self.quantised = np.array([m.joints[i].idx_q for i in range(1, m.njoints)
                                   if sensor.encoder_counts
                                   and m.joints[i].shortname() in REVOLUTE], dtype=np.int64)
        step = 2 * np.pi / sensor.encoder_counts if sensor.encoder_counts else 0.0
        self.resolution = np.full(self.quantised.size, step)
        self.q_noise, self.v_noise = _noise(sensor, robot.nv, rows)
        self._vector_space = robot.is_vector_space

    def measure(self, k: int, rec_q: np.ndarray, rec_v: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The (q, q̇) the controller sees at sample k, from the true states recorded so far.

        ``rec_q`` and ``rec_v`` hold the plant's states (rows, nq) and (rows, nv) up to row k;
        the arrays returned are new.
        """
        j = max(0, k - self.delay)
        q_m, v_m = rec_q[j].copy(), rec_v[j].copy()
        if self.quantised.size:
            res = self.resolution
            q_m[self.quantised] = np.round(q_m[self.quantised] / res) * res
        if self.q_noise is not None:
            dq = self.q_noise[j]
            q_m = q_m + dq if self._vector_space else self.robot.integrate(q_m, dq)
        if self.v_noise is not None:
            v_m = v_m + self.v_noise[j]
        return q_m, v_m


def _noise(sensor: Sensor, nv: int, rows: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The scaled noise on q and on q̇ of ``rows`` samples (rows, nv) each, ``None`` where none."""
    widths = (nv if sensor.q_noise_std else 0, nv if sensor.v_noise_std else 0)
    width = sum(widths)
    if not width:
        return None, None
    rng = np.random.default_rng(sensor.seed)
    scale = np.repeat([sensor.q_noise_std, sensor.v_noise_std], widths)
    blocks = [rng.standard_normal((NOISE_BLOCK, width)) * scale
              for _ in range(-(-rows // NOISE_BLOCK))]
    noise = np.concatenate(blocks)[:rows]
    q_noise = np.ascontiguousarray(noise[:, :widths[0]]) if widths[0] else None
    v_noise = np.ascontiguousarray(noise[:, widths[0]:]) if widths[1] else None
    return q_noise, v_noise
