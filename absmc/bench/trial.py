"""One bench trial, run where Dask puts it: a :class:`~absmc.bench.grid.Cell` to its row (§14.2).

The trial is absmc track's run of one controller (its reference, initial offset and the
paper's disturbance pattern scaled to the arm, :func:`absmc.track.track_setup`) with the
scenario's changes (:mod:`absmc.bench.scenarios`) on the cell's plant
(:mod:`absmc.bench.plants`), through :func:`absmc.simulate`. A run that diverges, whose
plant's simulator stops, or that the safety layer faults is a row with ``diverged`` or
``faulted`` set and NaN metrics, never an exception.
"""

from __future__ import annotations

import dataclasses
import warnings

from absmc.bench.grid import Cell
from absmc.bench.measures import trial_measures
from absmc.bench.plants import build_plant
from absmc.bench.rows import ROW_FIELDS, check_row, failed_row
from absmc.bench.scenarios import SCENARIOS
from absmc.errors import AbsmcError, ConfigurationError, GainsError


def prepared(cell: Cell, robot):
    """The trial's (TrackScenario, TrackSetup, plant) on ``robot``, without running it.

    Raises:
        ConfigurationError: The scenario is refused.
        ReferenceLimitError: The reference leaves the robot's position limits.
    """
    from absmc.track import track_setup

    bench = SCENARIOS[cell.scenario]
    scenario = bench.track_scenario(robot, seed=cell.seed, duration=cell.duration, dt=cell.dt,
                                    controller=cell.controller, gains=cell.gains)
    setup = track_setup(robot, cell.seed, cell.duration)
    extra = bench.extra_disturbance(setup.disturbance_scale)
    if extra is not None:
        setup = dataclasses.replace(setup, disturbance=setup.disturbance + extra)
    return scenario, setup, build_plant(cell.plant, robot, scenario, setup)


def simulate_cell(cell: Cell, robot):
    """Run the cell on ``robot``: (its setup, its :class:`absmc.SimulationResult`).

    Raises:
        ConfigurationError: The run is refused (the same for every seed).
        AbsmcError: The run diverged, or the plant's simulator stopped.
    """
    from absmc.controllers import make_controller
    from absmc.simulate import simulate

    scenario, setup, plant = prepared(cell, robot)
    ctrl = make_controller(cell.controller, robot, cell.gains, cell.dt, safety=scenario.safety)
    result = simulate(ctrl, setup.reference, duration=cell.duration,
                      disturbance=setup.disturbance, q0=setup.q0, plant=plant,
                      substeps=scenario.substeps, torque_limit=scenario.torque_limit,
                      sensor=scenario.sensor)
    return setup, result


def run_cell(cell: Cell) -> dict:
    """The row of ``cell`` (:data:`absmc.bench.rows.ROW_FIELDS`), on this process's robot.

    Raises:
        ConfigurationError: The run is refused for every seed alike: it stops the bench.
        GainsError: The controller refuses its gains (the bench checks them before).
        RobotModelError: The robot cannot be loaded here.
    """
    from absmc.cluster import worker_robot

    robot = worker_robot(cell.robot)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            setup, result = simulate_cell(cell, robot)
    except (ConfigurationError, GainsError):
        raise
    except AbsmcError as exc:
        return check_row(failed_row(cell.fields(), diverged=True, faulted=False,
                                    error=str(exc), violations=-1))
    if "safety_fault" in result.info:
        return check_row(failed_row(cell.fields(), diverged=False, faulted=True,
                                    error=f"safety fault: {result.info['safety_fault']}",
                                    violations=result.torque_limit_violations))
    row = {**cell.fields(), "diverged": False, "faulted": False, "error": "",
           **trial_measures(result, setup, robot),
           "torque_limit_violations": int(result.torque_limit_violations)}
    return check_row({k: row[k] for k in ROW_FIELDS})
