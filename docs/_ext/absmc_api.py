"""Two checks and three conveniences for absmc's API reference (a local Sphinx extension).

- **Completeness.** Every name in ``__all__`` of the modules in :data:`PUBLIC_MODULES` must be
  documented on an API page under that module's name (``absmc.NDOABSMC``,
  ``absmc.plants.Plant``) with a non-empty description; a name missing from the pages, or
  documented without a word, is a build warning, so ``sphinx-build -W`` fails.
- **One name per object.** absmc documents each object once, under the name a user imports
  it by (``absmc.Robot``), while its docstrings and signatures name it where it is defined
  (``absmc.robot.Robot``, or a bare ``Robot`` from a ``TYPE_CHECKING`` import). A reference
  that Sphinx cannot find is resolved to the page of the same object, found by identity
  (importing both names) or by a unique dotted suffix (``Robot.perturbed``). A reference to
  an absmc object that exists but has no page (an internal helper) is kept as plain code
  text; a reference to nothing (a typo, a renamed function) stays a warning
  (``nitpicky = True``): that is a broken reference.
- **Plain-text docstrings.** absmc's docstrings write absolute values and norms as ``|x|``
  and ``‖x‖``, which reStructuredText would read as substitutions: outside inline code and
  roles, ``|`` is escaped. Napoleon reads the first line of an attribute's or property's
  docstring as ``type: description``; absmc's are sentences, so they are parsed as a
  method's are (sections, no type).
"""

from __future__ import annotations

import importlib
import inspect
import re
import sys

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.ext import napoleon
from sphinx.util import logging

logger = logging.getLogger(__name__)

#: The modules whose ``__all__`` the API reference must cover, name by name.
PUBLIC_MODULES = ("absmc", "absmc.controllers", "absmc.plants", "absmc.trajectories",
                  "absmc.loop", "absmc.viz", "absmc.gains_file", "absmc.tune",
                  "absmc.bench")

def public_names(module_name: str) -> list[str]:
    """The names ``module_name.__all__`` exports (the package's ``__all__``)."""
    module = importlib.import_module(module_name)
    return list(getattr(module, "__all__", ()))


def required_names() -> list[str]:
    """Every full name the API reference must document, in :data:`PUBLIC_MODULES` order."""
    names, top = [], _top_level_ids()
    for module_name in PUBLIC_MODULES:
        for name in public_names(module_name):
            if module_name != "absmc" and id(getattr(importlib.import_module(module_name),
                                                     name)) in top:
                continue  # re-exported by absmc: documented there, once
            names.append(f"{module_name}.{name}")
    return names


def _top_level_ids() -> set[int]:
    """id() of every object ``absmc.__all__`` names (documented as ``absmc.NAME``)."""
    absmc = importlib.import_module("absmc")
    return {id(getattr(absmc, name)) for name in absmc.__all__}


def _resolve(full: str):
    """The object a dotted name names (module attributes, then submodules), or None."""
    obj = _resolve_or_missing(full)
    return None if obj is _MISSING else obj


def _documented(env) -> dict[int, str]:
    """id(object) -> the full name it is documented under (cached per build)."""
    cache = getattr(env, "_absmc_documented", None)
    if cache is None or cache[0] != len(env.domains["py"].objects):
        by_id = {}
        for full, entry in env.domains["py"].objects.items():
            if entry.objtype == "module" or getattr(entry, "aliased", False):
                continue
            obj = _resolve(full)
            if inspect.isclass(obj) or inspect.isroutine(obj) or isinstance(obj, property):
                by_id.setdefault(id(obj), full)
        cache = (len(env.domains["py"].objects), by_id)
        env._absmc_documented = cache
    return cache[1]


def _suffix_matches(env, target: str) -> list[str]:
    return [full for full, entry in env.domains["py"].objects.items()
            if full.endswith("." + target) and entry.objtype != "module"]


_MISSING = object()


_DOCSTRING_OF = re.compile(r"docstring of ([\w.]+)")


def _scopes(node) -> list[str]:
    """Where a name in ``node`` is looked up, innermost first.

    The docstring's own object, its class and module (from the node's source), then the
    page's current class and module.
    """
    scopes = []
    source = node.source or (node.parent.source if node.parent is not None else None) or ""
    match = _DOCSTRING_OF.search(source)
    if match:
        parts = match.group(1).split(".")
        scopes += [".".join(parts[:cut]) for cut in range(len(parts), 0, -1)]
    module, cls = node.get("py:module") or "", node.get("py:class") or ""
    if module and cls:
        scopes.append(f"{module}.{cls}")
        owner = _resolve(f"{module}.{cls}")
        if getattr(owner, "__module__", None):
            scopes += [f"{owner.__module__}.{cls}", owner.__module__]
    if module:
        scopes.append(module)
    return scopes


