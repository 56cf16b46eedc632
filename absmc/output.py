"""Writing run outputs: one run's files appear in their folder all at once, or not at all.

A run writes its files into a staging folder beside the output folder and, at the end,
swaps it into place (:func:`run_folder`), so the output folder holds either the earlier
complete run or the new complete run, never a mix, whatever interrupts the run. Each
run folder holds a manifest, :data:`MANIFEST`, listing the files absmc wrote there;
absmc replaces or deletes those files only, and refuses a folder that holds any other.
A lock beside the folder keeps a second run out while one is writing it. Each file is
also written atomically (:func:`write_atomically`).

Beside an output folder ``DIR``, absmc uses ``.DIR.absmc-lock`` (the lock, removed at
the end), ``.DIR.absmc-staging-*`` (the run being built) and ``.DIR.absmc-old-*`` (an
earlier run being replaced); a run killed before it could remove them leaves them, and
the next run on ``DIR`` removes them.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import io
import json
import os
import re
import stat
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from absmc.errors import OutputError

_UMASK = os.umask(0)
os.umask(_UMASK)


#: The files an absmc run writes into its output folder (``absmc paper``, ``absmc track``,
#: ``absmc montecarlo``, ``absmc tune``, ``absmc bench`` and the replay page). A manifest
#: may list these names only, so absmc never deletes a file of another name. A command
#: that writes a new file name must add it here.
RUN_FILES = frozenset({
    "metrics.json", "comparison.md", "summary.md", "run.npz", "replay.html",
    "fig2_tracking.png", "fig3_torques.png", "fig4_observer.png", "fig4_observer_gmo.png",
    "errors.png", "torques.png", "observer.png",
    "trials.csv", "boxplot.png", "summary.json", "feasibility.png",
    "gains.toml", "study.db", "study.db-journal", "study.png", "tune.json",
    "rows.csv", "cache.jsonl", "bench.json",
    "leaderboard.md", "heatmap.png", "pareto.png", "boxplots.png",
})

#: The manifest of a run folder: JSON ``{"format": 1, "command": ..., "files": [...]}``.
MANIFEST = ".absmc-manifest.json"
MANIFEST_FORMAT = 1

_LOCK = ".absmc-lock"
_STAGING = ".absmc-staging-"
_OLD = ".absmc-old-"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def safe_component(text: str, max_length: int = 100) -> str:
    """``text`` made one safe path component, e.g. for a name read from a URDF.

    Characters other than ``A-Z a-z 0-9 . _ -`` become ``_``, leading dots are dropped
    and the result is cut to ``max_length``; it is never empty, ``.`` or ``..``.

    Args:
        text: Any string.
        max_length: Longest result [characters].
    """
    name = _UNSAFE.sub("_", text).lstrip(".")[:max_length]
    return name or "unnamed"


@dataclass(frozen=True)
class RunFolder:
    """An output folder one run is writing (see :func:`run_folder`).

    Attributes:
        path: The staging folder beside :attr:`target`: write the run's files here.
        target: The output folder, symlinks resolved; the files move there at the end.
        command: The absmc command writing it: ``"paper"``, ``"track"``, ``"montecarlo"``.
    """

    path: Path
    target: Path
    command: str

    def final(self, paths: dict[str, Path]) -> dict[str, Path]:
        """Where files written into :attr:`path` are once the run is in place."""
        return {key: self.target / Path(p).name for key, p in paths.items()}


@contextmanager
def run_folder(out: str | Path, command: str) -> Iterator[RunFolder]:
    """Lock the output folder ``out`` for one run and move the run's files in at the end.

    On entry the folder is checked (it fails here, before a long run, rather than after),
    created if needed and locked; the block writes its files into the staging folder
    :attr:`RunFolder.path`. When the block ends normally, absmc writes the manifest there
    and swaps the staging folder with ``out`` (one atomic exchange on Linux), then
    deletes the earlier run. When it ends with an exception (KeyboardInterrupt too), the
    staging folder is deleted and ``out`` is untouched. The lock is held throughout.

    ``out`` may be a new or empty folder, or one holding an earlier run of the same
    ``command`` and nothing else: every entry listed in its manifest. A symlink is judged
    like the folder it points to, which receives the run; the link stays a link.

    Args:
        out: The output folder.
        command: The absmc command writing it; it replaces only runs of this command.

    Yields:
        The run folder.

    Raises:
        OutputError: ``out`` exists and is not a folder, cannot be created or written
            (nor its parent, which holds the lock and the staging folder), is a mount
            point, holds files absmc did not write or a run of another command, or
            another absmc run holds its lock.
    """
    given = Path(out)
    try:
        target = given.resolve()
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop
        raise OutputError(f"cannot resolve output folder {given}: {exc}") from None
    shown = str(given) if Path(os.path.abspath(given)) == target else f"{given} (link to {target})"
    cannot = f"cannot write to output folder {shown}"
    try:
        is_dir, exists = target.is_dir(), target.exists()
    except OSError as exc:
        raise OutputError(f"{cannot}: {exc.strerror or exc}") from None
    if exists and not is_dir:
        raise OutputError(f"output path {shown} exists and is not a folder")
    if is_dir:
        _check_contents(target, shown, command)  # refuse before creating anything
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{cannot}: {exc.strerror or exc}") from None
    lock = _lock(target, shown)
    try:
        _clean_beside(target, shown)
        _check_contents(target, shown, command)
        staging = _new_staging(target, shown)
        run = RunFolder(staging, target, command)
        try:
            yield run
            old = _commit(run, shown)
        except BaseException:
            _remove_run_folder(staging)
            raise
        _remove_run_folder(old)
    finally:
        _unlock(target, lock)


@contextmanager
def writing(out: str | Path | RunFolder, command: str) -> Iterator[RunFolder]:
    """The run folder to write ``command``'s files into.

    Args:
        out: An open :class:`RunFolder` (a caller that adds files of its own, like the
            command line's replay.html), or an output folder, which then becomes a
            :func:`run_folder` of its own, in place when the block ends.
        command: The absmc command writing it.
    """
    if isinstance(out, RunFolder):
        yield out
        return
    with run_folder(out, command) as run:
        yield run


def keep_in_place(run: RunFolder, names: tuple[str, ...]) -> dict[str, Path]:
    """Let ``run`` keep files ``names`` in its output folder itself while it runs.

    ``absmc tune``'s study database must outlive an interrupted run, so it lives in the
    output folder, not in the staging folder that an interruption deletes. The folder's
    manifest is written now, listing those names (beside the files of the earlier run it
    holds, if any), so the next run takes the folder as absmc's; the run's last step
    still moves its staging folder in, which must then hold a copy of those files.

    Returns:
        Each name's path in the output folder.

    Raises:
        OutputError: A name absmc does not write (:data:`RUN_FILES`), or the manifest
            cannot be written.
    """
    unknown = [n for n in names if n not in RUN_FILES]
    if unknown:
        raise OutputError(f"absmc {run.command} keeps {', '.join(unknown)} in its output "
                          "folder, which absmc.output.RUN_FILES does not list")
    manifest = _read_manifest(run.target, str(run.target))
    files = sorted(set(manifest["files"] if manifest else ()) | set(names))
    write_json(run.target / MANIFEST, {"format": MANIFEST_FORMAT, "command": run.command,
                                       "files": files})
    return {n: run.target / n for n in names}


def _names(entries) -> str:
    names = sorted(e.name for e in entries)
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def _check_contents(target: Path, shown: str, command: str) -> None:
    """Refuse ``target`` unless it is empty or holds one earlier ``command`` run only."""
    try:
        entries = list(target.iterdir())
    except OSError as exc:
        raise OutputError(f"cannot list output folder {shown}: {exc.strerror or exc}") from None
    if not entries:
        return
    manifest = _read_manifest(target, shown)
    if manifest is None:
        hint = ""
        if all(e.name in RUN_FILES for e in entries):
            hint = (f"; its files have absmc's output names but no {MANIFEST} lists them "
                    "(an older absmc, or not absmc, wrote them): delete them if they are "
                    "an old run")
        raise OutputError(f"output folder {shown} is not empty and holds no absmc run "
                          f"({_names(entries)}): choose a new or empty folder, or an "
                          f"earlier run's{hint}")
    listed = set(manifest["files"]) | {MANIFEST}
    others = [e for e in entries
              if e.name not in listed or e.is_symlink() or not e.is_file()]
    if others:
        raise OutputError(f"output folder {shown} holds files absmc did not write "
                          f"({_names(others)}): move them out or choose another folder")
    if manifest["command"] != command:
        raise OutputError(f"output folder {shown} holds an absmc {manifest['command']} run, "
                          f"and absmc {command} replaces only its own runs: choose another "
                          "folder")


def _read_manifest(folder: Path, shown: str) -> dict | None:
    """The folder's manifest, ``None`` if it has none.

    Raises:
        OutputError: The manifest is not one absmc wrote.
    """
    path = folder / MANIFEST
    if not os.path.lexists(path):
        return None
    try:
        if path.is_symlink() or not path.is_file():
            raise ValueError("not a regular file")
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not (isinstance(doc, dict) and doc.get("format") == MANIFEST_FORMAT
                and isinstance(doc.get("command"), str) and isinstance(doc.get("files"), list)
                and all(isinstance(f, str) and f in RUN_FILES for f in doc["files"])):
            raise ValueError(f"not an absmc manifest of format {MANIFEST_FORMAT}")
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise OutputError(f"output folder {shown} has a {MANIFEST} absmc cannot read "
                          f"({why}): choose another folder") from None
    return doc


def _lock_path(target: Path) -> Path:
    return target.parent / f".{target.name}{_LOCK}"


def _lock(target: Path, shown: str) -> int:
    """Take the run lock of ``target`` at once; return its file descriptor.

    The lock is ``flock`` on a file beside ``target``, which also holds the holder's
    pid; the kernel drops it when its process dies, so a killed run's lock is free.

    Raises:
        OutputError: Another process holds it, or it cannot be created.
    """
    path = _lock_path(target)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            raise OutputError(f"cannot write to output folder {shown}: cannot create its "
                              f"lock file {path}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            pid = os.read(fd, 32).decode("ascii", "replace").strip()
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise OutputError(f"output folder {shown} is in use by another absmc run "
                                  f"(pid {pid if pid.isdigit() else 'unknown'}): wait for "
                                  "it to end or choose another folder") from None
            raise OutputError(f"cannot lock output folder {shown}: "
                              f"{exc.strerror or exc}") from None
        mine = os.fstat(fd)
        try:
            now = os.stat(path, follow_symlinks=False)
        except FileNotFoundError:
            now = None
        if now is not None and (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino):
            break
        os.close(fd)  # the run that held it removed the file meanwhile: lock a new one
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def _unlock(target: Path, fd: int) -> None:
    try:
        os.unlink(_lock_path(target))  # while still held, so no run locks a file gone
    except OSError:
        pass
    os.close(fd)


def _written_by_absmc(name: str) -> bool:
    """Whether ``name`` is a file name absmc writes in a run folder (or a temporary one)."""
    known = RUN_FILES | {MANIFEST}
    if name in known:
        return True
    # write_atomically's temporary files: ".<name>.<random>.tmp"
    return name.startswith(".") and name.endswith(".tmp") and any(
        name.startswith(f".{k}.") for k in known)


def _remove_run_folder(folder: Path) -> None:
    """Delete a staging or replaced run folder: absmc's files in it, then it if empty.

    A folder that cannot be removed is left as it is, for the next run to retry.
    """
    try:
        if folder.is_symlink() or not folder.is_dir():
            return
        for entry in folder.iterdir():
            if _written_by_absmc(entry.name) and (entry.is_symlink() or entry.is_file()):
                entry.unlink(missing_ok=True)
        folder.rmdir()
    except OSError:
        pass


def _clean_beside(target: Path, shown: str) -> None:
    """Remove what killed runs on ``target`` left beside it; finish a cut-short swap.

    Called with the lock held, so no live run owns these folders. A two-step swap
    (:func:`_commit` where the file system cannot exchange two folders) killed between
    its steps leaves ``target`` missing (re-created empty since) and the earlier run in
    an ``.absmc-old-`` folder: that run is moved back.
    """
    staging, old = f".{target.name}{_STAGING}", f".{target.name}{_OLD}"
    try:
        left = sorted(e for e in target.parent.iterdir() if e.name.startswith((staging, old)))
        for entry in left:
            if entry.name.startswith(old) and not any(target.iterdir()):
                target.rmdir()
                os.rename(entry, target)
            else:
                _remove_run_folder(entry)
    except OSError as exc:
        raise OutputError(f"cannot tidy beside output folder {shown} after an interrupted "
                          f"run: {exc.strerror or exc}") from None


def _new_staging(target: Path, shown: str) -> Path:
    """A new, empty staging folder beside ``target``, with ``target``'s permissions."""
    try:
        staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}{_STAGING}"))
        info = os.stat(target)
        os.chmod(staging, stat.S_IMODE(info.st_mode))
        same_device = os.stat(staging).st_dev == info.st_dev
        writable = os.access(target, os.W_OK | os.X_OK)
    except OSError as exc:
        raise OutputError(f"cannot write beside output folder {shown}: "
                          f"{exc.strerror or exc}") from None
    if not same_device:
        _remove_run_folder(staging)
        raise OutputError(f"output folder {shown} is a mount point: absmc builds a run "
                          "beside it and moves it in, so choose a folder inside it")
    if not writable:
        _remove_run_folder(staging)
        raise OutputError(f"cannot write to output folder {shown}: permission denied")
    return staging


