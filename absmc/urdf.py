"""URDF-level reading and validation with yourdfpy, before Pinocchio sees a file.

Pinocchio's URDF parser reports a bad file with a C++ exception, or not at all; reading
the file with yourdfpy first lets absmc refuse it with a :class:`RobotModelError` that
names the problem.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

from absmc.errors import RobotModelError

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """One joint as the URDF declares it.

    Attributes:
        name: Joint name.
        type: URDF joint type (``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...).
        lower: Lower position limit in [rad] or [m]; ``-inf`` when absent.
        upper: Upper position limit in [rad] or [m]; ``inf`` when absent.
        velocity: Velocity limit in [rad/s] or [m/s]; ``None`` when absent.
        effort: Effort limit in [N·m] or [N]; ``None`` when absent.
        mimic: Name of the joint this one mimics, or ``None``.
        mimic_multiplier: q = multiplier · q_leader + offset for a mimic joint.
        mimic_offset: See ``mimic_multiplier``.
    """

    name: str
    type: str
    lower: float
    upper: float
    velocity: float | None
    effort: float | None
    mimic: str | None
    mimic_multiplier: float = 1.0
    mimic_offset: float = 0.0

    @property
    def movable(self) -> bool:
        """Whether the joint has a degree of freedom of its own (not fixed, not mimic)."""
        return self.type in MOVABLE_TYPES and self.mimic is None


@dataclass(frozen=True)
class UrdfInfo:
    """What absmc needs from a URDF file besides Pinocchio's model."""

    path: Path
    robot_name: str
    joints: tuple[UrdfJoint, ...]

    @property
    def movable_joints(self) -> tuple[UrdfJoint, ...]:
        """Joints with a degree of freedom of their own, in file order."""
        return tuple(j for j in self.joints if j.movable)

    def joint(self, name: str) -> UrdfJoint:
        """The joint called ``name``."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)


#: Bytes read at a time while looking for a DTD before the root element.
_PROLOG_CHUNK = 1 << 16


class _RootReached(Exception):
    """The prolog is over: the root element starts, no DTD can follow."""


class _EntityRefused(Exception):
    """The prolog declares an entity or names an external DTD."""


def refuse_xml_entities(path: Path) -> None:
    """Refuse a file whose DOCTYPE declares entities or names an external DTD.

    A URDF needs no DTD. Entity declarations are what an XML bomb ("billion laughs":
    entities that expand to gigabytes) and an external-entity read (``SYSTEM
    "file:///etc/passwd"``) are made of, and both expat and lxml would expand them. They
    can only stand in the DOCTYPE, before the root element, so only the file's prolog is
    read, in chunks, by an expat parser that stops at the first declaration, before
    anything is expanded, or at the root element's start tag. Memory stays bounded
    by the chunk size whatever the file holds.

    Args:
        path: The file, known to exist and be readable.

    Raises:
        RobotModelError: The DOCTYPE declares an entity or names an external DTD.
    """
    parser = expat.ParserCreate()

    def doctype(name, system_id, public_id, has_internal_subset):
        if system_id or public_id:
            raise _EntityRefused(f"its DOCTYPE names an external DTD {system_id or public_id!r}")

    def entity(name, is_parameter_entity, value, base, system_id, public_id, notation):
        kind = "external XML entity" if value is None else "XML entity"
        where = f" ({system_id or public_id!r})" if value is None else ""
        raise _EntityRefused(f"its DOCTYPE declares the {kind} {name!r}{where}")

    def root(name, attributes):
        raise _RootReached

    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    parser.StartElementHandler = root
    try:
        with path.open("rb") as f:
            while chunk := f.read(_PROLOG_CHUNK):
                parser.Parse(chunk, False)
            parser.Parse(b"", True)
    except (_RootReached, expat.ExpatError):
        return  # a clean prolog; or not XML, which the strict parse reports
    except _EntityRefused as exc:
        raise RobotModelError(
            f"refused URDF {path}: {exc}; a URDF needs no DTD entities, and absmc does not "
            "expand them (XML bombs and external-file reads are made of them)"
        ) from None


def _float_or(value, default):
    if value is None:
        return default
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def _check_inertial(path: Path, link) -> None:
    """Refuse a link whose mass or inertia is not finite, or whose mass is negative.

    urdfdom (Pinocchio's parser) drops such an ``<inertial>`` with a message on stderr
    and goes on with a massless link.
    """
    inertial = link.inertial
    if inertial is None:
        return
    mass = _float_or(inertial.mass, math.nan)
    if not (math.isfinite(mass) and mass >= 0):
        raise RobotModelError(f"URDF {path}: link {link.name!r} has mass {inertial.mass}: "
                              "a mass must be a finite number ≥ 0 [kg]")
    inertia = inertial.inertia
    if inertia is not None and not all(math.isfinite(float(x)) for x in inertia.flat):
        raise RobotModelError(f"URDF {path}: link {link.name!r} has a non-finite inertia "
                              "entry: inertias must be finite [kg·m²]")


def read_urdf(path: str | Path) -> UrdfInfo:
    """Read and check a URDF file.

    Args:
        path: Path to a ``.urdf`` file.

    Returns:
        The file's joints with their limits and mimic information.

    Raises:
        RobotModelError: The file is missing, unreadable, not a well-formed URDF, declares
            XML entities or an external DTD, gives a link a non-finite or negative mass
            or a non-finite inertia, or has no movable joint.
    """
    import yourdfpy  # deferred: it pulls in trimesh, which costs ~0.3 s to import

    path = Path(path)
    if not path.exists():
        raise RobotModelError(f"URDF file not found: {path}")
    if not path.is_file():
        raise RobotModelError(f"URDF path is not a file: {path}")
    try:
        with path.open("rb") as f:
            f.read(1)
    except OSError as exc:
        raise RobotModelError(f"cannot read URDF file {path}: {exc.strerror}") from None
    refuse_xml_entities(path)  # before any parser could expand one
    try:  # strict XML first: yourdfpy silently recovers from broken XML
        ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        raise RobotModelError(f"malformed URDF {path}: not well-formed XML ({exc})") from None
    try:
        urdf = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises lxml, ValueError, KeyError, ... on bad files
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotModelError(f"malformed URDF {path}: {msg}") from None
    robot = urdf.robot
    if robot is None or not robot.links:
        raise RobotModelError(f"malformed URDF {path}: no <robot> with links")
    for link in robot.links:
        _check_inertial(path, link)
    joints = []
    for j in robot.joints:
        limit = j.limit
        joints.append(
            UrdfJoint(
                name=j.name,
                type=j.type,
                lower=_float_or(getattr(limit, "lower", None), -math.inf),
                upper=_float_or(getattr(limit, "upper", None), math.inf),
                velocity=_float_or(getattr(limit, "velocity", None), None),
                effort=_float_or(getattr(limit, "effort", None), None),
                mimic=j.mimic.joint if j.mimic is not None else None,
                mimic_multiplier=_float_or(getattr(j.mimic, "multiplier", None), 1.0),
                mimic_offset=_float_or(getattr(j.mimic, "offset", None), 0.0),
            )
        )
    info = UrdfInfo(path=path, robot_name=robot.name or path.stem, joints=tuple(joints))
    if not info.movable_joints:
        raise RobotModelError(
            f"URDF {path} has no movable joint (revolute, continuous or prismatic): "
            "nothing to control"
        )
    return info


def pinocchio_ready_xml(path: str | Path) -> str | None:
    """The URDF text with what Pinocchio's parser refuses but the URDF spec allows filled in.

    urdfdom rejects a ``<limit>`` without ``effort`` or ``velocity``; absmc reads a
    missing effort limit as "no limit" (docs/design.md §7), so such attributes are set to 0, which
    :class:`~absmc.robot.Robot` treats as no limit.

    Returns:
        The patched XML, or ``None`` when the file needs no patch.
    """
    tree = ElementTree.parse(path)
    patched = False
    for limit in tree.getroot().iter("limit"):
        for attr in ("effort", "velocity"):
            if limit.get(attr) is None:
                limit.set(attr, "0")
                patched = True
    return ElementTree.tostring(tree.getroot(), encoding="unicode") if patched else None
