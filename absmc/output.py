"""Writing run outputs, each file atomically.

Each file is written to a temporary name and moved into place, so a crash never leaves a
file that looks complete but is not.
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


def prepare_out_dir(path: str | Path) -> Path:
    """Create the output folder if needed and check it can be written.

    Raises:
        OutputError: It exists as a file, or cannot be created or written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"output path {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".absmc-write-test-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write to output folder {path}: {exc.strerror or exc}") from None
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