def _commit(run: RunFolder, shown: str) -> Path:
    """Write the manifest and swap the staging folder into place; return the old folder.

    Raises:
        OutputError: A file absmc does not know was written, the folder changed since
            it was checked, or the swap failed (the target is untouched then).
    """
    names = sorted(e.name for e in run.path.iterdir())
    unknown = [n for n in names if n not in RUN_FILES]
    if unknown:
        raise OutputError(f"absmc {run.command} wrote {', '.join(unknown)} into {shown}, "
                          "which absmc.output.RUN_FILES does not list")
    write_json(run.path / MANIFEST, {"format": MANIFEST_FORMAT, "command": run.command,
                                     "files": names})
    _check_contents(run.target, shown, run.command)  # nothing was added meanwhile
    try:
        if _exchange(run.path, run.target):
            return run.path
        old = Path(tempfile.mkdtemp(dir=run.target.parent, prefix=f".{run.target.name}{_OLD}"))
        os.rename(run.target, old)  # replaces the empty folder old
        try:
            os.rename(run.path, run.target)
        except OSError:
            os.rename(old, run.target)
            raise
    except OSError as exc:
        raise OutputError(f"cannot move the run into output folder {shown}: "
                          f"{exc.strerror or exc}") from None
    return old


def _exchange(a: Path, b: Path) -> bool:
    """Swap folders ``a`` and ``b`` atomically (Linux ``renameat2``, RENAME_EXCHANGE).

    Returns:
        Whether they were swapped; ``False`` where the system or file system cannot.

    Raises:
        OSError: The exchange is supported and failed.
    """
    if not sys.platform.startswith("linux"):
        return False
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def write_atomically(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it to ``path``.

    The temporary file is removed if ``write`` fails or is interrupted.

    Raises:
        OutputError: The file cannot be written.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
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
