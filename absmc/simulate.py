"""Closed-loop simulation: the controller at its period with zero-order hold on a plant.

The plant (:class:`absmc.plants.Plant`; by default a :class:`~absmc.plants.PinocchioPlant`,
RK4 with Pinocchio's ABA, docs/design.md §9) is advanced one control period at a time under
the torque the controller returned; the loop records the state, the reference, τ, the
applied τ, the disturbance and the controller's estimates at every sample. The reference is
sampled once per run (:meth:`Reference.sample`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from absmc.controllers.base import Controller, checked_torque
from absmc.disturbances import Disturbance
from absmc.errors import ConfigurationError, DivergenceError, NonFiniteTorqueError, ShapeError
from absmc.loop import same_period
from absmc.plants import PinocchioPlant, Plant
from absmc.references import Reference
from absmc.robot import Robot
from absmc.sensors import Sensor

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one closed-loop run, sampled at the control period.

    Arrays have one row per sample k = 0..N (t_k = k h).

    Attributes:
        controller: The controller's short name.
        label: Its human name in figures and tables (:attr:`Controller.label`); empty
            when it has none.
        robot: The robot's name.
        joint_names: Names of the velocity coordinates (nv,).
        dt: Control period h in [s].
        t: Sample times (N+1,) in [s].
        q: Configurations (N+1, nq).
        v: Velocities q̇ (N+1, nv).
        q_ref, v_ref, a_ref: Reference q_d (N+1, nq), q̇_d, q̈_d (N+1, nv).
        z1: Position error q ⊖ q_d (N+1, nv).
        tau: Commanded torque (N+1, nv) in [N·m].
        tau_applied: Torque the plant received after saturation (N+1, nv).
        d: The disturbance injected into the plant at the samples (N+1, nv) in [N·m].
        d_hat: Observer estimate d̂ (N+1, nv), NaN without an observer.
        D_hat: Adaptive estimate D̂ (N+1, nv), NaN without adaptation.
        torque_limit_violations: Samples at which some |τ_i| exceeded its limit.
        info: Free-form run facts (observer condition, options).
        d_lumped: What an observer on the controller's model should estimate,
            M_c q̈ + C_c q̇ + G_c − τ with τ the torque it was fed (docs/design.md §1's
            lumped d: injected disturbance, model error, and saturation when it was fed the
            commanded τ), when the plant differs from the controller's model or τ was
            saturated and not fed back; ``None`` when it equals ``d``.
    """

    controller: str
    robot: str
    joint_names: tuple[str, ...]
    dt: float
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    z1: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    d: np.ndarray
    d_hat: np.ndarray
    D_hat: np.ndarray
    torque_limit_violations: int = 0
    info: dict = field(default_factory=dict)
    d_lumped: np.ndarray | None = None
    label: str = ""

    ARRAYS = ("t", "q", "v", "q_ref", "v_ref", "a_ref", "z1", "tau", "tau_applied", "d",
              "d_hat", "D_hat")

    @property
    def dz1(self) -> np.ndarray:
        """Velocity error q̇ − q̇_d (N+1, nv)."""
        return self.v - self.v_ref

    @property
    def duration(self) -> float:
        """Run length in [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def observed_d(self) -> np.ndarray:
        """The disturbance d̂ is to be compared with: ``d_lumped``, else ``d``."""
        return self.d if self.d_lumped is None else self.d_lumped

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The named arrays, keys prefixed (for ``np.savez``)."""
        out = {prefix + name: getattr(self, name) for name in self.ARRAYS}
        if self.d_lumped is not None:
            out[prefix + "d_lumped"] = self.d_lumped
        return out


#: Largest result :func:`simulate` records [bytes] (a 10-minute 6-joint run at 1 kHz takes
#: about 0.3 GiB).
MAX_RECORD_BYTES = 8 * 2**30


