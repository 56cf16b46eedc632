"""Bounded reading of trajectory files: what a CSV or NPZ holds, before any meaning.

A file is read only if it is a regular file (links followed: not a device such as
``/dev/zero``, a FIFO or a directory) of at most :data:`MAX_FILE_BYTES`, and never more
than its size when it was opened is read. Every limit is checked before the memory it
bounds is taken:

- **CSV**: lines of at most :data:`MAX_LINE_BYTES`, UTF-8, read one at a time; at most
  :data:`MAX_POINTS` rows and :data:`MAX_VALUES` numbers in all. The delimiter is the
  header's: a comma, else a tab, else a semicolon.
- **NPZ**: at most :data:`MAX_ZIP_ENTRIES` zip entries, each an allowed ``<key>.npy``
  whose uncompressed size (the zip's header) and dtype and shape (the ``.npy`` header)
  are checked against the same limits (:data:`MAX_POINTS` rows, :data:`MAX_VALUES`
  numbers in all) before it is decompressed; no pickled objects.
"""

from __future__ import annotations

import io
import math
import os
import stat
import zipfile
import zlib
from array import array
from pathlib import Path
from typing import NamedTuple

import numpy as np

from absmc.errors import AbsmcError

#: Largest file read [bytes].
MAX_FILE_BYTES = 512 * 2**20
#: Longest line of a CSV file [bytes] (a 128-joint file with derivatives needs ~10 kB).
MAX_LINE_BYTES = 64 * 2**10
#: Most points (rows) in a file.
MAX_POINTS = 1_000_000
#: Most numbers in a file, all columns or arrays together (256 MiB as float64).
MAX_VALUES = 2**25
#: Most entries in an NPZ's zip directory (an NPZ has at most five arrays).
MAX_ZIP_ENTRIES = 64
#: Largest ``.npy`` header [bytes] (NumPy's own default).
MAX_NPY_HEADER_BYTES = 10_000
#: Largest uncompressed size of an NPZ's members together [bytes]: the numbers as float64
#: and a MiB for the headers and the joint names.
MAX_NPZ_BYTES = 8 * MAX_VALUES + 2**20
#: The signature that starts every entry of a zip's central directory.
_ZIP_ENTRY_SIGNATURE = b"PK\x01\x02"
#: Delimiters a CSV header may use, in order of preference.
DELIMITERS = (",", "\t", ";")


class TrajectoryFileError(AbsmcError, ValueError):
    """A trajectory or waypoint file is refused.

    Attributes:
        path: The file.
        where: ``"line 7"``, ``"array 'q' row 3"``, ... or ``None`` for the whole file.
        reason: What is wrong there.
    """

    def __init__(self, path: str | os.PathLike[str], where: str | None, reason: str) -> None:
        self.path, self.where, self.reason = Path(path), where, reason
        super().__init__(f"{path}: {where}: {reason}" if where else f"{path}: {reason}")


class CsvTable(NamedTuple):
    """A CSV file's numbers.

    Attributes:
        header: Column names, stripped (and unquoted).
        header_line: Line number of the header (from 1).
        data: The rows' numbers (N, len(header)).
        lines: Line number of each row (N,).
    """

    header: list[str]
    header_line: int
    data: np.ndarray
    lines: np.ndarray


def open_regular(path: Path):
    """A regular file of at most :data:`MAX_FILE_BYTES`, open for binary reading.

    Args:
        path: The file; links are followed.

    Returns:
        The open file, at its start, for the caller to close.

    Raises:
        TrajectoryFileError: It cannot be opened, is not a regular file, or is too large.
    """
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise TrajectoryFileError(path, None, f"cannot read: {exc.strerror or exc}") from None
    try:
        _check_regular(path, os.fstat(fd))
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: Path) -> bytes:
    """The bytes of :func:`open_regular`'s file: at most :data:`MAX_FILE_BYTES`."""
    with open_regular(path) as f:
        return f.read(min(os.fstat(f.fileno()).st_size, MAX_FILE_BYTES))


