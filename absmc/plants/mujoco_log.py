"""MuJoCo's log messages kept out of the working directory (docs/design.md §8.7).

MuJoCo's default log handler prints each warning and appends it to ``MUJOCO_LOG.TXT`` in
the process's working directory; absmc writes only inside the folder it is given. While
absmc calls MuJoCo, a handler of its own is MuJoCo's thread-local log handler (the hook the
mujoco package's bindings use for their errors, which forward everything else to it): it
keeps each message's text here instead, and the plant turns it into an error
(:class:`~absmc.errors.PlantError` or :class:`~absmc.errors.DivergenceError`) or, for a
model's compilation, a :class:`MujocoWarning`. The compiled loop (``absmc._native``) does
the same in C++.

The hook is MuJoCo's private API (:mod:`~absmc.plants.mujoco_private`): a mujoco without
it, or of a release it was not tested on, leaves MuJoCo's own handler in place.
"""

from __future__ import annotations

import ctypes
import threading
import warnings

from absmc.errors import RobotModelError
from absmc.plants.mujoco_private import library, log_hook

__all__ = ["HANDLER", "MujocoWarning", "call", "compiled", "library", "pending", "take"]

#: MuJoCo's mjtLogLevel of a warning; below it, info and debug messages (dropped: MuJoCo
#: sends them to every handler, its own prints those of the topics enabled). An error
#: (level 3) the bindings raise before it reaches this handler.
_WARNING = 2


class MujocoWarning(UserWarning):
    """MuJoCo warned while compiling a model for a plant (its text, absmc's not)."""


class _Message(ctypes.Structure):
    """MuJoCo's ``mjLogMessage`` (mjtype.h, MuJoCo 4): what a log handler receives."""

    _fields_ = [("level", ctypes.c_int), ("topic", ctypes.c_int),
                ("subject", ctypes.c_char * 1024), ("body", ctypes.c_char_p),
                ("func", ctypes.c_char_p), ("file", ctypes.c_char_p), ("line", ctypes.c_int),
                ("timestamp", ctypes.c_int)]


class _Kept(threading.local):
    """The messages MuJoCo sent this thread's handler, oldest first."""

    def __init__(self):
        self.messages: list[str] = []


_kept = _Kept()


def _keep(message) -> None:
    """The log handler: keep a warning's text (MuJoCo calls it, on the calling thread)."""
    try:
        if message.contents.level < _WARNING:
            return
        text = message.contents.subject.decode("utf-8", "replace").strip()
        _kept.messages.append(text or "(a message without text)")
    except Exception:  # noqa: BLE001 - nothing may propagate into MuJoCo's C frames
        _kept.messages.append("(a message absmc could not read)")


_HANDLER = ctypes.CFUNCTYPE(None, ctypes.POINTER(_Message))(_keep)
#: The handler's C address, as MuJoCo's hook takes it.
HANDLER = ctypes.cast(_HANDLER, ctypes.c_void_p).value


def take() -> list[str]:
    """The messages kept on this thread since the last call, oldest first (and forget them)."""
    messages = _kept.messages
    if messages:
        _kept.messages = []
    return messages


def pending() -> bool:
    """Whether a message is kept on this thread (cheap: once per MuJoCo call)."""
    return bool(_kept.messages)


def call(function, *args):
    """``function(*args)``, a call into MuJoCo, with MuJoCo's messages kept here.

    Errors pass through as the bindings raise them (``mujoco.FatalError``).
    """
    hook = log_hook()
    if hook is None:
        return function(*args)
    previous = hook(HANDLER)
    try:
        return function(*args)
    finally:
        hook(previous)


def compiled(function, *args):
    """``function(*args)`` (a MuJoCo compilation), its messages as :class:`MujocoWarning`.

    Raises:
        RobotModelError: MuJoCo stopped with an error (mju_error: its memory cannot be
            allocated, say); its ValueError (a model it cannot read) passes through.
    """
    import mujoco

    try:
        return call(function, *args)
    except mujoco.FatalError as exc:
        text = next((line for line in str(exc).splitlines() if line.strip()), repr(exc))
        raise RobotModelError(f"MuJoCo cannot build the model: {text.strip()}") from None
    finally:
        for text in take():
            warnings.warn(f"MuJoCo: {text}", MujocoWarning, stacklevel=3)
