"""Which code runs a controller's period, chosen once, and the step of each path.

Three paths compute the same numbers (docs/design.md §8.1):

- ``"native"``: one call into ``absmc._native`` per period, which runs Pinocchio's CRBA,
  Coriolis matrix and gravity in C++ and then the step's compiled stages (the law's, the
  observer's, the safety layer's, :mod:`absmc.compiled.pieces`) at their C addresses;
- ``"bindings"``: Pinocchio's Python bindings for the three passes, then the same stages;
- ``"python"``: the controller's own :meth:`~absmc.Controller.law` in Python, called with
  every dynamics term; or a compiled law around an observer that runs in Python.

:func:`choose_path` is the one place that decides; the controllers only say whether their
law and observer are compiled. :func:`compiled_run` builds the step of a composed
controller.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from absmc.compiled import bridge
from absmc.compiled.compose import BAD_APPLIED, NONFINITE, OK, ComposedState, run_stages
from absmc.compiled.layout import D_OBS, TAU_NEW
from absmc.errors import NonFiniteError, NonFiniteTorqueError

if TYPE_CHECKING:  # type-only: the compiled core imports nothing above it at run time
    from absmc.robot import Robot

NATIVE, BINDINGS, PYTHON = "native", "bindings", "python"


class SlowPathWarning(UserWarning):
    """A controller's step runs on a slower path for a reason the user can change."""


class StepPath(NamedTuple):
    """The path a controller's step takes (docs/design.md §8.1)."""

    #: ``"native"``, ``"bindings"`` or ``"python"``.
    name: str
    #: Why no faster path is taken; empty on ``"native"``.
    reason: str

    def __str__(self) -> str:
        return self.name if not self.reason else f"{self.name} ({self.reason})"


_warned: set[str] = set()


def choose_path(robot: Robot, python_reason: str = "", *, fixable: bool = False) -> StepPath:
    """The fastest path a controller's step can take on ``robot``.

    Args:
        robot: The controller's model.
        python_reason: Why the step must run its law in Python (the law or the observer
            has no kernel), or empty when both have one.
        fixable: Whether the user can remove ``python_reason`` (then it is said once, as a
            :class:`SlowPathWarning`).
    """
    if python_reason:
        path = StepPath(PYTHON, python_reason)
        if fixable:
            _warn_once(f"the control step runs in Python, about 15× slower: {python_reason}")
        return path
    if robot.native_model() is not None:
        return StepPath(NATIVE, "")
    reason = bridge.unavailable_reason(robot.model)
    if bridge.fixable(reason):
        # (b)/(a) 3.1–4.6 on the bindings against 1.1–1.2 native (scripts/benchmark.py)
        _warn_once(f"the control step calls Pinocchio's Python bindings, about 3× slower "
                   f"than absmc's C++ extension: {reason}")
    return StepPath(BINDINGS, reason)


def _warn_once(message: str) -> None:
    if message not in _warned:
        _warned.add(message)
        warnings.warn(message, SlowPathWarning, stacklevel=4)


def compiled_run(path: StepPath, robot: Robot, state: ComposedState, checked: Callable,
                 hold: Callable | None = None, python_observer=None) -> Callable:
    """``run(q, v, q_d, v_d, a_d, tau_applied=None) -> τ`` (a copy) of a composed step.

    The stages of ``state`` (:meth:`ComposedState.stages`): on the native path in one call
    into absmc._native's Step (``run.native_step``; ``None`` on the others), else after
    Pinocchio's bindings from Python (:func:`~absmc.compiled.compose.run_stages`), with
    ``python_observer`` (an ``(estimate, undo)`` pair) as the estimate stage of an observer
    that runs in Python.

    τ is left in ``state.tau`` and copied out. Inputs the compiled step refuses (not
    C-contiguous float64 vectors of the right sizes, or not finite) go through ``checked``,
    which converts them or raises ShapeError / NonFiniteError, and the step runs once more.
    A result that is not finite raises :class:`~absmc.errors.NonFiniteTorqueError`, the
    state untouched. With a safety layer, ``hold(q, v)`` answers a measurement that is not
    finite, or makes the law overflow, instead (docs/design.md §8.5).
    """
    if path.name == NATIVE and python_observer is None:
        native = bridge.step(robot.native_model(), robot.is_vector_space, state)
        step = native.run
    else:
        step = _bindings_step(robot, state, python_observer)
        native = None
    tau, frame = state.tau, state.frame

    def run(q, v, q_d, v_d, a_d, tau_applied=None):
        if tau_applied is not None:
            frame.give_applied(tau_applied)
        status = step(q, v, q_d, v_d, a_d)
        if status != OK:
            inputs = refused(status, robot, state, checked, hold, q, v, q_d, v_d, a_d)
            if inputs is None:  # held
                return tau.copy()
            return run(*[np.ascontiguousarray(x) for x in inputs], tau_applied)
        return tau.copy()
    run.native_step = native  # for a compiled closed loop (absmc/plants/mujoco_loop.py)
    return run


