"""The gains file: controllers' gains in TOML, per-joint ones by joint name (docs/design.md §7.1).

::

    # absmc gains file: written by `absmc tune ur5 --controller ndo_absmc ...`
    robot = "ur5"
    [ndo_absmc]
    c1 = 4.0
    eta = { shoulder_pan_joint = 1.25, shoulder_lift_joint = 3.5, ... }
    eps = 80.0

One table per controller (a name of :data:`absmc.controllers.CONTROLLERS`), one key per
gain of its gains class; a per-joint gain is an inline table naming every joint of the
robot once (a joint of several degrees of freedom: a list of as many numbers), or one
number for every joint, or a list of nv numbers. :func:`read_gains_file` refuses anything
else naming the file, the line and what is wrong; :func:`write_gains_file` writes every
gain with ``repr(float)``, so the file reads back bit-identical. Reading takes the standard
library's ``tomllib`` (Python ≥ 3.11; on 3.10 the ``tomli`` package, its backport).
"""

from __future__ import annotations

import math
import os
import re
import stat
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path

from absmc.controllers.registry import CONTROLLERS, gains_of
from absmc.errors import ConfigurationError, GainsError, OutputError, ShapeError
from absmc.gains import LawGains
from absmc.output import write_atomically
from absmc.robot import Robot

__all__ = ["MARKER", "gains_text", "parse_gains_text", "read_gains_file", "write_gains_file"]

#: How every gains file begins (its first line); absmc overwrites no file that does not.
MARKER = "# absmc gains file"
#: Largest gains file read [bytes]: a gains file is a few kB.
MAX_BYTES = 1_000_000

_BARE = r"[A-Za-z0-9_-]+"
_KEY = rf'(?:{_BARE}|"(?:[^"\\]|\\.)*"|\'[^\']*\')'
_DOTTED = rf"{_KEY}(?:\s*\.\s*{_KEY})*"
_HEADER = re.compile(rf"^\s*\[\[?\s*({_DOTTED})\s*\]")
_ASSIGN = re.compile(rf"^\s*({_DOTTED})\s*=")
_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")


# ------------------------------------------------------------------ reading
def _toml():
    """The TOML reader: ``tomllib`` (Python ≥ 3.11) or its backport ``tomli``.

    Raises:
        GainsError: Neither is there (Python 3.10 without ``tomli``).
    """
    try:
        import tomllib
    except ModuleNotFoundError:
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise GainsError("reading a gains file needs Python ≥ 3.11 (tomllib) or, on "
                             "Python 3.10, the tomli package: pip install tomli") from None
    return tomllib


