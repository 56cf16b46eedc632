"""Trajectory and waypoint files: CSV or NPZ, columns matched to joints by name.

**CSV.** The first line that is neither blank nor a ``#`` comment is the header. A timed
trajectory has a time column (``t`` or ``time``, in [s]) and one column per controlled
joint, named as the joint, holding its coordinate θ in [rad] or [m] (for a continuous
joint the angle; q = (cos θ, sin θ)). Optional columns ``<joint>.velocity`` [rad/s or m/s]
and ``<joint>.acceleration`` [rad/s² or m/s²], for every joint or for none, give q̇ and q̈;
without them they come from the spline's derivatives (end conditions from the data by
default, docs/design.md §11.1). A waypoint file is the same without
a time column or derivatives.

**NPZ.** Arrays ``joint_names`` (n,) (strings), ``q`` (N, n) [rad or m] and, for a
trajectory, ``t`` (N,) [s]; optionally ``v`` and ``a`` (N, n).

A file is refused (:class:`TrajectoryFileError`, naming the line, or the array and row,
and the reason) for: what :mod:`absmc.trajectories.reading` refuses (not a regular file,
over the size limits, not UTF-8 or not a zip of plain arrays), an unknown, locked,
duplicated or missing joint column, a missing time column, a field that is not a number,
a NaN or infinity, a time that is negative or does not increase, points closer in time
than :data:`MIN_TIME_STEP` or lasting more than :data:`MAX_DURATION`, a position outside
the joint's limits, a value beyond ±:data:`MAX_MAGNITUDE`, fewer than two points. Times
that do not start at 0 are shifted to start there, with a :class:`TrajectoryWarning`; so
is a continuous joint asked to turn by π or more between two points (it goes the short
way).
"""

from __future__ import annotations

import difflib
import io
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from absmc.errors import ConfigurationError, OutputError
from absmc.trajectories.base import (
    JointChart,
    TrajectoryReference,
    TrajectoryWarning,
    short_way_steps,
)
from absmc.trajectories.reading import TrajectoryFileError, read_csv, read_npz
from absmc.trajectories.spline import SplineReference
from absmc.trajectories.stopping import STOP_MAX_ACCELERATION, STOP_MAX_JERK, stopped

if TYPE_CHECKING:
    import os

    from numpy.typing import ArrayLike

    from absmc.references import Reference
    from absmc.robot import Robot

#: Header names accepted for the time column (any case).
TIME_COLUMNS = ("t", "time")
#: Suffixes of the derivative columns of a CSV file.
VELOCITY_SUFFIX, ACCELERATION_SUFFIX = ".velocity", ".acceleration"
#: What follows a file's last point (docs/design.md §11.3): a smooth stop to rest, or nothing.
END_MODES = ("stop", "exact")
#: Closest two points may be in time [s] (1 µs; no controller samples so finely).
MIN_TIME_STEP = 1e-6
#: Longest time from a file's first point to its last [s] (a day).
MAX_DURATION = 86_400.0
#: Largest |θ|, |θ̇|, |θ̈| in a file [rad, rad/s, rad/s² or m, m/s, m/s²]: far past any arm,
#: and small enough that the model's products of them stay finite.
MAX_MAGNITUDE = 1e9


def load_trajectory(path: str | os.PathLike[str], robot: Robot, *, bc_type: str = "not-a-knot",
                    end: str = "stop",
                    max_acceleration: float = STOP_MAX_ACCELERATION,
                    max_jerk: float = STOP_MAX_JERK) -> TrajectoryReference:
    """A timed trajectory from a CSV or NPZ file, as a :class:`SplineReference`.

    The spline's end conditions and what follows the last point are docs/design.md
    §11.1 and §11.3.

    Args:
        path: A ``.csv`` or ``.npz`` file (module docstring for the layout).
        robot: The robot whose controlled joints the columns name.
        bc_type: End conditions of the spline when the file has no derivatives:
            ``"not-a-knot"`` (derivatives from the data), ``"natural"`` or ``"clamped"``
            (at rest at the first and last point).
        end: ``"stop"``: a file that ends moving is brought smoothly to rest after its
            last point (:func:`~absmc.trajectories.stopped`); ``"exact"``: it ends at its
            last point and holds it (:func:`absmc.feasibility.check` refuses it if it ends
            moving).
        max_acceleration: Deceleration limit of the stop [rad/s² or m/s²].
        max_jerk: Jerk limit of the stop [rad/s³ or m/s³].

    Returns:
        The :class:`SplineReference`, or, with ``end="stop"`` and a file that ends moving,
        the :class:`~absmc.trajectories.StoppedReference` of it.

    Raises:
        TrajectoryFileError: The file is refused; the message names where and why.
        ConfigurationError: An unknown ``bc_type`` or ``end``, a bad stop limit, or the
            robot has a joint of more than one degree of freedom.
    """
    if end not in END_MODES:
        raise ConfigurationError(f"end = {end!r}: expected one of {', '.join(END_MODES)}")
    table = _read(path, robot, timed=True)
    chart = JointChart.of(robot)
    if table.velocity is None:
        spline = SplineReference(table.t, chart.configs(table.q), robot, bc_type)
    else:
        spline = SplineReference(table.t, chart.configs(table.q), robot,
                                 velocities=table.velocity, accelerations=table.acceleration)
    if end == "exact":
        return spline
    return stopped(spline, robot, max_acceleration=max_acceleration, max_jerk=max_jerk)


