"""Can the arm follow a reference? Limits checked along its samples, before any run.

Along the samples of q_d, q̇_d, q̈_d (docs/design.md §11.4): the position limits of bounded
joints (continuous joints have none), the velocity limits, a trajectory's end (one that
holds its last point must reach it at rest), the torque the model needs to follow the
reference exactly, τ = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d) by RNEA (docs/design.md §1,
with d = 0), on the robot carrying the payload if any, against the effort limits, and that
torque's change per sample period against a torque-rate limit (the safety layer's,
docs/design.md §8.5). A limit that is 0, missing or infinite is no limit (docs/design.md
§7); a value that is not finite is over every limit. Violations are reported by kind, the
reference's own first (position, velocity, its end), then what the model needs (torque,
torque rate), each kind at its first time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from absmc.errors import ConfigurationError
from absmc.trajectories.base import JointChart, grid_periods

#: Relative slack on every limit (round-off of a trajectory planned exactly at a limit).
LIMIT_RTOL = 1e-9
#: Default sampling period of :func:`check` [s] (the control period).
CHECK_DT = 1e-3
#: Quantities checked, in the order they are reported: the reference's own, then the model's.
QUANTITIES = ("position", "velocity", "end velocity", "torque", "torque rate")
#: A held end moving faster than this [rad/s or m/s] is a step of q̇_d to rest.
END_SPEED_TOL = 1e-6


@dataclass(frozen=True)
class Violation:
    """A limit crossed.

    Attributes:
        time: Sample time [s].
        joint: Joint name.
        quantity: One of :data:`QUANTITIES`.
        needed: The reference's value there (signed) [rad, rad/s, N·m, N·m/s or m, m/s, N,
            N/s].
        limit: The limit crossed, with the sign of ``needed`` for velocity, torque and
            torque rate (0 for the end velocity).
        unit: Unit of ``needed`` and ``limit``.
    """

    time: float
    joint: str
    quantity: str
    needed: float
    limit: float
    unit: str

    def __str__(self) -> str:
        if self.quantity == "end velocity":
            return (f"at t = {self.time:.3f} s joint {self.joint!r} ends moving at "
                    f"{self.needed:.6g} {self.unit} and then holds its last point (a step to "
                    f"rest; it must end at rest or be stopped after its end)")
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
        violation: The first violation of the first kind in :data:`QUANTITIES` order (the
            reference's own before the model's), or ``None``.
        violations: The first violation of each (joint, quantity), by kind in
            :data:`QUANTITIES` order, then in time order.
        t: Sample times (N,) [s].
        q: q_d (N, nq).
        theta: Joint coordinates of q_d (N, nv), continuous joints unwrapped [rad or m].
        v: q̇_d (N, nv).
        a: q̈_d (N, nv).
        tau: Torque needed (N, nv) [N·m or N].
        tau_rate: Its change per sample period (N, nv) [N·m/s or N/s]; the first row from
            the reference one period before the first sample (an arm at rest before a
            trajectory starts).
        lower, upper: Position limits (nv,) (−inf, inf where none).
        velocity_limit, effort_limit: (nv,) (inf where none).
        torque_rate_limit: The torque-rate limit [N·m/s or N/s] (inf: none).
        position_min, position_max: Extremes of θ (nv,).
        velocity_peak, torque_peak, torque_rate_peak: Peaks of |q̇_d|, |τ|, |dτ/dt| (nv,).
        position_margin: Least distance of θ to a limit (nv,), negative when outside.
        velocity_margin, torque_margin, torque_rate_margin: Limit minus peak (nv,),
            negative when over.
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
    tau_rate: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    torque_rate_limit: float
    position_min: np.ndarray
    position_max: np.ndarray
    velocity_peak: np.ndarray
    torque_peak: np.ndarray
    torque_rate_peak: np.ndarray
    position_margin: np.ndarray
    velocity_margin: np.ndarray
    torque_margin: np.ndarray
    torque_rate_margin: np.ndarray

    @property
    def ok(self) -> bool:
        """Whether no limit is crossed at any sample."""
        return self.violation is None

    def first_of_each_kind(self) -> tuple[Violation, ...]:
        """The first violation in time of each quantity, in :data:`QUANTITIES` order."""
        first: dict[str, Violation] = {}
        for v in self.violations:
            if v.quantity not in first or v.time < first[v.quantity].time:
                first[v.quantity] = v
        return tuple(first[q] for q in QUANTITIES if q in first)

    def headline(self) -> str:
        """``"feasible"`` or ``"infeasible: at t = … s joint '…' needs …, limit …; …"``.

        One line: each kind of violation once, at its first time, the reference's own
        (position, velocity, its end) before the model's (torque, torque rate).
        """
        if self.ok:
            return "feasible"
        return "infeasible: " + "; ".join(str(v) for v in self.first_of_each_kind())

    def text(self) -> str:
        """The report for the command line: the headline, then a table per joint."""
        pos_u, vel_u, tau_u = self.units
        lines = [self.headline(),
                 f"robot {self.robot!r}, payload {self.payload:g} kg; {len(self.t)} samples, "
                 f"t = {self.t[0]:g} … {self.t[-1]:g} s; torque by RNEA on the model, no "
                 "disturbance; torque-rate limit "
                 f"{_limit_text(self.torque_rate_limit, 'N·m/s')}"]
        width = max(len(n) for n in self.joint_names)
        lines.append(f"{'joint':<{width}}  {'position range':>22}  {'limits':>22}  "
                     f"{'peak |dq/dt|':>12} / {'limit':<12}  {'peak |τ|':>9} / {'limit':<9}  "
                     "peak |dτ/dt|")
        for j, name in enumerate(self.joint_names):
            span = f"{self.position_min[j]:.4g} … {self.position_max[j]:.4g} {pos_u[j]}"
            limits = ("none" if not np.isfinite(self.lower[j]) and not np.isfinite(self.upper[j])
                      else f"{self.lower[j]:.4g} … {self.upper[j]:.4g} {pos_u[j]}")
            lines.append(
                f"{name:<{width}}  {span:>22}  {limits:>22}  {self.velocity_peak[j]:>12.4g} / "
                f"{_limit_text(self.velocity_limit[j], vel_u[j]):<12}  "
                f"{self.torque_peak[j]:>9.4g} / "
                f"{_limit_text(self.effort_limit[j], tau_u[j]):<9}  "
                f"{self.torque_rate_peak[j]:.4g} {tau_u[j]}/s")
        if len(self.violations) > 1:
            lines.append("every joint and quantity over its limit, first time each, the "
                         "reference's own first:")
            lines += [f"  {v}" for v in self.violations]
        return "\n".join(lines)


def _limit_text(limit: float, unit: str) -> str:
    return f"{limit:.4g} {unit}" if np.isfinite(limit) else "none"


def check(robot, reference, times=None, *, payload: float = 0.0, dt: float = CHECK_DT,
          torque_rate_limit: float | None = None) -> FeasibilityReport:
    """Check a reference against the robot's limits along its samples (docs/design.md §11.4).

    Args:
        robot: The robot (its controlled joints, each of one degree of freedom).
        reference: The reference to check.
        times: Sample times [s], increasing; by default t_k = k ``dt`` from 0 to one period
            past ``reference.duration`` (the run as the control loop samples it, the held
            end included).
        payload: Point mass [kg] at the tool (:meth:`Robot.with_payload`), ≥ 0.
        dt: Sampling period [s] when ``times`` is not given.
        torque_rate_limit: Largest |dτ/dt| per joint [N·m/s or N/s] (the safety layer's,
            ``Safety.torque_rate_limit``); ``None``: not checked.

    Returns:
        The report; ``report.ok`` is whether every sample is within every limit (with a
        relative slack of :data:`LIMIT_RTOL`), a NaN being over every limit.

    Raises:
        ConfigurationError: No ``times`` for a reference without a ``duration``, a bad
            ``dt``, ``payload`` or ``torque_rate_limit``, or a joint of more than one
            degree of freedom.
        ShapeError: The reference's samples do not fit the robot.
    """
    chart = JointChart.of(robot)
    t = _default_times(reference, dt) if times is None else np.asarray(times, dtype=float)
    rate_limit = math.inf if torque_rate_limit is None else _rate_limit(torque_rate_limit)
    q, v, a = (np.asarray(x, dtype=float) for x in reference.sample(t, robot.nq, robot.nv))
    model_robot = robot if payload == 0 else robot.with_payload(payload)
    tau = _needed_torque(model_robot, q, v, a)
    tau_rate = _torque_rate(model_robot, reference, t, tau, dt)
    theta = chart.path_angles(q)
    lo, hi = _position_limits(robot, chart)
    vlim, elim = _as_limit(robot.velocity_limit), _as_limit(robot.effort_limit)
    units = tuple(tuple(chart.unit(j, d) for j in range(chart.nv)) for d in (0, 1, -1))
    values = {"position": theta, "velocity": v, "torque": tau, "torque rate": tau_rate}
    limits = {"velocity": vlim, "torque": elim, "torque rate": np.full(chart.nv, rate_limit)}
    found = _limit_violations(chart, t, values, (lo, hi), limits, units)
    found += _end_violations(chart, reference, t, (robot.nq, robot.nv), units[1])
    violations = tuple(item[-1] for item in sorted(found, key=lambda item: item[:3]))
    rate_peak = np.abs(tau_rate).max(axis=0)
    return FeasibilityReport(
        robot=robot.name, payload=float(payload), joint_names=chart.names, units=units,
        violation=violations[0] if violations else None, violations=violations,
        t=t, q=q, theta=theta, v=v, a=a, tau=tau, tau_rate=tau_rate, lower=lo, upper=hi,
        velocity_limit=vlim, effort_limit=elim, torque_rate_limit=rate_limit,
        position_min=theta.min(axis=0), position_max=theta.max(axis=0),
        velocity_peak=np.abs(v).max(axis=0), torque_peak=np.abs(tau).max(axis=0),
        torque_rate_peak=rate_peak,
        position_margin=np.min(np.minimum(theta - lo, hi - theta), axis=0),
        velocity_margin=vlim - np.abs(v).max(axis=0),
        torque_margin=elim - np.abs(tau).max(axis=0), torque_rate_margin=rate_limit - rate_peak)


def _default_times(reference, dt: float) -> np.ndarray:
    """t_k = k dt for k = 0 … K + 1, K dt ≥ the reference's duration: one held sample."""
    duration = getattr(reference, "duration", None)
    if duration is None or not math.isfinite(duration):
        raise ConfigurationError("this reference has no finite duration: give the times "
                                 "to check")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigurationError(f"dt = {dt!r} must be a finite number > 0 [s]")
    return dt * np.arange(grid_periods(duration, dt) + 2)  # bounded: MAX_GRID_SAMPLES


