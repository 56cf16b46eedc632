"""simulate()'s periods on a MuJoCo plant in one compiled call (docs/design.md §8.7).

A period of :func:`absmc.simulate` on a :class:`~absmc.plants.MujocoPlant` is, in Python,
some twenty calls (the controller, the plant's ranges, MuJoCo's steps, reading the state
back, recording); they cost about twice MuJoCo's own stepping of a UR5. Here
``absmc._native.MujocoLoop`` runs the same periods in C++: the controller's compiled step
(its Pinocchio passes and law kernel), the plant's ranges, the held torque and
disturbance written into MuJoCo's ``qfrc_applied`` or ``ctrl``, ``mj_step`` through its C
address, the state read back and checked, every record of the run. The arithmetic is the
Python loop's term for term, so both give the same numbers (tests/test_mujoco_loop.py).

It runs when the run is one it knows: the controller on the ``"native"`` path and not a
subclass that changes ``__call__``, no sensor model, a disturbance whose state-dependent part
is viscous friction at most. Otherwise, and for any sample the compiled step refuses
(a measurement the safety layer must hold, an input to convert), the Python loop runs. A
MuJoCo error inside ``mj_step`` comes back as an exception, as the mujoco package's own
bindings make it (MuJoCo's default would end the process); its warnings go to
:mod:`~absmc.plants.mujoco_log` (MuJoCo's default writes them into the working directory)
and end the run as in the Python loop.
"""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np

from absmc.compiled import bridge
from absmc.compiled.layout import FS_APPLIED, TAU_APPLIED
from absmc.errors import DivergenceError, PlantError
from absmc.plants import mujoco_log, mujoco_private
from absmc.safety.state import SS_FAULT

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.mujoco import MujocoPlant

#: Why :meth:`CompiledPeriods.run`'s C++ loop stopped (``enum LoopStop``).
DONE, PYTHON_SAMPLE, FAULTED, BAD_PERIOD, MUJOCO_ERROR, BAD_TORQUE = range(6)


def why_not(plant: MujocoPlant, controller: Controller, sensed: bool) -> str:
    """Why this run cannot take the compiled loop, or ``""`` when it can."""
    from absmc.compiled.step import NATIVE
    from absmc.controllers.base import CompiledController

    if bridge._native is None or not hasattr(bridge._native, "MujocoLoop"):
        return bridge.NOT_BUILT
    if not isinstance(controller, CompiledController):
        return "the controller is not one of absmc's compiled controllers"
    if type(controller).__call__ is not CompiledController.__call__:
        return f"{type(controller).__qualname__} overrides __call__"
    if controller.path.name != NATIVE or controller.native_step is None:
        return f"the controller's step runs on the {controller.path} path"
    if sensed:
        return "a sensor model measures the state"
    if plant._forcing is not None and plant._forcing.state is not None:
        return "the disturbance has a state-dependent part other than viscous friction"
    if plant._limited != bool(np.isfinite(plant.effort_limit).any()):
        return "the plant's ranges and effort limits disagree"
    unsupported = mujoco_private.unsupported()
    if unsupported or mujoco_private.loop_functions() is None:
        return unsupported or "the mujoco package's library has no mj_step or log-handler hook"
    return ""