def simulate(controller: Controller, reference: Reference, *, duration: float = 10.0,
             disturbance: Disturbance | None = None, q0: ArrayLike | None = None,
             v0: ArrayLike | None = None,
             plant: Robot | Plant | None = None, substeps: int = 4,
             torque_limit: bool | np.ndarray = False, velocity_bound: float = 1e3,
             sensor: Sensor | None = None, progress: Callable[[float], None] | None = None,
             feed_applied: bool = True) -> SimulationResult:
    """Run ``controller`` in closed loop on ``plant`` tracking ``reference``.

    Args:
        controller: A controller; it is reset here with (q0, v0). Its ``dt`` is the
            control period h.
        reference: The reference q_d(t).
        duration: Run length in [s]; N = round(duration / h) periods.
        disturbance: d(t, q, q̇) acting on the plant, or ``None``.
        q0: Initial configuration (nq,); q_d(0) by default.
        v0: Initial velocity (nv,); zero by default.
        plant: The simulated arm: a :class:`Robot` (simulated by a
            :class:`~absmc.plants.PinocchioPlant` with ``disturbance``, ``substeps``,
            ``torque_limit`` and ``velocity_bound``), a :class:`~absmc.plants.Plant` of the
            controller's period (those four options are then its own), or ``None`` for a
            copy of the controller's model (no model mismatch). Must have the controller
            robot's nq and nv.
        substeps: RK4 steps per control period.
        torque_limit: ``True`` saturates τ at the plant's effort limits, an (nv,) array
            at those limits [N·m], ``False`` not at all.
        velocity_bound: |q̇_i| above this [rad/s] counts as divergence.
        sensor: What the controller measures (noise, encoder counts, delay); the exact
            state by default. The result records the plant's true state.
        progress: Called with the fraction done, about every 1 %.
        feed_applied: After a period in which the plant clipped τ, give the controller the
            torque the plant applied (``tau_applied``), so that its observer does not book
            the clipping as disturbance; ``False``: it takes the τ it commanded.

    Returns:
        The time series of the run.

    Raises:
        ConfigurationError: Inconsistent duration, period, substeps or plant options.
        DivergenceError: A state became non-finite or left the bound; names time and joint.
        ShapeError: The controller returned no vector of nv real numbers.
    """
    _check_run(controller, duration)
    plant, mismatch = _plant(plant, controller, disturbance, substeps, torque_limit,
                             velocity_bound)
    run = _start(controller, reference, plant, duration, q0, v0, sensor, feed_applied)
    end, violations = _periods(controller, plant, run, progress, feed_applied)
    if progress is not None:
        progress(1.0)
    return _result(controller, plant, run, end, violations,
                   mismatch or violations and not feed_applied, feed_applied)


@dataclass(frozen=True)
class _Run:
    """What :func:`simulate` prepares before the first period.

    Attributes:
        n_steps: The number of periods N.
        t: Sample times (N+1,) [s].
        times: The same, as a list of floats.
        rec: The records by name, (N+1, n) each, filled as the run goes.
        stream: The sensor's measurement stream, or ``None`` for the exact state.
        live: The controller's :meth:`~Controller.estimate_buffers`.
        disturbed: Whether the plant has a disturbance.
        saturates: Whether the plant has an effort limit.
        momentum: The plant's :meth:`~absmc.plants.Plant.lumped_records`.
        fast: The plant's :meth:`~absmc.plants.Plant.compiled_periods`, or ``None``.
    """

    n_steps: int
    t: np.ndarray
    times: list
    rec: dict
    stream: object
    live: tuple | None
    disturbed: bool
    saturates: bool
    momentum: tuple | None
    fast: object


def _check_run(controller: Controller, duration: float) -> None:
    """A ConfigurationError unless ``controller`` is a Controller and ``duration`` fits it."""
    if not isinstance(controller, Controller):
        raise ConfigurationError(f"controller = {type(controller).__name__} object: simulate "
                                 "runs an absmc.Controller (a subclass implementing law())")
    h = controller.dt
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigurationError(f"duration = {duration!r} must be a finite number > 0 [s]")
    if h > duration:
        raise ConfigurationError(f"control period dt = {h} s is longer than the run ({duration} s)")