def _rate_limit(limit) -> float:
    """``limit`` as a number > 0 [N·m/s], or a ConfigurationError."""
    if not (isinstance(limit, (int, float, np.integer, np.floating)) and limit > 0):
        raise ConfigurationError(f"torque_rate_limit = {limit!r} must be a number > 0 "
                                 "[N·m/s] or None")
    return float(limit)


def _needed_torque(model_robot, q, v, a) -> np.ndarray:
    """τ = M q̈ + C q̇ + G (N, nv) by RNEA on ``model_robot`` at each sample."""
    model, data = model_robot.model, model_robot.model.createData()
    return np.array([pin.rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q, v, a,
                                                                               strict=True)])


def _torque_rate(model_robot, reference, t, tau, dt: float) -> np.ndarray:
    """(τ_k − τ_{k−1}) / (t_k − t_{k−1}) (N, nv); τ_{−1} is the reference's at t_0 − Δ.

    Δ is the first sample period (``dt`` for a single sample): the step a controller
    starting at t_0 from the torque the arm held just before would have to make.
    """
    step = t[1] - t[0] if len(t) > 1 else dt
    times = np.r_[t[0] - step, t]
    before = (np.asarray(x, dtype=float) for x in
              reference.sample(times[:1], model_robot.nq, model_robot.nv))
    tau_before = _needed_torque(model_robot, *before)
    return np.diff(np.vstack([tau_before, tau]), axis=0) / np.diff(times)[:, None]


