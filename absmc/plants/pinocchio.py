"""The arm as Pinocchio models it: ABA integrated by classical RK4 (docs/design.md §9).

M q̈ + C q̇ + G = τ + d is integrated with Pinocchio's ABA by classical RK4 in the tangent
space (q advanced with ``pin.integrate``, so joints with nq ≠ nv are handled), ``substeps``
RK4 steps per control period, τ held over the period and d evaluated at every stage.

The RK4 step is chosen once, at :meth:`PinocchioPlant.reset` (docs/design.md §8.4): one
call into ``absmc._native`` when it is built and the disturbance's state-dependent part is
viscous friction at most; else compiled stage arithmetic around Pinocchio's bindings on a
vector-space model (where ``pin.integrate`` is q + dv bit for bit); else the plain
manifold step. All three give the same numbers. d at the first stage of a period is the
sample's d(t_k, q_k, q̇_k), evaluated once; its time-only terms are sampled ahead
(:mod:`absmc.forcing`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from absmc.disturbances import Disturbance
from absmc.errors import ConfigurationError, DivergenceError, ShapeError
from absmc.forcing import Forcing
from absmc.plants.base import RobotPlant
from absmc.robot import Robot

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.controllers.base import Controller
    from absmc.plants.compiled_loop import CompiledPeriods
    from absmc.sensors import SensorStream

#: Row of the time-only part (at t, t + h/2, t + h) that each RK4 stage takes.
_TIME_ROW = (0, 1, 1, 2)


class PinocchioPlant(RobotPlant):
    """A :class:`~absmc.robot.Robot` simulated by RK4 with ABA under a held torque.

    Args:
        robot: The simulated arm: the controller's model, or a copy with model error
            (:meth:`Robot.perturbed`) or a payload (:meth:`Robot.with_payload`).
        dt: Control period h in [s].
        disturbance: d(t, q, q̇) acting on the arm, or ``None``.
        substeps: RK4 steps per control period (an integer ≥ 1).
        torque_limit: ``True`` saturates τ at the robot's effort limits, an (nv,) array at
            those limits [N·m], ``False`` not at all.
        velocity_bound: |q̇_i| above this [rad/s] counts as divergence.

    Raises:
        ConfigurationError: ``dt``, ``substeps`` or the limits are not valid.
    """

    def __init__(self, robot: Robot, dt: float, *, disturbance: Disturbance | None = None,
                 substeps: int = 4, torque_limit: bool | np.ndarray = False,
                 velocity_bound: float = 1e3) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        if not (isinstance(substeps, (int, np.integer)) and not isinstance(substeps, bool)
                and substeps >= 1):
            raise ConfigurationError(f"substeps = {substeps!r} must be an integer ≥ 1")
        if not velocity_bound > 0:  # NaN too: it would switch the divergence check off
            raise ConfigurationError(f"velocity_bound = {velocity_bound!r} must be > 0 [rad/s] "
                                     "(inf for no bound)")
        self.robot = robot
        self.dt = float(dt)
        self.joint_names = robot.dof_joint_names
        self.disturbance_model = disturbance
        self.substeps = int(substeps)
        self.velocity_bound = float(velocity_bound)
        #: Effort limits the plant saturates at (nv,) [N·m], or ``None``.
        self.limit = _torque_limit(robot, torque_limit)
        self._q = self._v = self._tau_applied = None
        self._saturated = False

    # ------------------------------------------------------------------ the Plant interface
    @property
    def effort_limit(self) -> np.ndarray:
        """The limits τ is saturated at (nv,); ``inf`` everywhere without saturation."""
        return np.full(self.nv, np.inf) if self.limit is None else self.limit.copy()

    def reset(self, q0: ArrayLike, v0: ArrayLike, *, periods: int | None = None) -> None:
        """Start at (q0, q̇0) at t = 0; the RK4 implementation is chosen here, once.

        Raises:
            ShapeError, NonFiniteError: q0 or v0 is not a finite vector of its size.
        """
        self._q = self.robot.check_q(q0, "q0").copy()
        self._v = self.robot.check_v(v0, "v0").copy()
        self._k = 0
        self._d = None
        self._saturated = False
        self._tau_applied = np.zeros(self.nv)
        self._forcing = (None if self.disturbance_model is None else
                         Forcing(self.disturbance_model, self.dt, self.substeps, self.joint_names,
                                 periods))
        self._step, self._native = _rk4_step(self.robot, self._forcing, self.velocity_bound)
        if self._native is not None:  # the state lives in the native step's result buffers
            q_next, v_next = self._native.out
            q_next[:], v_next[:] = self._q, self._v
            self._q, self._v = q_next, v_next
        # the period's start state, kept where a disturbance is called at each stage (to
        # name it when the state goes bad: docs/design.md §9)
        self._start = (None if self._forcing is None or self._forcing.state is None
                       else (np.empty(self.nq), np.empty(self.nv)))

    def _unaccelerated_torque(self) -> np.ndarray:
        """C q̇ + G of the plant's model at the present state (RNEA with q̈ = 0)."""
        return self.robot.inverse_dynamics(self._q, self._v, np.zeros(self.nv))

    def lumped_records(self, rows: int) -> None:
        """None: :meth:`lumped_disturbance` is exact, from the plant's own dynamics."""
        return None

    def lumped_disturbance(self, model: Robot, rec: dict, fed: np.ndarray, h: float,
                           records: tuple[np.ndarray, np.ndarray] | None = None
                           ) -> np.ndarray:
        """M_c(q) q̈ + C_c q̇ + G_c − τ_fed at each sample, q̈ from the plant (design §9).

        The lumped d of docs/design.md §1 that an observer on the controller's model should
        estimate when it is fed the torques ``fed`` (N+1, nv) [N·m] (commanded or applied);
        evaluated once after the run, off the control loop: ABA on the plant, RNEA on the
        controller's model. ``h`` and ``records`` (:meth:`Plant.lumped_disturbance`) are
        not needed.
        """
        out = np.empty_like(rec["d"])
        forcing = rec["tau_applied"] + rec["d"]
        plant = self.robot
        for k, (q, v) in enumerate(zip(rec["q"], rec["v"], strict=True)):
            out[k] = model.inverse_dynamics(q, v, plant.forward_dynamics(q, v, forcing[k]))
        out -= fed
        return out

    def compiled_periods(self, controller: Controller, rec: dict, *, feed_applied: bool,
                         sensor: SensorStream | None = None,
                         momentum: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> CompiledPeriods | None:
        """The run's periods in one compiled loop (:mod:`absmc.plants.pinocchio_loop`), or None.

        ``None`` when the loop does not apply (:func:`~absmc.plants.pinocchio_loop.why_not`).
        """
        from absmc.plants import pinocchio_loop

        if pinocchio_loop.why_not(self, controller):
            return None
        return pinocchio_loop.PinocchioPeriods(self, controller, rec, feed_applied=feed_applied,
                                               sensor=sensor, momentum=momentum)

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """τ clipped at the limits; τ itself without limits or when within them."""
        limit = self.limit
        if limit is None or not (np.abs(tau) > limit).any():
            return tau
        return np.clip(tau, -limit, limit)

    def advance(self, tau: np.ndarray) -> None:
        """Hold τ (after saturation) over one period: ``substeps`` RK4 steps.

        Raises:
            DivergenceError: The state became non-finite or |q̇_i| passed the bound.
        """
        applied = self.saturate(tau)
        self._saturated = applied is not tau
        self._tau_applied = applied
        k, h = self._k, self.dt
        t = h * k
        forcing = self._forcing
        d = d_time = None
        if forcing is not None:
            d, d_time = self.disturbance, forcing.period(k)
        q, v = self._q, self._v
        if self._start is not None:
            self._start[0][:], self._start[1][:] = q, v
        hs = h / self.substeps
        for i in range(self.substeps):
            q, v, ok = self._step(q, v, applied, t + i * hs, hs, d if i == 0 else None,
                                  None if d_time is None else d_time[i])
            if not ok:
                self._diagnose(i, t, hs, q, v)
        self._q, self._v = q, v
        self._k = k + 1
        self._d = None

    # ------------------------------------------------------------------ errors
    def _diagnose(self, i: int, t: float, hs: float, q, v) -> None:
        """Raise the DivergenceError of a bad RK4 step i of the period that starts at t."""
        if self._start is not None:  # name a non-finite disturbance as the cause
            for ts in t + hs * np.arange(0.5, i + 1.25, 0.5):  # RK4 stage times
                _checked_disturbance(self.disturbance_model(ts, *self._start), ts, self.robot)
        _check_state(self.robot, q, v, t + self.dt, self.velocity_bound)


def _rk4_step(robot: Robot, forcing: Forcing | None, velocity_bound: float):
    """(``step(q, v, tau, t, h, d_first=None, d_time=None) -> (q, q̇, ok)``, native or None).

    One RK4 step of h [s] from time t [s]; ``ok`` says the new state is finite and within
    the velocity bound. ``d_first`` is the whole d(t, q, q̇) when the caller has it,
    ``d_time`` (3, nv) the time-only part at t, t + h/2 and t + h, or ``None``. The new
    q, q̇ may be buffers that the next step overwrites (and may take as its q, q̇). The
    second item is the native step's :class:`_Native` when the step is one, else ``None``.
    """
    native_model = robot.native_model()
    if native_model is not None and (forcing is None or forcing.state is None):
        native = _Native(robot, native_model, velocity_bound)
        return native.step_function(forcing), native
    if robot.is_vector_space:
        return _vector_step(robot, forcing, velocity_bound), None
    return _manifold_step(robot, forcing, velocity_bound), None


class _Native:
    """The RK4 step as one call of absmc._native (:func:`absmc.compiled.bridge.native_plant`).

    Taken unless the disturbance has terms that depend on the state other than viscous
    friction (those are Python calls at each stage). ``plant`` is the ``absmc._native.Plant``
    (a compiled loop steps it too: :mod:`absmc.plants.pinocchio_loop`), ``out`` its result
    buffers q (nq,) and q̇ (nv,).
    """

    def __init__(self, robot: Robot, native_model, velocity_bound: float):
        from absmc.compiled import bridge

        self.out = np.zeros(robot.nq), np.zeros(robot.nv)
        self.plant = bridge.native_plant(native_model, *self.out, velocity_bound)

    def step_function(self, forcing: Forcing | None):
        """The step as :func:`_rk4_step` gives it, into :attr:`out`."""
        run = self.plant.step
        q_next, v_next = self.out
        k = None if forcing is None else forcing.viscous

        def step(q, v, tau, t, h, d_first=None, d_time=None):
            ok = run(q, v, tau, h, d_first, d_time, k)
            if ok is None:  # an input of another layout: as contiguous float64 copies
                ok = run(*(np.ascontiguousarray(x, dtype=float) for x in (q, v, tau)), h,
                         d_first, None if d_time is None else np.ascontiguousarray(d_time), k)
            return q_next, v_next, ok
        return step


def _vector_step(robot: Robot, forcing: Forcing | None, bound: float):
    """The step on a vector space: compiled stages on preallocated buffers, as a closure."""
    from absmc.compiled import kernels

    stage = kernels.entry_point(kernels.rk4_stage)
    aba, m = pin.aba, robot.model
    data = m.createData()  # the plant's own
    r, tau_d, a = np.zeros((9, robot.nv)), np.zeros(robot.nv), data.ddq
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


def _manifold_step(robot: Robot, forcing: Forcing | None, velocity_bound: float):
    """The plain RK4 step with ``pin.integrate`` (any joint kind)."""
    robot = robot.copy()  # its own Pinocchio data
    tau_d = np.empty(robot.nv)

    def step(q, v, tau, t, h, d_first=None, d_time=None):
        def accel(i, tq, qq, vv):
            if i == 0 and d_first is not None:
                return robot.forward_dynamics(qq, vv, tau + d_first)
            if forcing is None:
                return robot.forward_dynamics(qq, vv, tau)
            forcing.load(tau_d, tau, None if d_time is None else d_time[_TIME_ROW[i]], tq, qq, vv)
            return robot.forward_dynamics(qq, vv, tau_d)

        a1 = accel(0, t, q, v)
        q2, v2 = robot.integrate(q, 0.5 * h * v), v + 0.5 * h * a1
        a2 = accel(1, t + 0.5 * h, q2, v2)
        q3, v3 = robot.integrate(q, 0.5 * h * v2), v + 0.5 * h * a2
        a3 = accel(2, t + 0.5 * h, q3, v3)
        q4, v4 = robot.integrate(q, h * v3), v + h * a3
        a4 = accel(3, t + h, q4, v4)
        q_next = robot.integrate(q, h / 6.0 * (v + 2 * v2 + 2 * v3 + v4))
        v_next = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        ok = bool(np.all(np.isfinite(q_next)) and np.all(np.abs(v_next) <= velocity_bound))
        return q_next, v_next, ok
    return step


def _checked_disturbance(d, t: float, robot: Robot) -> np.ndarray:
    """The disturbance at a sample as an (nv,) array, or ShapeError / DivergenceError."""
    d = np.asarray(d, dtype=float)
    if d.shape != (robot.nv,):
        raise ShapeError(f"disturbance returned shape {d.shape} but robot {robot.name!r} has "
                         f"nv={robot.nv}")
    if not np.all(np.isfinite(d)):
        j = int(np.flatnonzero(~np.isfinite(d))[0])
        raise DivergenceError(t, robot.dof_joint_names[j], "disturbance is not finite")
    return d


def _torque_limit(robot: Robot, torque_limit) -> np.ndarray | None:
    """The saturation limits (nv,) of a ``torque_limit`` option, or ``None`` for none."""
    if torque_limit is None or isinstance(torque_limit, (bool, np.bool_)) and not torque_limit:
        return None
    if torque_limit is True or isinstance(torque_limit, np.bool_) and torque_limit:
        lim = robot.effort_limit
    else:
        try:
            lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (robot.nv,)).copy()
        except (TypeError, ValueError):
            raise ConfigurationError(f"torque_limit must be True, False, one number or "
                                     f"{robot.nv} numbers [N·m], got {torque_limit!r}") from None
        if np.any(~(lim > 0)):
            raise ConfigurationError(f"torque limits must be > 0, got {lim}")
    return None if np.all(np.isinf(lim)) else lim


def _check_state(robot: Robot, q, v, t, velocity_bound):
    """Raise the DivergenceError that names the first bad coordinate of (q, q̇)."""
    if not np.all(np.isfinite(q)):
        i = int(np.flatnonzero(~np.isfinite(q))[0])
        # map a configuration index to its joint
        for j in range(1, robot.model.njoints):
            jm = robot.model.joints[j]
            if jm.idx_q <= i < jm.idx_q + jm.nq:
                raise DivergenceError(t, robot.model.names[j], "position is not finite")
    bad = ~np.isfinite(v) | (np.abs(v) > velocity_bound)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        what = ("velocity is not finite" if not np.isfinite(v[i])
                else f"|velocity| = {abs(v[i]):.3g} exceeds the bound {velocity_bound:g}")
        raise DivergenceError(t, robot.dof_joint_names[i], what)
