"""The trajectory flags: ``--to``, ``--waypoints``, ``--trajectory`` and its feasibility."""

from __future__ import annotations

import math
import sys
import warnings

from absmc.errors import ConfigurationError


def _target(text: str, robot):
    """The configuration (nq,) of ``--to``: one joint position per controlled joint.

    Warns (TrajectoryWarning) for a continuous joint asked to turn by π or more from home:
    it goes the short way.

    Raises:
        ConfigurationError: Not one finite number per controlled joint; the message names
            the joint.
    """
    import numpy as np

    from absmc.trajectories import JointChart

    chart = JointChart.of(robot)
    fields = [x.strip() for x in text.split(",")]
    if len(fields) != chart.nv:
        raise ConfigurationError(f"--to has {len(fields)} number(s); {robot.name} has "
                                 f"{chart.nv} controlled joints ({', '.join(chart.names)})")
    theta = np.empty(chart.nv)
    for j, (name, field) in enumerate(zip(chart.names, fields, strict=True)):
        try:
            theta[j] = float(field)
        except ValueError:
            raise ConfigurationError(f"--to: {field!r} for joint {name!r} is not a number"
                                     ) from None
        if not math.isfinite(theta[j]):
            raise ConfigurationError(f"--to: {field!r} for joint {name!r} is not a finite "
                                     "number")
    _warn_short_way(chart, chart.angles(robot.q_home), theta)
    return chart.configs(theta[None])[0]


def _warn_short_way(chart, home, theta) -> None:
    """Warn for each continuous joint ``--to`` asks to turn by π or more from home."""
    import numpy as np

    from absmc.trajectories import TrajectoryWarning
    from absmc.trajectories.base import short_way_steps

    for _, j, taken, _ in short_way_steps(chart, np.vstack([home, theta])):
        warnings.warn(TrajectoryWarning(
            f"--to: continuous joint {chart.names[j]!r} is asked to turn "
            f"{theta[j] - home[j]:+.4g} rad from home ({home[j]:.4g} rad) to {theta[j]:.4g} "
            f"rad; it goes the short way, {taken:+.4g} rad: for more than half a turn, give "
            "--waypoints less than π apart"), stacklevel=2)


def _move(robot, targets, args):
    """A :class:`absmc.trajectories.RuckigMove` from home through ``targets`` (K, nq)."""
    import numpy as np

    from absmc.trajectories import RuckigMove

    home = robot.q_home
    if len(targets) > 1 and np.allclose(targets[0], home, rtol=0.0, atol=1e-12):
        targets = targets[1:]  # a file that starts at home (a move to home alone: a hold)
    return RuckigMove(np.vstack([home[None], targets]), robot,
                      max_acceleration=args.max_acceleration, max_jerk=args.max_jerk,
                      dt=args.dt)


def _trajectory(args, robot):
    """The trajectory ``--to``, ``--waypoints`` or ``--trajectory`` gives, or ``None``."""
    from absmc.trajectories import load_trajectory, load_waypoints

    if args.trajectory is not None:
        return load_trajectory(args.trajectory, robot, **_file_options(args))
    if args.waypoints is not None:
        return _move(robot, load_waypoints(args.waypoints, robot), args)
    if args.to is not None:
        return _move(robot, _target(args.to, robot)[None], args)
    return None


def _file_options(args) -> dict:
    """``load_trajectory``'s options from ``--bc``, ``--end`` and the move limits."""
    return {"bc_type": args.bc, "end": args.end, "max_acceleration": args.max_acceleration,
            "max_jerk": args.max_jerk}


def _check_feasible(robot, scenario, allow: bool) -> None:
    """Refuse the scenario's trajectory if infeasible; with ``allow``, warn and go on.

    The check covers the run as it is tracked (blend-in, trajectory, stop) and the torque
    rate against the scenario's safety layer's limit, if it has one.

    Raises:
        ConfigurationError: The report's first line, when infeasible and not ``allow``.
    """
    from absmc.feasibility import check
    from absmc.track import trajectory_setup

    setup = trajectory_setup(robot, scenario.trajectory, scenario.seed, scenario.duration)
    rate = None if scenario.safety is None else scenario.safety.torque_rate_limit
    report = check(robot, setup.reference, payload=scenario.payload_kg, dt=scenario.dt,
                   torque_rate_limit=rate)
    if report.ok:
        return
    if not allow:
        raise ConfigurationError(f"{report.headline()} (absmc check prints the report; "
                                 "--allow-infeasible runs it anyway)")
    print(f"absmc: warning: {report.headline()}; running it (--allow-infeasible)",
          file=sys.stderr)