def _records(model: Robot, reference: Reference, duration: float, h: float,
             sensor: Sensor | None) -> tuple[int, np.ndarray, dict]:
    """N, the sample times and the empty records of a run, the reference sampled in them.

    Raises:
        ConfigurationError: The records (and the sensor's noise) would take more than
            :data:`MAX_RECORD_BYTES`.
    """
    n_steps = int(round(duration / h))
    rows = n_steps + 1
    noisy = 0 if sensor is None else bool(sensor.q_noise_std) + bool(sensor.v_noise_std)
    # the result's arrays and the noise drawn for the run [bytes]
    record = rows * 8 * (2 * model.nq + (10 + noisy) * model.nv + 1)
    if record > MAX_RECORD_BYTES:
        raise ConfigurationError(
            f"duration = {duration:g} s at dt = {h:g} s is {rows:.3g} samples: the result would "
            f"take {record / 2**30:.3g} GiB (limit {MAX_RECORD_BYTES / 2**30:g} GiB); shorten "
            "the run or lengthen dt")
    t_rec = h * np.arange(rows)
    rec = {name: np.empty((rows, n)) for name, n in (
        ("q", model.nq), ("v", model.nv), ("tau", model.nv), ("tau_applied", model.nv),
        ("d", model.nv), ("d_hat", model.nv), ("D_hat", model.nv))}
    rec["q_ref"], rec["v_ref"], rec["a_ref"] = reference.sample(t_rec, model.nq, model.nv)
    return n_steps, t_rec, rec


def _start(controller: Controller, reference: Reference, plant: Plant, duration: float,
           q0, v0, sensor: Sensor | None, feed_applied: bool) -> _Run:
    """The records, both resets at (q0, q̇0) and the plant's compiled periods, if any."""
    model, h = controller.robot, controller.dt
    if (plant.nq, plant.nv) != (model.nq, model.nv):
        raise ShapeError(f"plant has nq={plant.nq}, nv={plant.nv} but the controller's model "
                         f"has nq={model.nq}, nv={model.nv}")
    n_steps, t_rec, rec = _records(model, reference, duration, h, sensor)
    q = model.check_q(rec["q_ref"][0] if q0 is None else q0, "q0").copy()
    v = model.check_v(np.zeros(model.nv) if v0 is None else v0, "v0").copy()
    if sensor is not None:
        sensor.check_run(duration, h)  # a delay the run is too short for
    stream = None if sensor is None or sensor.ideal else sensor.stream(model, n_steps + 1)
    plant.reset(q, v, periods=n_steps)
    controller.reset(q, v, tau0=_holding_torque(plant, model))  # bumpless (§8.5)
    # d̂ and D̂ as buffers the controller updates in place, else read after each step
    live = controller.estimate_buffers()
    if live is not None:
        for name, buffer in zip(("d_hat", "D_hat"), live, strict=True):
            if buffer is None:
                rec[name][:] = np.nan
    disturbed = plant.disturbance is not None
    if not disturbed:
        rec["d"][:] = 0.0
    momentum = plant.lumped_records(n_steps + 1)  # filled by a compiled loop, if any
    # the periods in one compiled loop where the plant has one (docs/design.md §8.7)
    fast = plant.compiled_periods(controller, rec, feed_applied=feed_applied,
                                  sensor=stream, momentum=momentum)
    return _Run(n_steps, t_rec, t_rec.tolist(), rec, stream, live, disturbed,
                bool(np.isfinite(plant.effort_limit).any()), momentum, fast)