def load_waypoints(path: str | os.PathLike[str], robot: Robot) -> np.ndarray:
    """Waypoint configurations (K, nq) from a CSV or NPZ file without times.

    Raises:
        TrajectoryFileError: The file is refused; the message names where and why.
    """
    return JointChart.of(robot).configs(_read(path, robot, timed=False).q)


def save_trajectory(path: str | os.PathLike[str], reference: Reference, robot: Robot,
                    times: ArrayLike, *, derivatives: bool = True) -> Path:
    """Write ``reference`` sampled at ``times`` as a trajectory file that loads back.

    Continuous joints are written as angles unwrapped along the samples.

    Args:
        path: A ``.csv`` or ``.npz`` file; overwritten.
        reference: Any reference of the robot.
        robot: The robot.
        times: Sample times [s], strictly increasing, ≥ 0.
        derivatives: Also write q̇_d and q̈_d (then loading gives the quintic Hermite
            spline through them, which reproduces any quintic exactly).

    Returns:
        ``path``.

    Raises:
        ConfigurationError: Neither ``.csv`` nor ``.npz``.
        OutputError: The file cannot be written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise ConfigurationError(f"{path}: a trajectory file is .csv or .npz")
    chart = JointChart.of(robot)
    t = np.asarray(times, dtype=float)
    q, v, a = reference.sample(t, robot.nq, robot.nv)
    theta = chart.path_angles(q)
    names = list(chart.names)
    try:
        if suffix == ".npz":
            arrays = {"t": t, "q": theta, "joint_names": np.array(names)}
            if derivatives:
                arrays.update(v=np.asarray(v), a=np.asarray(a))
            with open(path, "wb") as f:
                np.savez(f, **arrays)
        else:
            header = ["time", *names]
            columns = [t[:, None], theta]
            if derivatives:
                header += [n + VELOCITY_SUFFIX for n in names]
                header += [n + ACCELERATION_SUFFIX for n in names]
                columns += [v, a]
            body = np.hstack(columns)
            text = io.StringIO()
            text.write(",".join(header) + "\n")
            np.savetxt(text, body, delimiter=",", fmt="%.17g")
            path.write_text(text.getvalue())
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


class _Table(NamedTuple):
    """A file's points: times t (N,) or None, θ (N, nv), θ̇ and θ̈ (N, nv) or None."""

    t: np.ndarray | None
    q: np.ndarray
    velocity: np.ndarray | None
    acceleration: np.ndarray | None


def _read(path, robot, *, timed: bool) -> _Table:
    """Read and check a CSV or NPZ trajectory (``timed``) or waypoint file.

    Warns (:class:`TrajectoryWarning`) when the times are shifted to start at 0 and when a
    continuous joint is asked to turn by π or more between two points.
    """
    path = Path(path)
    chart = JointChart.of(robot)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        columns, header_at, locate = _read_csv(path)
    elif suffix == ".npz":
        columns, header_at, locate = _read_npz(path, timed)
    else:
        raise TrajectoryFileError(path, None, "not a .csv or .npz file")
    table = _assemble(columns, robot, chart, timed, path, header_at)
    if len(table.q) < 2:
        raise TrajectoryFileError(path, None, f"{len(table.q)} point(s): at least 2 are "
                                  "needed")
    problem = _first_problem(table, robot, chart)
    if problem is not None:
        row, key, reason = problem
        raise TrajectoryFileError(path, locate(row, key), reason)
    _warn_short_way(table, chart, path, locate)
    if timed and table.t[0] != 0.0:
        warnings.warn(TrajectoryWarning(f"{path}: times start at {table.t[0]:.17g} s: shifted "
                                        "to start at 0 s"), stacklevel=3)
        table = table._replace(t=table.t - table.t[0])
    return table


