"""The controller interface: reset with the initial state, then one call per period."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from absmc.errors import ConfigurationError, ControllerStateError
from absmc.gains import Gains
from absmc.robot import DynamicsTerms, Robot


class Controller(ABC):
    """A joint-torque tracking controller for one robot, run at a fixed period.

    Use in a control loop::

        ctrl = absmc.NDOABSMC(robot, dt=1e-3)
        ctrl.reset(q0, dq0)
        while running:
            tau = ctrl(q, dq, q_d, dq_d, ddq_d)   # once per period

    The observer and adaptive states advance inside each call by one period ``dt``.

    Args:
        robot: The controller's model of the arm.
        gains: Shared gains (SPEC §2); :meth:`Gains.paper` by default.
        dt: Control period h in [s].
    """

    #: Short name used in outputs ("smc", "absmc", "ndo_absmc").
    name: str = ""

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        self.robot = robot
        self.gains = gains if gains is not None else Gains.paper()
        self.dt = float(dt)
        self._g = self.gains.for_joints(robot.nv)
        self._ready = False
        self.tau = np.zeros(robot.nv)
        self.s = np.zeros(robot.nv)

    def reset(self, q0, v0=None) -> None:
        """Start a run from measured state (q0, q̇0); q̇0 = 0 by default."""
        self.robot.check_q(q0, "q0")
        if v0 is not None:
            self.robot.check_v(v0, "v0")
        self.tau = np.zeros(self.robot.nv)
        self.s = np.zeros(self.robot.nv)
        self._tau_prev: np.ndarray | None = None
        self._reset_state()
        self._ready = True

    def __call__(self, q, v, q_d, v_d, a_d) -> np.ndarray:
        """One control period: measured state and reference sample in, torque out.

        Args:
            q: Measured configuration (nq,).
            v: Measured velocity q̇ (nv,).
            q_d: Reference configuration (nq,).
            v_d: Reference velocity q̇_d (nv,).
            a_d: Reference acceleration q̈_d (nv,).

        Returns:
            Joint torque τ (nv,) in [N·m] to hold over the next period.
        """
        if not self._ready:
            raise ControllerStateError(f"call {type(self).__name__}.reset(q0, v0) before "
                                       "the first control step")
        r = self.robot
        q = r.check_q(q, "q")
        v = r.check_v(v, "v")
        q_d = r.check_q(q_d, "q_d")
        v_d = r.check_v(v_d, "v_d")
        a_d = r.check_v(a_d, "a_d")
        z1 = r.difference(q_d, q)  # z1 = q ⊖ q_d (paper §3.2, step 1)
        dz1 = v - v_d
        terms = r.dynamics(q, v)
        tau = self._law(z1, dz1, a_d, v, terms)
        self._tau_prev = tau
        self.tau = tau
        return tau.copy()

    step = __call__

    @abstractmethod
    def _reset_state(self) -> None:
        """Reset observer and adaptive states."""

    @abstractmethod
    def _law(self, z1: np.ndarray, dz1: np.ndarray, a_d: np.ndarray, v: np.ndarray,
             terms: DynamicsTerms) -> np.ndarray:
        """The control law: τ (nv,) from the errors and the dynamics at the sample."""

    @property
    def d_hat(self) -> np.ndarray | None:
        """The observer's estimate d̂ (nv,) in [N·m], or ``None`` without an observer."""
        return None

    @property
    def D_hat(self) -> np.ndarray | None:
        """The adaptive estimate D̂ (nv,) in [N·m], or ``None`` without adaptation."""
        return None
