"""simulate()'s periods in one compiled call, on a plant with a compiled step (design.md §8.7).

A period of :func:`absmc.simulate` in Python is some twenty calls (the controller, the
plant's saturation, its steps, recording); on a 6-joint arm they cost about as much as the
compiled control step and the plant's own stepping together. ``absmc._native.Loop`` runs
the same periods in C++: the sample's record and its measurement (the sensor's delay,
quantisation and noise, :class:`absmc.sensors.SensorStream`'s arrays), the controller's
compiled step (its Pinocchio passes and stages), every record of the run, then the plant's
period: the Pinocchio plant's saturation and RK4
steps (:mod:`absmc.plants.pinocchio_loop`) or MuJoCo's ranges and ``mj_step``
(:mod:`absmc.plants.mujoco_loop`). The arithmetic is the Python loop's term for term, so
both give the same numbers (tests/test_compiled_loop.py, tests/test_mujoco_loop.py).

The loop's buffers go to C++ in one dict by name (``LOOP_BUFFERS`` in ``_native.cpp``): the
ones here, common to every plant, and the plant's own. It runs when the run is one it
knows (:func:`why_not`): the controller on the ``"native"`` path and not a subclass that
changes ``__call__``; the plant says what else it needs. Otherwise, and for
any sample the compiled step refuses (a measurement the safety layer must hold, an input to
convert), the Python loop runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from absmc.compiled import bridge
from absmc.compiled.layout import FS_APPLIED, TAU_APPLIED
from absmc.errors import DivergenceError
from absmc.safety.state import SS_FAULT

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.base import RobotPlant
    from absmc.sensors import SensorStream

#: Why the C++ loop's ``run`` stopped (``enum LoopStop``).
DONE, PYTHON_SAMPLE, FAULTED, BAD_PERIOD, MUJOCO_ERROR, BAD_TORQUE = range(6)


def why_not(controller: Controller) -> str:
    """Why a run of ``controller`` cannot take a compiled loop, or ``""`` when it can.

    What every plant's loop needs; a plant adds its own conditions.
    """
    from absmc.compiled.step import NATIVE
    from absmc.controllers.base import CompiledController

    if bridge._native is None or not hasattr(bridge._native, "Loop"):
        return bridge.NOT_BUILT
    if not isinstance(controller, CompiledController):
        return "the controller is not one of absmc's compiled controllers"
    if type(controller).__call__ is not CompiledController.__call__:
        return f"{type(controller).__qualname__} overrides __call__"
    if controller.path.name != NATIVE or controller.native_step is None:
        return f"the controller's step runs on the {controller.path} path"
    return ""


class CompiledPeriods:
    """A run's periods on a plant, compiled: what every plant's loop shares.

    Built for one run, after the plant's and the controller's reset, by the plant's
    ``compiled_periods``; a subclass gives the plant's part (:meth:`_plant_part`) and says
    the plant's errors (:meth:`_refuse`).

    Args:
        plant: The run's plant, reset.
        controller: The run's controller, reset (:func:`why_not` says it qualifies).
        rec: simulate's records: ``q_ref``, ``v_ref``, ``a_ref``, ``q``, ``v``, ``tau``,
            ``tau_applied``, ``d``, ``d_hat``, ``D_hat`` (rows, nq or nv).
        feed_applied: Whether the observer takes the applied τ after a clipped period.
        sensor: The run's measurements, or ``None``: the controller reads the plant's state.
        momentum: (p, β) records (rows, nv) of M q̇ and Cᵀ q̇ − G on the controller's model,
            or ``None``. The loop fills them from the controller's step, so only where it
            steps at the true state: with a sensor they are left to be computed after the run.
    """

    def __init__(self, plant: RobotPlant, controller: Controller, rec: dict, *,
                 feed_applied: bool, sensor: SensorStream | None = None,
                 momentum: tuple[np.ndarray, np.ndarray] | None = None):
        self._plant, self._controller = plant, controller
        rows = len(rec["q"])
        self._applied = plant._tau_applied.copy()
        dhat, Dhat = controller.estimate_buffers()
        state = controller.state
        forcing = plant._forcing
        if sensor is not None:
            momentum = None  # the step's passes are at the measured state, not the true one
        buffers = {
            "viscous": None if forcing is None else forcing.viscous,
            "q_ref": rec["q_ref"], "v_ref": rec["v_ref"], "a_ref": rec["a_ref"],
            "rec_q": rec["q"], "rec_v": rec["v"], "rec_tau": rec["tau"],
            "rec_applied": rec["tau_applied"], "rec_d": None if forcing is None else rec["d"],
            "rec_dhat": None if dhat is None else rec["d_hat"],
            "rec_Dhat": None if Dhat is None else rec["D_hat"],
            "rec_p": None if momentum is None else momentum[0],
            "rec_beta": None if momentum is None else momentum[1],
            "tau": state.tau, "applied_in": state.frame.w[TAU_APPLIED], "cs": state.frame.s,
            "ss": state.safety.ss, "dhat": dhat, "Dhat": Dhat,
            "plant_q": plant._q, "plant_v": plant._v, "plant_applied": self._applied,
            **_sensor_buffers(sensor)}
        part, plant_buffers, limited = self._plant_part(rows)
        # the loop holds these for its lifetime; it writes into the records, the plant's
        # and the controller's buffers (and MuJoCo's), and reads the rest (copies if need be)
        self._buffers = {name: _input(name, array, live=name in _LIVE or name in self.LIVE)
                         for name, array in {**buffers, **plant_buffers}.items()}
        self._loop = bridge._native.Loop(  # the buffers by name (LOOP_BUFFERS in C++)
            controller.native_step, part, self._buffers,
            (rows, plant.substeps, bool(feed_applied), bool(limited), FS_APPLIED, SS_FAULT,
             0 if sensor is None else sensor.delay),
            float(plant.velocity_bound), float(plant.dt))

    #: The plant's buffers that the loop writes into or that change under it.
    LIVE: frozenset[str] = frozenset()

    def _plant_part(self, rows: int) -> tuple[object, dict, bool]:
        """(the C++ loop's plant argument, the plant's buffers by name, whether τ is limited)."""
        raise NotImplementedError

    def _refuse(self, stop: int, k: int) -> None:
        """Raise the error of period k, which the loop stopped in with ``stop``.

        ``stop`` is BAD_PERIOD (the period ran, its end state is bad; the plant's buffers
        hold it) or MUJOCO_ERROR.
        """
        raise NotImplementedError

    def _call(self, k0: int, k1: int, clipped: bool) -> tuple[int, int, bool, int, bool]:
        """The C++ loop's ``run``: (k, stop, clipped, violations, saturated)."""
        return self._loop.run(k0, k1, clipped)

    @property
    def buffers(self) -> dict[str, np.ndarray | None]:
        """The buffers the C++ loop holds, by the names it takes them by (``LOOP_BUFFERS``)."""
        return dict(self._buffers)

    def run(self, k0: int, k1: int, clipped: bool) -> tuple[int, bool, int, bool]:
        """Samples and periods k0 … k1 − 1, or fewer.

        Returns:
            (k, clipped, violations, faulted): periods k0 … k − 1 are done; when k < k1,
            sample k is for the Python loop, or (``faulted``) it is recorded and the safety
            layer faulted there. ``clipped``: whether the last period clipped τ (and the
            observer takes the applied τ); ``violations``: the periods that clipped τ.

        Raises:
            DivergenceError: The plant's state became bad or the controller's torque is not
                finite.
            PlantError: The plant's own errors (:meth:`_refuse`).
        """
        plant = self._plant
        if plant._tau_applied is not self._applied:  # a period of the Python loop came between
            self._applied[:] = plant._tau_applied
        k, stop, clipped, violations, saturated = self._call(k0, k1, clipped)
        ran = k - k0 + (stop == BAD_PERIOD)  # periods done (a refused one ran to its end)
        if ran:
            plant._k += ran
            plant._d = None
            plant._saturated = saturated
            plant._tau_applied = self._applied
        if stop in (BAD_PERIOD, MUJOCO_ERROR):
            self._refuse(stop, k)
        if stop == BAD_TORQUE:
            tau = self._controller.state.tau
            joint = int(np.flatnonzero(~np.isfinite(tau))[0]) if not np.isfinite(tau).all() else 0
            raise DivergenceError(plant.dt * k, plant.joint_names[joint],
                                  "controller torque is not finite")
        return k, bool(clipped), int(violations), stop == FAULTED


