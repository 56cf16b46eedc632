"""Trajectory and waypoint files: CSV or NPZ, columns matched to joints by name.

**CSV.** The first line that is neither blank nor a ``#`` comment is the header. A timed
trajectory has a time column (``t`` or ``time``, in [s]) and one column per controlled
joint, named as the joint, holding its coordinate θ in [rad] or [m] (for a continuous
joint the angle; q = (cos θ, sin θ)). Optional columns ``<joint>.velocity`` [rad/s or m/s]
and ``<joint>.acceleration`` [rad/s² or m/s²], for every joint or for none, give q̇ and q̈;
without them they come from the spline's derivatives. A waypoint file is the same without
a time column or derivatives.

**NPZ.** Arrays ``joint_names`` (n,) (strings), ``q`` (N, n) [rad or m] and, for a
trajectory, ``t`` (N,) [s]; optionally ``v`` and ``a`` (N, n).

A file is refused (:class:`TrajectoryFileError`, naming the line, or the array and row,
and the reason) for: an unknown, locked, duplicated or missing joint column, a missing time
column, a field that is not a number, a NaN or infinity, a time that is negative or does
not increase, a position outside the joint's limits, fewer than two points.
"""

from __future__ import annotations

import csv
import difflib
import io
from pathlib import Path
from typing import NamedTuple

import numpy as np

from absmc.errors import AbsmcError, ConfigurationError, OutputError
from absmc.trajectories.base import JointChart
from absmc.trajectories.spline import SplineReference

#: Header names accepted for the time column (any case).
TIME_COLUMNS = ("t", "time")
#: Suffixes of the derivative columns of a CSV file.
VELOCITY_SUFFIX, ACCELERATION_SUFFIX = ".velocity", ".acceleration"
#: Largest file read [bytes].
MAX_FILE_BYTES = 512 * 2**20


class TrajectoryFileError(AbsmcError, ValueError):
    """A trajectory or waypoint file is refused.

    Attributes:
        path: The file.
        where: ``"line 7"``, ``"array 'q' row 3"``, ... or ``None`` for the whole file.
        reason: What is wrong there.
    """

    def __init__(self, path, where: str | None, reason: str):
        self.path, self.where, self.reason = Path(path), where, reason
        super().__init__(f"{path}: {where}: {reason}" if where else f"{path}: {reason}")


def load_trajectory(path, robot, *, bc_type: str = "clamped") -> SplineReference:
    """A timed trajectory from a CSV or NPZ file, as a :class:`SplineReference`.

    Args:
        path: A ``.csv`` or ``.npz`` file (module docstring for the layout).
        robot: The robot whose controlled joints the columns name.
        bc_type: End conditions of the spline when the file has no derivatives.

    Raises:
        TrajectoryFileError: The file is refused; the message names where and why.
        ConfigurationError: An unknown ``bc_type``, or the robot has a joint of more than
            one degree of freedom.
    """
    table = _read(path, robot, timed=True)
    chart = JointChart.of(robot)
    if table.velocity is None:
        return SplineReference(table.t, chart.configs(table.q), robot, bc_type)
    return SplineReference(table.t, chart.configs(table.q), robot, velocities=table.velocity,
                           accelerations=table.acceleration)


def load_waypoints(path, robot) -> np.ndarray:
    """Waypoint configurations (K, nq) from a CSV or NPZ file without times.

    Raises:
        TrajectoryFileError: The file is refused; the message names where and why.
    """
    return JointChart.of(robot).configs(_read(path, robot, timed=False).q)


def save_trajectory(path, reference, robot, times, *, derivatives: bool = True) -> Path:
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
    """Read and check a CSV or NPZ trajectory (``timed``) or waypoint file."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise TrajectoryFileError(path, None, f"cannot read: {exc.strerror or exc}") from None
    if size > MAX_FILE_BYTES:
        raise TrajectoryFileError(path, None, f"{size} bytes, over the limit of "
                                  f"{MAX_FILE_BYTES} bytes")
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
    return table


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
    increase, a position outside the limits (bounded joints; 1e-12 of slack).
    """
    names = chart.names
    checks = []  # (bad rows (N,), array key, reason of a bad row k)

    def per_joint(bad: np.ndarray, key: str, describe) -> None:
        """A check of an (N, nv) mask; the reason names the first joint at fault."""
        def reason(k):
            j = int(np.flatnonzero(bad[k])[0])
            return describe(k, j)
        checks.append((bad.any(axis=1), key, reason))

    t = table.t
    if t is not None:
        checks.append((~np.isfinite(t), "t", lambda k: f"time is {t[k]}"))
    for key, arr, what in (("q", table.q, ""), ("v", table.velocity, " velocity"),
                           ("a", table.acceleration, " acceleration")):
        if arr is not None:
            per_joint(~np.isfinite(arr), key,
                      lambda k, j, arr=arr, what=what: f"joint {names[j]!r}{what} is {arr[k, j]}")
    if t is not None:
        checks.append((t < 0, "t", lambda k: f"time {t[k]:g} s is negative"))
        checks.append((np.concatenate([[False], ~(t[1:] > t[:-1])]), "t",
                       lambda k: f"non-increasing time: {t[k]:.17g} s after {t[k - 1]:.17g} s "
                                 "on the previous point"))
    lo = robot.lower_position_limit[chart.q_index]
    hi = robot.upper_position_limit[chart.q_index]
    bounded = ~chart.circle & (hi > lo)  # lower == upper: no limit
    per_joint(bounded & ((table.q < lo - 1e-12) | (table.q > hi + 1e-12)), "q",
              lambda k, j: f"joint {names[j]!r} at {table.q[k, j]:.6g} {chart.unit(j)} is "
                           f"outside its limits [{lo[j]:.6g}, {hi[j]:.6g}] {chart.unit(j)}")
    first, found = len(table.q), None
    for rows, key, reason in checks:
        hits = np.flatnonzero(rows)
        if hits.size and hits[0] < first:
            first, found = int(hits[0]), (key, reason)
    return None if found is None else (first, found[0], found[1](first))