def _bindings_step(robot: Robot, state: ComposedState, python_observer) -> Callable:
    """``step(q, v, q_d, v_d, a_d) -> status``: Pinocchio's bindings, then the stages."""
    m = robot.model
    data = m.createData()  # the step's own: controllers sharing a robot may run in threads
    M, C, G = data.M, data.C, data.g
    stages = {name: (piece.entry, own.args) for name, (piece, own) in state.stages().items()}
    undo = None
    if python_observer is not None:
        estimate, undo = python_observer
        stages["estimate"] = (estimate, ())
    buffers = state.regressor_buffers()
    stages_run = run_stages(stages, state.frame.args, undo,
                            None if buffers is None else _regressor(m, data, *buffers))
    z1 = state.frame.z1
    crba, coriolis, gravity = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    vector_space, difference = robot.is_vector_space, pin.difference

    def step(q, v, q_d, v_d, a_d):
        try:
            # the kernels' entry points would read an (n, 1) array as a vector
            if not q.ndim == v.ndim == q_d.ndim == v_d.ndim == a_d.ndim == 1:
                raise TypeError
            if not vector_space:
                z1[:] = difference(m, q_d, q)
            crba(m, data, q)
            coriolis(m, data, q, v)
            gravity(m, data, q)
            return stages_run(q, v, q_d, v_d, a_d, M, C, G)
        except (AttributeError, TypeError, ValueError):  # not float64 vectors (or not
            return -1  # arrays), or sizes Pinocchio refuses
    return step


def _regressor(model: pin.Model, data: pin.Data, v_r, a_r, Y) -> Callable:
    """``regressor(q, v)``: Y(q, q̇, q̇_r, q̈_r) into ``Y`` from Pinocchio's bindings.

    The arithmetic of ``slotine_li_regressor`` in ``_native.cpp`` (docs/design.md §12.9).
    """
    nv = model.nv
    Y = Y.reshape(-1, nv)  # Yᵀ row by row: Y column-major
    regress, zero = pin.computeJointTorqueRegressor, np.zeros(nv)

    def regressor(q, v):
        total = regress(model, data, q, zero, a_r).copy()
        total += 0.25 * regress(model, data, q, v + v_r, zero)
        total -= 0.25 * regress(model, data, q, v - v_r, zero)
        Y[...] = total.T
    return regressor


def refused(status: int, robot: Robot, state: ComposedState, checked: Callable,
            hold: Callable | None, q, v, q_d, v_d, a_d):
    """What to do with a step that did not run to its end.

    Returns the inputs converted by ``checked`` (the caller runs the step again), or
    ``None`` when the safety layer held its torque (it is in ``state.tau``); raises the
    error of a result or an applied torque that is not finite, or of inputs ``checked``
    refuses. The call's applied torque is forgotten (the caller gives it again).
    """
    state.frame.forget_applied()
    if status == NONFINITE:
        if hold is not None:
            hold(q, v)
            return None
        raise_nonfinite(robot, state)
    if status == BAD_APPLIED:
        raise NonFiniteError("tau_applied is not finite: give the torque the actuators "
                             "applied over the last period, or None")
    try:
        return checked(q, v, q_d, v_d, a_d)
    except NonFiniteError:
        if hold is None:
            raise
        hold(q, v)
        return None


def raise_nonfinite(robot: Robot, state: ComposedState):
    """Raise the NonFiniteTorqueError of a step that did not commit, naming its joint.

    The joint of the first entry that is not finite in the law's τ, else in the observer's
    estimate, else in the law's rows (its new state).
    """
    frame = state.frame.w
    for candidate in (frame[TAU_NEW], frame[D_OBS], *state.law_state.w):
        bad = np.flatnonzero(~np.isfinite(candidate))
        if bad.size:
            raise NonFiniteTorqueError(robot.dof_joint_names[int(bad[0])], robot.name)
    raise NonFiniteTorqueError(robot.dof_joint_names[0], robot.name)
