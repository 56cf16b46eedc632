"""Trajectories as references: point-to-point moves, timed waypoints, files, joining.

Each is a :class:`~absmc.references.Reference` with a vectorised ``sample(times, nq, nv)``
and a ``duration`` after which it holds its last point:

- :class:`QuinticMove`: a minimum-jerk move of given duration, at rest at both ends.
- :class:`RuckigMove`: time-optimal jerk-limited moves through waypoints (ruckig).
- :class:`SplineReference`: a C² spline through timed waypoints (scipy), its end
  conditions from the data by default.
- :func:`load_trajectory` / :func:`save_trajectory` / :func:`load_waypoints`: CSV and NPZ
  files, columns matched to joints by name.
- :func:`joined`: a trajectory started from the measured state (position, velocity and
  acceleration), without a step.
- :func:`stopped`: a trajectory that ends moving, brought smoothly to rest after its end.

docs/design.md §11 derives the end conditions, the blend and the stop.

Positions are in Pinocchio's configuration convention (a continuous joint is
(cos θ, sin θ)); continuous joints always move the short way between consecutive points.
"""

from absmc.trajectories.base import JointChart, TrajectoryReference, TrajectoryWarning
from absmc.trajectories.files import (
    TrajectoryFileError,
    load_trajectory,
    load_waypoints,
    save_trajectory,
)
from absmc.trajectories.jerk_limited import RuckigMove
from absmc.trajectories.joining import JoinedReference, joined
from absmc.trajectories.quintic import QuinticMove, minimum_jerk
from absmc.trajectories.spline import SplineReference
from absmc.trajectories.stopping import StoppedReference, stopped

__all__ = [
    "JoinedReference",
    "JointChart",
    "QuinticMove",
    "RuckigMove",
    "SplineReference",
    "StoppedReference",
    "TrajectoryFileError",
    "TrajectoryReference",
    "TrajectoryWarning",
    "joined",
    "load_trajectory",
    "load_waypoints",
    "minimum_jerk",
    "save_trajectory",
    "stopped",
]
