"""The controller interface: reset with the initial state, then one call per period."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import pinocchio as pin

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
        gains: Shared gains (SPEC §2); :meth:`Gains.for_robot` (the SPEC §7 rule) by
            default.
        dt: Control period h in [s].
    """

    #: Short name used in outputs ("smc", "absmc", "ndo_absmc").
    name: str = ""

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
        self.robot = robot
        self.gains = gains if gains is not None else Gains.for_robot(robot)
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

        Raises:
            ShapeError: An input does not have nq or nv entries.
            NonFiniteError: An input is not finite.
        """
        if not self._ready:
            raise ControllerStateError(f"call {type(self).__name__}.reset(q0, v0) before "
                                       "the first control step")
        tau = self._step(q, v, q_d, v_d, a_d)
        self._tau_prev = tau
        self.tau = tau
        return tau.copy()

    def _checked(self, q, v, q_d, v_d, a_d) -> tuple[np.ndarray, ...]:
        """The inputs as float arrays of the robot's sizes, or ShapeError/NonFiniteError."""
        r = self.robot
        return (r.check_q(q, "q"), r.check_v(v, "v"), r.check_q(q_d, "q_d"),
                r.check_v(v_d, "v_d"), r.check_v(a_d, "a_d"))

    def _step(self, q, v, q_d, v_d, a_d) -> np.ndarray:
        """Checks, z1 = q ⊖ q_d (paper §3.2, step 1), every dynamics term, then :meth:`_law`."""
        q, v, q_d, v_d, a_d = self._checked(q, v, q_d, v_d, a_d)
        z1 = self.robot.difference(q_d, q)
        return self._law(z1, v - v_d, a_d, v, self.robot.dynamics(q, v))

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

    def estimate_buffers(self) -> tuple[np.ndarray | None, np.ndarray | None] | None:
        """(d̂, D̂) as buffers each step updates in place, for a recorder; or ``None``.

        The buffers stay valid until the next reset; an entry is ``None`` for an estimate the
        controller does not have. ``None`` in all: read :attr:`d_hat` and :attr:`D_hat`
        after each step instead.
        """
        return None


def compiled_kernels():
    """The module of compiled kernels; numba is imported with it, on first use only."""
    from absmc.controllers import _kernels

    return _kernels


