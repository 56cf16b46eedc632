"""MuJoCo's private API, in one place, on the versions it was tested on (docs/design.md §8.7).

absmc reaches MuJoCo past the mujoco package's public Python API in three ways, all here:

- the MuJoCo library inside the mujoco package (the one its bindings use), loaded with
  ctypes, for C addresses: ``mj_step`` and the hook below;
- ``_mjPRIVATE_setTlsLogHandler``, MuJoCo's thread-local log-handler hook (the bindings'
  own, for their errors): absmc's handler (:mod:`~absmc.plants.mujoco_log`) keeps MuJoCo's
  warnings out of ``MUJOCO_LOG.TXT``; it receives an ``mjLogMessage``, whose layout
  ``mujoco_log`` and ``absmc/_native.cpp`` declare;
- ``MjModel._address`` and ``MjData._address``: the C addresses of the bindings' mjModel
  and mjData, which the compiled loop steps.

Each is used only on a mujoco of :data:`TESTED_VERSIONS` that has it; otherwise absmc
falls back to the public API (:func:`log_hook` and :func:`loop_functions` give ``None``:
MuJoCo's own log handler stays, the Python loop runs) and :func:`raw_pointers` raises.
``tests/test_mujoco_private.py`` fails when a mujoco release changes any of it.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

from absmc.errors import PlantError

#: The mujoco releases (major.minor) whose private API absmc was tested on.
TESTED_VERSIONS = ("4.2",)

#: MuJoCo's thread-local log-handler hook: handler address → the previous handler's.
HOOK = "_mjPRIVATE_setTlsLogHandler"

#: The C functions the compiled loop calls, in the order :func:`loop_functions` gives them.
LOOP_SYMBOLS = ("mj_step", HOOK)


@functools.cache
def library() -> ctypes.CDLL | None:
    """The MuJoCo library inside the imported mujoco package (its bindings'), or ``None``."""
    import mujoco

    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not found:
        return None
    try:
        return ctypes.CDLL(str(found[0]))
    except OSError:
        return None


@functools.cache
def unsupported() -> str:
    """Why absmc does not use MuJoCo's private API with this mujoco, or ``""`` if it does."""
    import mujoco

    version = mujoco.__version__
    if ".".join(version.split(".")[:2]) not in TESTED_VERSIONS:
        return (f"mujoco {version} is not a release absmc's use of MuJoCo's private API was "
                f"tested on ({', '.join(TESTED_VERSIONS)})")
    lib = library()
    if lib is None:
        return "the mujoco package has no MuJoCo library absmc can load"
    missing = [name for name in LOOP_SYMBOLS if not hasattr(lib, name)]
    if missing:
        return f"the mujoco package's MuJoCo library has no {missing[0]}"
    if not all(isinstance(getattr(kind, "_address", None), property)
               for kind in (mujoco.MjModel, mujoco.MjData)):
        return "the mujoco package's MjModel or MjData has no _address"
    return ""


@functools.cache
def log_hook():
    """MuJoCo's thread-local log-handler hook (handler address → previous one), or ``None``.

    ``None`` (MuJoCo's own handler stays) when :func:`unsupported` says why.
    """
    if unsupported():
        return None
    hook = getattr(library(), HOOK)
    hook.restype = ctypes.c_void_p
    hook.argtypes = [ctypes.c_void_p]
    return hook


@functools.cache
def loop_functions() -> tuple[int, int] | None:
    """The C addresses of :data:`LOOP_SYMBOLS` (``mj_step``, the log-handler hook), or ``None``.

    ``None`` (the Python loop runs) when :func:`unsupported` says why.
    """
    if unsupported():
        return None
    lib = library()
    return tuple(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
                 for name in LOOP_SYMBOLS)


def raw_pointers(model, data) -> tuple[int, int]:
    """The C addresses of a model's mjModel and a data's mjData, as the bindings hold them.

    Args:
        model: A ``mujoco.MjModel``.
        data: A ``mujoco.MjData`` of it.

    Raises:
        PlantError: At t = 0, when :func:`unsupported` says why (take the Python loop).
    """
    why = unsupported()
    if why:
        raise PlantError(0.0, f"absmc cannot hand MuJoCo's model to its compiled loop: {why}")
    return int(model._address), int(data._address)
