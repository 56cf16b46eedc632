"""``absmc check``: the feasibility report of a trajectory file on a robot."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

from absmc.cli.console import _print_warnings
from absmc.cli.options import _default_out, _load
from absmc.cli.trajectory import _file_options, _move

#: Exit status of ``absmc check`` for an infeasible trajectory.
INFEASIBLE_STATUS = 1


def _cmd_check(args) -> int:
    from absmc.feasibility import check, feasibility_figure
    from absmc.output import run_folder, write_atomically
    from absmc.track import trajectory_setup
    from absmc.trajectories import load_trajectory, load_waypoints

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        trajectory = (_move(robot, load_waypoints(args.file, robot), args) if args.waypoints
                      else load_trajectory(args.file, robot, **_file_options(args)))
        reference = trajectory_setup(robot, trajectory).reference
        rate = None if math.isinf(args.torque_rate_limit) else args.torque_rate_limit
        report = check(robot, reference, payload=args.payload, dt=args.dt,
                       torque_rate_limit=rate)
    _print_warnings(caught)
    out = args.out or _default_out(f"check-{robot.name}")
    with run_folder(out, "check") as run:
        write_atomically(run.path / "feasibility.png",
                         lambda p: feasibility_figure(report, p))
    print(report.text())
    print(f"wrote feasibility.png to {Path(out)}/", flush=True)
    return 0 if report.ok else INFEASIBLE_STATUS
