"""Tracking on any URDF arm (docs/design.md §7): ``absmc track ROBOT``.

Per-joint sinusoids about a home pose inside the position limits (amplitude 0.2 rad,
prismatic joints 10 % of their range, ω = 0.35π rad/s as in the paper), started from rest
at their centre and joined onto the sinusoids over :data:`SINUSOID_BLEND` (docs/design.md
§11.2: no step in q̇_d or q̈_d), the arm at rest at an initial offset of 0.1 rad from it
(prismatic 5 % of range: the error the controller must remove), under the
paper's disturbance pattern scaled to each joint's inertia, with torque saturation at the
URDF effort limits. Every controller runs behind the scenario's safety layer when it has
one (docs/design.md §8.5; ``absmc track`` gives it :data:`DEFAULT_SAFETY`, effort
saturation and a 1000 N·m/s torque-rate limit; the library's :class:`TrackScenario` has
none unless asked); its interventions go into metrics.json and summary.md, and a run the
layer faults ends at the fault and gets no §6 metrics (they are defined over the whole run).

A scenario may carry a trajectory of the user's instead (:attr:`TrackScenario.trajectory`:
a move, waypoints, a file): the arm then starts at rest at its home pose and the reference
is the trajectory joined from there (:func:`absmc.trajectories.joined`), under the same
disturbance. :attr:`TrackScenario.plant` steps a MuJoCo model (:class:`MujocoSpec`)
instead of Pinocchio's.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from absmc import figures
from absmc.controllers import CONTROLLERS, make_controller
from absmc.disturbances import Disturbance, paper_disturbance
from absmc.errors import ConfigurationError, ReferenceLimitError
from absmc.gains import Gains, LawGains
from absmc.gains_file import controller_gains_pairs, gains_for
from absmc.metrics import SETTLING_FRACTION, Metrics, compute_metrics
from absmc.output import (
    RunFolder,
    write_atomically,
    write_json,
    write_npz,
    write_text,
    writing,
)
from absmc.plants import Plant
from absmc.references import Reference, SinusoidReference
from absmc.robot import Robot
from absmc.safety import Safety, SafetyFault
from absmc.sensors import IDEAL, Sensor
from absmc.simulate import SimulationResult, simulate
from absmc.trajectories import joined

OMEGA = 0.35 * np.pi
AMPLITUDE_RAD = 0.2
OFFSET_RAD = 0.1
PRISMATIC_AMPLITUDE = 0.10  # fraction of the joint's range
PRISMATIC_OFFSET = 0.05
#: Time [s] over which the sinusoids are joined from the arm at rest at its offset (a
#: minimum-jerk blend; over 0.2 s its own torque rate, ≈ M·60·offset/T³, would exceed
#: 1000 N·m/s on the UR5).
SINUSOID_BLEND = 0.5
#: Joint inertia at which the disturbance has the paper's size [kg·m²].
DISTURBANCE_INERTIA = 3.0
#: The safety layer of the ``absmc track`` command by default: saturation at the URDF effort
#: limits and a torque-rate limit of 1000 N·m/s per joint (libfranka's own limit).
DEFAULT_SAFETY = Safety(effort_limit=True, torque_rate_limit=1000.0)
#: The least settling amplitudes of a trajectory run [rad or m, rad/s or m/s] (a joint the
#: trajectory does not move still gets a settling band).
TRAJECTORY_MIN_AMPLITUDE = 0.01
#: How reports name each kind of intervention, in the order they list them.
INTERVENTION_LABELS = {"rate_limited": "rate-limited", "saturated": "saturated",
                       "position_guard": "position guard", "held": "held"}


class EffortLimitWarning(UserWarning):
    """Some joints have no usable effort limit, or one too low to hold the arm up."""


@dataclass(frozen=True)
class TrackSetup:
    """The reference, initial state and disturbance of a track run on one robot.

    Attributes:
        reference: q_d(t).
        q0: Initial configuration (nq,).
        amplitude: Reference amplitude per velocity coordinate [rad] or [m].
        disturbance: d(t, q, q̇) on the plant.
        disturbance_scale: Factor on the paper's disturbance, per joint.
        center: The pose the disturbance is scaled at (the sinusoids' centre, or home).
        velocity_amplitude: Reference velocity amplitude per joint; ``amplitude`` × ω
            for the sinusoids.
        description: What the reference is, for metrics.json.
    """

    reference: Reference
    q0: np.ndarray
    amplitude: np.ndarray
    disturbance: Disturbance
    disturbance_scale: np.ndarray
    center: np.ndarray
    velocity_amplitude: np.ndarray
    description: str = "per-joint q_d = home ⊕ A sin(0.35 π t)"


@dataclass(frozen=True)
class MujocoSpec:
    """A MuJoCo plant instead of Pinocchio's (``--plant mujoco`` or ``--plant FILE.xml``).

    Attributes:
        mjcf: A user's MJCF file; ``None``: the controller's URDF compiled by MuJoCo.
        joint_map: (controller joint, MJCF joint) pairs for joints named differently.
        replace_actuators: Remove the MJCF's servos on controlled joints.
        mount_fixed: Fix an MJCF arm whose root body has a free joint.
    """

    mjcf: Path | None = None
    joint_map: tuple[tuple[str, str], ...] = ()
    replace_actuators: bool = False
    mount_fixed: bool = False

    def describe(self) -> str:
        """``mujoco (same URDF)`` or ``mujoco (FILE.xml)``."""
        return "mujoco (same URDF)" if self.mjcf is None else f"mujoco ({Path(self.mjcf).name})"

    def build(self, robot: Robot, dt: float, *, disturbance: Disturbance | None,
              substeps: int, torque_limit: bool, payload: float) -> Plant:
        """The :class:`~absmc.plants.mujoco.MujocoPlant` for controller model ``robot``.

        The same-URDF plant takes ``substeps`` and ``torque_limit`` (the URDF's effort
        limits); an MJCF keeps its own time step, integrator and actuator limits.

        Raises:
            ConfigurationError: mujoco is not installed, or an MJCF actuator is a servo.
            RobotModelError: The model does not match the controller's.
        """
        from absmc.plants.mujoco import MujocoPlant

        if self.mjcf is None:
            return MujocoPlant.from_robot(robot, dt, disturbance=disturbance, substeps=substeps,
                                          torque_limit=torque_limit, payload=payload)
        return MujocoPlant.from_mjcf(self.mjcf, robot, dt, joint_map=dict(self.joint_map),
                                     replace_actuators=self.replace_actuators,
                                     mount_fixed=self.mount_fixed, disturbance=disturbance,
                                     payload=payload)


@dataclass(frozen=True)
class TrackScenario:
    """Options of ``absmc track``.

    Attributes:
        duration: Run length [s].
        dt: Control period [s].
        substeps: RK4 steps per control period.
        payload_kg: Point mass at the tool, in the plant only [kg].
        seed: Seed of the disturbance's random part.
        controllers: Short names of the controllers to compare.
        gains: Gains; :meth:`Gains.for_robot` when ``None``.
        torque_limit: Saturate τ at the URDF effort limits.
        mass_error: Each plant body's mass and inertia scaled by a factor from
            [1 − X, 1 + X], drawn from ``seed`` (:meth:`Robot.perturbed`); 0: none.
        sensor: What the controller measures (:class:`~absmc.sensors.Sensor`).
        safety: The safety layer every controller runs behind (:class:`~absmc.Safety`), or
            ``None`` (the default; the command line's default is :data:`DEFAULT_SAFETY`).
            It comes before the plant's own saturation (``torque_limit``), which stays.
        trajectory: A reference of the user's, followed from rest at ``robot.q_home``
            instead of the sinusoids; ``None``: the sinusoids.
        plant: A MuJoCo plant (:class:`MujocoSpec`); ``None``: Pinocchio's.
        controller_gains: Per-controller gains, ``(name, gains)`` pairs (a mapping is
            taken too, kept as pairs sorted by name), e.g. from a gains file
            (:func:`absmc.read_gains_file`); a controller's entry takes precedence over
            ``gains``, a controller without one runs with ``gains`` or its default rule
            (:meth:`law_gains`).
    """

    duration: float = 10.0
    dt: float = 1e-3
    substeps: int = 2
    payload_kg: float = 0.0
    seed: int = 0
    controllers: tuple[str, ...] = ("ndo_absmc", "absmc")
    gains: Gains | None = None
    torque_limit: bool = True
    mass_error: float = 0.0
    sensor: Sensor = IDEAL
    safety: Safety | None = None
    trajectory: Reference | None = None
    plant: MujocoSpec | None = None
    controller_gains: tuple[tuple[str, LawGains], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "controller_gains", controller_gains_pairs(self.controller_gains))
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown or not self.controllers:
            raise ConfigurationError(f"unknown controller {unknown[0] if unknown else ''!r}; "
                                     f"choose from {', '.join(CONTROLLERS)}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ConfigurationError(f"duration = {self.duration!r} must be > 0 [s]")
        if not (np.isfinite(self.dt) and 0 < self.dt <= self.duration):
            raise ConfigurationError(f"dt = {self.dt!r} must be > 0 and at most the duration")
        if not (np.isfinite(self.payload_kg) and self.payload_kg >= 0):
            raise ConfigurationError(f"payload = {self.payload_kg!r} must be ≥ 0 [kg]")
        if not (np.isfinite(self.mass_error) and 0 <= self.mass_error < 1):
            raise ConfigurationError(
                f"mass error = {100 * self.mass_error:g} % must be in [0, 100) %")
        if self.safety is not None and not isinstance(self.safety, Safety):
            raise ConfigurationError(f"safety = {self.safety!r} must be an absmc.Safety or None")
        if self.plant is not None and self.mass_error:
            raise ConfigurationError("a mass error (--mass-error) is not supported on a MuJoCo "
                                     "plant")

    def plant_name(self) -> str:
        """Which plant runs: ``pinocchio`` or :meth:`MujocoSpec.describe`."""
        return "pinocchio" if self.plant is None else self.plant.describe()

    def law_gains(self, name: str, robot: Robot, shared: LawGains | None = None) -> LawGains:
        """The gains controller ``name`` runs with on ``robot``.

        Its entry of :attr:`controller_gains`, else ``shared`` (``gains``, or
        :meth:`Gains.for_robot` when ``None``) when of its class, else its default rule.
        """
        shared = shared or self.gains or Gains.for_robot(robot)
        return gains_for(self.controller_gains, name, robot, shared)


def _joint_slices(robot: Robot):
    """(name, idx_q, nq, idx_v, nv, is_prismatic) per joint with a degree of freedom."""
    m = robot.model
    for i in range(1, m.njoints):
        j = m.joints[i]
        if j.nv:
            yield m.names[i], j.idx_q, j.nq, j.idx_v, j.nv, "Prismatic" in j.shortname() or (
                j.shortname() in ("JointModelPX", "JointModelPY", "JointModelPZ"))


def track_setup(robot: Robot, seed: int = 0, duration: float = 10.0,
                trajectory: Reference | None = None,
                blend: float | None = SINUSOID_BLEND) -> TrackSetup:
    """The reference about a home pose inside the limits, q0 and the scaled disturbance.

    The sinusoids are joined from rest at their centre over ``blend``
    (:func:`absmc.trajectories.joined`, docs/design.md §11.2), so q̇_d and q̈_d start at the
    arm's (zero) while q_d starts at the centre, the initial offset away from q0: the
    tracking error the controller must remove. The disturbance is scaled at the centre.

    Args:
        robot: The controller's model.
        seed: Seed of the disturbance's random part.
        duration: Run length [s].
        trajectory: A reference of the user's (:func:`trajectory_setup`); ``None``: the
            sinusoids.
        blend: The sinusoids' blend time [s]; ``None``: the bare sinusoids, which step
            q̇_d at t = 0.

    Raises:
        ReferenceLimitError: The sinusoids or q0 would leave a joint's position limits
            (a trajectory is checked by :func:`absmc.feasibility.check` instead).
    """
    if trajectory is not None:
        return trajectory_setup(robot, trajectory, seed, duration)
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    center = robot.q_home.copy()
    amplitude = np.zeros(robot.nv)
    offset = np.zeros(robot.nv)
    for _name, iq, nq, iv, nv, prismatic in _joint_slices(robot):
        if nq != 1 or nv != 1:  # continuous (cos/sin) or multi-dof joint: no position limit
            amplitude[iv:iv + nv], offset[iv:iv + nv] = AMPLITUDE_RAD, OFFSET_RAD
            continue
        span = hi[iq] - lo[iq] if hi[iq] > lo[iq] else np.inf  # lower == upper: no limit
        if prismatic:
            a = PRISMATIC_AMPLITUDE * span if np.isfinite(span) else 0.05
            off = PRISMATIC_OFFSET * span if np.isfinite(span) else 0.025
        else:
            a, off = AMPLITUDE_RAD, OFFSET_RAD
        if np.isfinite(span):
            need = 1.1 * (a + off)
            if span < 2 * need:  # a short range: scale the motion to it
                a, off = 0.3 * span, 0.15 * span
                need = 1.1 * (a + off)
            center[iq] = np.clip(center[iq], lo[iq] + need, hi[iq] - need)
            sign = 1.0 if center[iq] <= 0.5 * (lo[iq] + hi[iq]) else -1.0
        else:
            sign = 1.0
        amplitude[iv], offset[iv] = a, sign * off
    sinusoids = SinusoidReference(amplitude, OMEGA, center=center, robot=robot)
    q0 = robot.integrate(center, offset)
    reference = (sinusoids if blend is None
                 else joined(sinusoids, center, np.zeros(robot.nv), robot, blend=blend))
    check_reference_within_limits(robot, reference, duration, q0)
    disturbance, scale = _scaled_disturbance(robot, center, seed)
    joining = "" if blend is None else f", joined from rest at the centre over {blend:g} s"
    return TrackSetup(reference, q0, amplitude, disturbance, scale, center, amplitude * OMEGA,
                      TrackSetup.description + joining)


def _scaled_disturbance(robot: Robot, center: np.ndarray, seed: int
                        ) -> tuple[Disturbance, np.ndarray]:
    """The paper's disturbance scaled to each joint's inertia at ``center``, and the scale."""
    scale = np.diag(robot.mass_matrix(center)) / DISTURBANCE_INERTIA
    return paper_disturbance(seed, nv=robot.nv, scale=scale), scale


def trajectory_setup(robot: Robot, trajectory: Reference, seed: int = 0,
                     duration: float = 10.0) -> TrackSetup:
    """A run of ``trajectory`` from rest at ``robot.q_home``, joined there without a step.

    The disturbance is the sinusoid scenario's, scaled at home. The settling amplitudes
    are half the reference's range per joint over the run (at least
    :data:`TRAJECTORY_MIN_AMPLITUDE`).
    """
    q0 = robot.q_home.copy()
    reference = joined(trajectory, q0, np.zeros(robot.nv), robot)
    times = np.linspace(0.0, duration, 400)
    q_d, v_d, _ = reference.sample(times, robot.nq, robot.nv)
    theta = np.array([robot.difference(q0, q) for q in q_d])
    amplitude = np.maximum(0.5 * np.ptp(theta, axis=0), TRAJECTORY_MIN_AMPLITUDE)
    velocity = np.maximum(0.5 * np.ptp(v_d, axis=0), TRAJECTORY_MIN_AMPLITUDE)
    disturbance, scale = _scaled_disturbance(robot, q0, seed)
    return TrackSetup(reference, q0, amplitude, disturbance, scale, q0, velocity,
                      f"{type(trajectory).__name__} of the user's, joined from rest at home")


def check_reference_within_limits(robot: Robot, reference, duration: float, q0=None,
                                  samples: int = 400) -> None:
    """Refuse a reference (or initial configuration) outside the position limits.

    Raises:
        ReferenceLimitError: Names the joint, the value and the limit crossed.
    """
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    configs = list(reference.sample(np.linspace(0.0, duration, samples), robot.nq, robot.nv)[0])
    if q0 is not None:
        configs.append(np.asarray(q0))
    for name, iq, nq, _iv, _nv, _p in _joint_slices(robot):
        if nq != 1 or not hi[iq] > lo[iq]:  # continuous, or lower == upper (no limit)
            continue
        for q in configs:
            if q[iq] < lo[iq] - 1e-12 or q[iq] > hi[iq] + 1e-12:
                raise ReferenceLimitError(name, float(q[iq]), float(lo[iq]), float(hi[iq]))


def unlimited_effort_joints(robot: Robot) -> list[str]:
    """Joints whose effort limit is 0, missing or infinite (treated as no limit)."""
    lim = robot.effort_limit
    return [robot.dof_joint_names[i] for i in range(robot.nv) if not np.isfinite(lim[i])]


def plant_robot(robot: Robot, scenario: TrackScenario) -> Robot | None:
    """The simulated arm of a track run: ``robot`` with the scenario's mass error and payload.

    Returns:
        ``None`` when the scenario has neither (the plant is then a copy of ``robot``).
    """
    plant = robot.perturbed(scenario.mass_error, scenario.seed) if scenario.mass_error else None
    if scenario.payload_kg > 0:
        plant = (plant or robot).with_payload(scenario.payload_kg)
    return plant


def scenario_plant(robot: Robot, scenario: TrackScenario, setup: TrackSetup
                   ) -> Plant | Robot | None:
    """The plant of one run: a MuJoCo plant (``scenario.plant``), else :func:`plant_robot`."""
    if scenario.plant is None:
        return plant_robot(robot, scenario)
    return scenario.plant.build(robot, scenario.dt, disturbance=setup.disturbance,
                                substeps=scenario.substeps,
                                torque_limit=scenario.torque_limit,
                                payload=scenario.payload_kg)


def run_track(robot: Robot, scenario: TrackScenario,
              progress: Callable[[str, float], None] | None = None,
              notes: Callable[[str], None] | None = None
              ) -> tuple[TrackSetup, Gains, dict[str, SimulationResult]]:
    """Run each controller of the scenario on ``robot`` (plant: :func:`scenario_plant`).

    Each controller runs with :meth:`TrackScenario.law_gains` (its entry of
    ``controller_gains``, else the shared gains returned, else its default rule) and
    behind ``scenario.safety``; a run the layer faults ends at the fault
    (its result's ``info["safety_fault"]``). Warns (EffortLimitWarning) once if some joints
    have no effort limit. A MuJoCo plant is built afresh for each controller; ``notes``
    gets its :attr:`~absmc.plants.mujoco.MujocoPlant.notes` once, one line per call.
    """
    setup = track_setup(robot, scenario.seed, scenario.duration, scenario.trajectory)
    gains = scenario.gains or Gains.for_robot(robot)
    plant = plant_robot(robot, scenario)
    free = unlimited_effort_joints(robot)
    if scenario.torque_limit and free:
        warnings.warn(f"effort limits of {len(free)} joint(s) ({', '.join(free[:4])}"
                      f"{', ...' if len(free) > 4 else ''}) are 0, missing or infinite: "
                      "treated as no limit", EffortLimitWarning, stacklevel=2)
    gravity = np.abs((plant or robot).gravity(setup.center))
    weak = [robot.dof_joint_names[i] for i in range(robot.nv)
            if gravity[i] > robot.effort_limit[i]]
    if scenario.torque_limit and weak:
        warnings.warn(f"gravity at the home pose needs more torque than the effort limit of "
                      f"{', '.join(weak)}: the arm cannot hold that pose, expect saturation and "
                      "tracking loss there", EffortLimitWarning, stacklevel=2)
    results = {}
    for i, name in enumerate(scenario.controllers):
        ctrl = make_controller(name, robot, scenario.law_gains(name, robot, gains), scenario.dt,
                               safety=scenario.safety)
        report = None if progress is None else (lambda f, n=name: progress(n, f))
        if scenario.plant is not None:
            plant = scenario_plant(robot, scenario, setup)
            for line in plant.notes if notes is not None and i == 0 else ():
                notes(line)
        results[name] = simulate(ctrl, setup.reference, duration=scenario.duration,
                                 disturbance=setup.disturbance, q0=setup.q0, plant=plant,
                                 substeps=scenario.substeps,
                                 torque_limit=scenario.torque_limit, sensor=scenario.sensor,
                                 progress=report)
    return setup, gains, results


def track_metrics(setup: TrackSetup, results: dict[str, SimulationResult]
                  ) -> dict[str, Metrics]:
    """docs/design.md §6 metrics of each run, with the reference's own amplitudes.

    A run the safety layer faulted is left out: it ended at the fault, and the metrics are
    defined over the whole run (settling until the end, the second half as steady window).
    """
    return {n: compute_metrics(r, setup.amplitude, setup.velocity_amplitude)
            for n, r in results.items()
            if "safety_fault" not in r.info}


def safety_description(safety: Safety) -> str:
    """What the layer ``safety`` does, in a few words (for a summary)."""
    effort = safety.effort_limit
    parts = ["effort saturation at the URDF limits" if effort is True
             else f"effort saturation at {effort} N·m" if effort else "no effort saturation"]
    if safety.torque_rate_limit is not None:
        parts.append(f"torque rate ≤ {safety.torque_rate_limit} N·m/s")
    if safety.position_margin is not None:
        parts.append(f"position guard {safety.position_margin} rad inside the limits")
    vmax = safety.velocity_limit
    if vmax is True:
        parts.append("velocity guard at the URDF limits")
    elif vmax:
        parts.append(f"velocity guard at {vmax} rad/s")
    parts.append(f"a non-finite measurement held for up to {safety.hold_periods} periods")
    return "; ".join(parts)


def _worst(counts: dict[str, int]) -> tuple[int, str, int]:
    """Total over the joints, the joint with the most, and its count."""
    joint = max(counts, key=counts.get)
    return sum(counts.values()), joint, counts[joint]


def _count(counts: dict[str, int], label: str | None = None) -> str:
    """``12 rate-limited (elbow_joint 9)``; without ``label``: ``12 (elbow_joint 9)``."""
    total, joint, most = _worst(counts)
    head = f"{total} {label}" if label else str(total)
    return f"{head} ({joint} {most})" if total else head


def safety_line(name: str, report: dict) -> str:
    """One line on the interventions and the fault in ``report`` of controller ``name``.

    ``report`` is a :meth:`~absmc.controllers.CompiledController.safety_report`; the line
    reads e.g. ``ndo_absmc: safety: 12 rate-limited (elbow_joint 9), 0 saturated, 0
    position guard, 0 held; no fault``: periods in which the layer changed a joint's
    torque, summed over the joints, with the joint that had the most.
    """
    counts = ", ".join(_count(report[kind], label) for kind, label in INTERVENTION_LABELS.items())
    fault = report["fault"]
    return f"{name}: safety: {counts}; {'no fault' if fault is None else SafetyFault(**fault)}"


def safety_markdown(safety: Safety, results: dict[str, SimulationResult]) -> list[str]:
    """The safety section of a summary: the layer, its interventions per kind, the faults.

    Every result must come from a controller with that layer (``info["safety"]``).
    """
    lines = ["## Safety layer", "",
             f"{safety_description(safety)} (docs/design.md §8.5). Periods in which the "
             "layer changed a joint's torque, summed over the joints (the joint with the "
             "most):", "",
             "| controller | " + " | ".join(INTERVENTION_LABELS.values()) + " | fault |",
             "|---|" + "---|" * (len(INTERVENTION_LABELS) + 1)]
    faults = []
    for name, res in results.items():
        report = res.info["safety"]
        cells = [_count(report[kind]) for kind in INTERVENTION_LABELS]
        fault = report["fault"]
        cells.append("none" if fault is None else
                     f"t = {fault['time']:.4f} s, {fault['joint']}: {fault['cause']}")
        lines.append(f"| {name} | {' | '.join(cells)} |")
        if fault is not None:
            faults.append(f"- {name}: {res.info['safety_fault']}; the run ended there, so it "
                          "has no metrics above (they are defined over the whole run).")
    return lines + ([""] + faults if faults else [])


def summary_table(robot: Robot, metrics: dict[str, Metrics],
                  results: dict[str, SimulationResult]) -> str:
    """Markdown table, one row per joint and controller."""
    rows = ["| joint | controller | settling q [s] | steady RMS z1 [rad] | chattering [N·m] "
            "| max abs τ [N·m] | effort limit [N·m] | observer RMS err / RMS d |",
            "|---|---|---|---|---|---|---|---|"]
    lim = robot.effort_limit
    for j, joint in enumerate(robot.dof_joint_names):
        for name, m in metrics.items():
            settle = f"{m.settling_time_s[j]:.2f}" if m.settled[j] else "never"
            rel = m.observer_relative_rms_error
            obs = "—" if rel is None or rel[j] is None else f"{100 * rel[j]:.1f} %"
            rows.append(f"| {joint} | {name} | {settle} | {m.rms_error_rad[j]:.1e} | "
                        f"±{m.chatter_amplitude_Nm[j]:.3g} | {m.max_abs_torque_Nm[j]:.3g} | "
                        f"{lim[j]:.4g} | {obs} |")
    viol = ", ".join(f"{n}: {r.torque_limit_violations}" for n, r in results.items())
    rows.append("")
    rows.append(f"torque-limit violations (samples with some |τ| above its limit): {viol}")
    return "\n".join(rows)


def observer_gain_summary(metrics: dict[str, Metrics]) -> str | None:
    """One sentence on what the observer buys against absmc on the same run."""
    if "ndo_absmc" not in metrics or "absmc" not in metrics:
        return None
    a, b = np.array(metrics["ndo_absmc"].rms_error_rad), np.array(metrics["absmc"].rms_error_rad)
    ca = np.array(metrics["ndo_absmc"].chatter_amplitude_Nm)
    cb = np.array(metrics["absmc"].chatter_amplitude_Nm)
    return (f"ndo_absmc vs absmc on the same run: steady RMS error {a.max():.2e} vs "
            f"{b.max():.2e} rad (worst joint, ratio {b.max() / a.max():.3g}), chattering "
            f"±{ca.max():.3g} vs ±{cb.max():.3g} N·m (worst joint).")


def write_track_outputs(out_dir: str | Path | RunFolder, robot: Robot,
                        scenario: TrackScenario, setup: TrackSetup, gains: Gains,
                        results: dict[str, SimulationResult],
                        metrics: dict[str, Metrics] | None = None) -> dict[str, Path]:
    """Write metrics.json, summary.md, figures and run.npz into ``out_dir``.

    ``metrics`` are :func:`track_metrics` of the runs when the caller has them already.
    With a safety layer, each controller's entry in metrics.json has ``safety`` (its
    :meth:`~absmc.controllers.CompiledController.safety_report`) and, when it faulted,
    ``safety_fault`` (and no §6 metrics); summary.md gets a table of the interventions.

    The files replace an earlier ``absmc track`` run in ``out_dir`` all at once, or, if
    writing fails, not at all (:func:`~absmc.output.run_folder`); ``out_dir`` may also be
    an open :class:`~absmc.output.RunFolder`, which then gets the files.

    Returns:
        Each file's path in the output folder.

    Raises:
        OutputError: The folder cannot be written, holds files absmc did not write or
            another command's run, or another absmc run is writing it.
    """
    with writing(out_dir, "track") as run:
        return run.final(_write_track_files(run.path, robot, scenario, setup, gains, results,
                                            metrics))


def _write_track_files(out: Path, robot: Robot, scenario: TrackScenario, setup: TrackSetup,
                       gains: Gains, results: dict[str, SimulationResult],
                       metrics: dict[str, Metrics] | None) -> dict[str, Path]:
    if metrics is None:
        metrics = track_metrics(setup, results)
    paths = {}
    arrays = {}
    for name, res in results.items():
        arrays.update(res.arrays(prefix=f"{name}/"))
    paths["run.npz"] = write_npz(out / "run.npz", arrays)
    shown = figures.first_joints(results, figures.MAX_JOINTS_SHOWN)
    paths["errors.png"] = write_atomically(
        out / "errors.png", lambda p: figures.error_figure(
            shown, SETTLING_FRACTION * setup.amplitude, p))
    paths["torques.png"] = write_atomically(out / "torques.png",
                                            lambda p: figures.torque_figure(shown, p))
    observed = [r for r in shown.values() if not np.all(np.isnan(r.d_hat))]
    if observed:
        paths["observer.png"] = write_atomically(
            out / "observer.png", lambda p: figures.observer_figure(observed[0], p))
    summary = [f"# absmc track {robot.name}", "", f"plant: {scenario.plant_name()}", "",
               summary_table(robot, metrics, results), ""]
    note = observer_gain_summary(metrics)
    if note:
        summary += [note, ""]
    if scenario.safety is not None:
        summary += [*safety_markdown(scenario.safety, results), ""]
    paths["summary.md"] = write_text(out / "summary.md", "\n".join(summary))
    controllers = {}
    for name, res in results.items():
        entry = {"gains": scenario.law_gains(name, robot, gains).to_dict()}
        if name in metrics:
            entry.update(metrics[name].to_dict())
        entry["torque_limit_violations"] = res.torque_limit_violations
        entry["observer_condition_held"] = res.info.get("observer_condition_held")
        for key in ("safety", "safety_fault"):
            if key in res.info:
                entry[key] = res.info[key]
        controllers[name] = entry
    doc = {
        "robot": robot.name,
        "nq": robot.nq,
        "nv": robot.nv,
        "plant": scenario.plant_name(),
        "controlled_joints": list(robot.joint_names),
        "locked_joints": {k: v.tolist() for k, v in robot.locked_joints.items()},
        "torque_limit_violations": {n: r.torque_limit_violations for n, r in results.items()},
        "scenario": {
            "duration_s": scenario.duration, "control_period_s": scenario.dt,
            "substeps": scenario.substeps, "payload_kg": scenario.payload_kg,
            "seed": scenario.seed, "torque_limit": scenario.torque_limit,
            "mass_error": scenario.mass_error, "sensor": dataclasses.asdict(scenario.sensor),
            "safety": None if scenario.safety is None else dataclasses.asdict(scenario.safety),
            "reference": setup.description,
            "amplitude": setup.amplitude.tolist(), "q0": setup.q0.tolist(),
            "center": setup.center.tolist(),
            "disturbance": "paper pattern (-1.5 dq + 2 sin t + w) × M_ii(home) / 3 kg m²",
            "disturbance_scale": setup.disturbance_scale.tolist(),
            "effort_limit_Nm": [None if not np.isfinite(x) else float(x)
                                for x in robot.effort_limit],
        },
        "controllers": controllers,
    }
    paths["metrics.json"] = write_json(out / "metrics.json", doc)
    return paths