#: The common buffers the C++ loop writes into or that change under it (the records, the
#: controller's and the plant's state): taken as they are, where a copy would lose the
#: writes or go stale.
_LIVE = frozenset({"rec_q", "rec_v", "rec_tau", "rec_applied", "rec_d", "rec_dhat", "rec_Dhat",
                   "rec_p", "rec_beta", "tau", "applied_in", "cs", "ss", "dhat", "Dhat",
                   "plant_q", "plant_v", "plant_applied"})


def _sensor_buffers(sensor: SensorStream | None) -> dict[str, np.ndarray | None]:
    """The sensor's arrays by the loop's names: quantised q indices and their steps, noise."""
    if sensor is None or not sensor.quantised.size:
        quantised = resolution = None
    else:
        quantised, resolution = sensor.quantised, sensor.resolution
    return {"quantised": quantised, "resolution": resolution,
            "noise_q": None if sensor is None else sensor.q_noise,
            "noise_v": None if sensor is None else sensor.v_noise}


def _input(name: str, array, *, live: bool):
    """Buffer ``name`` for the loop: as it is if live, else a writable C-contiguous array."""
    if array is None or live:
        return array
    return np.require(array, np.int64 if np.asarray(array).dtype.kind in "iu" else np.float64,
                      ["C", "W"])