class CompiledController(Controller):
    """A controller whose whole period runs as one compiled kernel on preallocated buffers.

    The fast path (SPEC §8): three Pinocchio passes give M, C and G, then one kernel checks
    the inputs, forms z1 and ż1 and runs the law, the observer and the adaptive law;
    nothing is allocated but the returned copy of τ. With absmc._native (:mod:`absmc.native`)
    the passes and the kernel are one compiled call on the extension's own data; without
    it the passes fill the robot's data through Pinocchio's bindings
    (:meth:`Robot.update_dynamics`). Inputs that are not float arrays of the right sizes,
    or not finite, fall back to the usual checks, which convert them or raise the usual
    ShapeError or NonFiniteError.

    The kernel runs only when the class that defines :meth:`_law` also defines
    :meth:`_kernel_and_state`: a subclass that overrides :meth:`_law` gets the generic path
    (:meth:`Controller._step`), which calls its law with every dynamics term.
    """

    def __init__(self, robot: Robot, gains: Gains | None = None, dt: float = 1e-3):
        super().__init__(robot, gains, dt)
        k = self._k = compiled_kernels()
        n = robot.nv
        self._w = np.zeros((k.W_ROWS, n))
        for row, gain in ((k.C1, "c1"), (k.K1, "k1"), (k.GAMMA, "gamma"), (k.DELTA, "delta"),
                          (k.ETA, "eta"), (k.RHO, "rho")):
            self._w[row] = self._g[gain]
        self._wm = np.zeros((2, n, n))
        self._cs = np.zeros(k.CS_SIZE)
        self._cs[k.CS_DT] = self.dt
        self._cs[k.CS_NQ] = robot.nq
        self._cs[k.CS_VECTOR_SPACE] = robot.is_vector_space
        self._tau = self._w[k.TAU]
        owner = next(c for c in type(self).__mro__ if "_law" in c.__dict__)
        self._fused = "_kernel_and_state" in owner.__dict__
        self._run = None

    def reset(self, q0, v0=None) -> None:
        """Start a run from measured state (q0, q̇0); q̇0 = 0 by default."""
        super().reset(q0, v0)
        k = self._k
        for row in (k.D_HAT, k.TAU, k.S):
            self._w[row] = 0.0
        self._cs[k.CS_HAS_TAU] = 0.0
        self.s = self._w[k.S]
        self._run = self._fast_step() if self._fused else None

    def __call__(self, q, v, q_d, v_d, a_d) -> np.ndarray:
        """One control period, as :meth:`Controller.__call__` (same inputs, output, errors)."""
        run = self._run
        if run is None:  # before reset, or the generic path
            return super().__call__(q, v, q_d, v_d, a_d)
        return run(q, v, q_d, v_d, a_d)

    step = __call__

    def _fast_step(self):
        """The whole period as one closure over the buffers (SPEC §8).

        With the compiled extension (:mod:`absmc.native`), one call that runs Pinocchio's
        three passes and the kernel; without it, Pinocchio's bindings and then the kernel.
        τ lives in the work buffer, so ``self.tau`` (and τ_{k−1}) is that buffer; the
        closure returns a copy.
        """
        kernel, state = self._kernel_and_state()
        self._tau_prev = self.tau = self._tau
        native = self.robot.native_model()
        if native is None:
            return self._bindings_step(kernel, state)
        return self._native_step(native, kernel, state[3:])

    def _native_step(self, native, kernel, state):
        """One call of the extension per period; inputs it refuses are checked, converted."""
        from absmc import native as compiled

        k = self._k
        step = compiled.step(native, k.native_law(kernel), self.robot.is_vector_space, k.Z1,
                             state)
        tau, ok, checked = self._tau, k.OK, self._checked

        def run(q, v, q_d, v_d, a_d):
            if step(q, v, q_d, v_d, a_d) != ok:  # converted (or an error raised), once more
                return run(*[np.ascontiguousarray(x) for x in checked(q, v, q_d, v_d, a_d)])
            return tau.copy()
        return run

    def _bindings_step(self, kernel, state):
        """Pinocchio's bindings (:meth:`Robot.update_dynamics`, inlined), then the kernel."""
        robot, k = self.robot, self._k
        kernel = k.entry_point(kernel)
        M, C, G, w, wm, cs, ov, om, os = state
        m, d = robot.model, robot.data
        crba, coriolis, gravity = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
        tau, ok, checked = self._tau, k.OK, self._checked
        vector_space, difference, z1 = robot.is_vector_space, robot.difference, self._w[k.Z1]

        def run(q, v, q_d, v_d, a_d):
            try:
                if not vector_space:
                    z1[:] = difference(q_d, q)
                crba(m, d, q)
                coriolis(m, d, q, v)
                gravity(m, d, q)
                status = kernel(q, v, q_d, v_d, a_d, M, C, G, w, wm, cs, ov, om, os)
            except (TypeError, ValueError):  # not float64 vectors, or sizes Pinocchio refuses
                status = -1
            if status != ok:  # once more with converted inputs (float vectors of the right
                return run(*checked(q, v, q_d, v_d, a_d))  # sizes), or an error raised
            return tau.copy()
        return run

    def _no_observer(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observer buffers for a step kernel that runs without the NDO (left untouched)."""
        k, n = self._k, self.robot.nv
        return np.zeros((k.O_ROWS, n)), np.zeros((k.OM_MATS, n, n)), np.zeros(k.OS_SIZE)

    @abstractmethod
    def _kernel_and_state(self) -> tuple:
        """The compiled step and the buffers it takes after (q, q̇, q_d, q̇_d, q̈_d).

        The kernel reads M, C and G from the robot's data (filled just before), leaves τ
        in the work buffer's TAU row and returns its status.
        """

    def _load_terms(self, z1: np.ndarray, dz1: np.ndarray, terms: DynamicsTerms) -> None:
        """Put z1, ż1 and M into the kernel's buffers (generic path)."""
        k = self._k
        self._w[k.Z1] = z1
        self._w[k.DZ1] = dz1
        self._wm[k.M_SYM] = terms.M