def _read_csv(path: Path):
    """The named columns of a CSV file, where its header is, and the line of each row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryFileError(path, None, f"cannot read: {exc}") from None
    header, header_line, rows, lines = None, 0, [], []
    for fields in (reader := csv.reader(io.StringIO(text))):
        fields = [f.strip() for f in fields]
        if not any(fields) or fields[0].startswith("#"):
            continue
        if header is None:
            header, header_line = fields, reader.line_num
            continue
        if len(fields) != len(header):
            raise TrajectoryFileError(path, f"line {reader.line_num}", f"{len(fields)} fields "
                                      f"but the header (line {header_line}) has {len(header)}")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            bad = next(i for i, f in enumerate(fields) if not _is_number(f))
            raise TrajectoryFileError(path, f"line {reader.line_num}", f"column "
                                      f"{header[bad]!r}: {fields[bad]!r} is not a number"
                                      ) from None
        lines.append(reader.line_num)
    if header is None:
        raise TrajectoryFileError(path, None, "empty: no header line")
    where = f"line {header_line} (header)"
    duplicated = [n for i, n in enumerate(header) if n in header[:i]]
    if duplicated:
        raise TrajectoryFileError(path, where, f"column {duplicated[0]!r} appears twice")
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return ({name: data[:, i] for i, name in enumerate(header)}, where,
            lambda row, key: f"line {lines[row]}")


def _is_number(text: str) -> bool:
    """Whether ``float(text)`` succeeds."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_npz(path: Path, timed: bool):
    """The named columns of an NPZ file, where its names are, and the array row of a row."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as exc:
        raise TrajectoryFileError(path, None, f"cannot read as NPZ: {exc}") from None
    for key in ("t", "q", "joint_names") if timed else ("q", "joint_names"):
        if key not in arrays:
            raise TrajectoryFileError(path, None, f"no array {key!r} (it has "
                                      f"{', '.join(sorted(arrays)) or 'none'})")
    extra = sorted(set(arrays) - {"t", "q", "v", "a", "joint_names"} if timed
                   else set(arrays) - {"q", "joint_names"})
    if extra:
        raise TrajectoryFileError(path, f"array {extra[0]!r}", "unknown array (a "
                                  + ("trajectory has t, q, v, a, joint_names)" if timed else
                                     "waypoint file has q, joint_names)"))
    names = arrays["joint_names"]
    if names.ndim != 1 or names.dtype.kind not in "US":
        raise TrajectoryFileError(path, "array 'joint_names'", "must be a vector of strings")
    names = [str(n) for n in names]
    where = "array 'joint_names'"
    duplicated = [n for i, n in enumerate(names) if n in names[:i]]
    if duplicated:
        raise TrajectoryFileError(path, where, f"joint {duplicated[0]!r} appears twice")
    rows = arrays["q"].shape[0] if arrays["q"].ndim else 0
    columns = {}
    for key, suffix in (("t", None), ("q", ""), ("v", VELOCITY_SUFFIX),
                        ("a", ACCELERATION_SUFFIX)):
        if key not in arrays:
            continue
        arr = arrays[key]
        shape = (rows,) if suffix is None else (rows, len(names))
        if arr.dtype.kind not in "fiu" or arr.shape != shape:
            raise TrajectoryFileError(path, f"array {key!r}", f"{arr.dtype} of shape "
                                      f"{arr.shape}: expected numbers of shape {shape}"
                                      + ("" if suffix is None else
                                         ", one column per entry of joint_names"))
        arr = arr.astype(float)
        if suffix is None:
            columns["t"] = arr
        else:
            columns.update({n + suffix: arr[:, j] for j, n in enumerate(names)})
    return columns, where, lambda row, key: f"array {key!r} row {row}"
