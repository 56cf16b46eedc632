"""The typed surface (issue 26): absmc ships ``py.typed``, so its public API is annotated.

Every function, method and property reachable from a name in the ``__all__`` of the
public modules below must annotate each of its parameters (but ``self``, ``cls``,
``*args`` and ``**kwargs``) and its return; a property, its getter's return.
"""

from __future__ import annotations

import importlib
import importlib.resources
import inspect

#: The public modules whose ``__all__`` is the typed surface.
MODULES = ("absmc", "absmc.controllers", "absmc.plants", "absmc.trajectories", "absmc.loop",
           "absmc.viz", "absmc.gains_file", "absmc.tune", "absmc.bench")

#: Qualified names whose annotations are impossible, each with its reason.
ALLOWED: frozenset[str] = frozenset()

_SKIP_PARAMS = ("self", "cls")


def _module(name):
    # importlib, not getattr: ``absmc.bench`` and ``absmc.tune`` are functions on ``absmc``.
    return importlib.import_module(name)


def _exported(module):
    for name in module.__all__:
        try:
            yield getattr(module, name)
        except ImportError:  # an optional dependency's lazy export (MujocoPlant without mujoco)
            continue


def _ours(obj):
    return (getattr(obj, "__module__", None) or "").split(".")[0] == "absmc"


def _unannotated(func):
    """What ``func`` leaves unannotated: its parameters' names and ``return``."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return ["<no signature>"]
    missing = [p.name for p in sig.parameters.values()
               if p.name not in _SKIP_PARAMS
               and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
               and p.annotation is p.empty]
    if sig.return_annotation is sig.empty:
        missing.append("return")
    return missing


def _callables():
    """(qualified name, function) for every public callable of the typed surface."""
    seen = set()
    for module_name in MODULES:
        for obj in _exported(_module(module_name)):
            if inspect.isclass(obj):
                for cls in (c for c in obj.__mro__ if _ours(c)):
                    for attr, member in vars(cls).items():
                        if attr.startswith("_") and attr not in ("__init__", "__call__"):
                            continue
                        if isinstance(member, (staticmethod, classmethod)):
                            member = member.__func__
                        elif isinstance(member, property):
                            member = member.fget
                        elif hasattr(member, "func") and type(member).__name__ == "cached_property":
                            member = member.func
                        if not inspect.isfunction(member) or not _ours(member):
                            continue
                        if member in seen:
                            continue
                        seen.add(member)
                        yield f"{cls.__module__}.{cls.__qualname__}.{attr}", member
            elif inspect.isfunction(obj) and _ours(obj) and obj not in seen:
                seen.add(obj)
                yield f"{obj.__module__}.{obj.__qualname__}", obj


def test_the_public_api_is_annotated():
    offenders = []
    count = 0
    for qualname, func in _callables():
        count += 1
        missing = _unannotated(func)
        if missing and qualname not in ALLOWED:
            offenders.append(f"{qualname}: {', '.join(missing)}")
    assert count > 50, f"only {count} public callables found: the walk is broken"
    assert not offenders, (f"{len(offenders)} public callables lack annotations:\n"
                           + "\n".join(sorted(offenders)))


def test_py_typed_is_shipped():
    assert importlib.resources.files("absmc").joinpath("py.typed").is_file()
