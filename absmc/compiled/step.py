"""Which code runs a controller's period, chosen once, and the step of each path.

Three paths compute the same numbers (docs/design.md §8.1):

- ``"native"``: one call into ``absmc._native`` per period, which runs Pinocchio's CRBA,
  Coriolis matrix and gravity in C++ and then the law's numba kernel at its C address;
- ``"bindings"``: Pinocchio's Python bindings for the three passes, then the same kernel;
- ``"python"``: the controller's :meth:`~absmc.Controller.law` in Python, called with every
  dynamics term; the path of a controller whose law or observer has no kernel.

:func:`choose_path` is the one place that decides; the controllers only say whether their
law and observer have kernels. :func:`compiled_run` builds the step of the two compiled
paths.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from absmc.compiled import bridge
from absmc.compiled.layout import D_NEW, O_DNEW, TAU_NEW
from absmc.errors import NonFiniteError, NonFiniteTorqueError

if TYPE_CHECKING:  # type-only: the compiled core imports nothing above it at run time
    from absmc.compiled.layout import ControllerState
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
        _warn_once(f"the control step calls Pinocchio's Python bindings, about 1.6× slower: "
                   f"{reason}")
    return StepPath(BINDINGS, reason)


def _warn_once(message: str) -> None:
    if message not in _warned:
        _warned.add(message)
        warnings.warn(message, SlowPathWarning, stacklevel=4)


def compiled_run(path: StepPath, robot: Robot, kernel, state: ControllerState,
                 checked: Callable, hold: Callable | None = None) -> Callable:
    """``run(q, v, q_d, v_d, a_d, tau_applied=None) -> τ`` (a copy) on a compiled path.

    On the native path ``run.native_step`` is the ``absmc._native.Step`` it calls.

    τ is left in ``state.tau`` and copied out. Inputs the compiled step refuses (not
    C-contiguous float64 vectors of the right sizes, or not finite) go through ``checked``,
    which converts them or raises ShapeError / NonFiniteError, and the step runs once more.
    A result that is not finite raises :class:`~absmc.errors.NonFiniteTorqueError`, the
    state untouched. With a safety layer, ``hold(q, v)`` answers a measurement that is not
    finite, or makes the law overflow, instead (docs/design.md §8.5).

    Args:
        path: :func:`choose_path`'s answer, ``native`` or ``bindings``.
        robot: The controller's model.
        kernel: The law's step kernel (``kernels.absmc_step`` or ``kernels.smc_step``).
        state: The controller's compiled state.
        checked: The controller's input check: the five inputs in, float arrays out.
        hold: The safety layer's answer to a bad measurement, or ``None``.
    """
    from absmc.compiled import kernels

    if path.name == NATIVE:
        native = bridge.step(robot.native_model(), kernels.native_law(kernel),
                             robot.is_vector_space, state)
        step = native.run
        tau, ok, give_applied = state.tau, kernels.OK, state.give_applied

        def run(q, v, q_d, v_d, a_d, tau_applied=None):
            if tau_applied is not None:
                give_applied(tau_applied)
            status = step(q, v, q_d, v_d, a_d)
            if status != ok:
                inputs = refused(status, robot, state, kernels, checked, hold, q, v, q_d, v_d,
                                 a_d)
                if inputs is None:  # held
                    return tau.copy()
                return run(*[np.ascontiguousarray(x) for x in inputs], tau_applied)
            return tau.copy()
        run.native_step = native  # for a compiled closed loop (absmc/plants/mujoco_loop.py)
        return run
    return _bindings_run(robot, kernels, kernels.entry_point(kernel), state, checked, hold)


def _bindings_run(robot: Robot, kernels, kernel, state: ControllerState,
                  checked: Callable, hold: Callable | None) -> Callable:
    """Pinocchio's bindings on this step's own data, then the kernel."""
    m = robot.model
    data = m.createData()  # the step's own: controllers sharing a robot may run in threads
    M, C, G = data.M, data.C, data.g
    w, wm, cs, ov, om, os, sv, ss = state.args
    crba, coriolis, gravity = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    tau, z1, ok, give_applied = state.tau, state.z1, kernels.OK, state.give_applied
    vector_space, difference = robot.is_vector_space, pin.difference

    def run(q, v, q_d, v_d, a_d, tau_applied=None):
        if tau_applied is not None:
            give_applied(tau_applied)
        try:
            # the kernel's entry point would read an (n, 1) array as a vector
            if not q.ndim == v.ndim == q_d.ndim == v_d.ndim == a_d.ndim == 1:
                raise TypeError
            if not vector_space:
                z1[:] = difference(m, q_d, q)
            crba(m, data, q)
            coriolis(m, data, q, v)
            gravity(m, data, q)
            status = kernel(q, v, q_d, v_d, a_d, M, C, G, w, wm, cs, ov, om, os, sv, ss)
        except (AttributeError, TypeError, ValueError):  # not float64 vectors (or not
            status = -1  # arrays), or sizes Pinocchio refuses
        if status != ok:
            inputs = refused(status, robot, state, kernels, checked, hold, q, v, q_d, v_d, a_d)
            if inputs is None:  # held
                return tau.copy()
            return run(*inputs, tau_applied)  # converted: once more
        return tau.copy()
    return run


def refused(status: int, robot: Robot, state: ControllerState, kernels, checked: Callable,
            hold: Callable | None, q, v, q_d, v_d, a_d):
    """What to do with a step the kernel did not run to its end.

    Returns the inputs converted by ``checked`` (the caller runs the step again), or
    ``None`` when the safety layer held its torque (it is in ``state.tau``); raises the
    error of a result or an applied torque that is not finite, or of inputs ``checked``
    refuses. The call's applied torque is forgotten (the caller gives it again).
    """
    state.forget_applied()
    if status == kernels.NONFINITE:
        if hold is not None:
            hold(q, v)
            return None
        raise_nonfinite(robot, state)
    if status == kernels.BAD_APPLIED:
        raise NonFiniteError("tau_applied is not finite: give the torque the actuators "
                             "applied over the last period, or None")
    try:
        return checked(q, v, q_d, v_d, a_d)
    except NonFiniteError:
        if hold is None:
            raise
        hold(q, v)
        return None


def raise_nonfinite(robot: Robot, state: ControllerState):
    """Raise the NonFiniteTorqueError of a step that did not commit, naming its joint."""
    for candidate in (state.w[TAU_NEW], state.w[D_NEW], state.observer.ov[O_DNEW]):
        bad = np.flatnonzero(~np.isfinite(candidate))
        if bad.size:
            raise NonFiniteTorqueError(robot.dof_joint_names[int(bad[0])], robot.name)
    raise NonFiniteTorqueError(robot.dof_joint_names[0], robot.name)
