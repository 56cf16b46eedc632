"""The safety layer between a controller and the actuators (docs/design.md §8.5).

One value object, :class:`Safety`, configures every part; each part is optional:

- effort saturation at the URDF's (or given) limits;
- a per-joint torque-rate limit [N·m/s] (libfranka, for one, stops the robot above
  1000 N·m/s), from the first period after reset on: the rate limit starts from the torque
  the arm holds (``reset(q0, v0, tau0=…)``, else the model's C q̇ + G), a bumpless start;
- a position guard: inside ``position_margin`` of a URDF limit and moving toward it, the
  joint gets G − K_d q̇ (gravity compensation and damping: it is braked); past the limit,
  a fault;
- a velocity guard: |q̇_i| above its limit is a fault;
- a measurement that is not finite (or makes the law overflow) holds the last torque sent
  for ``hold_periods`` periods, then faults.

In the fault state the controller moves τ toward G − K_d q̇ within the effort limits (G at
the last good measurement when the measurement is not finite), at the rate limit, until
:meth:`Controller.reset`; the fault is recorded as a :class:`SafetyFault`. The layer runs
inside the compiled step (:mod:`absmc.compiled.kernels`), so what it costs is a few
comparisons per joint; the observer takes the torque that was sent, not the law's, and the
adaptive law integrates only the part of s the law caused (the hedge ξ: no wind-up,
docs/design.md §8.5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from absmc.errors import ConfigurationError

if TYPE_CHECKING:  # type-only
    from absmc.robot import Robot

#: The causes of a fault, by the code the compiled layer records.
FAULT_CAUSES = {1: "position limit reached", 2: "velocity above its guard",
                3: "measurement not finite", 4: "control period late"}
#: The interventions counted per joint, by their name in reports.
INTERVENTIONS = ("saturated", "rate_limited", "position_guard", "held")


class SafetyFault(NamedTuple):
    """Why the safety layer stopped the controller.

    Attributes:
        time: When, in [s] since reset (periods × h).
        joint: The joint at fault.
        cause: What happened (:data:`FAULT_CAUSES`).
    """

    time: float
    joint: str
    cause: str

    def __str__(self) -> str:
        return f"safety fault at t = {self.time:.4f} s, joint {self.joint!r}: {self.cause}"


@dataclass(frozen=True)
class Safety:
    """What the safety layer does; every part is optional (``None`` or ``False``: off).

    Args:
        effort_limit: ``True``: saturate at the robot's effort limits; one number or one
            per joint [N·m]; ``False``/``None``: no saturation.
        torque_rate_limit: Largest |dτ/dt| per joint [N·m/s], one number or one per joint.
        position_margin: Width of the position guard inside the URDF limits [rad] (joints
            with nq = nv only; a robot with continuous joints has no position guard).
        velocity_limit: ``True``: the URDF's velocity limits; one number or one per joint
            [rad/s]; a faster joint is a fault.
        hold_periods: Periods a non-finite measurement is bridged by holding the last τ.
        damping: K_d of the fault and brake torque G − K_d q̇ [N·m·s/rad], one number or
            one per joint; by default 10 1/s × M_ii at the home configuration.

    Raises:
        ConfigurationError: A limit is not a positive number (or inf), a margin is
            negative, ``hold_periods`` is not an integer ≥ 0.
    """

    effort_limit: bool | float | tuple[float, ...] | None = True
    torque_rate_limit: float | tuple[float, ...] | None = None
    position_margin: float | None = None
    velocity_limit: bool | float | tuple[float, ...] | None = None
    hold_periods: int = 5
    damping: float | tuple[float, ...] | None = None

    def __post_init__(self):
        for name in ("effort_limit", "torque_rate_limit", "velocity_limit", "damping"):
            value = getattr(self, name)
            if value is None or isinstance(value, bool):
                continue
            array = _numbers(value, name)
            if not np.all(array > 0):
                raise ConfigurationError(f"safety {name} = {value!r} must be > 0 (inf: none)")
        if self.position_margin is not None and not (
                np.isfinite(self.position_margin) and self.position_margin >= 0):
            raise ConfigurationError(f"safety position_margin = {self.position_margin!r} must "
                                     "be a finite number ≥ 0 [rad]")
        if not (isinstance(self.hold_periods, (int, np.integer))
                and not isinstance(self.hold_periods, bool) and self.hold_periods >= 0):
            raise ConfigurationError(f"safety hold_periods = {self.hold_periods!r} must be an "
                                     "integer ≥ 0")

    @classmethod
    def rate_limited_drive(cls, robot: Robot, rate_per_s: float) -> Safety:
        """Effort saturation and |dτ_j/dt| ≤ ``rate_per_s`` · τ_lim,j on every joint of ``robot``.

        The drive of ``absmc bench``'s ``rate_limited`` scenario and of ``absmc tune
        --rate-limit`` (docs/design.md §14.1): ``rate_per_s`` [1/s] is the torque rate as a
        multiple of each joint's effort limit per second (5: 0.2 s from zero to full torque).

        Raises:
            ConfigurationError: ``rate_per_s`` is not a finite number > 0, or a joint of
                ``robot`` has no effort limit to scale.
        """
        if isinstance(rate_per_s, bool) or not (np.isfinite(rate_per_s) and rate_per_s > 0):
            raise ConfigurationError(f"torque-rate limit of {rate_per_s!r} × the effort limits "
                                     "per second must be a finite number > 0 [1/s]")
        limit = np.asarray(robot.effort_limit, dtype=float)
        if not np.all(np.isfinite(limit)):
            raise ConfigurationError(f"robot {robot.name}: a rate-limited drive scales its "
                                     "torque-rate limit to the effort limits, and some joints "
                                     "have none")
        return cls(effort_limit=True,
                   torque_rate_limit=tuple(float(x) for x in rate_per_s * limit))

    def limits(self, robot: Robot, dt: float) -> dict[str, np.ndarray]:
        """The per-joint arrays of the compiled layer for ``robot`` at period ``dt`` [s].

        Raises:
            ConfigurationError: A per-joint value has another length than nv, or the
                position margin leaves a joint no free range (2 × margin ≥ its range).
        """
        n = robot.nv
        inf = np.full(n, np.inf)
        effort = _choice(self.effort_limit, robot.effort_limit, n, "effort_limit")
        rate = _choice(self.torque_rate_limit, inf, n, "torque_rate_limit")
        vmax = _choice(self.velocity_limit, robot.velocity_limit, n, "velocity_limit")
        vmax = np.where(vmax > 0, vmax, np.inf)  # a URDF's 0 means none
        lower, upper = -inf, inf.copy()
        if self.position_margin is not None and robot.is_vector_space:
            lower, upper = robot.lower_position_limit, robot.upper_position_limit
            _check_margin(self.position_margin, lower, upper, robot.dof_joint_names)
        margin = np.full(n, 0.0 if self.position_margin is None else self.position_margin)
        if self.damping is None:
            damping = 10.0 * np.diag(robot.mass_matrix(robot.q_home))
        else:
            damping = _per_joint(self.damping, n, "damping")
        return {"effort": effort, "step": rate * dt, "lower": lower, "upper": upper,
                "margin": margin, "vmax": vmax, "damping": damping}


def _check_margin(margin: float, lower: np.ndarray, upper: np.ndarray,
                  names: tuple[str, ...]) -> None:
    """A ConfigurationError when the guard's margin [rad] covers a joint's whole range.

    Inside ``margin`` of either limit, moving toward it, a joint is braked; with
    2 × margin ≥ upper − lower it would be braked everywhere and never track.
    """
    if margin <= 0:
        return
    with np.errstate(over="ignore", invalid="ignore"):  # ±inf limits: no range to cover
        covered = np.flatnonzero(2.0 * margin >= upper - lower)
    if covered.size:
        i = int(covered[0])
        raise ConfigurationError(
            f"safety position_margin = {margin:g} rad leaves joint {names[i]!r} no free "
            f"range: its limits [{lower[i]:.4g}, {upper[i]:.4g}] are {upper[i] - lower[i]:.4g} "
            f"rad apart and the guard brakes within {margin:g} rad of each; give a margin "
            f"below half the range ({(upper[i] - lower[i]) / 2:.4g} rad)")


def _choice(value, robots: np.ndarray, n: int, name: str) -> np.ndarray:
    """A per-joint limit (nv,): ``True`` the robot's, ``None``/``False`` none, else given."""
    if value is True:
        return robots
    if value is None or value is False:
        return np.full(n, np.inf)
    return _per_joint(value, n, name)


def _numbers(value, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(f"safety {name} = {value!r} must be a number or numbers") from None
    if array.ndim > 1 or array.size == 0 or np.any(np.isnan(array)):
        raise ConfigurationError(f"safety {name} = {value!r} must be a number or a 1-D "
                                 "sequence of numbers")
    return array


def _per_joint(value, n: int, name: str) -> np.ndarray:
    array = _numbers(value, name)
    if array.ndim == 1 and array.size != n:
        raise ConfigurationError(f"safety {name} has {array.size} values but the robot has "
                                 f"nv = {n} joints")
    return np.broadcast_to(array, (n,)).astype(float)