def read_gains_file(path: str | Path, robot: Robot, *,
                    base: LawGains | None = None) -> dict[str, LawGains]:
    """Each controller's gains from the gains file ``path``, for ``robot``.

    Args:
        path: A gains file (TOML, module docstring).
        robot: The controllers' model: per-joint gains are read by its joint names.
        base: Where a controller's missing gains come from when they are of ``base``'s
            class (``absmc paper`` passes the paper's shared :class:`~absmc.Gains`), as
            :func:`~absmc.controllers.make_controller` takes gains; else its class's default
            rule ``gains_class.for_robot(robot)``.

    Returns:
        The gains by controller name, in the file's order; each of that controller's
        ``gains_class``, validated.

    Raises:
        GainsError: The file does not exist or cannot be read, is not TOML (tomllib's
            message, with its line and column), or names an unknown controller or gain, a
            joint not in the robot, misses a joint, holds a value that is not a positive
            finite number, or gains that break a condition of the law: ``FILE:LINE: what``.
    """
    p = Path(path)
    try:
        info = os.stat(p)
        if not stat.S_ISREG(info.st_mode):
            raise GainsError(f"gains file {p} is not a regular file")
        if info.st_size > MAX_BYTES:
            raise GainsError(f"gains file {p} is larger than {MAX_BYTES // 1000} kB: not a "
                             "gains file")
        raw = p.read_bytes()
    except FileNotFoundError:
        raise GainsError(f"gains file {p} not found") from None
    except OSError as exc:
        raise GainsError(f"cannot read gains file {p}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise GainsError(f"{p}:{line}: not UTF-8 text (byte {exc.start})") from None
    return parse_gains_text(text, robot, source=str(p), base=base)


def parse_gains_text(text: str, robot: Robot, *, source: str = "<gains>",
                     base: LawGains | None = None) -> dict[str, LawGains]:
    """:func:`read_gains_file` on the text of a gains file; ``source`` names it in errors."""
    toml = _toml()
    try:
        data = toml.loads(text)
    except toml.TOMLDecodeError as exc:
        raise GainsError(f"{source}: not a TOML file: {exc}") from None
    lines = _KeyLines(text)
    out = {}
    for name, table in data.items():
        where = f"{source}:{lines.find((name,))}"
        if name == "robot":
            if not isinstance(table, str):
                raise GainsError(f"{where}: robot must be a string, the robot's name; got "
                                 f"{table!r}")
            continue
        if name not in CONTROLLERS:
            if isinstance(table, dict):
                raise GainsError(f"{where}: unknown controller [{name}]; choose from "
                                 f"{', '.join(CONTROLLERS)}")
            raise GainsError(f"{where}: {name} is outside any controller's table: only "
                             "robot = \"NAME\" stands there, gains go in a table [CONTROLLER]")
        if not isinstance(table, dict):
            raise GainsError(f"{where}: {name} must be a table [{name}] of its gains")
        out[name] = _controller_gains(name, table, robot, base, lines, source)
    return out


def _controller_gains(name: str, table: dict, robot: Robot, base: LawGains | None,
                      lines: _KeyLines, source: str) -> LawGains:
    """Controller ``name``'s gains from its table: its missing ones from ``base``'s rule."""
    cls = CONTROLLERS[name].gains_class
    known = [f.name for f in fields(cls)]
    changes, where = {}, {}
    for gain, value in table.items():
        where[gain] = f"{source}:{lines.find((name, gain))}"
        if gain not in known:
            raise GainsError(f"{where[gain]}: unknown gain {gain!r} of controller {name} "
                             f"({cls.__name__}); its gains: {', '.join(known)}")
        changes[gain] = _gain_value(value, robot, f"{where[gain]}: gain {gain} of {name}")
    try:
        return gains_of(name, robot, base).replace(**changes)
    except GainsError as exc:
        message = str(exc)
        named = sorted((m.start(), g) for g in changes
                       for m in [re.search(rf"\b{re.escape(g)}\b", message)] if m)
        at = where[named[0][1]] if named else f"{source}:{lines.find((name,))}"
        raise GainsError(f"{at}: {name}: {message}") from None


def _gain_value(value, robot: Robot, what: str) -> float | tuple[float, ...]:
    """One gain's value: a number, a list of nv numbers, or a table by joint name."""
    if isinstance(value, dict):
        return _by_joint(value, robot, what)
    if isinstance(value, list):
        if len(value) != robot.nv:
            raise GainsError(f"{what}: a list of {len(value)} numbers, the robot has "
                             f"nv = {robot.nv} (or give a table by joint name)")
        return tuple(_number(x, f"{what}[{i}]") for i, x in enumerate(value))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _number(value, what)
    raise GainsError(f"{what}: {value!r} is not a number, a list of nv numbers or a table "
                     "by joint name")


def _by_joint(table: dict, robot: Robot, what: str) -> tuple[float, ...]:
    """A per-joint gain from ``{joint = value, ...}``, every joint of ``robot`` once."""
    unknown = [j for j in table if j not in robot.joint_names]
    if unknown:
        raise GainsError(f"{what}: joint {unknown[0]!r} is not a controlled joint of robot "
                         f"{robot.name!r} ({', '.join(robot.joint_names)})")
    missing = [j for j in robot.joint_names if j not in table]
    if missing:
        raise GainsError(f"{what}: no value for joint{'s' if len(missing) > 1 else ''} "
                         f"{', '.join(missing)} (name every joint once, or give one number)")
    out = []
    for joint in robot.joint_names:
        count = robot.dof_joint_names.count(joint)
        value = table[joint]
        if isinstance(value, list):
            if len(value) != count:
                raise GainsError(f"{what}: joint {joint} has {count} degree(s) of freedom, "
                                 f"got a list of {len(value)}")
            out += [_number(x, f"{what}, joint {joint}") for x in value]
        else:
            out += [_number(value, f"{what}, joint {joint}")] * count
    return tuple(out)


def _number(value, what: str) -> float:
    """``value`` as a float, refused unless it is a positive finite number."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    try:
        x = float(value) if ok else math.nan
    except OverflowError:  # a TOML integer beyond a float
        x = math.inf
    if not (ok and math.isfinite(x) and x > 0):
        raise GainsError(f"{what} = {value!r} is not a positive finite number")
    return x


class _KeyLines:
    """The line of each key of a TOML text, found by scanning it (tomllib gives none)."""

    def __init__(self, text: str):
        self.keys: list[tuple[int, tuple[str, ...]]] = []
        table: tuple[str, ...] = ()
        for number, line in enumerate(text.splitlines(), start=1):
            header = _HEADER.match(line)
            if header:
                table = _key_parts(header.group(1))
                self.keys.append((number, table))
                continue
            assign = _ASSIGN.match(line)
            if assign:
                self.keys.append((number, table + _key_parts(assign.group(1))))

    def find(self, path: tuple[str, ...]) -> int:
        """The first line that defines ``path`` or, failing that, the most of it (1 if none)."""
        best, best_line = 0, 1
        for number, key in self.keys:
            depth = min(len(key), len(path))
            if key[:depth] == path[:depth] and depth > best:
                best, best_line = depth, number
        return best_line


def _key_parts(dotted: str) -> tuple[str, ...]:
    """The parts of a dotted TOML key, quotes removed."""
    toml, parts = _toml(), []
    for token in re.findall(_KEY, dotted):
        if token.startswith('"'):
            try:
                token = toml.loads(f"k = {token}")["k"]
            except toml.TOMLDecodeError:
                token = token[1:-1]
        elif token.startswith("'"):
            token = token[1:-1]
        parts.append(token)
    return tuple(parts)


# ------------------------------------------------------------------ writing
def write_gains_file(path: str | Path, robot: Robot, gains: Mapping[str, LawGains], *,
                     header: str = "") -> Path:
    """Write ``gains`` into the gains file ``path``, atomically.

    Args:
        path: The file; an existing one is replaced only if it is an absmc gains file
            (its first line begins with :data:`MARKER`).
        robot: The controllers' model: per-joint gains are written by its joint names.
        gains: Each controller's gains (of its class's ``gains_class``), by short name.
        header: Comment text after the marker on the first line (more lines: more
            comment lines), e.g. the command that found the gains.

    Returns:
        ``path``.

    Raises:
        GainsError: An unknown controller, gains not of its class, or per-joint gains
            without one entry per velocity coordinate of ``robot``; nothing is written.
        OutputError: ``path`` exists and is not an absmc gains file, or it cannot be
            written.
    """
    p = Path(path)
    text = gains_text(robot, gains, header=header)
    if parse_gains_text(text, robot, source=str(p)) != dict(gains):  # a bug, not bad input
        raise GainsError(f"the gains written to {p} would not read back as given")
    target = p.resolve() if p.is_symlink() else p
    _check_replaceable(target)
    return write_atomically(target, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _check_replaceable(path: Path) -> None:
    """Refuse to replace ``path`` unless it is missing or an absmc gains file."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise OutputError(f"{path} exists and is not a file: no gains file written")
        with open(path, "rb") as f:
            head = f.read(len(MARKER))
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if head != MARKER.encode():
        raise OutputError(f"{path} exists and is not an absmc gains file (its first line does "
                          f"not begin with {MARKER!r}): not overwritten")