def _check_regular(path: Path, info: os.stat_result) -> None:
    """Refuse a file (``info``, its ``fstat``) that is not regular, or is too large."""
    if not stat.S_ISREG(info.st_mode):
        target = Path(path).resolve()
        shown = "" if target == Path(path).absolute() else f" ({target})"
        raise TrajectoryFileError(path, None, f"{_kind(info.st_mode)}{shown}, not a regular "
                                  "file: absmc reads trajectories from files only")
    if info.st_size > MAX_FILE_BYTES:
        raise TrajectoryFileError(path, None, f"{info.st_size} bytes, over the limit of "
                                  f"{MAX_FILE_BYTES} bytes")


def _kind(mode: int) -> str:
    """What a file of ``st_mode`` is, for a message."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def read_csv(path: Path) -> CsvTable:
    """The header and numbers of a CSV file, read a line at a time within the limits.

    The header is the first line that is neither blank nor a ``#`` comment; later blank
    and comment lines are skipped.

    Raises:
        TrajectoryFileError: Not readable, a line too long or not UTF-8, a row of another
            number of fields than the header, a field that is not a number, or too many
            rows or numbers; the message names the line.
    """
    header, header_line, delimiter = None, 0, ","
    values, lines = array("d"), array("q")
    with open_regular(path) as f:
        for number, text in _lines(f, path):
            if not text.strip() or text.lstrip().startswith("#"):
                continue
            if header is None:
                header, delimiter, header_line = *_header(path, number, text), number
                continue
            fields = [field.strip() for field in text.split(delimiter)]
            _check_row(path, number, fields, header, header_line, len(lines))
            values.extend(_numbers(path, number, fields, header, delimiter))
            lines.append(number)
    if header is None:
        raise TrajectoryFileError(path, None, "empty: no header line")
    data = np.frombuffer(values, dtype=float).reshape(len(lines), len(header))
    return CsvTable(header, header_line, data, np.frombuffer(lines, dtype=np.int64))


def _header(path: Path, number: int, text: str) -> tuple[list[str], str]:
    """The column names of a header line and its delimiter (a comma, tab or semicolon)."""
    delimiter = next((d for d in DELIMITERS if d in text), ",")
    header = [name.strip().strip('"').strip() for name in text.split(delimiter)]
    if len(header) == 1 and len(header[0].split()) > 1:
        shown = header[0] if len(header[0]) <= 36 else header[0][:36] + "…"
        raise TrajectoryFileError(path, f"line {number} (header)", f"one column, {shown!r}: "
                                  "separate the columns with commas")
    return header, delimiter


def _lines(f, path: Path):
    """(line number, text) of each line of the open binary file ``f``, within the limits."""
    total, number = 0, 0
    while raw := f.readline(MAX_LINE_BYTES + 1):
        number += 1
        total += len(raw)
        if len(raw) > MAX_LINE_BYTES:
            raise TrajectoryFileError(path, f"line {number}", f"longer than {MAX_LINE_BYTES} "
                                      "bytes")
        if total > MAX_FILE_BYTES:
            raise TrajectoryFileError(path, None, f"grew past {MAX_FILE_BYTES} bytes while "
                                      "read")
        try:
            text = raw.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError as exc:
            raise TrajectoryFileError(path, f"line {number}", f"not UTF-8 text ({exc.reason} "
                                      f"at byte {exc.start})") from None
        yield number, text


def _check_row(path: Path, number: int, fields: list[str], header: list[str],
               header_line: int, rows: int) -> None:
    """Refuse a row of another width than the header, or one past the limits."""
    if len(fields) != len(header):
        raise TrajectoryFileError(path, f"line {number}", f"{len(fields)} fields but the "
                                  f"header (line {header_line}) has {len(header)}")
    if rows + 1 > MAX_POINTS or (rows + 1) * len(header) > MAX_VALUES:
        raise TrajectoryFileError(path, f"line {number}", f"row {rows + 1} of {len(header)} "
                                  f"numbers: over the limits of {MAX_POINTS} rows and "
                                  f"{MAX_VALUES} numbers")


def _numbers(path: Path, number: int, fields: list[str], header: list[str],
             delimiter: str) -> list[float]:
    """The row's fields as floats; the first that is not a number refused by column."""
    try:
        return [float(field) for field in fields]
    except ValueError:
        bad = next(i for i, field in enumerate(fields) if not _is_number(field))
        hint = (" (a decimal comma? write a point)" if delimiter != "," and "," in fields[bad]
                else "")
        raise TrajectoryFileError(path, f"line {number}", f"column {header[bad]!r}: "
                                  f"{fields[bad]!r} is not a number{hint}") from None


