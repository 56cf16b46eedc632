"""Writing run outputs, each file atomically, never mixed with an earlier run's.

Each file is written to a temporary name and moved into place, so a crash never leaves a
file that looks complete but is not. An output folder that holds an earlier absmc run
has that run's files (:data:`RUN_FILES`) deleted before the new run writes any, so one
folder never mixes two runs; a folder that holds other files and no absmc run is
refused rather than written into.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from absmc.errors import OutputError

_UMASK = os.umask(0)
os.umask(_UMASK)


#: The files an absmc run writes into its output folder (``absmc paper``, ``absmc track``,
#: ``absmc montecarlo`` and the replay page); any of them marks the folder as an absmc run
#: folder. A command that writes a new file name must add it here.
RUN_FILES = frozenset({
    "metrics.json", "comparison.md", "summary.md", "run.npz", "replay.html",
    "fig2_tracking.png", "fig3_torques.png", "fig4_observer.png", "fig4_observer_gmo.png",
    "errors.png", "torques.png", "observer.png",
    "trials.csv", "boxplot.png", "summary.json",
})

_WRITE_TEST_PREFIX = ".absmc-write-test-"


def _is_run_file(entry: Path) -> bool:
    """Whether ``entry`` is a file of an absmc run, or a temporary one a crash left."""
    if entry.is_dir() and not entry.is_symlink():
        return False
    name = entry.name
    if name in RUN_FILES or name.startswith(_WRITE_TEST_PREFIX):
        return True
    # write_atomically's temporary files: ".<run file>.<random>.tmp"
    return name.startswith(".") and name.endswith(".tmp") and any(
        name.startswith(f".{known}.") for known in RUN_FILES)


def prepare_out_dir(path: str | Path, *, clear: bool = False) -> Path:
    """Create the output folder if needed and check it can be written.

    An existing folder must be empty or hold an earlier absmc run: at least one of
    :data:`RUN_FILES` (or a temporary file a crashed absmc write left). Any other files
    are the user's; a folder with such files and no absmc run is refused, so absmc never
    writes into, say, a source tree by mistake. In an absmc run folder, files absmc does
    not know are left alone.

    Args:
        path: The output folder.
        clear: Delete the earlier run's files (:data:`RUN_FILES` and crash leftovers)
            now, so the new run's files are never mixed with the old ones. The command
            line checks with ``clear=False`` before a run, and the ``write_*_outputs``
            functions clear just before they write, so a run that fails keeps the
            earlier run's files.

    Raises:
        OutputError: It exists as a file, cannot be created, listed or written, holds
            files but no absmc run, or an earlier run's file cannot be deleted.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"output path {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        entries = sorted(path.iterdir())
        with tempfile.NamedTemporaryFile(dir=path, prefix=_WRITE_TEST_PREFIX):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write to output folder {path}: {exc.strerror or exc}") from None
    ours = [e for e in entries if _is_run_file(e)]
    others = [e.name for e in entries if not _is_run_file(e)]
    if others and not ours:
        shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
        raise OutputError(f"output folder {path} is not empty and holds no absmc run "
                          f"({shown}): choose a new or empty folder, or an earlier run's")
    if clear:
        for entry in ours:
            try:
                entry.unlink(missing_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot delete {entry} of the earlier run in {path}: "
                                  f"{exc.strerror or exc}") from None
    return path


def write_atomically(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it to ``path``.

    Raises:
        OutputError: The file cannot be written.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, path)
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically."""
    return write_atomically(Path(path), lambda p: p.write_text(text, encoding="utf-8"))


def write_json(path: Path, obj) -> Path:
    """Write a JSON file atomically (indented, NaN refused)."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write a compressed ``.npz`` atomically and reproducibly.

    ``np.savez_compressed`` stamps each member with the current time, so two identical
    runs would give different bytes; here every member gets the same fixed timestamp and
    the file depends on the arrays alone. ``np.load`` reads it as usual.
    """
    def write(p: Path):
        with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, value in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=False)
                zf.writestr(info, buf.getvalue())

    return write_atomically(Path(path), write)