def gains_text(robot: Robot, gains: Mapping[str, LawGains], *, header: str = "") -> str:
    """The text :func:`write_gains_file` writes (its arguments, without the path).

    Raises:
        GainsError: As :func:`write_gains_file`.
    """
    head = [_comment(line) for line in header.splitlines()] or [""]
    lines = [MARKER + (f": {head[0]}" if head[0] else "")]
    lines += [f"# {line}" for line in head[1:]]
    lines += [f"robot = {_string(robot.name)}"]
    for name, law in gains.items():
        lines += ["", f"[{_key(name)}]", *_table_lines(name, law, robot)]
    return "\n".join(lines) + "\n"


def _table_lines(name: str, law: LawGains, robot: Robot) -> list[str]:
    """The lines ``gain = value  # what it is`` of controller ``name``'s table."""
    cls = CONTROLLERS[name].gains_class if name in CONTROLLERS else None
    if cls is None:
        raise GainsError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    if not isinstance(law, cls):
        raise GainsError(f"the gains of {name} must be a {cls.__name__}, got "
                         f"{type(law).__name__}")
    try:
        law.for_joints(robot.nv)
    except ShapeError as exc:
        raise GainsError(f"the gains of {name}: {exc}") from None
    out = []
    for f in fields(law):
        value = getattr(law, f.name)
        text = _per_joint_text(value, robot) if isinstance(value, tuple) else repr(float(value))
        doc = law.DOCS.get(f.name)
        out.append(f"{_key(f.name)} = {text}" + (f"  # {_comment(doc)}" if doc else ""))
    return out