def _resolve_candidates(node, target: str) -> list:
    """The absmc objects ``target`` may name where it is written.

    Looked up in its scopes, then in any absmc module that defines the name it begins with.
    """
    names = [target] + [f"{scope}.{target}" for scope in _scopes(node)]
    head = target.split(".", 1)[0]
    names += [f"{name}.{target}" for name, module in sorted(sys.modules.items())
              if name.startswith("absmc") and module is not None and head in vars(module)]
    found = []
    for name in names:
        if name.startswith("absmc.") or name == "absmc":
            obj = _resolve_or_missing(name)
            if obj is not _MISSING:
                found.append(obj)
    return found


def _resolve_or_missing(full: str):
    parts = full.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for part in parts[cut:]:
            if not hasattr(obj, part):
                return _MISSING
            obj = getattr(obj, part)
        return obj
    return _MISSING


def _inherited(env, node, target: str) -> str | None:
    """``target`` as a documented member of a base class of the docstring's class."""
    objects, documented = env.domains["py"].objects, _documented(env)
    for scope in _scopes(node):
        owner = _resolve(scope)
        for base in getattr(owner, "__mro__", ())[1:] if inspect.isclass(owner) else ():
            full = f"{documented.get(id(base))}.{target}"
            if id(base) in documented and full in objects:
                return full
    return None


def on_missing_reference(app: Sphinx, env, node, contnode):
    """Resolve ``absmc.robot.Robot`` (or ``Robot``) to the page of ``absmc.Robot``."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    objects = _resolve_candidates(node, target)
    documented = _documented(env)
    found = next((documented[id(obj)] for obj in objects if id(obj) in documented), None)
    if found is None:
        found = _inherited(env, node, target)
    if found is None:
        matches = _suffix_matches(env, target)
        if len(matches) == 1:
            found = matches[0]
    if found is None or found == target:
        # An absmc object that exists but has no page: plain code text, no link.
        return contnode if objects else None
    domain = env.domains["py"]
    new = node.deepcopy()
    new["reftarget"] = found
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], found,
                               new, contnode)


def on_object_description(app: Sphinx, domain: str, objtype: str, contentnode) -> None:
    """Note, per documented object, whether its description says anything."""
    if domain != "py":
        return
    desc = contentnode.parent
    for sig in desc.children:
        if isinstance(sig, nodes.Element) and sig.get("fullname"):
            module = sig.get("module") or ""
            full = f"{module}.{sig['fullname']}" if module else sig["fullname"]
            described = app.env.__dict__.setdefault("absmc_described", {})
            described[full] = bool(contentnode.astext().strip())


def on_check(app: Sphinx, env) -> None:
    """Warn for every public name without an API entry or without a description."""
    objects = env.domains["py"].objects
    described = env.__dict__.get("absmc_described", {})
    for full in required_names():
        if full not in objects:
            logger.warning("absmc API reference: %s (in its module's __all__) is on no API "
                           "page (docs/api/)", full)
        elif objects[full].objtype != "module" and not described.get(full, False):
            logger.warning("absmc API reference: %s is documented without a description "
                           "(no docstring)", full)


def on_merge(app, env, docnames, other) -> None:
    """Parallel reads: keep the other process's notes too."""
    env.__dict__.setdefault("absmc_described", {}).update(
        other.__dict__.get("absmc_described", {}))


_CODE = re.compile(r"(``.+?``|:[a-z:]+:`[^`]*`|`[^`]*`)")


def escape_bars(lines: list[str]) -> None:
    """Escape ``|`` outside code, roles and math blocks, in place (``|x|`` is no substitution)."""
    math_indent = None  # the indentation of the ``.. math::`` directive we are inside
    for i, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if math_indent is not None and (not line.strip() or indent > math_indent):
            continue
        math_indent = indent if line.lstrip().startswith(".. math::") else None
        if "|" in line and math_indent is None:
            parts = _CODE.split(line)
            lines[i] = "".join(part if k % 2 else part.replace("|", "\\|")
                               for k, part in enumerate(parts))


def on_docstring(app, what, name, obj, options, lines) -> None:
    """Napoleon without its ``type: description`` reading of attributes, then ``|``."""
    napoleon._process_docstring(app, "method" if what in ("attribute", "property", "data")
                                else what, name, obj, options, lines)
    escape_bars(lines)


def on_skip_member(app, what, name, obj, skip, options):
    """A NamedTuple's fields are documented by its docstring's Attributes, not twice."""
    if (getattr(obj, "__doc__", None) or "").startswith("Alias for field number"):
        return True
    return None


def setup(app: Sphinx) -> dict:
    """Register the handlers (after sphinx.ext.napoleon, whose handler this one replaces)."""
    for listener in list(app.events.listeners.get("autodoc-process-docstring", [])):
        if listener.handler is napoleon._process_docstring:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", on_docstring)
    app.connect("autodoc-skip-member", on_skip_member)
    app.connect("missing-reference", on_missing_reference)
    app.connect("object-description-transform", on_object_description)
    app.connect("env-check-consistency", on_check)
    app.connect("env-merge-info", on_merge)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