def _position_limits(robot, chart: JointChart) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper position limits (nv,), ±inf for a continuous or unlimited joint."""
    lo = np.where(chart.circle, -np.inf, robot.lower_position_limit[chart.q_index])
    hi = np.where(chart.circle, np.inf, robot.upper_position_limit[chart.q_index])
    unbounded = ~(hi > lo)  # lower == upper: no limit (a URDF without one)
    return np.where(unbounded, -np.inf, lo), np.where(unbounded, np.inf, hi)


def _limit_violations(chart, t, values, bounds, limits, units) -> list:
    """(order, time index, joint, Violation) of the first sample over each limit.

    A sample is over unless it is provably within (so a NaN is over every limit).
    """
    lo, hi = bounds
    theta = values["position"]
    inside = {"position": ((theta >= lo - LIMIT_RTOL * np.maximum(1.0, np.abs(lo)))
                           & (theta <= hi + LIMIT_RTOL * np.maximum(1.0, np.abs(hi))))}
    for quantity, limit in limits.items():
        inside[quantity] = np.abs(values[quantity]) <= limit * (1 + LIMIT_RTOL)
    unit_of = {"position": units[0], "velocity": units[1], "torque": units[2],
               "torque rate": tuple(u + "/s" for u in units[2])}
    found = []
    for quantity, ok in inside.items():
        order = QUANTITIES.index(quantity)
        for j in range(chart.nv):
            rows = np.flatnonzero(~ok[:, j])
            if not rows.size:
                continue
            k = int(rows[0])
            needed = float(values[quantity][k, j])
            if quantity == "position":
                limit = lo[j] if needed < lo[j] else hi[j]
            else:
                limit = math.copysign(limits[quantity][j], needed)
            found.append((order, k, j, Violation(float(t[k]), chart.names[j], quantity, needed,
                                                 float(limit), unit_of[quantity][j])))
    return found


def _end_violations(chart, reference, t, sizes: tuple[int, int], velocity_units) -> list:
    """(order, time index, joint, Violation) of each joint still moving at the held end.

    Only for a reference with a finite ``duration`` within the sampled times: after it, it
    holds its last point (q̇_d = 0), so a speed over :data:`END_SPEED_TOL` there is a step.
    """
    end = getattr(reference, "duration", None)
    if end is None or not math.isfinite(end) or not t.size or t[-1] <= end:
        return []
    _, v, _ = reference.sample(np.array([float(end)]), *sizes)
    k = int(np.searchsorted(t, end))
    order = QUANTITIES.index("end velocity")
    return [(order, k, j, Violation(float(end), chart.names[j], "end velocity",
                                    float(v[0, j]), 0.0, velocity_units[j]))
            for j in range(chart.nv) if not abs(v[0, j]) <= END_SPEED_TOL]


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
