"""simulate()'s periods on a MuJoCo plant in one compiled call (docs/design.md §8.7).

The MuJoCo plant's part of :mod:`absmc.plants.compiled_loop`: per period, after the
sample's record and the controller's step, the plant's ranges, the held torque and
disturbance written into MuJoCo's ``qfrc_applied`` or ``ctrl``, ``mj_step`` through its C
address, the state read back and checked. The arithmetic is the Python loop's (and
:meth:`MujocoPlant.advance`'s) term for term, so both give the same numbers
(tests/test_mujoco_loop.py).

Besides what every compiled loop needs (:func:`absmc.plants.compiled_loop.why_not`), it
takes a disturbance whose state-dependent part is viscous friction at most, and a mujoco
release whose private log-handler hook it knows (:mod:`~absmc.plants.mujoco_private`). A
MuJoCo error inside ``mj_step`` comes back as an exception, as the mujoco package's own
bindings make it (MuJoCo's default would end the process); its warnings go to
:mod:`~absmc.plants.mujoco_log` (MuJoCo's default writes them into the working directory)
and end the run as in the Python loop.
"""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np

from absmc.errors import DivergenceError, PlantError
from absmc.plants import compiled_loop, mujoco_log, mujoco_private
from absmc.plants.compiled_loop import MUJOCO_ERROR, CompiledPeriods

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.mujoco import MujocoPlant


def why_not(plant: MujocoPlant, controller: Controller) -> str:
    """Why this run cannot take the compiled loop, or ``""`` when it can."""
    common = compiled_loop.why_not(controller)
    if common:
        return common
    if plant._forcing is not None and plant._forcing.state is not None:
        return "the disturbance has a state-dependent part other than viscous friction"
    if plant._limited != bool(np.isfinite(plant.effort_limit).any()):
        return "the plant's ranges and effort limits disagree"
    unsupported = mujoco_private.unsupported()
    if unsupported or mujoco_private.loop_functions() is None:
        return unsupported or "the mujoco package's library has no mj_step or log-handler hook"
    return ""


class MujocoPeriods(CompiledPeriods):
    """A run's periods on a MuJoCo plant, compiled (:class:`CompiledPeriods`' arguments)."""

    LIVE = frozenset({"qpos", "qvel", "qfrc_applied", "ctrl", "qfrc_actuator", "warnings"})

    def _plant_part(self, rows: int) -> tuple[object, dict, bool]:
        """MuJoCo's addresses and objects, its buffers, and whether the plant has ranges.

        The buffers: mjData's, the plant's index maps and ranges, the disturbance ahead.
        """
        plant: MujocoPlant = self._plant
        forcing, data = plant._forcing, plant.data
        d_sample = d_mean = None
        if forcing is not None and forcing.timed:
            d_sample, d_mean = forcing.run_ahead(rows - 1)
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
            "d_sample": d_sample, "d_mean": d_mean}
        part = (mujoco_private.loop_functions(), plant.model, data,
                mujoco_private.raw_pointers(plant.model, data))
        return part, buffers, plant._limited

    def _call(self, k0: int, k1: int, clipped: bool) -> tuple[int, int, bool, int, bool]:
        """The C++ loop's run, MuJoCo's messages passed on to mujoco_log's handler."""
        return mujoco_log.call(self._loop.run, k0, k1, clipped)

    def _refuse(self, stop: int, k: int) -> None:
        """Raise the error of period k as :meth:`MujocoPlant.advance` would.

        Raises:
            PlantError: MuJoCo stopped with an error (its words) or warned, or an actuator
                torque MuJoCo did not apply as sent.
            DivergenceError: A bad state (names the joint).
        """
        plant = self._plant
        if stop == MUJOCO_ERROR:  # as MujocoPlant._mj_steps says it
            raise PlantError(plant.dt * k, f"MuJoCo: {self._loop.error.splitlines()[0]}")
        t = plant.dt * (k + 1)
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
