"""The bench's cache: each finished trial's row, by a hash of what determines it (§14.4).

A cell's key is the SHA-256 of a canonical JSON of: the robot (its spec, the bytes of its
URDF file, its controlled joints), the plant (:func:`absmc.bench.plants.plant_key`), the
scenario's fields, the controller and its gains' values, the seed, the run length, the
control period, absmc's version and :data:`FORMAT` (the bench's own). The rows live in one
JSON-lines file, :data:`CACHE_FILE`, in the output folder itself while the bench runs
(:func:`absmc.output.keep_in_place`, as absmc tune's study.db): a line is appended, and
flushed to disk, as each trial's row arrives, so an interruption loses no finished trial;
a last line cut short by a kill is ignored. At the end the run's folder gets the file
again, one line per key, sorted.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from pathlib import Path

from absmc.bench.rows import FLOAT_FIELDS, ROW_FIELDS
from absmc.errors import OutputError

#: The cache's file in the output folder.
CACHE_FILE = "cache.jsonl"
#: The bench's own version in every key: raise it when a trial's numbers change meaning.
FORMAT = 1


def absmc_version() -> str:
    """``absmc.__version__``, read off the package this module belongs to.

    The package is imported before any of its modules, so it is there; reading it through
    ``sys.modules`` keeps this floor from importing the package's top (tests/
    test_architecture.py).
    """
    return sys.modules["absmc"].__version__


def robot_identity(spec: str, robot) -> dict:
    """What of robot ``spec`` (loaded as ``robot``) determines a trial: spec, URDF bytes, joints."""
    urdf = getattr(robot, "urdf", None)
    digest = ""
    if urdf is not None and urdf.path is not None:
        try:
            digest = hashlib.sha256(Path(urdf.path).read_bytes()).hexdigest()
        except OSError as exc:
            raise OutputError(f"cannot read {urdf.path} to key the bench's cache: "
                              f"{exc.strerror or exc}") from None
    return {"spec": spec, "urdf_sha256": digest, "joints": list(robot.joint_names)}


def cell_key(cell, robot: dict, plant: dict, scenario: dict, version: str) -> str:
    """The SHA-256 hex key of ``cell`` (module docstring).

    Args:
        cell: The :class:`absmc.bench.grid.Cell`.
        robot: :func:`robot_identity` of its robot.
        plant: :func:`absmc.bench.plants.plant_key` of its plant.
        scenario: :meth:`absmc.bench.scenarios.BenchScenario.key` of its scenario.
        version: ``absmc.__version__``.
    """
    doc = {"format": FORMAT, "absmc": version, "robot": robot, "plant": plant,
           "scenario": scenario, "controller": cell.controller,
           "gains": cell.gains.to_dict(), "gains_source": cell.gains_source,
           "seed": cell.seed, "duration_s": cell.duration, "dt_s": cell.dt}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _line(key: str, row: dict) -> str:
    """One cache line: the key and the row, NaN as null."""
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
             for k, v in row.items()}
    return json.dumps({"key": key, "row": clean}, separators=(",", ":"), allow_nan=False)


def _parse(line: str) -> tuple[str, dict] | None:
    """A cache line's (key, row), ``None`` if it is not a whole line of this format."""
    try:
        doc = json.loads(line)
        key, row = doc["key"], doc["row"]
    except (ValueError, KeyError, TypeError):
        return None
    if not (isinstance(key, str) and isinstance(row, dict) and list(row) == list(ROW_FIELDS)):
        return None
    for k in FLOAT_FIELDS:
        row[k] = math.nan if row[k] is None else float(row[k])
    return key, row


class Cache:
    """The rows by key, read from and appended to one JSON-lines file.

    Raises:
        OutputError: The file cannot be read or written.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows: dict[str, dict] = {}
        try:
            text = self.path.read_text(encoding="utf-8") if self.path.exists() else ""
        except (OSError, UnicodeDecodeError) as exc:
            raise OutputError(f"cannot read the bench cache {self.path}: {exc}") from None
        for line in text.splitlines():
            parsed = _parse(line)
            if parsed is not None:
                self.rows[parsed[0]] = parsed[1]
        self._torn = bool(text) and not text.endswith("\n")

    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def __getitem__(self, key: str) -> dict:
        return self.rows[key]

    def add(self, key: str, row: dict) -> None:
        """Keep ``row`` under ``key``, appended to the file and flushed to disk."""
        self.rows[key] = row
        text = ("\n" if self._torn else "") + _line(key, row) + "\n"
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise OutputError(f"cannot write the bench cache {self.path}: "
                              f"{exc.strerror or exc}") from None
        self._torn = False

    def text(self) -> str:
        """The whole cache as its file's text: one line per key, sorted by key."""
        return "".join(_line(k, self.rows[k]) + "\n" for k in sorted(self.rows))
