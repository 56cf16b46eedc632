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

import numpy as np

from absmc.controllers.base import Controller, checked_torque
from absmc.disturbances import Disturbance
from absmc.errors import ConfigurationError, DivergenceError, NonFiniteTorqueError, ShapeError
from absmc.loop import same_period
from absmc.plants import PinocchioPlant, Plant
from absmc.references import Reference
from absmc.robot import Robot
from absmc.sensors import Sensor


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one closed-loop run, sampled at the control period.

    Arrays have one row per sample k = 0..N (t_k = k h).

    Attributes:
        controller: The controller's short name.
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


def simulate(
    controller: Controller,
    reference: Reference,
    *,
    duration: float = 10.0,
    disturbance: Disturbance | None = None,
    q0=None,
    v0=None,
    plant: Robot | Plant | None = None,
    substeps: int = 4,
    torque_limit: bool | np.ndarray = False,
    velocity_bound: float = 1e3,
    sensor: Sensor | None = None,
    progress: Callable[[float], None] | None = None,
    feed_applied: bool = True,
) -> SimulationResult:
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
    if not isinstance(controller, Controller):
        raise ConfigurationError(f"controller = {type(controller).__name__} object: simulate "
                                 "runs an absmc.Controller (a subclass implementing law())")
    h = controller.dt
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigurationError(f"duration = {duration!r} must be a finite number > 0 [s]")
    if h > duration:
        raise ConfigurationError(f"control period dt = {h} s is longer than the run ({duration} s)")
    model = controller.robot
    plant, mismatch = _plant(plant, controller, disturbance, substeps, torque_limit,
                             velocity_bound)
    if (plant.nq, plant.nv) != (model.nq, model.nv):
        raise ShapeError(f"plant has nq={plant.nq}, nv={plant.nv} but the controller's model "
                         f"has nq={model.nq}, nv={model.nv}")

    n_steps = int(round(duration / h))
    rows = n_steps + 1
    record = rows * 8 * (2 * model.nq + 10 * model.nv + 1)  # the result's arrays [bytes]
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
    q = model.check_q(rec["q_ref"][0] if q0 is None else q0, "q0").copy()
    v = model.check_v(np.zeros(model.nv) if v0 is None else v0, "v0").copy()
    if sensor is not None:
        sensor.check_run(duration, h)  # a delay the run is too short for
    stream = None if sensor is None or sensor.ideal else sensor.stream(model)
    plant.reset(q, v, periods=n_steps)
    controller.reset(q, v, tau0=plant.holding_torque())  # bumpless (docs/design.md §8.5)
    # d̂ and D̂ as buffers the controller updates in place, else read after each step
    live = controller.estimate_buffers()
    d_hat_buffer, D_hat_buffer = (None, None) if live is None else live
    if live is not None:
        for name, buffer in zip(("d_hat", "D_hat"), live, strict=True):
            if buffer is None:
                rec[name][:] = np.nan
    disturbed = plant.disturbance is not None
    if not disturbed:
        rec["d"][:] = 0.0
    saturates = np.isfinite(plant.effort_limit).any()
    violations = 0
    report_every = max(1, rows // 100)
    rec_q, rec_v, rec_tau, rec_applied, rec_d, rec_dh, rec_Dh = (rec[name] for name in (
        "q", "v", "tau", "tau_applied", "d", "d_hat", "D_hat"))
    # p = M q̇ and β = Cᵀ q̇ − G at the samples, for the lumped d of a plant of its own
    momentum = (None if not mismatch or isinstance(plant, PinocchioPlant) else
                (np.full((rows, model.nv), np.nan), np.full((rows, model.nv), np.nan)))
    # the periods in one compiled loop where the plant has one (docs/design.md §8.7)
    fast = plant.compiled_periods(controller, rec, feed_applied=feed_applied,
                                  sensed=stream is not None, momentum=momentum)
    times = t_rec.tolist()
    q_refs, v_refs, a_refs = rec["q_ref"], rec["v_ref"], rec["a_ref"]
    clipped = False  # whether the last period's applied τ differs from the commanded one
    guarded = getattr(controller, "safety", None) is not None
    end = n_steps  # the last sample: earlier when the safety layer faults
    k = 0
    while True:
        if fast is not None and k < n_steps:
            chunk_end = min(n_steps, k + report_every)
            k, clipped, added, faulted = fast.run(k, chunk_end, clipped)
            violations += added
            if progress is not None:
                progress(k / n_steps)
            if faulted:  # sample k is recorded; the run ends on the fault
                end = k
                if saturates:
                    rec_applied[k] = plant.saturate(rec_tau[k])
                break
            if k == chunk_end < n_steps:
                continue
            # else sample k here: the last one, or one the compiled step left to Python
        t, q_d, v_d, a_d = times[k], q_refs[k], v_refs[k], a_refs[k]
        rec_q[k], rec_v[k] = q, v = plant.q, plant.v
        if stream is not None:
            q, v = stream.measure(q, v)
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
        if guarded and controller.fault is not None:  # the run ends on the fault
            end = k
        if k == end:  # the last sample's torque is never applied
            if saturates:
                rec_applied[k] = plant.saturate(tau)
            break
        plant.advance(tau)
        if saturates:
            rec_applied[k] = plant.tau_applied
            violations += plant.saturated
            clipped = feed_applied and plant.saturated
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
        k += 1
    if progress is not None:
        progress(1.0)
    if end < n_steps:
        rec = {name: array[:end + 1] for name, array in rec.items()}
        rec_q, rec_tau, rec_applied = rec["q"], rec["tau"], rec["tau_applied"]
        t_rec = t_rec[:end + 1]
    if not saturates:  # τ was applied as commanded
        rec_applied[:] = rec_tau
    if model.is_vector_space:
        rec["z1"] = rec_q - rec["q_ref"]  # q ⊖ q_d
    else:
        rec["z1"] = np.array([model.difference(qd, qk)
                              for qd, qk in zip(rec["q_ref"], rec_q, strict=True)])
    d_lumped = None
    if mismatch or violations and not feed_applied:
        fed = rec_applied if feed_applied else rec_tau
        d_lumped = (_lumped_disturbance(model, plant.robot, rec, fed)
                    if isinstance(plant, PinocchioPlant) else
                    _one_step_disturbance(model, rec, fed, h, momentum))
    info = {}
    if guarded:
        info["safety"] = controller.safety_report()
        if controller.fault is not None:
            info["safety_fault"] = str(controller.fault)
    observer = getattr(controller, "observer", None)
    if observer is not None and hasattr(observer, "check_condition"):
        info["observer_condition_held"] = observer.check_condition()
        info["mdot_norm_sup"] = observer.mdot_norm_sup
    return SimulationResult(
        controller=controller.name or type(controller).__name__,
        robot=model.name,
        joint_names=model.dof_joint_names,
        dt=h,
        t=t_rec,
        torque_limit_violations=violations,
        info=info,
        d_lumped=d_lumped,
        **rec,
    )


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


def _one_step_disturbance(model: Robot, rec: dict, fed: np.ndarray, h: float,
                          momentum: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The lumped d over each period, seen through the controller's model, for any plant.

    y_k = (p_{k+1} − p_k)/h − τ_k − C_kᵀ q̇_k + G_k with p = M_c q̇ (docs/design.md §3.3):
    the one-step estimate the NDO itself is built on, here from the plant's true recorded
    state, so it needs no access to the plant's dynamics (a MuJoCo plant, a real robot). Row
    k is the mean over period k; the last row repeats the one before. M_c q̇ is RNEA's
    M q̈ + G at zero velocity and q̈ = q̇, minus G. ``momentum``: (p, β) rows the run
    already has (from the controller's own passes at the true state), NaN where it has not.
    """
    q, v = rec["q"], rec["v"]
    zero = np.zeros(model.nv)
    if momentum is None:
        p, beta = np.empty_like(v), np.empty_like(v)
        todo = range(len(q))
    else:
        p, beta = (x[:len(q)] for x in momentum)
        todo = np.flatnonzero(np.isnan(p[:, 0])).tolist()
    for k in todo:
        qk, vk = q[k], v[k]
        g = model.gravity(qk)
        p[k] = model.inverse_dynamics(qk, zero, vk) - g
        beta[k] = model.coriolis_matrix(qk, vk).T @ vk - g
    out = np.empty_like(rec["d"])
    out[:-1] = (p[1:] - p[:-1]) / h - fed[:-1] - beta[:-1]
    out[-1] = out[-2] if len(out) > 1 else 0.0
    return out


def _lumped_disturbance(model: Robot, plant: Robot, rec: dict, fed: np.ndarray) -> np.ndarray:
    """M_c(q) q̈ + C_c q̇ + G_c − τ_fed at each sample, q̈ from the plant (docs/design.md §9).

    The lumped d of docs/design.md §1 that an observer on the controller's model should
    estimate when it is fed the torques ``fed`` (N+1, nv) (commanded or applied);
    evaluated once after the run, off the control loop: ABA on the plant, RNEA on the
    controller's model.
    """
    out = np.empty_like(rec["d"])
    forcing = rec["tau_applied"] + rec["d"]
    for k, (q, v) in enumerate(zip(rec["q"], rec["v"], strict=True)):
        out[k] = model.inverse_dynamics(q, v, plant.forward_dynamics(q, v, forcing[k]))
    out -= fed
    return out