def _warn_short_way(table: _Table, chart: JointChart, path: Path, locate) -> None:
    """Warn for each continuous joint that the file asks to turn by π or more at once."""
    for k, j, taken, count in short_way_steps(chart, table.q):
        asked = table.q[k, j] - table.q[k - 1, j]
        more = f" (and at {count - 1} more points)" if count > 1 else ""
        warnings.warn(TrajectoryWarning(
            f"{path}: {locate(k, 'q')}: continuous joint {chart.names[j]!r} is asked to turn "
            f"{asked:+.4g} rad from the previous point{more}; it goes the short way, "
            f"{taken:+.4g} rad: for more than half a turn, add points less than π apart"),
            stacklevel=4)


def _assemble(columns: dict[str, np.ndarray], robot, chart: JointChart, timed: bool, path,
              where: str) -> _Table:
    """The table of a file's named columns, matched to the robot's joints by name."""
    def refuse(reason):
        raise TrajectoryFileError(path, where, reason)

    names = list(columns)
    time = [n for n in names if n.lower() in TIME_COLUMNS]
    if timed and not time:
        refuse(f"no time column (named {' or '.join(TIME_COLUMNS)}, in s)")
    if len(time) > 1:
        refuse(f"two time columns, {time[0]!r} and {time[1]!r}")
    if not timed and time:
        refuse(f"column {time[0]!r}: waypoints have no times (a timed file is a trajectory)")
    suffixes = (VELOCITY_SUFFIX, ACCELERATION_SUFFIX) if timed else ()
    known = {*chart.names, *(n + s for n in chart.names for s in suffixes), *time}
    for name in names:
        if name in known:
            continue
        if name in robot.locked_joints:
            refuse(f"column {name!r}: joint {name!r} is locked in this model of "
                   f"{robot.name!r} (not controlled); remove the column or control the joint")
        close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        refuse(f"column {name!r}: unknown joint, not a controlled joint of {robot.name!r} "
               f"(its joints: {', '.join(chart.names)}){hint}")
    missing = [n for n in chart.names if n not in columns]
    if missing:
        refuse("missing joint: no column for " + ", ".join(repr(m) for m in missing))
    derivatives = []
    for suffix in suffixes:
        found = [n + suffix in columns for n in chart.names]
        if any(found) and not all(found):
            refuse(f"no column {chart.names[found.index(False)] + suffix!r}: give "
                   f"{suffix[1:]} columns for every joint or for none")
        derivatives.append(np.column_stack([columns[n + suffix] for n in chart.names])
                           if all(found) else None)
    if timed and (derivatives[0] is None) != (derivatives[1] is None):
        refuse("velocity and acceleration columns go together: give both or neither")
    q = np.column_stack([columns[n] for n in chart.names])
    return _Table(columns[time[0]] if timed else None, q,
                  *(derivatives if timed else (None, None)))


def _first_problem(table: _Table, robot, chart: JointChart):
    """(row, array key, reason) of the first bad point, or ``None``.

    Per point, in this order: a NaN or infinity, a negative time, a time that does not
    increase, one less than :data:`MIN_TIME_STEP` after the previous point or more than
    :data:`MAX_DURATION` after the first, a position outside the limits (bounded joints;
    1e-12 of slack), a value beyond ±:data:`MAX_MAGNITUDE`.
    """
    names = chart.names
    values = (("q", table.q, ""), ("v", table.velocity, " velocity"),
              ("a", table.acceleration, " acceleration"))
    values = [(key, arr, what) for key, arr, what in values if arr is not None]
    checks = []  # (bad rows (N,), array key, reason of a bad row k)
    t = table.t
    if t is not None:
        checks.append((~np.isfinite(t), "t", lambda k: f"time is {t[k]}"))
    for key, arr, what in values:
        checks.append(_per_joint(~np.isfinite(arr), key, lambda k, j, arr=arr, what=what:
                                 f"joint {names[j]!r}{what} is {arr[k, j]}"))
    if t is not None:
        checks += _time_checks(t)
    lo = robot.lower_position_limit[chart.q_index]
    hi = robot.upper_position_limit[chart.q_index]
    bounded = ~chart.circle & (hi > lo)  # lower == upper: no limit
    checks.append(_per_joint(
        bounded & ((table.q < lo - 1e-12) | (table.q > hi + 1e-12)), "q",
        lambda k, j: f"joint {names[j]!r} at {table.q[k, j]:.6g} {chart.unit(j)} is outside "
                     f"its limits [{lo[j]:.6g}, {hi[j]:.6g}] {chart.unit(j)}"))
    for key, arr, what in values:
        checks.append(_per_joint(np.abs(arr) > MAX_MAGNITUDE, key, lambda k, j, arr=arr,
                                 what=what: f"joint {names[j]!r}{what} is {arr[k, j]:.6g}, "
                                            f"beyond ±{MAX_MAGNITUDE:g}: not an arm's"))
    first, found = len(table.q), None
    for rows, key, reason in checks:
        hits = np.flatnonzero(rows)
        if hits.size and hits[0] < first:
            first, found = int(hits[0]), (key, reason)
    return None if found is None else (first, found[0], found[1](first))