def _is_number(text: str) -> bool:
    """Whether ``float(text)`` succeeds."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays of an NPZ file, each checked from its headers before it is read.

    Args:
        path: The file.
        keys: The array names it may hold; any other is refused before anything is
            decompressed.

    Raises:
        TrajectoryFileError: Not a zip archive, an unknown, duplicated, encrypted or
            damaged member, a pickled (object) array, or arrays past the limits.
    """
    data = read_regular(path)
    if data.count(_ZIP_ENTRY_SIGNATURE) > MAX_ZIP_ENTRIES:  # each entry starts so
        raise TrajectoryFileError(path, None, f"more than {MAX_ZIP_ENTRIES} zip entries: "
                                  "not an NPZ of trajectory arrays")
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as exc:
        raise TrajectoryFileError(path, None, f"not an NPZ file (np.savez writes a zip of "
                                  f".npy arrays): {exc}") from None
    with archive:
        members = _members(archive, path, keys)
        arrays, numbers = {}, 0
        for key, info in members.items():
            arrays[key] = _array(archive, info, path, key, MAX_VALUES - numbers)
            numbers += arrays[key].size
        return arrays


def _members(archive: zipfile.ZipFile, path: Path, keys) -> dict[str, zipfile.ZipInfo]:
    """The zip entries by array name, refused if unknown, repeated, encrypted or too large.

    The sizes are those the zip's directory declares; a member never decompresses to more.
    """
    members: dict[str, zipfile.ZipInfo] = {}
    total = 0
    for info in archive.infolist():
        key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
        where = f"array {key!r}"
        if key not in keys or not info.filename.endswith(".npy"):
            raise TrajectoryFileError(path, where, f"unknown array (this file may hold "
                                      f"{', '.join(keys)})")
        if key in members:
            raise TrajectoryFileError(path, where, "appears twice")
        if info.flag_bits & 0x1:
            raise TrajectoryFileError(path, where, "encrypted")
        total += info.file_size
        if total > MAX_NPZ_BYTES:
            raise TrajectoryFileError(path, where, f"{info.file_size} bytes uncompressed: the "
                                      f"arrays together are over the limit of {MAX_NPZ_BYTES} "
                                      "bytes")
        members[key] = info
    return members


def _array(archive: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path, key: str,
           numbers: int) -> np.ndarray:
    """One member's array of at most ``numbers`` entries, its header checked before its data."""
    where = f"array {key!r}"
    try:
        with archive.open(info) as member:
            dtype, shape, order = _npy_header(member, path, where)
            count = math.prod(shape)
            if count > numbers or (shape and shape[0] > MAX_POINTS):
                raise TrajectoryFileError(path, where, f"shape {shape}: over the limits of "
                                          f"{MAX_POINTS} rows and {MAX_VALUES} numbers in all")
            size = count * dtype.itemsize
            if size > info.file_size:
                raise TrajectoryFileError(path, where, f"shape {shape} of {dtype} needs {size} "
                                          f"bytes; the member holds {info.file_size}")
            raw = member.read(size)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error,
            NotImplementedError, RuntimeError) as exc:
        raise TrajectoryFileError(path, where, f"cannot read: {exc}") from None
    if len(raw) != size:
        raise TrajectoryFileError(path, where, "truncated")
    return np.frombuffer(raw, dtype=dtype).reshape(shape, order=order)


def _npy_header(member, path: Path, where: str) -> tuple[np.dtype, tuple[int, ...], str]:
    """dtype, shape and memory order a ``.npy`` header declares, checked."""
    fmt = np.lib.format
    version = fmt.read_magic(member)
    if version not in ((1, 0), (2, 0)):
        raise TrajectoryFileError(path, where, f".npy format version {version}: absmc reads "
                                  "1.0 and 2.0 (plain arrays)")
    read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
    shape, fortran, dtype = read(member, max_header_size=MAX_NPY_HEADER_BYTES)
    if (dtype.hasobject or dtype.itemsize == 0 or dtype.fields is not None
            or dtype.subdtype is not None):
        raise TrajectoryFileError(path, where, f"dtype {dtype}: not an array of numbers or "
                                  "strings")
    if any(n < 0 for n in shape):
        raise TrajectoryFileError(path, where, f"shape {shape}")
    return dtype, tuple(shape), "F" if fortran else "C"
