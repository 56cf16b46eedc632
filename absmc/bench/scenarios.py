"""The bench's scenarios: what each trial's plant, sensor and drive do (docs/design.md §14.1).

Each is a small frozen dataclass; :meth:`BenchScenario.track_scenario` turns it, with the
trial's robot, seed, run length and controller, into the :class:`absmc.track.TrackScenario`
that runs it. Every scenario keeps absmc track's reference and the paper's disturbance
pattern scaled to each joint's inertia (:func:`absmc.track.track_setup`), and torque
saturation at the URDF effort limits in the plant; each changes one thing:

- ``nominal``: nothing;
- ``payload``: a point mass at the tool, in the plant only: 1 kg, or a quarter of the
  arm's mass where that is less (0.5 kg on the 2 kg paper arm);
- ``mass_error``: every plant body's mass and inertia scaled by a seeded factor in
  [0.8, 1.2];
- ``friction``: viscous friction 3 × the paper's (4.5 N·m·s/rad more, scaled like the
  disturbance, M_ii(centre) / 3 kg·m²) and a constant load torque of 1 N·m (scaled
  alike) on every joint: the level of a Coulomb friction on a joint that does not
  reverse (absmc.disturbances has no friction of the velocity's sign);
- ``noise_delay``: position noise of std 1e-4 rad, velocity noise of std 1e-3 rad/s
  (ten times absmc montecarlo's) and a measurement delay of 2 control periods;
- ``rate_limited``: the same :class:`absmc.Safety` behind every controller, effort
  saturation and a torque-rate limit of 5 × each joint's effort limit per second (a drive
  that needs 0.2 s from zero to full torque; 1000 N·m/s on the paper arm's 200 N·m).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.disturbances import ConstantDisturbance, Disturbance, ViscousFriction
from absmc.safety import Safety
from absmc.sensors import IDEAL, Sensor

if TYPE_CHECKING:
    from absmc.track import TrackScenario


@dataclass(frozen=True)
class BenchScenario:
    """A scenario: the nominal case; subclasses change one thing (module docstring)."""

    name: ClassVar[str] = "nominal"

    def payload_kg(self, robot) -> float:
        """The plant's payload on ``robot`` [kg]."""
        return 0.0

    def mass_error(self) -> float:
        """Spread X of the plant bodies' mass and inertia factors, in [0, 1)."""
        return 0.0

    def sensor(self, seed: int) -> Sensor:
        """What the controller measures, its noise drawn from ``seed``."""
        return IDEAL

    def safety(self, robot) -> Safety | None:
        """The safety layer behind every controller on ``robot``, or ``None``."""
        return None

    def extra_disturbance(self, scale: np.ndarray) -> Disturbance | None:
        """What the plant gets besides the paper's disturbance of per-joint ``scale``."""
        return None

    def key(self) -> dict:
        """What determines the scenario, for the cache key (design §14.4)."""
        return {"name": self.name, **asdict(self)}

    def track_scenario(self, robot, *, seed: int, duration: float, dt: float,
                       controller: str, gains) -> TrackScenario:
        """The :class:`absmc.track.TrackScenario` of one trial.

        Its plant is Pinocchio's: :mod:`absmc.bench.plants` builds the bench's plants from it.
        """
        from absmc.track import TrackScenario

        return TrackScenario(duration=duration, dt=dt, seed=seed, controllers=(controller,),
                             payload_kg=self.payload_kg(robot), mass_error=self.mass_error(),
                             sensor=self.sensor(seed), safety=self.safety(robot),
                             controller_gains=((controller, gains),))


@dataclass(frozen=True)
class Nominal(BenchScenario):
    """The paper's disturbance pattern on the model itself."""

    name: ClassVar[str] = "nominal"


@dataclass(frozen=True)
class Payload(BenchScenario):
    """A point mass at the tool, in the plant only.

    Attributes:
        kg: The payload [kg] ...
        arm_fraction: ... or this fraction of the arm's total mass where that is less.
    """

    name: ClassVar[str] = "payload"
    kg: float = 1.0
    arm_fraction: float = 0.25

    def payload_kg(self, robot) -> float:
        """min(:attr:`kg`, :attr:`arm_fraction` × the arm's mass) [kg]."""
        mass = float(sum(body.mass for body in robot.model.inertias))
        return min(self.kg, self.arm_fraction * mass)


@dataclass(frozen=True)
class MassError(BenchScenario):
    """Plant bodies' masses and inertias off by a seeded factor in [1 − X, 1 + X]."""

    name: ClassVar[str] = "mass_error"
    fraction: float = 0.2

    def mass_error(self) -> float:
        """:attr:`fraction`."""
        return self.fraction


@dataclass(frozen=True)
class Friction(BenchScenario):
    """More viscous friction and a constant load torque, scaled like the disturbance.

    Attributes:
        viscous_Nms_per_rad: Extra viscous coefficient at scale 1 [N·m·s/rad].
        load_Nm: Constant load torque at scale 1 [N·m].
    """

    name: ClassVar[str] = "friction"
    viscous_Nms_per_rad: float = 4.5
    load_Nm: float = 1.0

    def extra_disturbance(self, scale: np.ndarray) -> Disturbance:
        """−k·scale q̇ − load·scale."""
        return (ViscousFriction(self.viscous_Nms_per_rad * scale)
                + ConstantDisturbance(-self.load_Nm * scale))


@dataclass(frozen=True)
class NoiseDelay(BenchScenario):
    """Measurement noise and delay.

    Attributes:
        q_noise_std: Position noise std [rad].
        v_noise_std: Velocity noise std [rad/s].
        delay_steps: Measurement delay [control periods].
    """

    name: ClassVar[str] = "noise_delay"
    q_noise_std: float = 1e-4
    v_noise_std: float = 1e-3
    delay_steps: int = 2

    def sensor(self, seed: int) -> Sensor:
        """Noise and delay, drawn from ``seed``."""
        return Sensor(q_noise_std=self.q_noise_std, v_noise_std=self.v_noise_std,
                      delay_steps=self.delay_steps, seed=seed)


@dataclass(frozen=True)
class RateLimited(BenchScenario):
    """A rate-limited drive: the same safety layer behind every controller.

    Attributes:
        rate_per_s: The torque-rate limit as a multiple of each joint's effort limit per
            second [1/s] (|dτ_j/dt| ≤ rate_per_s · τ_lim,j).
    """

    name: ClassVar[str] = "rate_limited"
    rate_per_s: float = 5.0

    def safety(self, robot) -> Safety:
        """Effort saturation and the torque-rate limit of each joint."""
        return Safety.rate_limited_drive(robot, self.rate_per_s)


#: The scenarios by name, in the bench's order.
SCENARIOS: dict[str, BenchScenario] = {s.name: s for s in (
    Nominal(), Payload(), MassError(), Friction(), NoiseDelay(), RateLimited())}
