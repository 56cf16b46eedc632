"""The controller interface: reset with the initial state, then one call per period."""

from __future__ import annotations

import copy
import reprlib
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np

from absmc.compiled.compose import CompiledLaw, ComposedState
from absmc.compiled.layout import (
    D_OBS,
    FS_HAS_PREV,
    TAU_NEW,
    TAU_PREV,
    FrameState,
    tree_parents,
)
from absmc.compiled.step import PYTHON, StepPath, choose_path, compiled_run, raise_nonfinite
from absmc.errors import (
    ConcurrentCallError,
    ConfigurationError,
    ControllerStateError,
    NonFiniteError,
    NonFiniteTorqueError,
    ShapeError,
)
from absmc.gains import Gains, LawGains
from absmc.observers.base import DisturbanceObserver
from absmc.robot import DynamicsTerms, Robot
from absmc.safety import FAULT_CAUSES, INTERVENTIONS, Safety, SafetyFault
from absmc.safety import kernels as safety_kernels
from absmc.safety.state import SV_GRAV, SafetyState

if TYPE_CHECKING:
    from numpy.typing import ArrayLike  # q, q̇, ... as anything np.asarray takes


def checked_torque(value, nv: int, owner: object, source: str) -> np.ndarray:
    """A torque a law (or a controller) returned, as a float vector (nv,) [N·m].

    Args:
        value: What it returned.
        nv: The robot's number of joints.
        owner: Its controller, named in the error.
        source: What returned it, after the controller's class name: ``".law()"``, say.

    Raises:
        ShapeError: ``value`` is not a vector of nv real numbers: another shape (a scalar,
            (n, 1), another length), strings, booleans, complex numbers or objects; it is
            never broadcast or cast.
    """
    if isinstance(value, np.ndarray) and value.shape == (nv,) and value.dtype.kind in "fiu":
        return value.astype(float, copy=False)
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # a ragged sequence, say
        array = None
    if array is not None and array.shape == (nv,) and array.dtype.kind in "fiu":
        return array.astype(float)
    sequence = {np.ndarray: "an array", list: "a list", tuple: "a tuple"}.get(type(value))
    got = (f"{sequence} of shape {array.shape}, dtype {array.dtype}"
           if array is not None and sequence else
           f"{type(value).__name__} {reprlib.repr(value)}" if value is not None else "None")
    raise ShapeError(f"{type(owner).__qualname__}{source} returned {got}: a torque is a "
                     f"vector of nv = {nv} real numbers [N·m], shape ({nv},)")


def _concurrent_call(controller: object) -> ConcurrentCallError:
    """The error of a call that began while another call of ``controller`` was running."""
    return ConcurrentCallError(
        f"{type(controller).__name__} was called while a call of it was still running (from "
        "another thread, or from inside its own law): one controller serves one control "
        "loop; give each thread its own controller")


def _v_index(model, i: int) -> int:
    """The first velocity coordinate of the joint that holds configuration coordinate i."""
    for joint in range(1, model.njoints):
        if model.idx_qs[joint] <= i < model.idx_qs[joint] + model.nqs[joint]:
            return int(model.idx_vs[joint])
    return 0


