"""``absmc track``: any URDF arm on sinusoids or a trajectory, and its ``--realtime`` rehearsal."""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

from absmc.cli.console import _end, _print_warnings, _safety_lines
from absmc.cli.options import (
    _controller_names,
    _default_out,
    _file_gains,
    _load,
    _plant_spec,
)
from absmc.cli.safety import _track_safety
from absmc.cli.trajectory import _check_feasible, _trajectory
from absmc.cli.viewer import _replay, _serve


def _cmd_track(args) -> int:
    from absmc.cli import Progress  # absmc.cli's, looked up now: callers may replace it
    from absmc.output import run_folder
    from absmc.track import (
        observer_gain_summary,
        run_track,
        summary_table,
        track_metrics,
        write_track_outputs,
    )

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        scenario = _track_scenario(args, robot)
    out = args.out or _default_out(f"track-{robot.name}")  # the URDF's name: made safe
    with run_folder(out, "track") as run:  # checked and locked before the runs, to the end
        print(_track_headline(robot, scenario), file=sys.stderr)
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as running:
            warnings.simplefilter("always")
            setup, gains, results = run_track(
                robot, scenario, progress=Progress(),
                notes=lambda line: print(f"  {'plant':<13s} {line}", file=sys.stderr))
        _print_warnings(caught + running)
        metrics = track_metrics(setup, results)
        paths = write_track_outputs(run, robot, scenario, setup, gains, results, metrics)
        shown = _replay(args, robot, results, run)
        paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(summary_table(robot, metrics, results))
    note = observer_gain_summary(metrics)
    if note:
        print(note)
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    faults = _safety_lines(results)
    if args.realtime:
        faults += _rehearse(robot, scenario, setup, gains)
    status = _end(faults)
    _serve(args, shown)
    return status


def _track_scenario(args, robot):
    """The :class:`absmc.track.TrackScenario` of ``absmc track``'s flags, checked before the runs.

    Raises:
        AbsmcError: A flag, the trajectory (infeasible, unless ``--allow-infeasible``), the
            sensor against the run or the ``--plant`` model does not fit: one line, before
            any run.
    """
    from absmc.gains import Gains
    from absmc.sensors import Sensor
    from absmc.track import TrackScenario

    controllers = _controller_names(args.controller, ("ndo_absmc", "absmc"))
    gains = Gains.for_robot(robot)
    file_gains = _file_gains(args, robot, controllers)
    if args.gains:  # on the shared gains, and on the file's gains of that class
        gains = Gains.parse(args.gains, gains)
        file_gains = {name: Gains.parse(args.gains, law) if isinstance(law, Gains) else law
                      for name, law in file_gains.items()}
    sensor = Sensor(q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                    encoder_counts=args.encoder_counts, delay_steps=args.delay,
                    seed=args.seed + 1)
    trajectory = _trajectory(args, robot)
    duration = args.duration or (10.0 if trajectory is None else trajectory.duration + 1.0)
    scenario = TrackScenario(duration=duration, dt=args.dt, payload_kg=args.payload,
                             seed=args.seed, controllers=controllers, gains=gains,
                             torque_limit=not args.no_torque_limit,
                             mass_error=args.mass_error / 100.0, sensor=sensor,
                             safety=_track_safety(args), trajectory=trajectory,
                             plant=_plant_spec(args), controller_gains=file_gains)
    sensor.check_run(scenario.duration, scenario.dt)
    if trajectory is not None:
        _check_feasible(robot, scenario, args.allow_infeasible)
    if scenario.plant is not None:  # a model that does not match fails here, in one line
        scenario.plant.build(robot, scenario.dt, disturbance=None,
                             substeps=scenario.substeps, torque_limit=scenario.torque_limit,
                             payload=scenario.payload_kg)
    return scenario


def _track_headline(robot, scenario) -> str:
    """The line on stderr before the runs: robot, controllers, run, plant, trajectory."""
    trajectory = scenario.trajectory
    return (f"absmc track {robot.name}: {robot.nv} controlled joints "
            f"({len(robot.locked_joints)} locked), {', '.join(scenario.controllers)}, "
            f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz, plant "
            f"{scenario.plant_name()}"
            + (f", payload {scenario.payload_kg:g} kg in the plant" if scenario.payload_kg
               else "")
            + ("" if trajectory is None else f", {type(trajectory).__name__} from home"))


def _rehearse(robot, scenario, setup, gains) -> list[str]:
    """Run the scenario's first controller once more through :func:`absmc.loop.run_loop`.

    On a :class:`~absmc.loop.SimulatedInterface` paced at wall-clock rate, with the plant,
    reference, q0 and disturbance of :func:`absmc.track.run_track` (the exact state is
    measured: no sensor model), for the scenario's duration. Prints the loop's report and
    the layer's line (stdout); writes nothing.

    Returns:
        The faults, one phrase each: late periods in a row, the safety layer's.
    """
    from absmc.controllers import make_controller
    from absmc.loop import SimulatedInterface, run_loop
    from absmc.plants import PinocchioPlant, Plant
    from absmc.track import safety_line, scenario_plant

    name = scenario.controllers[0]
    print(f"  {'realtime':<13s} {name} through absmc.loop at wall-clock rate, "
          f"{scenario.duration:g} s ...", file=sys.stderr, flush=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = make_controller(name, robot, scenario.law_gains(name, robot, gains), scenario.dt,
                               safety=scenario.safety)
        plant = scenario_plant(robot, scenario, setup)
        if not isinstance(plant, Plant):
            plant = PinocchioPlant(plant or robot.copy(), scenario.dt,
                                   disturbance=setup.disturbance, substeps=scenario.substeps,
                                   torque_limit=scenario.torque_limit)
        arm = SimulatedInterface(plant, setup.q0,
                                 periods=round(scenario.duration / scenario.dt))
        report = run_loop(ctrl, setup.reference, arm, duration=scenario.duration)
    _print_warnings(caught)
    sys.stderr.flush()
    print(f"realtime rehearsal of {name} through absmc.loop (not written):")
    print(report.text())
    faults = []
    if ctrl.safety is not None:
        print(safety_line(f"{name} (realtime)", ctrl.safety_report()))
        if ctrl.fault is not None:
            faults.append(f"realtime {name}: {ctrl.fault}")
    if report.fault is not None and report.fault.cause == "late":  # else ctrl.fault's
        faults.append(f"realtime {name}: {report.fault}; the loop stopped")
    sys.stdout.flush()
    return faults