def _periods(controller: Controller, plant: Plant, run: _Run, progress, feed_applied: bool
             ) -> tuple[int, int]:
    """The run's periods: (its last sample, the periods that clipped τ).

    Chunks of about 1 % of the run in the plant's compiled loop when it has one, a sample
    it leaves (the last one, say) in :func:`_python_periods`; all in that one without.
    """
    n_steps, fast = run.n_steps, run.fast
    every = max(1, (n_steps + 1) // 100)
    k, clipped, violations = 0, False, 0
    if fast is not None and progress is not None:
        progress(0.0)  # as the Python loop reports its first sample
    while fast is not None and k < n_steps:
        chunk_end = min(n_steps, k + every)
        k, clipped, added, faulted = fast.run(k, chunk_end, clipped)
        violations += added
        if progress is not None:
            progress(k / n_steps)
        if faulted:  # sample k is recorded; the run ends on the fault
            if run.saturates:
                run.rec["tau_applied"][k] = plant.saturate(run.rec["tau"][k])
            return k, violations
        if k < chunk_end:  # sample k is left to Python
            k, clipped, added, ended = _python_periods(controller, plant, run, k, k + 1,
                                                       clipped, progress, feed_applied, every)
            violations += added
            if ended:
                return k, violations
    k, _, added, _ = _python_periods(controller, plant, run, k, n_steps + 1, clipped, progress,
                                     feed_applied, every)
    return k, violations + added


def _python_periods(controller: Controller, plant: Plant, run: _Run, k0: int, k1: int,
                    clipped: bool, progress, feed_applied: bool, every: int
                    ) -> tuple[int, bool, int, bool]:
    """Samples k0 … k1 − 1 of the run in Python, each followed by its period but the last.

    ``clipped``: whether the period before sample k0 clipped τ; progress is reported at
    the samples that are multiples of ``every``. Returns (k, clipped, violations, ended):
    the next sample, whether the last period clipped τ, the periods that did, and whether
    the run ended at sample k (the last sample, or the safety layer's fault).
    """
    model, n_steps, stream, saturates = controller.robot, run.n_steps, run.stream, run.saturates
    disturbed, live, rec, times = run.disturbed, run.live, run.rec, run.times
    d_hat_buffer, D_hat_buffer = (None, None) if live is None else live
    rec_q, rec_v, rec_tau, rec_applied, rec_d, rec_dh, rec_Dh = (rec[name] for name in (
        "q", "v", "tau", "tau_applied", "d", "d_hat", "D_hat"))
    q_refs, v_refs, a_refs = rec["q_ref"], rec["v_ref"], rec["a_ref"]
    guarded, violations = controller.safety is not None, 0
    for k in range(k0, k1):
        t, q_d, v_d, a_d = times[k], q_refs[k], v_refs[k], a_refs[k]
        rec_q[k], rec_v[k] = q, v = plant.q, plant.v
        if stream is not None:
            q, v = stream.measure(k, rec_q, rec_v)
        try:
            if clipped:  # the observer takes what was applied (docs/design.md §9)
                tau = controller(q, v, q_d, v_d, a_d, tau_applied=plant.tau_applied)
            else:
                tau = controller(q, v, q_d, v_d, a_d)
        except NonFiniteTorqueError as exc:
            raise DivergenceError(t, exc.joint, "controller torque is not finite") from None
        tau = checked_torque(tau, model.nv, controller, "()")  # a user's may be of any type
        # τ·τ is finite whenever τ is (short of overflow, which the full check clears)
        if not math.isfinite(tau.dot(tau)) and not np.all(np.isfinite(tau)):
            j = int(np.flatnonzero(~np.isfinite(tau))[0])
            raise DivergenceError(t, model.dof_joint_names[j], "controller torque is not finite")
        rec_tau[k] = tau
        if disturbed:
            rec_d[k] = plant.disturbance
        if live is None:
            d_hat, D_hat = controller.d_hat, controller.D_hat
            rec_dh[k] = np.nan if d_hat is None else d_hat
            rec_Dh[k] = np.nan if D_hat is None else D_hat
        else:
            if d_hat_buffer is not None:
                rec_dh[k] = d_hat_buffer
            if D_hat_buffer is not None:
                rec_Dh[k] = D_hat_buffer
        # the run ends here (the last sample's torque is never applied), or on the fault
        if k == n_steps or guarded and controller.fault is not None:
            if saturates:
                rec_applied[k] = plant.saturate(tau)
            return k, clipped, violations, True
        plant.advance(tau)
        if saturates:
            rec_applied[k] = plant.tau_applied
            violations += plant.saturated
            clipped = feed_applied and plant.saturated
        if progress is not None and k % every == 0:
            progress(k / n_steps)
    return k1, clipped, violations, False


def _result(controller: Controller, plant: Plant, run: _Run, end: int, violations: int,
            lumped: bool, feed_applied: bool) -> SimulationResult:
    """The run's result, its records cut at sample ``end`` (a fault's, or N).

    ``lumped``: whether to record d_lumped (a plant not the controller's model, or τ
    clipped and not fed back).
    """
    model, rec, t_rec = controller.robot, run.rec, run.t
    if end < run.n_steps:
        rec = {name: array[:end + 1] for name, array in rec.items()}
        t_rec = t_rec[:end + 1]
    if not run.saturates:  # τ was applied as commanded
        rec["tau_applied"][:] = rec["tau"]
    if model.is_vector_space:
        rec["z1"] = rec["q"] - rec["q_ref"]  # q ⊖ q_d
    else:
        rec["z1"] = np.array([model.difference(qd, qk)
                              for qd, qk in zip(rec["q_ref"], rec["q"], strict=True)])
    d_lumped = None
    if lumped:
        fed = rec["tau_applied"] if feed_applied else rec["tau"]
        d_lumped = plant.lumped_disturbance(model, rec, fed, controller.dt, run.momentum)
    return SimulationResult(
        controller=controller.name or type(controller).__name__, robot=model.name,
        joint_names=model.dof_joint_names, dt=controller.dt, t=t_rec,
        torque_limit_violations=violations, info=_info(controller), d_lumped=d_lumped,
        label=controller.label, **rec)


def _info(controller: Controller) -> dict:
    """The run's facts: the safety layer's report and fault, the observer's diagnostics."""
    info = {}
    if controller.safety is not None:
        info["safety"] = controller.safety_report()
        if controller.fault is not None:
            info["safety_fault"] = str(controller.fault)
    info.update(controller.diagnostics())
    return info


def _holding_torque(plant: Plant, model: Robot) -> np.ndarray | None:
    """The torque the plant holds at its start (:meth:`Plant.holding_torque`), checked.

    Raises:
        DivergenceError: It is not finite (the plant's dynamics at q0 are not), naming the
            joint, at t = 0.
    """
    held = plant.holding_torque()
    if held is not None and not np.all(np.isfinite(held)):
        joint = model.dof_joint_names[int(np.flatnonzero(~np.isfinite(held))[0])]
        raise DivergenceError(0.0, joint, "the plant's torque to hold its start state is not "
                                          "finite (its C q̇ + G at q0 is not)")
    return held


def _plant(plant, controller: Controller, disturbance, substeps, torque_limit,
           velocity_bound) -> tuple[Plant, bool]:
    """The run's plant, and whether it differs from the controller's model."""
    if isinstance(plant, Plant):
        if not same_period(plant.dt, controller.dt):
            raise ConfigurationError(f"the plant advances {plant.dt!r} s per period but the "
                                     f"controller's period is {controller.dt!r} s")
        return plant, True
    if plant is not None and not isinstance(plant, Robot):
        raise ConfigurationError(
            f"plant = {type(plant).__name__} object: give an absmc.Robot (simulated by a "
            "PinocchioPlant), an absmc.plants.Plant (a subclass providing dt, nq, nv, "
            "effort_limit, reset(q0, v0, periods=), advance(tau), q, v and tau_applied), or "
            "None (a copy of the controller's model)")
    mismatch = plant is not None
    robot = controller.robot.copy() if plant is None else plant
    return PinocchioPlant(robot, controller.dt, disturbance=disturbance, substeps=substeps,
                          torque_limit=torque_limit, velocity_bound=velocity_bound), mismatch