class CompiledPeriods:
    """A run's periods on a MuJoCo plant, compiled.

    Built for one run, after the plant's and the controller's reset.

    Args:
        plant: The run's plant, reset.
        controller: The run's controller, reset (:func:`why_not` says it qualifies).
        rec: simulate's records: ``q_ref``, ``v_ref``, ``a_ref``, ``q``, ``v``, ``tau``,
            ``tau_applied``, ``d``, ``d_hat``, ``D_hat`` (rows, nq or nv).
        feed_applied: Whether the observer takes the applied τ after a clipped period.
        momentum: (p, β) records (rows, nv) of M q̇ and Cᵀ q̇ − G on the controller's model,
            or ``None``.
    """

    def __init__(self, plant: MujocoPlant, controller: Controller, rec: dict, *,
                 feed_applied: bool, momentum: tuple[np.ndarray, np.ndarray] | None):
        self._plant, self._controller = plant, controller
        rows = len(rec["q"])
        forcing = plant._forcing
        d_sample = d_mean = viscous = None
        if forcing is not None:
            viscous = forcing.viscous
            if forcing.timed:
                d_sample, d_mean = forcing.run_ahead(rows - 1)
        dhat, Dhat = controller.estimate_buffers()
        state = controller.state
        data = plant.data
        self._applied = plant._tau_applied.copy()
        ints = _int_index
        buffers = {
            "qpos": data.qpos, "qvel": data.qvel, "qfrc_applied": data.qfrc_applied,
            "ctrl": data.ctrl, "qfrc_actuator": data.qfrc_actuator,
            "warnings": _warning_words(data),
            "plain_q": ints(plant._plain_q), "plain_adr": ints(plant._plain_adr),
            "cos_q": ints(plant._cos_q), "cont_adr": ints(plant._cont_adr),
            "dof": ints(plant.dof_index),
            "motor_joint": ints(plant._motor_joint), "motor_ctrl": ints(plant._motor_ctrl),
            "watched": 2 * np.arange(len(data.warning.number), dtype=np.int64) + 1,  # every count
            "inv_scale": plant._inv_scale, "ctrl_lo": plant._ctrl_lo, "ctrl_hi": plant._ctrl_hi,
            "gain": plant._gain, "force_lo": plant._force_lo, "force_hi": plant._force_hi,
            "gear": plant._gear, "act_lo": plant._act_lo, "act_hi": plant._act_hi,
            "viscous": viscous, "d_sample": d_sample, "d_mean": d_mean,
            "q_ref": rec["q_ref"], "v_ref": rec["v_ref"], "a_ref": rec["a_ref"],
            "rec_q": rec["q"], "rec_v": rec["v"], "rec_tau": rec["tau"],
            "rec_applied": rec["tau_applied"], "rec_d": None if forcing is None else rec["d"],
            "rec_dhat": None if dhat is None else rec["d_hat"],
            "rec_Dhat": None if Dhat is None else rec["D_hat"],
            "rec_p": None if momentum is None else momentum[0],
            "rec_beta": None if momentum is None else momentum[1],
            "tau": state.tau, "applied_in": state.frame.w[TAU_APPLIED], "cs": state.frame.s,
            "ss": state.safety.ss, "dhat": dhat, "Dhat": Dhat,
            "plant_q": plant._q, "plant_v": plant._v, "plant_applied": self._applied}
        # the loop holds these for its lifetime; it writes into the records, the plant's
        # and the controller's buffers and MuJoCo's, and reads the rest (copies if need be)
        self._buffers = {name: _input(name, array) for name, array in buffers.items()}
        self._loop = bridge._native.MujocoLoop(  # the buffers by name (LOOP_BUFFERS in C++)
            controller.native_step, mujoco_private.loop_functions(), plant.model, data,
            mujoco_private.raw_pointers(plant.model, data), self._buffers,
            (rows, plant.substeps, bool(feed_applied), bool(plant._limited), FS_APPLIED,
             SS_FAULT), float(plant.velocity_bound))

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
            PlantError: MuJoCo stopped with an error or warned, or applied another torque
                than the one sent (as :meth:`MujocoPlant.advance` says them).
        """
        plant = self._plant
        if plant._tau_applied is not self._applied:  # a period of the Python loop came between
            self._applied[:] = plant._tau_applied
        # MuJoCo's messages: the C++ handler passes the warnings on to mujoco_log's
        k, stop, clipped, violations, saturated = mujoco_log.call(self._loop.run, k0, k1,
                                                                  clipped)
        ran = k - k0 + (stop == BAD_PERIOD)  # periods done (a refused one ran to its end)
        if ran:
            plant._k += ran
            plant._d = None
            plant._saturated = saturated
            plant._tau_applied = self._applied
        if stop == BAD_PERIOD:
            self._refuse(plant.dt * plant._k)
        if stop == MUJOCO_ERROR:  # as MujocoPlant._mj_steps says it
            raise PlantError(plant.dt * plant._k, f"MuJoCo: {self._loop.error.splitlines()[0]}")
        if stop == BAD_TORQUE:
            tau = self._controller.state.tau
            joint = int(np.flatnonzero(~np.isfinite(tau))[0]) if not np.isfinite(tau).all() else 0
            raise DivergenceError(plant.dt * k, plant.joint_names[joint],
                                  "controller torque is not finite")
        return k, bool(clipped), int(violations), stop == FAULTED

    def _refuse(self, t: float) -> None:
        """Raise the error of the period ending at t [s] the loop refused, as advance() would.

        Raises:
            DivergenceError, PlantError: A bad state or a MuJoCo warning (names the joint or
                MuJoCo's words), or an actuator torque MuJoCo did not apply as sent.
        """
        plant = self._plant
        plant._check(t)
        if plant._motor_joint is not None:  # the period's τ is still the controller's
            plant._check_applied(plant.saturate(self._controller.state.tau), t)
        raise DivergenceError(t, "?", "the plant's state is bad")


def _warning_words(data) -> np.ndarray:
    """MuJoCo's warning statistics as one int32 array over the same memory.

    ``mjData.warning`` is an array of {lastinfo, number} (two int32 each), so the count of
    warning i is word 2 i + 1. The array does not own its memory: the loop holds ``data``.
    """
    lastinfo = data.warning.lastinfo
    words = (ctypes.c_int32 * (2 * len(lastinfo))).from_address(lastinfo.ctypes.data)
    return np.ctypeslib.as_array(words)


def _int_index(index) -> np.ndarray:
    """An index (array, slice or ``None``) as an int64 array."""
    if index is None:
        return np.zeros(0, dtype=np.int64)
    if isinstance(index, slice):
        return np.arange(index.start, index.stop, dtype=np.int64)
    return np.asarray(index, dtype=np.int64)


#: The buffers the C++ loop writes into or that change under it (MuJoCo's, the
#: controller's): taken as they are, where a copy would lose the writes or go stale.
_LIVE = frozenset({"qpos", "qvel", "qfrc_applied", "ctrl", "qfrc_actuator", "warnings",
                   "rec_q", "rec_v", "rec_tau", "rec_applied", "rec_d", "rec_dhat", "rec_Dhat",
                   "rec_p", "rec_beta", "tau", "applied_in", "cs", "ss", "dhat", "Dhat",
                   "plant_q", "plant_v", "plant_applied"})


def _input(name: str, array):
    """Buffer ``name`` for the loop: as it is if live, else a writable C-contiguous array."""
    if array is None or name in _LIVE:
        return array
    return np.require(array, np.int64 if np.asarray(array).dtype.kind in "iu" else np.float64,
                      ["C", "W"])
