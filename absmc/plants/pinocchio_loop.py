"""simulate()'s periods on the Pinocchio plant in one compiled call (docs/design.md §8.7).

The Pinocchio plant's part of :mod:`absmc.plants.compiled_loop`: per period, after the
sample's record and the controller's step, τ clipped at the plant's limits and ``substeps``
steps of the plant's own RK4 (``absmc._native.Plant``, the step :meth:`PinocchioPlant.advance`
takes one at a time), the first taking the sample's disturbance, each the time-only part of
the disturbance at its stage times. The arithmetic is the Python loop's term for term, so
both give the same numbers (tests/test_compiled_loop.py).

Besides what every compiled loop needs (:func:`absmc.plants.compiled_loop.why_not`), it
takes the plant whose RK4 step is the native one: ``absmc._native`` built and a
disturbance whose state-dependent part is viscous friction at most.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from absmc.errors import DivergenceError
from absmc.plants import compiled_loop
from absmc.plants.compiled_loop import BAD_PERIOD, DONE, CompiledPeriods

if TYPE_CHECKING:
    from absmc.controllers.base import Controller
    from absmc.plants.pinocchio import PinocchioPlant


def why_not(plant: PinocchioPlant, controller: Controller) -> str:
    """Why this run cannot take the compiled loop, or ``""`` when it can."""
    common = compiled_loop.why_not(controller)
    if common:
        return common
    if plant._native is None:
        if plant._forcing is not None and plant._forcing.state is not None:
            return "the disturbance has a state-dependent part other than viscous friction"
        return "the plant's RK4 step is not the native one"
    return ""


class PinocchioPeriods(CompiledPeriods):
    """A run's periods on a Pinocchio plant, compiled (:class:`CompiledPeriods`' arguments)."""

    def _plant_part(self, rows: int) -> tuple[object, dict, bool]:
        """The plant's native RK4 step, its limits, and whether it has them."""
        plant: PinocchioPlant = self._plant
        return plant._native.plant, {"limit": plant.limit}, plant.limit is not None

    def _call(self, k0: int, k1: int, clipped: bool) -> tuple[int, int, bool, int, bool]:
        """The C++ loop's run, in pieces that each lie in one block of the disturbance.

        The blocks of its time-only part, sampled ahead (:meth:`absmc.forcing.Forcing.block`).
        """
        forcing = self._plant._forcing
        if forcing is None or not forcing.timed:
            return self._loop.run(k0, k1, clipped)
        k, violations, saturated = k0, 0, False
        while True:
            first, block = forcing.block(k)
            end = min(k1, first + len(block))
            k_next, stop, clipped, added, last = self._loop.run(k, end, clipped,
                                                                block[:end - first], first)
            violations += added
            if k_next > k or stop == BAD_PERIOD:  # the last period run is in this piece
                saturated = last
            k = k_next
            if stop != DONE or k >= k1:
                return k, stop, clipped, violations, saturated

    def _refuse(self, stop: int, k: int) -> None:
        """Raise the DivergenceError of period k as :meth:`PinocchioPlant.advance` would."""
        from absmc.plants.pinocchio import _check_state

        plant = self._plant
        t = plant.dt * k + plant.dt
        _check_state(plant.robot, plant._q, plant._v, t, plant.velocity_bound)
        raise DivergenceError(t, "?", "the plant's state is bad")
