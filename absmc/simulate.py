"""Closed-loop simulation: controller at its period with zero-order hold, plant by RK4.

The plant integrates M q̈ + C q̇ + G = τ + d with Pinocchio's ABA by classical RK4 in the
tangent space (q advanced with ``pin.integrate``, so joints with nq ≠ nv are handled),
``substeps`` RK4 steps per control period, τ held constant over the period and d
evaluated at every stage.

Speed (SPEC §8): on a vector-space model (:attr:`Robot.is_vector_space`, where
``pin.integrate`` is q + dv bit for bit) the stage arithmetic runs compiled on
preallocated buffers and ABA writes into the plant's data without copies; d at the first
stage of a period is the recorded d(t_k, q_k, q̇_k), evaluated once; d's time-only terms
are sampled ahead (:mod:`absmc.forcing`); the reference is sampled once per run
(:meth:`Reference.sample`); the record's rows hold the state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from absmc.controllers.base import Controller
from absmc.disturbances import Disturbance
from absmc.errors import ConfigurationError, DivergenceError, ShapeError
from absmc.forcing import Forcing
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
            M_c q̈ + C_c q̇ + G_c − τ (SPEC §1's lumped d: injected disturbance, model
            error and saturation), when the plant differs from the controller's model or
            τ was saturated; ``None`` when it equals ``d``.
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


class _RK4:
    """Classical RK4 steps of the plant under a held torque τ and the disturbance d.

    d at a stage comes from :meth:`absmc.forcing.Forcing.load` (its time-only part
    sampled ahead and passed in as ``d_time``).

    Args:
        plant: The simulated robot.
        forcing: The run's disturbance, or ``None``.
        velocity_bound: |q̇_i| above this [rad/s] makes :meth:`step` report a bad state.
    """

    def __init__(self, plant: Robot, forcing: Forcing | None, velocity_bound: float):
        self.plant = plant
        self.forcing = forcing
        self.velocity_bound = float(velocity_bound)
        #: ``step(q, v, tau, t, h, d_first=None, d_time=None)`` → (q, q̇, ok): one RK4 step
        #: of h [s] from time t [s]; ``ok`` says the new state is finite and within the
        #: velocity bound. ``d_first`` is the whole d(t, q, q̇) when the caller has it,
        #: ``d_time`` (3, nv) the time-only part at t, t + h/2 and t + h, or ``None``. The
        #: new q, q̇ may be buffers that the next step overwrites (and may take as its q,
        #: q̇): copy them to keep them.
        native_model = plant.native_model()
        if native_model is not None and (forcing is None or forcing.state is None):
            self.step = self._native_step(native_model)
        else:
            self.step = self._vector_step() if plant.is_vector_space else self._step_manifold

    def _native_step(self, native_model):
        """The step as one call of absmc._native (:func:`absmc.native.plant_step`).

        Taken unless the disturbance has terms that depend on the state other than viscous
        friction (those are Python calls at each stage).
        """
        from absmc import native

        q_next, v_next = np.zeros(self.plant.nq), np.zeros(self.plant.nv)
        run = native.plant_step(native_model, q_next, v_next, self.velocity_bound)
        k = None if self.forcing is None else self.forcing.viscous

        def step(q, v, tau, t, h, d_first=None, d_time=None):
            ok = run(q, v, tau, h, d_first, d_time, k)
            if ok is None:  # an input of another layout: as contiguous float64 copies
                ok = run(*(np.ascontiguousarray(x, dtype=float) for x in (q, v, tau)), h,
                         d_first, None if d_time is None else np.ascontiguousarray(d_time), k)
            return q_next, v_next, ok
        return step

    def _vector_step(self):
        """The step on a vector space: compiled stages on preallocated buffers, as a closure."""
        plant, forcing, bound = self.plant, self.forcing, self.velocity_bound
        from absmc.controllers.base import compiled_kernels

        kernels = compiled_kernels()
        stage = kernels.entry_point(kernels.rk4_stage)
        aba, m, data = pin.aba, plant.model, plant.data
        r, tau_d, a = np.zeros((9, plant.nv)), np.zeros(plant.nv), plant.acceleration_view()
        q_s, v_s = r[0], r[1]  # the state each stage evaluates

        if forcing is None:
            def step(q, v, tau, t, h, d_first=None, d_time=None):
                aba(m, data, q, v, tau)
                stage(0, h, q, v, a, r, bound)
                aba(m, data, q_s, v_s, tau)
                stage(1, h, q, v, a, r, bound)
                aba(m, data, q_s, v_s, tau)
                stage(2, h, q, v, a, r, bound)
                aba(m, data, q_s, v_s, tau)
                return r[7], r[8], stage(3, h, q, v, a, r, bound)
            return step

        load = forcing.load

        def step(q, v, tau, t, h, d_first=None, d_time=None):
            for i, ts in enumerate((t, t + 0.5 * h, t + 0.5 * h, t + h)):
                qs, vs = (q, v) if i == 0 else (q_s, v_s)
                if i == 0 and d_first is not None:
                    np.add(tau, d_first, out=tau_d)
                else:
                    load(tau_d, tau, None if d_time is None else d_time[_TIME_ROW[i]], ts, qs, vs)
                aba(m, data, qs, vs, tau_d)
                ok = stage(i, h, q, v, a, r, bound)
            return r[7], r[8], ok
        return step

    def _step_manifold(self, q, v, tau, t, h, d_first, d_time):
        plant = self.plant
        tau_d = np.empty(plant.nv)

        def accel(i, tq, qq, vv):
            if i == 0 and d_first is not None:
                return plant.forward_dynamics(qq, vv, tau + d_first)
            if self.forcing is None:
                return plant.forward_dynamics(qq, vv, tau)
            self.forcing.load(tau_d, tau, None if d_time is None else d_time[_TIME_ROW[i]],
                              tq, qq, vv)
            return plant.forward_dynamics(qq, vv, tau_d)

        a1 = accel(0, t, q, v)
        q2, v2 = plant.integrate(q, 0.5 * h * v), v + 0.5 * h * a1
        a2 = accel(1, t + 0.5 * h, q2, v2)
        q3, v3 = plant.integrate(q, 0.5 * h * v2), v + 0.5 * h * a2
        a3 = accel(2, t + 0.5 * h, q3, v3)
        q4, v4 = plant.integrate(q, h * v3), v + h * a3
        a4 = accel(3, t + h, q4, v4)
        q_next = plant.integrate(q, h / 6.0 * (v + 2 * v2 + 2 * v3 + v4))
        v_next = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        ok = bool(np.all(np.isfinite(q_next)) and np.all(np.abs(v_next) <= self.velocity_bound))
        return q_next, v_next, ok


#: Row of the time-only part (at t, t + h/2, t + h) that each RK4 stage takes.
_TIME_ROW = (0, 1, 1, 2)


def simulate(
    controller: Controller,
    reference: Reference,
    *,
    duration: float = 10.0,
    disturbance: Disturbance | None = None,
    q0=None,
    v0=None,
    plant: Robot | None = None,
    substeps: int = 4,
    torque_limit: bool | np.ndarray = False,
    velocity_bound: float = 1e3,
    sensor: Sensor | None = None,
    progress: Callable[[float], None] | None = None,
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
        plant: The simulated robot; a copy of the controller's model by default (no
            model mismatch). Must have the controller robot's nq and nv.
        substeps: RK4 steps per control period.
        torque_limit: ``True`` saturates τ at the plant's effort limits, an (nv,) array
            at those limits [N·m], ``False`` not at all.
        velocity_bound: |q̇_i| above this [rad/s] counts as divergence.
        sensor: What the controller measures (noise, encoder counts, delay); the exact
            state by default. The result records the plant's true state.
        progress: Called with the fraction done, about every 1 %.

    Returns:
        The time series of the run.

    Raises:
        ConfigurationError: Inconsistent duration, period or substeps.
        DivergenceError: A state became non-finite or left the bound; names time and joint.
    """
    h = controller.dt
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigurationError(f"duration = {duration!r} must be a finite number > 0 [s]")
    if h > duration:
        raise ConfigurationError(f"control period dt = {h} s is longer than the run ({duration} s)")
    if int(substeps) < 1:
        raise ConfigurationError(f"substeps = {substeps!r} must be ≥ 1")
    model = controller.robot
    mismatch = plant is not None
    plant = model.copy() if plant is None else plant
    if (plant.nq, plant.nv) != (model.nq, model.nv):
        raise ShapeError(f"plant has nq={plant.nq}, nv={plant.nv} but the controller's model "
                         f"has nq={model.nq}, nv={model.nv}")
    limit = _torque_limit(plant, torque_limit)

    n_steps = int(round(duration / h))
    rows = n_steps + 1
    t_rec = h * np.arange(rows)
    rec = {name: np.empty((rows, n)) for name, n in (
        ("q", model.nq), ("v", model.nv), ("tau", model.nv), ("tau_applied", model.nv),
        ("d", model.nv), ("d_hat", model.nv), ("D_hat", model.nv))}
    rec["q_ref"], rec["v_ref"], rec["a_ref"] = reference.sample(t_rec, model.nq, model.nv)
    q = model.check_q(rec["q_ref"][0] if q0 is None else q0, "q0").copy()
    v = model.check_v(np.zeros(model.nv) if v0 is None else v0, "v0").copy()
    stream = None if sensor is None or sensor.ideal else sensor.stream(model)
    controller.reset(q, v)
    rec["q"][0], rec["v"][0] = q, v
    # d̂ and D̂ as buffers the controller updates in place, else read after each step
    live = controller.estimate_buffers()
    if live is not None:
        for name, buffer in zip(("d_hat", "D_hat"), live, strict=True):
            if buffer is None:
                rec[name][:] = np.nan

    if disturbance is None:
        rec["d"][:] = 0.0
    violations = 0
    n_sub = range(int(substeps))
    hs = h / int(substeps)
    report_every = max(1, rows // 100)
    forcing = (None if disturbance is None else
               Forcing(disturbance, t_rec, h, substeps, model.dof_joint_names))
    rk4 = _RK4(plant, forcing, velocity_bound)
    rec_q, rec_v, rec_tau, rec_d, rec_dh, rec_Dh = (rec[name] for name in (
        "q", "v", "tau", "d", "d_hat", "D_hat"))
    d_hat_buffer, D_hat_buffer = (None, None) if live is None else live
    samples = zip(t_rec.tolist(), rec["q_ref"], rec["v_ref"], rec["a_ref"], strict=True)
    for k, (t, q_d, v_d, a_d) in enumerate(samples):
        if stream is None:
            tau = controller(q, v, q_d, v_d, a_d)
        else:
            tau = controller(*stream.measure(q, v), q_d, v_d, a_d)
        tau = np.asarray(tau, dtype=float)  # a user controller's τ may be of another type
        # τ·τ is finite whenever τ is (short of overflow, which the full check clears)
        if not math.isfinite(tau.dot(tau)) and not np.all(np.isfinite(tau)):
            j = int(np.flatnonzero(~np.isfinite(tau))[0])
            raise DivergenceError(t, model.dof_joint_names[j], "controller torque is not finite")
        rec_tau[k] = tau_applied = tau
        if limit is not None:
            over = np.abs(tau) > limit
            if over.any():
                violations += k < n_steps  # the last sample's torque is never applied
                tau_applied = np.clip(tau, -limit, limit)
            rec["tau_applied"][k] = tau_applied
        d = d_time = None
        if forcing is not None:
            rec_d[k] = d = _checked_disturbance(forcing.at_sample(k, t, q, v), t, model)
            d_time = forcing.period(k)
        if live is None:
            d_hat, D_hat = controller.d_hat, controller.D_hat
            rec_dh[k] = np.nan if d_hat is None else d_hat
            rec_Dh[k] = np.nan if D_hat is None else D_hat
        else:
            if d_hat_buffer is not None:
                rec_dh[k] = d_hat_buffer
            if D_hat_buffer is not None:
                rec_Dh[k] = D_hat_buffer
        if k == n_steps:
            break
        for i in n_sub:
            q, v, ok = rk4.step(q, v, tau_applied, t + i * hs, hs, d if i == 0 else None,
                                None if d_time is None else d_time[i])
            if not ok:
                if disturbance is not None:  # name a non-finite disturbance as the cause
                    for ts in t + hs * np.arange(0.5, i + 1.25, 0.5):  # RK4 stage times
                        _checked_disturbance(disturbance(ts, rec_q[k], rec_v[k]), ts, model)
                _check_state(plant, q, v, t + h, velocity_bound)  # the period's end
        # the state lives in the record from here on: its rows are never written again
        rec_q[k + 1], rec_v[k + 1] = q, v
        q, v = rec_q[k + 1], rec_v[k + 1]
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    if progress is not None:
        progress(1.0)
    if limit is None:  # τ was applied as commanded
        rec["tau_applied"][:] = rec["tau"]
    if model.is_vector_space:
        rec["z1"] = rec["q"] - rec["q_ref"]  # q ⊖ q_d
    else:
        rec["z1"] = np.array([model.difference(qd, qk)
                              for qd, qk in zip(rec["q_ref"], rec["q"], strict=True)])
    d_lumped = None
    if mismatch or violations:
        d_lumped = _lumped_disturbance(model, plant, rec)
    info = {}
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


def _lumped_disturbance(model: Robot, plant: Robot, rec: dict) -> np.ndarray:
    """M_c(q) q̈ + C_c q̇ + G_c − τ at each sample, q̈ from the plant (SPEC §1's lumped d).

    Evaluated once after the run, off the control loop.
    """
    out = np.empty_like(rec["d"])
    for k in range(len(out)):
        q, v = rec["q"][k], rec["v"][k]
        a = plant.forward_dynamics(q, v, rec["tau_applied"][k] + rec["d"][k])
        out[k] = model.mass_matrix(q) @ a + model.nonlinear_effects(q, v) - rec["tau"][k]
    return out


def _checked_disturbance(d, t: float, model: Robot) -> np.ndarray:
    """The disturbance at a sample as an (nv,) array, or ShapeError / DivergenceError."""
    d = np.asarray(d, dtype=float)
    if d.shape != (model.nv,):
        raise ShapeError(f"disturbance returned shape {d.shape} but robot {model.name!r} has "
                         f"nv={model.nv}")
    if not np.all(np.isfinite(d)):
        j = int(np.flatnonzero(~np.isfinite(d))[0])
        raise DivergenceError(t, model.dof_joint_names[j], "disturbance is not finite")
    return d


def _torque_limit(plant: Robot, torque_limit) -> np.ndarray | None:
    if torque_limit is None or isinstance(torque_limit, (bool, np.bool_)) and not torque_limit:
        return None
    if torque_limit is True or isinstance(torque_limit, np.bool_) and torque_limit:
        lim = plant.effort_limit
    else:
        lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (plant.nv,)).copy()
        if np.any(~(lim > 0)):
            raise ConfigurationError(f"torque limits must be > 0, got {lim}")
    return None if np.all(np.isinf(lim)) else lim


def _check_state(plant: Robot, q, v, t, velocity_bound):
    if not np.all(np.isfinite(q)):
        i = int(np.flatnonzero(~np.isfinite(q))[0])
        # map a configuration index to its joint
        for j in range(1, plant.model.njoints):
            jm = plant.model.joints[j]
            if jm.idx_q <= i < jm.idx_q + jm.nq:
                raise DivergenceError(t, plant.model.names[j], "position is not finite")
    bad = ~np.isfinite(v) | (np.abs(v) > velocity_bound)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        what = ("velocity is not finite" if not np.isfinite(v[i])
                else f"|velocity| = {abs(v[i]):.3g} exceeds the bound {velocity_bound:g}")
        raise DivergenceError(t, plant.dof_joint_names[i], what)