def _per_joint_text(values: tuple[float, ...], robot: Robot) -> str:
    """``{ joint = value, ... }``: a list for a joint of several degrees of freedom."""
    items, i = [], 0
    for joint in robot.joint_names:
        count = robot.dof_joint_names.count(joint)
        mine = [repr(float(x)) for x in values[i:i + count]]
        i += count
        items.append(f"{_key(joint)} = " + (mine[0] if count == 1 else f"[{', '.join(mine)}]"))
    return "{ " + ", ".join(items) + " }"


def _key(name: str) -> str:
    """``name`` as a TOML key: bare when it can be, else a quoted string."""
    return name if re.fullmatch(_BARE, name) else _string(name)


def _string(text: str) -> str:
    """``text`` as a TOML basic string."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ch == "\x7f":
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    """``text`` made one TOML comment's content (no control character but tab)."""
    return _CONTROL.sub(" ", text).strip()


# ------------------------------------------------------------------ in scenarios
def controller_gains_pairs(value) -> tuple[tuple[str, LawGains], ...]:
    """Per-controller gains as the sorted ``(name, gains)`` pairs a frozen scenario holds.

    Args:
        value: A mapping of controller name to its gains, or such pairs.

    Raises:
        ConfigurationError: Not such pairs, an unknown controller, or a name twice.
        GainsError: Gains not of the controller's ``gains_class``.
    """
    items = list(value.items()) if isinstance(value, Mapping) else list(value)
    seen = set()
    for item in items:
        if not (isinstance(item, tuple) and len(item) == 2):
            raise ConfigurationError(f"controller gains: {item!r} is not a (name, gains) pair")
        name, law = item
        if name not in CONTROLLERS:
            raise ConfigurationError(f"controller gains: unknown controller {name!r}; choose "
                                     f"from {', '.join(CONTROLLERS)}")
        if name in seen:
            raise ConfigurationError(f"controller gains: {name} given twice")
        seen.add(name)
        cls = CONTROLLERS[name].gains_class
        if not isinstance(law, cls):
            raise GainsError(f"controller gains of {name} must be a {cls.__name__}, got "
                             f"{type(law).__name__}")
    return tuple(sorted(items, key=lambda item: item[0]))


def gains_for(pairs: tuple[tuple[str, LawGains], ...], name: str, robot: Robot,
              shared: LawGains | None = None) -> LawGains:
    """The gains controller ``name`` runs with: its entry of ``pairs``, else the shared ones.

    The shared ones as :func:`~absmc.controllers.registry.gains_of` takes them: ``shared``
    when of the controller's gains class, else its default rule.
    """
    for key, law in pairs:
        if key == name:
            return law
    return gains_of(name, robot, shared)
