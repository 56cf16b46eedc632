"""The bench's grid: controllers × robots × plants × scenarios × seeds (docs/design.md §14).

:func:`make_grid` checks the names and fills the defaults: every registered controller;
the robots :data:`DEFAULT_ROBOTS`; both plants (:data:`absmc.bench.plants.PLANTS`; mujoco
dropped, with a note, where it is not installed); every scenario
(:data:`absmc.bench.scenarios.SCENARIOS`); seeds 0 … N − 1 of :data:`DEFAULT_SEEDS` and runs
of :data:`DEFAULT_DURATION`. Its cells (:class:`Cell`, one trial each) come in one fixed
order: robot, plant, scenario, controller, seed, each in the grid's order — the order of
rows.csv.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from absmc.bench.plants import PLANTS, mujoco_missing
from absmc.bench.scenarios import SCENARIOS, BenchScenario
from absmc.controllers import CONTROLLERS
from absmc.errors import ConfigurationError
from absmc.gains import LawGains

if TYPE_CHECKING:
    from collections.abc import Iterable

#: The default robots: the paper's 2-link arm, the UR5 (6 joints) and the Panda (7).
DEFAULT_ROBOTS = ("paper", "ur5", "panda")
#: Seeds per cell by default: ≥ 10, so that a paired signed-rank test over them can reject
#: at 5 % after Holm's correction over a scenario's pairs of controllers (design §14.3).
DEFAULT_SEEDS = 10
#: Run length of each trial by default [s]: the 0.5 s blend, the offset removed, and a
#: steady second half of 3 s of the 5.7 s sinusoid period.
DEFAULT_DURATION = 6.0
#: Control period of every trial [s].
DEFAULT_DT = 1e-3


@dataclass(frozen=True)
class BenchGrid:
    """What a bench runs (:func:`make_grid` makes one, checked).

    Attributes:
        controllers: Registered controller names.
        robots: Robot specs (``paper``, example-robot-data names, absolute URDF paths).
        plants: ``pinocchio`` and/or ``mujoco``.
        scenarios: Scenario names (:data:`absmc.bench.scenarios.SCENARIOS`).
        seeds: Seeds per cell N: seeds 0 … N − 1.
        duration: Run length of each trial [s].
        dt: Control period [s].
        notes: What the defaults left out, and why (one line each).
    """

    controllers: tuple[str, ...]
    robots: tuple[str, ...]
    plants: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: int
    duration: float
    dt: float = DEFAULT_DT
    notes: tuple[str, ...] = ()

    def scenario(self, name: str) -> BenchScenario:
        """The scenario of ``name``."""
        return SCENARIOS[name]

    def size(self) -> int:
        """The number of trials (cells)."""
        return (len(self.controllers) * len(self.robots) * len(self.plants)
                * len(self.scenarios) * self.seeds)

    def to_dict(self) -> dict:
        """Plain dict for JSON (bench.json, the report)."""
        return {"controllers": list(self.controllers), "robots": list(self.robots),
                "plants": list(self.plants), "scenarios": list(self.scenarios),
                "seeds": self.seeds, "duration_s": self.duration, "dt_s": self.dt,
                "notes": list(self.notes)}


@dataclass(frozen=True)
class Cell:
    """One trial: a (controller, robot, plant, scenario, seed) of the grid, with its gains.

    Attributes:
        controller, robot, plant, scenario, seed: Its coordinates (``scenario`` a name).
        duration: Run length [s].
        dt: Control period [s].
        gains: The controller's gains on the robot.
        gains_source: ``"rule"`` or ``"file"``.
    """

    controller: str
    robot: str
    plant: str
    scenario: str
    seed: int
    duration: float
    dt: float
    gains: LawGains
    gains_source: str

    def fields(self) -> dict:
        """Its coordinates and gains source, as a row has them."""
        return {"controller": self.controller, "robot": self.robot, "plant": self.plant,
                "scenario": self.scenario, "seed": self.seed,
                "gains_source": self.gains_source}


def _names(given, known, what: str, default) -> tuple[str, ...]:
    """``given`` (names, or ``None`` for ``default``), each checked to be in ``known``."""
    names = tuple(default if given is None else given)
    if not names:
        raise ConfigurationError(f"no {what} given")
    for name in names:
        if name not in known:
            raise ConfigurationError(f"unknown {what} {name!r}; choose from {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ConfigurationError(f"a {what} is given twice: {', '.join(names)}")
    return names


def _robots(given) -> tuple[str, ...]:
    """Robot specs, a URDF path made absolute (the workers read it there)."""
    from absmc.cluster import is_path

    names = tuple(DEFAULT_ROBOTS if given is None else given)
    if not names:
        raise ConfigurationError("no robot given")
    names = tuple(str(Path(n).resolve()) if is_path(n) else n for n in names)
    if len(set(names)) != len(names):
        raise ConfigurationError(f"a robot is given twice: {', '.join(names)}")
    return names


def _plants(given) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The plants and the notes on what was dropped."""
    plants = _names(given, PLANTS, "plant", PLANTS)
    missing = mujoco_missing() if "mujoco" in plants else ""
    if missing and given is not None:
        raise ConfigurationError(f"plant mujoco: {missing}")
    if missing:
        return tuple(p for p in plants if p != "mujoco"), (f"mujoco plant left out: {missing}",)
    return plants, ()


def make_grid(controllers: Iterable[str] | None = None, robots: Iterable[str] | None = None,
              plants: Iterable[str] | None = None, scenarios: Iterable[str] | None = None, *,
              seeds: int = DEFAULT_SEEDS, duration: float = DEFAULT_DURATION,
              dt: float = DEFAULT_DT) -> BenchGrid:
    """The grid of these names (``None``: the default of each), checked.

    Raises:
        ConfigurationError: An unknown or repeated controller, plant or scenario; the
            mujoco plant asked for and not installed; seeds not a whole number ≥ 1; a
            duration or period that is not a positive number (robots are checked when
            the bench loads them).
    """
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ConfigurationError(f"seeds = {seeds!r} must be a whole number ≥ 1")
    for name, value in (("duration", duration), ("dt", dt)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigurationError(f"{name} = {value!r} must be a number > 0 [s]")
    if dt > duration:
        raise ConfigurationError(f"dt = {dt!r} s must be at most the duration {duration!r} s")
    kinds, notes = _plants(plants)
    return BenchGrid(controllers=_names(controllers, tuple(CONTROLLERS), "controller",
                                        tuple(CONTROLLERS)),
                     robots=_robots(robots), plants=kinds,
                     scenarios=_names(scenarios, tuple(SCENARIOS), "scenario",
                                      tuple(SCENARIOS)),
                     seeds=int(seeds), duration=float(duration), dt=float(dt), notes=notes)
