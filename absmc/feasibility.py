"""Can the arm follow a reference? Limits checked along its samples, before any run.

Along the samples of q_d, q̇_d, q̈_d: the position limits of bounded joints (continuous
joints have none), the velocity limits, and the torque the model needs to follow the
reference exactly, τ = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d) by RNEA (docs/design.md §1,
with d = 0), on the robot carrying the payload if any, against the effort limits. A limit
that is 0, missing or infinite is no limit (docs/design.md §7). The first violation in time
is reported with its joint, quantity, needed value and limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from absmc.errors import ConfigurationError
from absmc.trajectories.base import JointChart

#: Relative slack on every limit (round-off of a trajectory planned exactly at a limit).
LIMIT_RTOL = 1e-9
#: Default sampling period of :func:`check` [s] (the control period).
CHECK_DT = 1e-3
#: Quantities checked, in the order ties at one sample are reported.
QUANTITIES = ("position", "velocity", "torque")


@dataclass(frozen=True)
class Violation:
    """A limit crossed.

    Attributes:
        time: Sample time [s].
        joint: Joint name.
        quantity: ``"position"``, ``"velocity"`` or ``"torque"``.
        needed: The reference's value there (signed) [rad, rad/s, N·m or m, m/s, N].
        limit: The limit crossed, with the sign of ``needed`` for velocity and torque.
        unit: Unit of ``needed`` and ``limit``.
    """

    time: float
    joint: str
    quantity: str
    needed: float
    limit: float
    unit: str

    def __str__(self) -> str:
        return (f"at t = {self.time:.3f} s joint {self.joint!r} needs {self.quantity} "
                f"{self.needed:.6g} {self.unit}, limit {self.limit:.6g} {self.unit}")


@dataclass(frozen=True)
class FeasibilityReport:
    """What :func:`check` found, with the sampled arrays for plotting.

    Per-joint arrays have one entry per joint (nv,); a joint without a limit has ±inf
    there and an infinite margin.

    Attributes:
        robot: The robot's name.
        payload: Payload [kg] at the tool in the torque computation.
        joint_names: Joint names (nv,).
        units: Units of each joint's position, velocity and torque, as (nv,) tuples.
        violation: The first violation in time, or ``None``.
        violations: The first violation of each (joint, quantity), in time order.
        t: Sample times (N,) [s].
        q: q_d (N, nq).
        theta: Joint coordinates of q_d (N, nv), continuous joints unwrapped [rad or m].
        v: q̇_d (N, nv).
        a: q̈_d (N, nv).
        tau: Torque needed (N, nv) [N·m or N].
        lower, upper: Position limits (nv,) (−inf, inf where none).
        velocity_limit, effort_limit: (nv,) (inf where none).
        position_min, position_max: Extremes of θ (nv,).
        velocity_peak, torque_peak: Peaks of |q̇_d| and |τ| (nv,).
        position_margin: Least distance of θ to a limit (nv,), negative when outside.
        velocity_margin, torque_margin: Limit minus peak (nv,), negative when over.
    """

    robot: str
    payload: float
    joint_names: tuple[str, ...]
    units: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
    violation: Violation | None
    violations: tuple[Violation, ...]
    t: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    position_min: np.ndarray
    position_max: np.ndarray
    velocity_peak: np.ndarray
    torque_peak: np.ndarray
    position_margin: np.ndarray
    velocity_margin: np.ndarray
    torque_margin: np.ndarray

    @property
    def ok(self) -> bool:
        """Whether no limit is crossed at any sample."""
        return self.violation is None

    def headline(self) -> str:
        """``"feasible"`` or ``"infeasible: at t = … s joint '…' needs …, limit …"``."""
        return "feasible" if self.ok else f"infeasible: {self.violation}"

    def text(self) -> str:
        """The report for the command line: the headline, then a table per joint."""
        pos_u, vel_u, tau_u = self.units
        lines = [self.headline(),
                 f"robot {self.robot!r}, payload {self.payload:g} kg; {len(self.t)} samples, "
                 f"t = {self.t[0]:g} … {self.t[-1]:g} s; torque by RNEA on the model, no "
                 "disturbance"]
        width = max(len(n) for n in self.joint_names)
        lines.append(f"{'joint':<{width}}  {'position range':>22}  {'limits':>22}  "
                     f"{'peak |dq/dt|':>12} / {'limit':<12}  {'peak |τ|':>9} / limit")
        for j, name in enumerate(self.joint_names):
            span = f"{self.position_min[j]:.4g} … {self.position_max[j]:.4g} {pos_u[j]}"
            limits = ("none" if not np.isfinite(self.lower[j]) and not np.isfinite(self.upper[j])
                      else f"{self.lower[j]:.4g} … {self.upper[j]:.4g} {pos_u[j]}")
            lines.append(
                f"{name:<{width}}  {span:>22}  {limits:>22}  {self.velocity_peak[j]:>12.4g} / "
                f"{_limit_text(self.velocity_limit[j], vel_u[j]):<12}  "
                f"{self.torque_peak[j]:>9.4g} / {_limit_text(self.effort_limit[j], tau_u[j])}")
        if len(self.violations) > 1:
            lines.append("every joint and quantity over its limit, first time each:")
            lines += [f"  {v}" for v in self.violations]
        return "\n".join(lines)


def _limit_text(limit: float, unit: str) -> str:
    return f"{limit:.4g} {unit}" if np.isfinite(limit) else "none"


def check(robot, reference, times=None, *, payload: float = 0.0, dt: float = CHECK_DT
          ) -> FeasibilityReport:
    """Check a reference against the robot's position, velocity and effort limits.

    Args:
        robot: The robot (its controlled joints, each of one degree of freedom).
        reference: The reference to check.
        times: Sample times [s]; by default every ``dt`` from 0 to ``reference.duration``.
        payload: Point mass [kg] at the tool (:meth:`Robot.with_payload`), ≥ 0.
        dt: Sampling period [s] when ``times`` is not given.

    Returns:
        The report; ``report.ok`` is whether every sample is within every limit (with a
        relative slack of :data:`LIMIT_RTOL`).

    Raises:
        ConfigurationError: No ``times`` for a reference without a ``duration``, a bad
            ``dt`` or ``payload``, or a joint of more than one degree of freedom.
        ShapeError: The reference's samples do not fit the robot.
    """
    chart = JointChart.of(robot)
    if times is None:
        duration = getattr(reference, "duration", None)
        if duration is None or not math.isfinite(duration):
            raise ConfigurationError("this reference has no finite duration: give the times "
                                     "to check")
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"dt = {dt!r} must be a finite number > 0 [s]")
        times = np.linspace(0.0, duration, int(math.ceil(duration / dt - 1e-9)) + 1)
    t = np.asarray(times, dtype=float)
    q, v, a = (np.asarray(x, dtype=float) for x in reference.sample(t, robot.nq, robot.nv))
    model_robot = robot if payload == 0 else robot.with_payload(payload)
    model, data = model_robot.model, model_robot.model.createData()
    tau = np.array([pin.rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q, v, a,
                                                                               strict=True)])
    theta = chart.path_angles(q)
    lo = np.where(chart.circle, -np.inf, robot.lower_position_limit[chart.q_index])
    hi = np.where(chart.circle, np.inf, robot.upper_position_limit[chart.q_index])
    unbounded = ~(hi > lo)  # lower == upper: no limit (a URDF without one)
    lo, hi = np.where(unbounded, -np.inf, lo), np.where(unbounded, np.inf, hi)
    vlim = _as_limit(robot.velocity_limit)
    elim = _as_limit(robot.effort_limit)
    units = tuple(tuple(chart.unit(j, d) for j in range(chart.nv)) for d in (0, 1, -1))

    over = {"position": ((theta < lo - LIMIT_RTOL * np.maximum(1.0, np.abs(lo)))
                         | (theta > hi + LIMIT_RTOL * np.maximum(1.0, np.abs(hi)))),
            "velocity": np.abs(v) > vlim * (1 + LIMIT_RTOL),
            "torque": np.abs(tau) > elim * (1 + LIMIT_RTOL)}
    values = {"position": theta, "velocity": v, "torque": tau}
    found = []
    for order, quantity in enumerate(QUANTITIES):
        for j in range(chart.nv):
            rows = np.flatnonzero(over[quantity][:, j])
            if rows.size:
                k = int(rows[0])
                needed = float(values[quantity][k, j])
                if quantity == "position":
                    limit = lo[j] if needed < lo[j] else hi[j]
                else:
                    limit = math.copysign((vlim if quantity == "velocity" else elim)[j], needed)
                unit = units[order][j]
                found.append((k, order, j, Violation(float(t[k]), chart.names[j], quantity,
                                                     needed, float(limit), unit)))
    violations = tuple(item[-1] for item in sorted(found, key=lambda item: item[:3]))
    position_margin = np.min(np.minimum(theta - lo, hi - theta), axis=0)
    return FeasibilityReport(
        robot=robot.name, payload=float(payload), joint_names=chart.names, units=units,
        violation=violations[0] if violations else None, violations=violations,
        t=t, q=q, theta=theta, v=v, a=a, tau=tau, lower=lo, upper=hi,
        velocity_limit=vlim, effort_limit=elim,
        position_min=theta.min(axis=0), position_max=theta.max(axis=0),
        velocity_peak=np.abs(v).max(axis=0), torque_peak=np.abs(tau).max(axis=0),
        position_margin=position_margin, velocity_margin=vlim - np.abs(v).max(axis=0),
        torque_margin=elim - np.abs(tau).max(axis=0))


def _as_limit(limit: np.ndarray) -> np.ndarray:
    """A URDF limit with every entry that is not > 0 read as none (inf)."""
    limit = np.array(limit, dtype=float)
    limit[~(limit > 0)] = np.inf
    return limit


def feasibility_figure(report: FeasibilityReport, path) -> Path:
    """Write the report's figure: per joint q, q̇ and τ against their limits.

    One block of three stacked panels per joint (position with its limits, velocity with
    ±its limit, needed torque with ±the effort limit), at most 3 blocks side by side; the
    first violation is marked with a red cross.

    Args:
        report: What :func:`check` returned.
        path: The PNG file to write (``feasibility.png``).

    Returns:
        ``path`` as a Path.
    """
    from absmc.figures import joint_axes, pyplot, save_figure

    plt = pyplot()
    nv = len(report.joint_names)
    fig, blocks = joint_axes(plt, nv, 3, 7.5,
                             f"Feasibility on {report.robot}: {report.headline()}", sharex=True)
    pos_u, vel_u, tau_u = report.units
    series = (("position", report.theta, report.lower, report.upper, pos_u, "q"),
              ("velocity", report.v, -report.velocity_limit, report.velocity_limit, vel_u,
               "dq/dt"),
              ("torque", report.tau, -report.effort_limit, report.effort_limit, tau_u, "τ"))
    for j, axes in enumerate(blocks):
        for ax, (quantity, values, low, high, unit, symbol) in zip(axes, series, strict=True):
            ax.plot(report.t, values[:, j], color="tab:blue", lw=1, label="reference")
            for bound in (low[j], high[j]):
                if np.isfinite(bound):
                    ax.axhline(bound, color="tab:red", ls="--", lw=1, label="limit")
            v = report.violation
            if v is not None and v.joint == report.joint_names[j] and v.quantity == quantity:
                ax.plot([v.time], [v.needed], "x", color="tab:red", ms=10, mew=2,
                        label="first violation")
            ax.set_ylabel(f"{symbol}{j + 1} [{unit[j]}]")
        axes[0].set_title(f"joint {j + 1} ({report.joint_names[j]})")
        axes[-1].set_xlabel("t [s]")
    handles, labels = blocks[0][0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    blocks[0][0].legend(unique.values(), unique.keys(), fontsize=8, loc="upper right")
    return save_figure(fig, Path(path))