class Controller(ABC):
    """A joint-torque tracking controller for one robot, run at a fixed period.

    Use in a control loop::

        ctrl = absmc.NDOABSMC(robot, dt=1e-3)
        ctrl.reset(q0, dq0)
        while running:
            tau = ctrl(q, dq, q_d, dq_d, ddq_d)   # once per period

    The observer and adaptive states advance inside each call by one period ``dt``. A
    controller may be used from one thread at a time; controllers that share a
    :class:`Robot` may run in different threads (each owns its working data).

    To write a new control law, subclass this (or :class:`CompiledController`) and
    implement :meth:`law`; it is called once per period with every dynamics term.

    What the rest of absmc reads of a controller is declared here: :attr:`name`,
    :attr:`label`, :attr:`observer`, :attr:`safety`, :attr:`fault`, :meth:`safety_report`
    and :meth:`diagnostics`, :attr:`d_hat`, :attr:`D_hat` and :meth:`estimate_buffers`;
    nothing else is looked up. One decorator line, :func:`absmc.controllers.register`,
    makes a class known by its name (docs/design.md §10.1).

    Args:
        robot: The controller's model of the arm.
        gains: Its gains, of :attr:`gains_class` (:class:`Gains` shared by the paper's
            three, docs/design.md §2); the class's ``for_robot`` rule by default.
        dt: Control period h in [s].
        safety: The safety layer, or ``None``; only a class with :attr:`supports_safety`
            takes one.

    Raises:
        ConfigurationError: ``dt`` is not a finite number > 0, or a safety layer was given
            to a class that runs none.
    """

    #: Short name used in outputs and by :func:`~absmc.controllers.make_controller`
    #: ("smc", "absmc", "ndo_absmc"); a registered class's key (:func:`register`).
    name: str = ""
    #: The human name in figures and tables ("conventional SMC"); ``name`` when empty.
    label: str = ""
    #: The disturbance observer whose estimate d̂ the law uses, or ``None``.
    observer: DisturbanceObserver | None = None
    #: The safety layer between the law and the actuators (docs/design.md §8.5), or ``None``.
    safety: Safety | None = None
    #: The class of its gains (:class:`absmc.Gains` for the paper's three; a law with
    #: gains of its own declares them in its file): made by its ``for_robot`` by default.
    gains_class: type[LawGains] = Gains
    #: The gains of :attr:`gains_class` the tuner searches (docs/design.md §13.1), or
    #: ``None``: every gain of its :meth:`~absmc.gains.LawGains.search_space`. A law that
    #: shares a gains class whose gains it does not all use names the ones it does.
    tuned_gains: tuple[str, ...] | None = None
    #: Whether the class runs a safety layer (``safety=``): :class:`CompiledController`'s
    #: do, on every path; a plain :class:`Controller` does not.
    supports_safety: bool = False

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 safety: Safety | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        if safety is not None and not self.supports_safety:
            raise ConfigurationError(
                f"{type(self).__qualname__} runs no safety layer: derive it from "
                "absmc.controllers.CompiledController (its python path applies one too) or "
                "run it with safety=None")
        if gains is not None and not isinstance(gains, self.gains_class):
            raise ConfigurationError(f"{type(self).__qualname__} takes "
                                     f"{self.gains_class.__qualname__}, got "
                                     f"{type(gains).__qualname__}")
        self.safety = safety
        self.robot = robot
        self.gains = gains if gains is not None else self.gains_class.for_robot(robot)
        self.dt = float(dt)
        self._g = self.gains.for_joints(robot.nv)
        self._ready = False
        self.tau = np.zeros(robot.nv)
        self.s = np.zeros(robot.nv)

    @property
    def path(self) -> StepPath:
        """Which code runs a period (docs/design.md §8.1): here ``"python"``, :meth:`law`."""
        return StepPath(PYTHON, f"{type(self).__qualname__} has no compiled step")

    def reset(self, q0: ArrayLike, v0: ArrayLike | None = None,
              tau0: ArrayLike | None = None) -> None:
        """Start a run from measured state (q0, q̇0); q̇0 = 0 by default.

        Args:
            q0: Measured configuration (nq,).
            v0: Measured velocity (nv,) [rad/s]; zero by default.
            tau0: The torque (nv,) [N·m] the arm's drives hold now, measured, where the
                caller has it; a safety layer's rate limit starts from it (bumpless start,
                docs/design.md §8.5). ``None``: the model's C(q0, q̇0) q̇0 + G(q0).

        Raises:
            ShapeError, NonFiniteError: An argument is not a finite vector of its size.
        """
        self._checked_start(q0, v0, tau0)
        self.tau = np.zeros(self.robot.nv)
        self.s = np.zeros(self.robot.nv)
        self._tau_prev: np.ndarray | None = None
        self._reset_state()
        self._ready = True

    def _checked_start(self, q0, v0, tau0) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(q0, q̇0, τ0) of :meth:`reset` as float arrays (q̇0 = 0 by default), or raise."""
        robot = self.robot
        return (robot.check_q(q0, "q0"),
                np.zeros(robot.nv) if v0 is None else robot.check_v(v0, "v0"),
                None if tau0 is None else robot.check_v(tau0, "tau0"))

    def __call__(self, q: ArrayLike, v: ArrayLike, q_d: ArrayLike, v_d: ArrayLike,
                 a_d: ArrayLike, tau_applied: ArrayLike | None = None) -> np.ndarray:
        """One control period: measured state and reference sample in, torque out.

        Args:
            q: Measured configuration (nq,).
            v: Measured velocity q̇ (nv,).
            q_d: Reference configuration (nq,).
            v_d: Reference velocity q̇_d (nv,).
            a_d: Reference acceleration q̈_d (nv,).
            tau_applied: The torque the actuators really applied over the period that just
                ended (nv,) [N·m], after saturation or a safety layer, when the caller
                knows it; the observer then books only the true disturbance, not the
                clipping (docs/design.md §9). ``None`` (the default): the τ this
                controller returned last.

        Returns:
            Joint torque τ (nv,) in [N·m] to hold over the next period.

        Raises:
            ShapeError: An input does not have nq or nv entries, or is not a real vector.
            NonFiniteError: An input is not finite.
            NonFiniteTorqueError: The torque would not be finite (an overflow at an
                unphysical measurement); the call then leaves the controller as it was
                (a subclass's own law: its own attributes are its to keep).
            ShapeError: A subclass's :meth:`law` returned no vector of nv real numbers.
            ConcurrentCallError: Called while a call of it was running (another thread).
        """
        if self._in_call:
            raise _concurrent_call(self)
        self._in_call = True  # no call between test and set: atomic under the GIL
        try:
            return self._call(q, v, q_d, v_d, a_d, tau_applied)
        finally:
            self._in_call = False

    #: Whether a call is running (:class:`ConcurrentCallError` for a second one).
    _in_call = False
    _tau_prev: np.ndarray | None = None  # τ_{k−1} (:attr:`tau_prev`)

    def _call(self, q, v, q_d, v_d, a_d, tau_applied) -> np.ndarray:
        """:meth:`__call__`'s period, inside its guard against a concurrent call."""
        if not self._ready:
            raise ControllerStateError(f"call {type(self).__name__}.reset(q0, v0) before "
                                       "the first control step")
        commanded = self._tau_prev
        if tau_applied is not None and commanded is not None:
            self._tau_prev = self.robot.check_v(tau_applied, "tau_applied")
        try:
            tau = self._step(q, v, q_d, v_d, a_d)
        except Exception:
            self._tau_prev = commanded
            raise
        self._tau_prev = tau
        self.tau = tau
        return tau.copy()

    def _checked(self, q, v, q_d, v_d, a_d) -> tuple[np.ndarray, ...]:
        """The inputs as float arrays of the robot's sizes, or ShapeError/NonFiniteError."""
        r = self.robot
        return (r.check_q(q, "q"), r.check_v(v, "v"), r.check_q(q_d, "q_d"),
                r.check_v(v_d, "v_d"), r.check_v(a_d, "a_d"))

    def _step(self, q, v, q_d, v_d, a_d) -> np.ndarray:
        """Checks, z1 = q ⊖ q_d (paper §3.2, step 1), every dynamics term, then :meth:`law`."""
        q, v, q_d, v_d, a_d = self._checked(q, v, q_d, v_d, a_d)
        z1 = self.robot.difference(q_d, q)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            tau = self.law(z1, v - v_d, a_d, v, self.robot.dynamics(q, v))
        tau = checked_torque(tau, self.robot.nv, self, ".law()")
        if not np.all(np.isfinite(tau)):
            raise NonFiniteTorqueError(self.robot.dof_joint_names[int(np.flatnonzero(
                ~np.isfinite(tau))[0])], type(self).__name__)
        return tau

    step = __call__

    @abstractmethod
    def _reset_state(self) -> None:
        """Reset observer and adaptive states."""

    @abstractmethod
    def law(self, z1: np.ndarray, dz1: np.ndarray, a_d: np.ndarray, v: np.ndarray,
            terms: DynamicsTerms) -> np.ndarray:
        """The control law: τ (nv,) in [N·m] from the errors and the dynamics at the sample.

        Args:
            z1: Position error q ⊖ q_d (nv,).
            dz1: Velocity error q̇ − q̇_d (nv,).
            a_d: Reference acceleration q̈_d (nv,).
            v: Measured velocity q̇ (nv,).
            terms: M, M⁻¹, C, G and C q̇ + G at the measured state.
        """

    @property
    def tau_prev(self) -> np.ndarray | None:
        """τ_{k−1} (nv,) [N·m] over the period that just ended, as an observer takes it.

        Within :meth:`law`: the caller's ``tau_applied`` when it gave one, else the τ this
        controller returned last; ``None`` at the first call after :meth:`reset`.
        """
        return self._tau_prev

    @property
    def d_hat(self) -> np.ndarray | None:
        """The observer's estimate d̂ (nv,) in [N·m], or ``None`` without an observer."""
        return None

    @property
    def D_hat(self) -> np.ndarray | None:
        """The adaptive estimate D̂ (nv,) in [N·m], or ``None`` without adaptation."""
        return None

    def estimate_buffers(self) -> tuple[np.ndarray | None, np.ndarray | None] | None:
        """(d̂, D̂) as buffers each step updates in place, for a recorder; or ``None``.

        The buffers stay valid until the next reset; an entry is ``None`` for an estimate the
        controller does not have. ``None`` in all: read :attr:`d_hat` and :attr:`D_hat`
        after each step instead.
        """
        return None

    @property
    def fault(self) -> SafetyFault | None:
        """The safety layer's fault since reset, or ``None`` (always, without a layer)."""
        return None

    def safety_report(self) -> dict | None:
        """The safety layer's interventions since reset, or ``None`` without a layer.

        Returns:
            ``{kind: {joint: count}}`` for each kind of :data:`absmc.safety.INTERVENTIONS`,
            and ``"fault"``: the fault as a dict, or ``None``.
        """
        return None

    def diagnostics(self) -> dict:
        """Facts about the run since reset that a result's ``info`` records.

        Returns:
            The observer's :meth:`~DisturbanceObserver.diagnostics` (the NDO's design
            condition and sup ‖Ṁ‖ [kg·m²/s]); empty without an observer.
        """
        return {} if self.observer is None else self.observer.diagnostics()


class CompiledController(Controller):
    """A controller whose whole period runs compiled: a law, an observer, a safety layer.

    A subclass declares its law's compiled form in :attr:`compiled_law` (a
    :class:`~absmc.compiled.compose.CompiledLaw`, written in the law's file: its stages and
    its layout, docs/design.md §10.1). A period is then the stages of the frame, the law,
    the observer (when it has compiled stages, :attr:`DisturbanceObserver.stages`) and the
    safety layer, run in one compiled call on the buffers of :attr:`state`; nothing is
    allocated but the returned copy of τ. :attr:`path` says which code runs
    (:func:`absmc.compiled.step.choose_path` decides, once, at construction).

    A subclass that overrides :meth:`law` runs its own law on the ``"python"`` path (about
    15 times slower; said once in a :class:`~absmc.compiled.step.SlowPathWarning` unless
    the subclass declares ``compiled_law = None`` itself); its ``super().law(…)`` still
    runs the compiled law. An observer without compiled stages is called from Python, the
    law's stages around it (also the ``"python"`` path).

    Args:
        robot: The controller's model of the arm.
        gains: Shared gains.
        dt: Control period h in [s].
        observer: The disturbance observer, or ``None``.
        safety: The safety layer between the law and the actuators, or ``None``.
    """

    #: The law's compiled form (:class:`~absmc.compiled.compose.CompiledLaw`), or ``None``
    #: (then :meth:`law` runs in Python).
    compiled_law: CompiledLaw | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "law" in cls.__dict__ and "compiled_law" not in cls.__dict__:
            cls.compiled_law = None  # no compiled stage computes this class's own law
            cls._overrides_law = True

    _overrides_law = False
    supports_safety = True

    #: Whether the law adapts an estimate from s (D̂): its hedge then keeps the part of s
    #: the safety layer caused out of the adaptation (docs/design.md §8.5).
    adapts: bool = False

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3, *,
                 observer: DisturbanceObserver | None = None, safety: Safety | None = None) -> None:
        super().__init__(robot, gains, dt, safety=safety)
        self.observer = observer
        if observer is not None:
            observer.reset(robot.nv)
        law = self._declared_law()
        law_state = law.state(self._g, robot.nv, self._law_mats())
        self._configure(law_state)
        frame = FrameState(self.dt, robot.nq, robot.nv, robot.is_vector_space,
                           parents=tree_parents(robot.model))
        #: The compiled state (docs/design.md §8.2): the frame and each part's buffers.
        self.state = ComposedState(frame, law, law_state, SafetyState(robot.nv),
                                   safety_kernels.STAGES, hedge=self.adapts)
        if safety is not None:
            self.state.safety.configure(**safety.limits(robot, self.dt),
                                        hold_max=safety.hold_periods)
        self._path = self._choose_path()
        self._run = None

    def _configure(self, law_state) -> None:
        """Set the law's configuration in ``law_state`` (after each reset); none by default."""

    def _law_mats(self) -> int | None:
        """The law's matrices on this robot when they depend on it; ``None``: its layout's."""
        return None

    @classmethod
    def _declared_law(cls) -> CompiledLaw:
        """The nearest class's :attr:`compiled_law` (a subclass's own law may call it)."""
        for klass in cls.__mro__:
            law = klass.__dict__.get("compiled_law")
            if law is not None:
                return law
        raise ConfigurationError(f"{cls.__qualname__} declares no compiled_law: derive a law "
                                 "of your own from absmc.Controller")

    def _choose_path(self) -> StepPath:
        cls = type(self)
        if cls.compiled_law is None:
            return choose_path(self.robot, f"{cls.__qualname__} overrides law()",
                               fixable=cls._overrides_law)
        if not self._observer_compiled:
            return choose_path(self.robot, f"the observer {type(self.observer).__qualname__} "
                                           "has no compiled update")
        return choose_path(self.robot)

    @property
    def _observer_compiled(self) -> bool:
        observer = self.observer
        return observer is None or (observer.runs_compiled and observer.stages is not None)

    @property
    def path(self) -> StepPath:
        """Which code runs a period: ``"native"``, ``"bindings"`` or ``"python"``, and why."""
        return self._path

    @property
    def native_step(self) -> Any | None:
        """The ``absmc._native.Step`` that runs a period on the native path since reset.

        ``None`` before reset and on the other paths. A compiled closed loop
        (docs/design.md §8.7) calls it in place of this controller.
        """
        return None if self._run is None else self._run.native_step

    def _reset_state(self) -> None:
        """Zero the compiled state and the observer's; build this run's step."""
        observer, state = self.observer, self.state
        state.frame.reset()
        state.law.reset(state.law_state)
        self._configure(state.law_state)
        state.safety.reset()
        if observer is not None:
            observer.reset(self.robot.nv)
            observer.use_tree(state.frame.parents)
        compiled = self._observer_compiled and observer is not None
        state.attach(observer.state if compiled else None, observer.stages if compiled else None)
        state.frame.observe(observer is not None)  # one in Python writes d̂ into the frame too
        self.s = state.s if state.s is not None else self.s
        robot = self.robot
        self._sample = (np.zeros(robot.nq), np.zeros(robot.nq), np.zeros(robot.nv))
        self._run = None
        self._entries = None
        if type(self).compiled_law is not None:
            self._run = compiled_run(self._path, self.robot, state, self._checked,
                                     None if self.safety is None else self._hold,
                                     None if self._observer_compiled else self._python_observer())
            self._tau_prev = self.tau = state.tau

    def reset(self, q0: ArrayLike, v0: ArrayLike | None = None,
              tau0: ArrayLike | None = None) -> None:
        """Start a run, as :meth:`Controller.reset`; the safety layer from the held torque.

        The rate limit starts from ``tau0``, or the model's C(q0, q̇0) q̇0 + G(q0) without
        it (a bumpless start, docs/design.md §8.5).
        """
        super().reset(q0, v0, tau0)
        if self.safety is not None:
            q0, v0, tau0 = self._checked_start(q0, v0, tau0)
            if tau0 is None:
                tau0 = self.robot.inverse_dynamics(q0, v0, np.zeros(self.robot.nv))
            self.state.safety.reset(tau0)

    def __call__(self, q: ArrayLike, v: ArrayLike, q_d: ArrayLike, v_d: ArrayLike,
                 a_d: ArrayLike, tau_applied: ArrayLike | None = None) -> np.ndarray:
        """One control period, as :meth:`Controller.__call__` (same inputs, output, errors)."""
        if self._in_call:
            raise _concurrent_call(self)
        self._in_call = True  # no call between test and set: atomic under the GIL
        try:
            run = self._run
            if run is None:  # before reset, or a law of its own
                return self._call(q, v, q_d, v_d, a_d, tau_applied)
            return run(q, v, q_d, v_d, a_d, tau_applied)
        finally:
            self._in_call = False

    step = __call__

    def _python_observer(self):
        """The ``estimate`` stage of an observer without compiled stages, and its undo."""
        frame, observer, robot = self.state.frame.w, self.observer, self.robot
        saved = {}

        def estimate(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, *own):
            saved.clear()
            saved.update(copy.deepcopy(vars(observer)))
            tau_prev = frame[TAU_PREV].copy() if fs[FS_HAS_PREV] else None
            try:
                frame[D_OBS] = observer.update(v, robot.dynamics(q, v), tau_prev)
            except NonFiniteError:
                return 0
            return int(np.all(np.isfinite(frame[D_OBS])))

        def undo():
            vars(observer).update(saved)
        return estimate, undo

    def law(self, z1: np.ndarray, dz1: np.ndarray, a_d: np.ndarray, v: np.ndarray,
            terms: DynamicsTerms) -> np.ndarray:
        """The compiled law's τ with every term given; its state advanced by one period.

        For a subclass's own :meth:`law` (the ``"python"`` path) to build on: the law's
        stages run on these terms, an observer's :meth:`~DisturbanceObserver.update`
        subtracted.

        Raises:
            NonFiniteTorqueError: τ or the law's new state is not finite (nothing of the law
                committed).
        """
        state, frame = self.state, self.state.frame
        frame.z1[:] = z1
        frame.dz1[:] = dz1
        frame.M[:] = terms.M
        observer = self.observer
        frame.observe(observer is not None)
        if observer is not None:
            try:
                frame.d_obs[:] = observer.update(v, terms, self.tau_prev)
            except NonFiniteError:  # the torque is not finite: said below, naming a joint
                frame.d_obs[:] = np.nan
        q, q_d, v_d = self._sample
        stages, own = state.law.stages, state.law_state.args
        args = (q, np.asarray(v, float), q_d, v_d, np.asarray(a_d, float), terms.M, terms.C,
                terms.G, *frame.args, *own)
        if not stages["law"].entry(*args):
            raise_nonfinite(self.robot, state)
        if "law_commit" in stages:
            stages["law_commit"].entry(*args)
        return frame.w[TAU_NEW].copy()

    #: (q, q_d, q̇_d) of the period in progress on the python path (:meth:`law` reads them).
    _sample: tuple = ()
    #: The stages' entry points on the python path, built on its first call after reset.
    _entries: dict | None = None

    def _step(self, q, v, q_d, v_d, a_d) -> np.ndarray:
        """The python path (:meth:`Controller._step`), undone if its torque is not finite.

        With a safety layer: its guard before the law and its shaping (and the law's hedge)
        after, the compiled stages; a bad measurement held.
        """
        state, safety = self.state, self.state.safety
        try:
            q, v, q_d, v_d, a_d = self._checked(q, v, q_d, v_d, a_d)
        except NonFiniteError:
            if safety.on:
                return self._hold(q, v)
            raise
        self._sample = (q, q_d, v_d)
        frame = state.frame
        if self._entries is None:  # its safety layer's stages and the hedge, compiled once
            self._entries = {name: piece.entry for name, (piece, _) in state.stages().items()}
        stages = self._entries
        G = self.robot.gravity(q) if safety.on else None
        inputs = (q, v, q_d, v_d, a_d, frame.M, frame.M, G)
        if safety.on and stages["guard"](*inputs, *frame.args, *safety.args):
            return frame.tau.copy()
        saved = [a.copy() for part in (frame, state.law_state) for a in part.args]
        observer = None if self.observer is None else copy.deepcopy(vars(self.observer))
        try:
            tau = super()._step(q, v, q_d, v_d, a_d)
        except (NonFiniteError, ShapeError) as exc:  # the law's or the observer's: undo both
            for buffer, before in zip((a for p in (frame, state.law_state) for a in p.args),
                                      saved, strict=True):
                buffer[...] = before
            if observer is not None:
                vars(self.observer).update(observer)
            if safety.on and isinstance(exc, NonFiniteError):
                return self._hold(q, v)
            raise
        frame.tau[:] = tau
        if safety.on:
            stages["shape"](*inputs, *frame.args, *safety.args)
            if "hedge" in stages:
                stages["hedge"](*inputs, *frame.args, *state.law_state.args)
            tau = frame.tau.copy()
        return tau

    def _hold(self, q, v) -> np.ndarray:
        """The safety layer's answer to a measurement that is not finite (§8.5).

        The last torque sent, for up to ``hold_periods`` periods in a row; then a fault:
        gravity compensation at the last good measurement, within the effort limits,
        reached at the rate limit. The observer skips the sample (its next one-step
        estimate starts afresh instead of spanning the gap).
        """
        safety, tau, sv = self.state.safety, self.state.tau, self.state.safety.sv
        if safety.hold(self._bad_joint(q, v)):  # the fault torque with q̇ unknown: G alone
            safety_kernels.safe_torque(np.zeros(self.robot.nv), sv[SV_GRAV].copy(), tau, sv)
        if self.observer is not None:
            self.observer.skip_sample()
        tau[:] = safety.last
        return tau.copy()

    def _bad_joint(self, q, v) -> int:
        """The first joint whose measured q̇, else q, is not finite (0 when none can be told)."""
        robot = self.robot
        for x, size in ((v, robot.nv), (q, robot.nq)):
            x = np.ravel(np.asarray(x, dtype=float)) if np.size(x) == size else None
            bad = [] if x is None else np.flatnonzero(~np.isfinite(x))
            if len(bad):
                return int(bad[0]) if size == robot.nv else _v_index(robot.model, int(bad[0]))
        return 0

    @property
    def fault(self) -> SafetyFault | None:
        """The safety layer's fault since reset, or ``None`` (also without a layer)."""
        at = self.state.safety.fault_at()
        if at is None:
            return None
        cause, joint, sample = at
        return SafetyFault(float(sample) * self.dt, self.robot.dof_joint_names[joint],
                           FAULT_CAUSES[cause])

    def safety_report(self) -> dict | None:
        """Interventions per kind and per joint since reset, and the fault (for metrics).

        ``None`` without a safety layer (:meth:`Controller.safety_report`).
        """
        if self.safety is None:
            return None
        names = self.robot.dof_joint_names
        report = {kind: {name: int(n) for name, n in zip(names, counts, strict=True)}
                  for kind, counts in zip(INTERVENTIONS, self.state.safety.counts(), strict=True)}
        fault = self.fault
        report["fault"] = None if fault is None else fault._asdict()
        return report

    @property
    def d_hat(self) -> np.ndarray | None:
        """The observer's estimate d̂ (nv,) in [N·m], or ``None`` without an observer."""
        return None if self.observer is None else np.array(self.observer.d_hat, float)

    @property
    def D_hat(self) -> np.ndarray | None:
        """The adaptive estimate D̂ (nv,) in [N·m] for the next step, or ``None``."""
        D_hat = self.state.D_hat
        return None if D_hat is None else D_hat.copy()

    def estimate_buffers(self) -> tuple[np.ndarray | None, np.ndarray | None] | None:
        """d̂ and D̂ in the step's buffers when the whole step runs compiled; else ``None``."""
        if self._run is None or not self._observer_compiled:
            return None
        return (None if self.observer is None else self.observer.d_hat), self.state.D_hat