def _per_joint(bad: np.ndarray, key: str, describe):
    """The check of an (N, nv) mask; its reason names the first joint at fault."""
    return bad.any(axis=1), key, lambda k: describe(k, int(np.flatnonzero(bad[k])[0]))


def _time_checks(t: np.ndarray) -> list:
    """The checks of the times t (N,) [s] after their finiteness, in order."""
    with np.errstate(all="ignore"):  # inf − inf: those rows fail the finiteness check first
        step = np.concatenate([[np.inf], np.diff(t)])
        span = t - t[0]
    return [(t < 0, "t", lambda k: f"time {t[k]:g} s is negative"),
            (~(step > 0), "t", lambda k: f"non-increasing time: {t[k]:.17g} s after "
                                         f"{t[k - 1]:.17g} s on the previous point"),
            (step < MIN_TIME_STEP, "t",
             lambda k: f"time {t[k]:.17g} s is {step[k]:.3g} s after the previous point: "
                       f"points closer than {MIN_TIME_STEP:g} s are refused (no controller "
                       "samples so finely, and the spline's acceleration grows as 1/Δt²)"),
            (span > MAX_DURATION, "t",
             lambda k: f"time {t[k]:.6g} s is {span[k]:.6g} s after the first point: a "
                       f"trajectory lasts at most {MAX_DURATION:g} s (a day)")]


def _read_csv(path: Path):
    """The named columns of a CSV file, where its header is, and the line of each row."""
    table = read_csv(path)
    where = f"line {table.header_line} (header)"
    header = table.header
    duplicated = [n for i, n in enumerate(header) if n in header[:i]]
    if duplicated:
        raise TrajectoryFileError(path, where, f"column {duplicated[0]!r} appears twice")
    return ({name: table.data[:, i] for i, name in enumerate(header)}, where,
            lambda row, key: f"line {table.lines[row]}")


def _read_npz(path: Path, timed: bool):
    """The named columns of an NPZ file, where its names are, and the array row of a row."""
    keys = ("t", "q", "v", "a", "joint_names") if timed else ("q", "joint_names")
    arrays = read_npz(path, keys)
    for key in ("t", "q", "joint_names") if timed else ("q", "joint_names"):
        if key not in arrays:
            raise TrajectoryFileError(path, None, f"no array {key!r} (it has "
                                      f"{', '.join(sorted(arrays)) or 'none'})")
    names = _joint_names(path, arrays["joint_names"])
    q = arrays["q"]
    rows = q.shape[0] if q.ndim == 2 else "N"
    columns = {}
    for key, suffix in (("q", ""), ("t", None), ("v", VELOCITY_SUFFIX),
                        ("a", ACCELERATION_SUFFIX)):
        if key not in arrays:
            continue
        arr = arrays[key]
        shape = (rows,) if suffix is None else (rows, len(names))
        if arr.dtype.kind not in "fiu" or arr.shape != shape:
            shown = str(shape).replace("'", "")
            raise TrajectoryFileError(path, f"array {key!r}", f"{arr.dtype} of shape "
                                      f"{arr.shape}: expected real numbers of shape {shown}"
                                      + (", one per row of q" if suffix is None else
                                         ", one column per entry of joint_names"))
        arr = arr.astype(float)
        if suffix is None:
            columns["t"] = arr
        else:
            columns.update({n + suffix: arr[:, j] for j, n in enumerate(names)})
    return columns, "array 'joint_names'", lambda row, key: f"array {key!r} row {row}"


def _joint_names(path: Path, names: np.ndarray) -> list[str]:
    """An NPZ's ``joint_names`` as strings (bytes decoded as UTF-8), each once."""
    where = "array 'joint_names'"
    if names.ndim != 1 or names.dtype.kind not in "US" or not names.size:
        raise TrajectoryFileError(path, where, f"{names.dtype} of shape {names.shape}: must "
                                  "be a vector of strings, one per column of q")
    try:
        names = [n.decode("utf-8") if isinstance(n, bytes) else str(n) for n in names.tolist()]
    except UnicodeDecodeError as exc:
        raise TrajectoryFileError(path, where, f"not UTF-8 text: {exc}") from None
    duplicated = [n for i, n in enumerate(names) if n in names[:i]]
    if duplicated:
        raise TrajectoryFileError(path, where, f"joint {duplicated[0]!r} appears twice")
    return names
