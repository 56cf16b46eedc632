"""The interface every plant implements: what the closed loop steps (docs/design.md §9)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.compiled_loop import CompiledPeriods
    from absmc.robot import Robot
    from absmc.sensors import SensorStream


class Plant(ABC):
    """A simulated (or real) arm that the closed loop advances one control period at a time.

    :func:`absmc.simulate` calls :meth:`reset` once, then per period reads the state
    (:attr:`q`, :attr:`v`), asks the controller for τ and calls :meth:`advance` with it. A
    plant applies its own limits: :attr:`tau_applied` is what it really applied over the
    last period, and :attr:`saturated` says whether that differs from what was commanded.

    Attributes:
        dt: The control period h in [s] that :meth:`advance` covers.
        joint_names: Names of the velocity coordinates (nv,), as the controller's model
            names them.
    """

    dt: float
    joint_names: tuple[str, ...]

    @property
    @abstractmethod
    def nq(self) -> int:
        """Size of a configuration vector q."""

    @property
    @abstractmethod
    def nv(self) -> int:
        """Size of a velocity vector q̇ (and of τ)."""

    @property
    @abstractmethod
    def effort_limit(self) -> np.ndarray:
        """Torques the plant can apply, (nv,) in [N·m] or [N]; ``inf`` where unlimited."""

    @abstractmethod
    def reset(self, q0: np.ndarray, v0: np.ndarray, *, periods: int | None = None) -> None:
        """Start at (q0, q̇0) at t = 0.

        Args:
            q0: Configuration (nq,).
            v0: Velocity (nv,).
            periods: How many periods the run will take, when known (a plant may prepare
                for them, e.g. sample a time-only disturbance ahead).
        """

    @abstractmethod
    def advance(self, tau: np.ndarray) -> None:
        """Hold the commanded τ (nv,) [N·m] over one period, after the plant's own limits.

        Raises:
            DivergenceError: The state became non-finite or left the plant's bounds.
        """

    @property
    @abstractmethod
    def q(self) -> np.ndarray:
        """The configuration now (nq,), in the controller's coordinates."""

    @property
    @abstractmethod
    def v(self) -> np.ndarray:
        """The velocity q̇ now (nv,)."""

    @property
    @abstractmethod
    def tau_applied(self) -> np.ndarray:
        """The torque applied over the last period (nv,) in [N·m]."""

    @property
    def saturated(self) -> bool:
        """Whether the last period's applied torque differs from the commanded one."""
        return False

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """The torque the plant's limits let through for a commanded τ (nv,)."""
        return tau

    @property
    def disturbance(self) -> np.ndarray | None:
        """The disturbance acting at the present sample (nv,) in [N·m], or ``None``."""
        return None

    def holding_torque(self) -> np.ndarray | None:
        """The torque (nv,) [N·m] that holds the present state unaccelerated, or ``None``.

        What the arm's drives hold before the controller starts (a joint-torque sensor's
        reading): :func:`absmc.simulate` gives it to ``controller.reset`` so that a safety
        layer's rate limit starts from it (docs/design.md §8.5). ``None`` (the default):
        unknown; the controller then starts from its model's.
        """
        return None

    def compiled_periods(self, controller: Controller, rec: dict, *, feed_applied: bool,
                         sensor: SensorStream | None = None,
                         momentum: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> CompiledPeriods | None:
        """:func:`absmc.simulate`'s periods on this plant as one compiled loop, or ``None``.

        Called after both resets. A plant that can run the whole period (controller,
        records, the sensor's measurements, its own step) compiled returns an object whose
        ``run(k0, k1, clipped)`` does so (:class:`absmc.plants.mujoco_loop.CompiledPeriods`);
        ``None`` (the default) leaves the periods to simulate's Python loop.
        """
        return None

    def lumped_records(self, rows: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Rows for the momentum terms :meth:`lumped_disturbance` reads, or ``None``.

        The default (one-step) estimate reads p = M_c q̇ [N·m·s] and β = C_cᵀ q̇ − G_c
        [N·m] at every sample: two (rows, nv) arrays of NaN that a compiled loop fills from
        the controller's own passes at the true state (:meth:`compiled_periods`'s
        ``momentum``); the NaN rows left are computed after the run. ``None``: the plant's
        :meth:`lumped_disturbance` needs none.
        """
        return np.full((rows, self.nv), np.nan), np.full((rows, self.nv), np.nan)

    def lumped_disturbance(self, model: Robot, rec: dict, fed: np.ndarray, h: float,
                           records: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """What an observer on ``model`` should estimate at each sample (N+1, nv) [N·m].

        The lumped d of docs/design.md §1 seen through the controller's model, by default
        over each period: y_k = (p_{k+1} − p_k)/h − τ_k − C_kᵀ q̇_k + G_k with p = M_c q̇
        (docs/design.md §3.3), the one-step estimate the NDO itself is built on, here from
        the plant's true recorded state, so it needs no access to the plant's dynamics (a
        MuJoCo plant, a real robot). Row k is the mean over period k; the last row repeats
        the one before. M_c q̇ is RNEA's M q̈ + G at zero velocity and q̈ = q̇, minus G.

        Args:
            model: The controller's model.
            rec: The run's records by name: ``q`` (N+1, nq), ``v``, ``d`` and
                ``tau_applied`` (N+1, nv).
            fed: The torques the observer was fed (N+1, nv) [N·m]: commanded or applied.
            h: The control period [s].
            records: The (p, β) rows of :meth:`lumped_records`, NaN where the run left
                them; ``None``: all computed here.
        """
        q, v = rec["q"], rec["v"]
        zero = np.zeros(model.nv)
        if records is None:
            p, beta = np.empty_like(v), np.empty_like(v)
            todo = range(len(q))
        else:
            p, beta = (x[:len(q)] for x in records)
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


class RobotPlant(Plant):
    """A plant in an absmc :class:`~absmc.robot.Robot`'s coordinates, its state in buffers.

    What :class:`~absmc.plants.PinocchioPlant` and :class:`~absmc.plants.MujocoPlant`
    share: the sizes of ``robot``, the state and the applied torque as buffers the
    subclass's :meth:`reset` and :meth:`advance` fill (``_q``, ``_v``, ``_tau_applied``,
    ``_saturated``), and the disturbance at the present sample ``_k`` from an
    :class:`absmc.forcing.Forcing` ``_forcing`` (``None`` without one), evaluated once per
    sample (``_d``, cleared by :meth:`advance`).
    """

    @property
    def nq(self) -> int:
        """Size of a configuration vector q (the controller's)."""
        return self.robot.nq

    @property
    def nv(self) -> int:
        """Size of a velocity vector q̇ (and of τ)."""
        return self.robot.nv

    @property
    def q(self) -> np.ndarray:
        """The configuration now (nq,); a buffer the next :meth:`advance` may overwrite."""
        return self._q

    @property
    def v(self) -> np.ndarray:
        """The velocity now (nv,); a buffer the next :meth:`advance` may overwrite."""
        return self._v

    @property
    def tau_applied(self) -> np.ndarray:
        """The torque applied over the last period (nv,) in [N·m], after the plant's limits."""
        return self._tau_applied

    @property
    def saturated(self) -> bool:
        """Whether some τ_i was clipped in the last period (a limit of the plant's)."""
        return self._saturated

    def holding_torque(self) -> np.ndarray:
        """τ (nv,) [N·m] for which the plant's q̈ = 0 now: its C q̇ + G and passive forces − d."""
        d = self.disturbance
        tau = self._unaccelerated_torque()
        return tau if d is None else tau - d

    def _unaccelerated_torque(self) -> np.ndarray:
        """τ (nv,) [N·m] for q̈ = 0 at the present state without the disturbance model."""
        raise NotImplementedError

    @property
    def disturbance(self) -> np.ndarray | None:
        """d(t_k, q_k, q̇_k) at the present sample (nv,) [N·m], or ``None`` without one.

        Evaluated once per sample (the plant's first integration stage reuses it).

        Raises:
            ShapeError: The disturbance does not return nv values.
            DivergenceError: It is not finite (names the time and joint).
        """
        if self._forcing is None:
            return None
        if self._d is None:
            self._d = self._forcing.at_sample(self._k, self.dt * self._k, self._q, self._v)
        return self._d
