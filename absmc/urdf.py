"""URDF-level reading and validation with yourdfpy, before Pinocchio sees a file.

Pinocchio's URDF parser reports a bad file with a C++ exception, or not at all; reading
the file with yourdfpy first lets absmc refuse it with a :class:`RobotModelError` that
names the problem.

What absmc refuses, in the order it looks (:func:`read_urdf`), each with a one-line
:class:`RobotModelError` naming the file, the limit or the link or joint, and the fault:

1. Size, on the raw bytes before any parser runs (:func:`read_bounded`): more than
   :data:`MAX_URDF_BYTES` bytes, :data:`MAX_JOINT_TAGS` ``<joint``, :data:`MAX_LINK_TAGS`
   ``<link``, :data:`MAX_VISUAL_TAGS` ``<visual`` or :data:`MAX_XML_TAGS` ``<`` tags.
2. DTD entities and external DTDs (:func:`refuse_xml_entities`), then XML that is not
   well-formed.
3. What yourdfpy or urdfdom cannot read, on the parsed XML (:func:`_check_xml`):
   nesting deeper than :data:`MAX_XML_DEPTH`, more than :data:`MAX_XML_ATTRIBUTES`
   attributes on an element, a root that is not a named ``<robot>``, nameless links,
   joints and materials, a material declared twice, a joint without a URDF type, parent
   or child, a visual or collision without a shape, a number of the model that is not
   finite numbers as urdfdom reads them.
4. The tree (:func:`_check_tree`): a link or joint declared twice, a joint naming a link
   that is not declared or joining a link to itself, a link with two parent joints,
   more than one root link, links the root does not reach (a cycle), more than
   :data:`MAX_DEGREES_OF_FREEDOM` degrees of freedom.
5. The physics (:func:`_check_inertial`, :func:`_check_joint`): a mass that is negative
   or above :data:`MAX_MASS`; an inertia entry above :data:`MAX_INERTIA`; a negative
   moment of inertia; an inertia tensor that is not positive semi-definite or breaks the
   triangle inequality (tolerances :data:`INERTIA_RTOL`, :data:`INERTIA_ATOL`); an origin
   farther than :data:`MAX_OFFSET`; a movable joint's axis of zero length; negative
   damping or friction; a revolute or prismatic joint without ``<limit>`` or with a lower
   position limit above the upper one; a negative effort or velocity limit (0 or missing
   means no limit).

Within the limits, time and memory are linear in the file's size, except Pinocchio's
data: 64 nv³ bytes, capped by :data:`MAX_DEGREES_OF_FREEDOM`.
"""

from __future__ import annotations

import math
import re
import warnings
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

import numpy as np

from absmc.errors import RobotModelError

#: Largest URDF file absmc reads [bytes]; a larger one is refused before any parser reads
#: it. The largest example-robot-data URDF (tiago_dual) has 0.21 MB; lxml (yourdfpy) reads
#: a text or comment of 10,000,000 bytes or more only in its recovery mode.
MAX_URDF_BYTES = 10_000_000

#: Most ``<joint`` tags a URDF may hold, counted on the raw bytes (in UTF-8 and UTF-16)
#: before any parser runs: joints, the joint references of ``<transmission>`` elements,
#: commented-out ones. example-robot-data's tiago_dual has 220 (129 joints); Pinocchio's
#: parser recurses once per link of a chain and crashes (SIGSEGV) between 3,000 and 5,000.
MAX_JOINT_TAGS = 256

#: Most ``<link`` tags a URDF may hold, counted like :data:`MAX_JOINT_TAGS`: one more, for
#: the root of a tree of :data:`MAX_JOINT_TAGS` joints (example-robot-data's largest,
#: tiago_dual: 130).
MAX_LINK_TAGS = MAX_JOINT_TAGS + 1

#: Most ``<visual`` tags, counted like :data:`MAX_JOINT_TAGS`
#: (example-robot-data's largest, tiago_dual: 114). Pinocchio's geometry builder takes
#: time growing faster than the square of their number: 0.04 s for 500, 25 s for 2,000.
MAX_VISUAL_TAGS = 256

#: Most XML tags (``<`` characters, comments and closing tags included), counted like
#: :data:`MAX_JOINT_TAGS`: it bounds the elements every parser builds (example-robot-data's
#: largest, tiago_dual: 6,337). 50,000 elements cost the parsers about 0.6 s and 65 MB.
MAX_XML_TAGS = 50_000

#: Deepest nesting of XML elements (example-robot-data: 7). lxml (yourdfpy) stops at 256
#: and then reads the file in recovery mode, as another file than urdfdom reads.
MAX_XML_DEPTH = 32

#: Most attributes of one element (example-robot-data: 12). Pinocchio's parser takes
#: time quadratic in their number: 0.8 s for 20,000, minutes for 500,000.
MAX_XML_ATTRIBUTES = 32

#: Most degrees of freedom (revolute, continuous, prismatic joints 1, planar 3, floating
#: 6; mimic joints included) a URDF may have, counted before Pinocchio builds it.
#: Pinocchio's data holds nv × nv × nv derivative tensors, 64 nv³ bytes in all (140 MB
#: at 128, 510 MB at 200, 8 GB at 500) and each controller has its own; example-robot-data's
#: largest, tiago_dual, has 101.
MAX_DEGREES_OF_FREEDOM = 128

#: Largest mass of a link [kg]: far above any robot's link (example-robot-data's largest
#: is 200 kg), far below where M(q) overflows.
MAX_MASS = 1e6

#: Largest magnitude of an inertia entry [kg·m²] (example-robot-data's largest: 9.2).
MAX_INERTIA = 1e6

#: Largest magnitude of an origin's coordinates (joint and inertial frames) [m]
#: (example-robot-data's largest: 0.9 m).
MAX_OFFSET = 1e3

#: Round-off allowed when checking an inertia tensor's principal moments: relative to the
#: largest one (URDFs print about six digits) ...
INERTIA_RTOL = 1e-6

#: ... plus this [kg·m²], for tensors of round-off only (icub has entries of -5e-20).
INERTIA_ATOL = 1e-15

#: Degrees of freedom of each URDF joint type.
JOINT_DOF = {"revolute": 1, "continuous": 1, "prismatic": 1, "planar": 3, "floating": 6,
             "fixed": 0}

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


class ImpossibleInertiaWarning(UserWarning):
    """A shipped model (example-robot-data) has a link whose inertia no rigid body has.

    Issued instead of a :class:`RobotModelError` only for models absmc does not own and
    the user cannot fix: several example-robot-data URDFs break the triangle
    inequality (allegro's fingertips, pr2's sensor mounts) or are not positive
    semi-definite (tiago's antennas). Pinocchio simulates them all the same; a URDF
    given by path with such a link is refused.
    """


#: Tags counted on the raw bytes: (spelling, limit, the limit's name).
_TAG_LIMITS = (("<joint", MAX_JOINT_TAGS, "MAX_JOINT_TAGS"),
               ("<link", MAX_LINK_TAGS, "MAX_LINK_TAGS"),
               ("<visual", MAX_VISUAL_TAGS, "MAX_VISUAL_TAGS"),
               ("<", MAX_XML_TAGS, "MAX_XML_TAGS"))


def read_bounded(path: Path) -> bytes:
    """The file's bytes, refused when over the size limits before any parser reads them.

    Reads at most :data:`MAX_URDF_BYTES` + 1 bytes (a file in ``/proc`` claims size 0)
    and counts tags in them as UTF-8 and UTF-16 would spell them: an upper bound on the
    joints, links, visuals and elements whatever the encoding (a ``<`` stands only in
    markup), in time linear in the size.

    Args:
        path: The file, known to exist.

    Returns:
        The file's content, at most :data:`MAX_URDF_BYTES` bytes.

    Raises:
        OSError: The file cannot be read.
        RobotModelError: Too many bytes, or too many tags of a kind (one line naming the
            limit and the count).
    """
    with path.open("rb") as f:
        data = f.read(MAX_URDF_BYTES + 1)
    if len(data) > MAX_URDF_BYTES:
        size = max(path.stat().st_size, len(data))
        raise RobotModelError(f"refused URDF {path}: {size:,} bytes, more than absmc's "
                              f"limit of {MAX_URDF_BYTES:,} (absmc.urdf.MAX_URDF_BYTES)")
    for tag, limit, name in _TAG_LIMITS:
        count = max(data.count(tag.encode(enc)) for enc in ("utf-8", "utf-16-le", "utf-16-be"))
        if count > limit:
            what = "XML tags (<)" if tag == "<" else f"{tag}> tags"
            raise RobotModelError(f"refused URDF {path}: {count:,} {what}, more than absmc's "
                                  f"limit of {limit:,} (absmc.urdf.{name})")
    return data


class _RootReached(Exception):
    """The prolog is over: the root element starts, no DTD can follow."""


class _EntityRefused(Exception):
    """The prolog declares an entity or names an external DTD."""


def refuse_xml_entities(path: Path, data: bytes) -> None:
    """Refuse a file whose DOCTYPE declares entities or names an external DTD.

    A URDF needs no DTD. Entity declarations are what an XML bomb ("billion laughs":
    entities that expand to gigabytes) and an external-entity read (``SYSTEM
    "file:///etc/passwd"``) are made of, and both expat and lxml would expand them. They
    can only stand in the DOCTYPE, before the root element, so only the file's prolog is
    read, by an expat parser that stops at the first declaration, before anything is
    expanded, or at the root element's start tag. The bytes go to expat in one call: fed
    in chunks, expat 2.5 rescans a token that spans them (a long comment) at each
    chunk, in time quadratic in its length.

    Args:
        path: The file, for messages.
        data: Its content (:func:`read_bounded`).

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
        parser.Parse(data, True)
    except (_RootReached, expat.ExpatError):
        return  # a clean prolog; or not XML, which the strict parse reports
    except _EntityRefused as exc:
        raise RobotModelError(
            f"refused URDF {path}: {exc}; a URDF needs no DTD entities, and absmc does not "
            "expand them (XML bombs and external-file reads are made of them)"
        ) from None


def _float_or(value, default):
    """``value`` as a float (yourdfpy's numbers, checked finite), or ``default`` if None."""
    return default if value is None else float(value)


def _numbers(values) -> str:
    """Numbers as a URDF writes them: ``0 0 1``."""
    return " ".join(f"{float(x):g}" for x in np.ravel(values))


def _check_xml(path: Path, root) -> None:
    """Refuse XML beyond the limits, or elements yourdfpy or urdfdom cannot read.

    Nesting and attributes within :data:`MAX_XML_DEPTH` and :data:`MAX_XML_ATTRIBUTES`;
    links, joints and materials named; joints of a URDF type with a parent and a child;
    every number of the model a finite number (:func:`_check_numbers`); every visual and
    collision a shape. Iterative, in time linear in the number of elements.
    """
    if root.tag != "robot":
        raise RobotModelError(f"malformed URDF {path}: its root element is <{root.tag}>, not "
                              "<robot>")
    if not root.get("name"):
        raise RobotModelError(f"malformed URDF {path}: <robot> has no name")
    todo = [(root, 1)]
    while todo:
        element, depth = todo.pop()
        if depth > MAX_XML_DEPTH:
            raise RobotModelError(f"refused URDF {path}: elements nested more than "
                                  f"{MAX_XML_DEPTH} deep (absmc.urdf.MAX_XML_DEPTH), at "
                                  f"<{element.tag}>")
        if len(element.attrib) > MAX_XML_ATTRIBUTES:
            raise RobotModelError(f"refused URDF {path}: <{element.tag}> has "
                                  f"{len(element.attrib):,} attributes, more than absmc's "
                                  f"limit of {MAX_XML_ATTRIBUTES} "
                                  "(absmc.urdf.MAX_XML_ATTRIBUTES)")
        todo.extend((child, depth + 1) for child in element)
    materials = set()
    for tag in ("link", "joint", "material"):
        for i, element in enumerate(root.findall(tag), start=1):
            if not element.get("name"):
                raise RobotModelError(f"malformed URDF {path}: <{tag}> number {i} has no name")
            if tag == "material" and element.get("name") in materials:  # urdfdom refuses it
                raise RobotModelError(f"malformed URDF {path}: material {element.get('name')!r} "
                                      "is declared twice")
            materials.add(element.get("name"))
    for element in root.findall("joint"):
        where = f"malformed URDF {path}: joint {element.get('name')!r}"
        kind = element.get("type")
        if kind not in JOINT_DOF:
            said = "has no type" if kind is None else f"type {kind[:40]!r} is not a URDF type"
            raise RobotModelError(f"{where}: {said} ({', '.join(JOINT_DOF)})")
        for part in ("parent", "child"):
            sub = element.find(part)
            if sub is None or not sub.get("link"):
                raise RobotModelError(f"{where} has no <{part} link=\"...\"/>")
    for link in root.findall("link"):
        if link.find("inertial") is not None:
            _check_inertial_parts(path, link, link.find("inertial"))
        for container in (*link.findall("visual"), *link.findall("collision")):
            _check_shape(path, link, container)
    _check_numbers(path, root)


_INERTIA_ENTRIES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _check_inertial_parts(path: Path, link, inertial) -> None:
    """Refuse an ``<inertial>`` without a mass value or all six inertia entries.

    urdfdom drops such an ``<inertial>`` (a line on stderr) and builds a massless link,
    where yourdfpy fills in a mass of 0 and moments of 1.
    """
    where = f"malformed URDF {path}: link {link.get('name')!r}: its <inertial>"
    mass, inertia = inertial.find("mass"), inertial.find("inertia")
    if mass is None or mass.get("value") is None:
        raise RobotModelError(f"{where} has no <mass value=\"...\"/>")
    missing = [e for e in _INERTIA_ENTRIES if inertia is None or inertia.get(e) is None]
    if missing:
        raise RobotModelError(f"{where} has no inertia {', '.join(missing)} (urdfdom needs all "
                              "six)")


#: The shapes yourdfpy and urdfdom read, with their required attributes.
_SHAPES = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",),
           "mesh": ("filename",)}


def _check_shape(path: Path, link, container) -> None:
    """Refuse a ``<visual>`` or ``<collision>`` whose ``<geometry>`` is not one shape."""
    where = f"malformed URDF {path}: link {link.get('name')!r}: <{container.tag}>"
    geometry = container.find("geometry")
    shape = geometry[0] if geometry is not None and len(geometry) else None
    if shape is None or shape.tag not in _SHAPES:
        found = "nothing" if shape is None else f"<{shape.tag}>"
        raise RobotModelError(f"{where}: its <geometry> holds {found}, not a "
                              f"{', '.join(_SHAPES)}")
    for attribute in _SHAPES[shape.tag]:
        if shape.get(attribute) is None:
            raise RobotModelError(f"{where}: <{shape.tag}> has no {attribute}")


#: A decimal number as urdfdom reads one (``std::istringstream``): no hexadecimal, no
#: ``_``, no NaN or infinity, nothing after it; yourdfpy's ``float`` takes them all.
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")

_POSE = {"origin": {"xyz": 3, "rpy": 3}}

_GEOMETRY = {"geometry/box": {"size": 3}, "geometry/cylinder": {"radius": 1, "length": 1},
             "geometry/sphere": {"radius": 1}, "geometry/mesh": {"scale": 3}}

#: The numeric attributes: {owner: {element under it: {attribute: how many numbers}}};
#: the owners are a link's ``<inertial>``, its visuals and collisions, joints and the
#: robot's materials.
_NUMBERS = {
    "inertial": {**_POSE, "mass": {"value": 1},
                 "inertia": dict.fromkeys(_INERTIA_ENTRIES, 1)},
    "visual": {**_POSE, **_GEOMETRY, "material/color": {"rgba": 4}},
    "collision": {**_POSE, **_GEOMETRY},
    "joint": {**_POSE, "axis": {"xyz": 3},
              "limit": dict.fromkeys(("lower", "upper", "effort", "velocity"), 1),
              "mimic": dict.fromkeys(("multiplier", "offset"), 1),
              "dynamics": dict.fromkeys(("damping", "friction"), 1),
              "safety_controller": dict.fromkeys(
                  ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"), 1),
              "calibration": dict.fromkeys(("rising", "falling"), 1)},
    "material": {"color": {"rgba": 4}},
}


def _finite_number(token: str) -> bool:
    return bool(_NUMBER.fullmatch(token)) and math.isfinite(float(token))


def _check_numbers(path: Path, root) -> None:
    """Refuse a numeric attribute that is not finite numbers, naming its link or joint.

    The grammar is urdfdom's: one number may have blanks before it, not after; a vector's
    numbers are separated by spaces only. yourdfpy takes more (``nan``, ``1e400``,
    ``0x10``, ``1 ``, tabs), and where urdfdom cannot read an ``<inertial>`` it drops it
    with a line on stderr and builds a massless link: absmc would check one model and
    simulate another. The first ``<inertial>`` and the first element of each kind under
    an owner count, as for yourdfpy and urdfdom.
    """
    owners = [(link, link.find("inertial")) for link in root.findall("link")]
    owners += [(link, element) for link in root.findall("link")
               for element in (*link.findall("visual"), *link.findall("collision"))]
    owners += [(element, element) for element in (*root.findall("joint"),
                                                  *root.findall("material"))]
    for owner, element in owners:
        if element is None:
            continue
        for tag, attributes in _NUMBERS[element.tag].items():
            sub = element.find(tag)
            if sub is None:
                continue
            for attribute, count in attributes.items():
                value = sub.get(attribute)
                if value is None:
                    continue
                tokens = [t for t in value.split(" ") if t] if count > 1 else [value.lstrip()]
                if len(tokens) != count or not all(_finite_number(t) for t in tokens):
                    inside = "" if element is owner else f"<{element.tag}> "
                    what = "a finite number" if count == 1 else f"{count} finite numbers"
                    raise RobotModelError(
                        f"malformed URDF {path}: {owner.tag} {owner.get('name')!r}: {inside}"
                        f"<{sub.tag}> {attribute}={value[:40]!r} is not {what}")


def _check_tree(path: Path, robot) -> None:
    """Refuse a URDF whose links and joints are not one tree, or that has too many DOF.

    Iterative, in time linear in the number of links and joints.
    """
    links = set()
    for link in robot.links:
        if link.name in links:
            raise RobotModelError(f"URDF {path}: link {link.name!r} is declared twice")
        links.add(link.name)
    joints, parent_joint, children = set(), {}, {}
    for j in robot.joints:
        where = f"URDF {path}: joint {j.name!r}"
        if j.name in joints:
            raise RobotModelError(f"{where} is declared twice")
        joints.add(j.name)
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise RobotModelError(f"{where}: its {role} link {link!r} is not declared")
        if j.parent == j.child:
            raise RobotModelError(f"{where} joins link {j.child!r} to itself")
        if j.child in parent_joint:
            raise RobotModelError(f"URDF {path}: link {j.child!r} has two parent joints: "
                                  f"{parent_joint[j.child]!r} and {j.name!r}")
        parent_joint[j.child] = j.name
        children.setdefault(j.parent, []).append(j.child)
    roots = [link.name for link in robot.links if link.name not in parent_joint]
    if not roots:
        raise RobotModelError(f"URDF {path}: every link has a parent joint, so the joints form "
                              "a cycle; a URDF is a tree with one root link")
    if len(roots) > 1:
        raise RobotModelError(f"URDF {path}: {len(roots)} root links ({roots[0]!r} and "
                              f"{roots[1]!r}{', ...' if len(roots) > 2 else ''}): a URDF is "
                              "one tree, every link but the root needs a parent joint")
    reached, todo = {roots[0]}, [roots[0]]
    while todo:
        for child in children.get(todo.pop(), ()):
            reached.add(child)
            todo.append(child)
    for link in robot.links:
        if link.name not in reached:
            raise RobotModelError(f"URDF {path}: link {link.name!r} is not connected to the "
                                  f"root link {roots[0]!r}: its joints form a cycle")
    dof = sum(JOINT_DOF.get(j.type, 0) for j in robot.joints)
    if dof > MAX_DEGREES_OF_FREEDOM:
        raise RobotModelError(f"refused URDF {path}: {dof} degrees of freedom, more than "
                              f"absmc's limit of {MAX_DEGREES_OF_FREEDOM} "
                              "(absmc.urdf.MAX_DEGREES_OF_FREEDOM)")


def _check_origin(where: str, origin) -> None:
    """Refuse an origin (yourdfpy's 4 × 4 pose of finite numbers) that lies too far."""
    if origin is None:
        return
    xyz = np.asarray(origin, dtype=float)[:3, 3]
    if np.max(np.abs(xyz)) > MAX_OFFSET:
        raise RobotModelError(f"{where}: origin xyz {_numbers(xyz)} is not a physical placement "
                              f"(coordinates within ±{MAX_OFFSET:g} m)")


def _inertia_fault(inertia: np.ndarray) -> str | None:
    """What makes a finite inertia tensor one no rigid body has, or ``None``.

    A rigid body's rotational inertia has moments ≥ 0, is positive semi-definite (a point
    mass or a thin rod has zero eigenvalues) and its eigenvalues (principal moments)
    a ≤ b ≤ c satisfy a + b ≥ c, up to :data:`INERTIA_RTOL` · c + :data:`INERTIA_ATOL`.
    """
    eig = np.linalg.eigvalsh(inertia)
    tol = INERTIA_RTOL * float(np.max(np.abs(eig))) + INERTIA_ATOL
    for name, value in zip(("ixx", "iyy", "izz"), np.diag(inertia), strict=True):
        if value < -tol:
            return f"{name} = {value:g} kg·m² is negative: a moment of inertia is ≥ 0"
    if eig[0] < -tol:
        return (f"is not positive semi-definite (eigenvalues {_numbers(eig)} kg·m²): no rigid "
                "body has a negative principal moment")
    if eig[0] + eig[1] < eig[2] - tol:
        return (f"breaks the triangle inequality (eigenvalues {eig[0]:g} + {eig[1]:g} < "
                f"{eig[2]:g} kg·m²): no rigid body has these principal moments")
    return None


def _check_inertial(path: Path, link, warn_inertia: bool) -> None:
    """Refuse a link whose mass, inertia or centre of mass no rigid body has.

    Its mass and six inertia entries are there (:func:`_check_inertial_parts`) and finite
    (:func:`_check_numbers`); urdfdom (Pinocchio's parser) takes any such numbers. With
    ``warn_inertia`` an impossible inertia tensor is an :class:`ImpossibleInertiaWarning`
    instead.
    """
    inertial = link.inertial
    if inertial is None:
        return
    where = f"URDF {path}: link {link.name!r}"
    if not 0 <= inertial.mass <= MAX_MASS:
        raise RobotModelError(f"{where} has mass {inertial.mass:g} kg: not a physical mass (a "
                              f"mass must be ≥ 0 and ≤ {MAX_MASS:g} kg)")
    _check_origin(f"{where}'s <inertial>", inertial.origin)
    inertia = np.asarray(inertial.inertia, dtype=float)
    if np.max(np.abs(inertia)) > MAX_INERTIA:
        raise RobotModelError(f"{where} has an inertia entry of {np.max(np.abs(inertia)):g} "
                              f"kg·m²: not a physical inertia (entries within "
                              f"±{MAX_INERTIA:g} kg·m²)")
    fault = _inertia_fault(inertia)
    if fault is None:
        return
    if not warn_inertia:
        raise RobotModelError(f"{where}: inertia {fault}")
    warnings.warn(f"{where}: inertia {fault}; loaded all the same (a shipped model)",
                  ImpossibleInertiaWarning, stacklevel=4)


def _check_joint(path: Path, joint) -> None:
    """Refuse a joint whose placement, axis, friction or limits are impossible.

    Its numbers are finite (:func:`_check_numbers`).
    """
    where = f"URDF {path}: joint {joint.name!r}"
    _check_origin(where, joint.origin)
    if joint.type in MOVABLE_TYPES:
        square = sum(x * x for x in joint.axis.tolist())  # Python floats: inf, no warning
        if square == 0:
            raise RobotModelError(f"{where}: axis {_numbers(joint.axis)} has no direction")
        if not math.isfinite(square):
            raise RobotModelError(f"{where}: axis {_numbers(joint.axis)} is too long to "
                                  "normalise")
    for what in ("damping", "friction"):
        value = getattr(joint.dynamics, what, None)  # yourdfpy keeps the text
        if value is not None and float(value) < 0:
            raise RobotModelError(f"{where}: {what} {float(value):g} is negative")
    limit = joint.limit
    if limit is None:
        if joint.type in ("revolute", "prismatic"):
            raise RobotModelError(f"{where} is {joint.type} but has no <limit> (lower and "
                                  "upper position limits)")
        return
    for what in ("effort", "velocity"):
        value = getattr(limit, what)
        if value is not None and value < 0:
            raise RobotModelError(f"{where}: {what} limit {value:g} is negative (0 or a missing "
                                  "limit means no limit)")
    if joint.type in ("revolute", "prismatic"):  # urdfdom reads a missing one as 0
        lower = 0.0 if limit.lower is None else limit.lower
        upper = 0.0 if limit.upper is None else limit.upper
        if lower > upper:
            missing = " (a missing limit reads as 0)" if None in (limit.lower, limit.upper) else ""
            raise RobotModelError(f"{where}: lower limit {lower:g} > upper limit {upper:g}"
                                  f"{missing}")


def read_urdf(path: str | Path, *, warn_inertia: bool = False) -> UrdfInfo:
    """Read and check a URDF file: size, XML, tree and physics (the module's list).

    Time and memory are linear in the file's size, up to the limits checked first.

    Args:
        path: Path to a ``.urdf`` file.
        warn_inertia: Warn (:class:`ImpossibleInertiaWarning`) instead of refusing a link
            whose inertia tensor no rigid body has; for shipped models only.

    Returns:
        The file's joints with their limits and mimic information.

    Raises:
        RobotModelError: The file is missing, unreadable, over a size limit, not a
            well-formed URDF, declares XML entities or an external DTD, is not one tree,
            has a physically impossible link or joint (named, with its fault) or has no
            movable joint.
    """
    import yourdfpy  # deferred: it pulls in trimesh, which costs ~0.3 s to import

    path = Path(path)
    if not path.exists():
        raise RobotModelError(f"URDF file not found: {path}")
    if not path.is_file():
        raise RobotModelError(f"URDF path is not a file: {path}")
    try:
        data = read_bounded(path)  # before any parser reads it
    except OSError as exc:
        raise RobotModelError(f"cannot read URDF file {path}: {exc.strerror}") from None
    refuse_xml_entities(path, data)  # before any parser could expand one
    try:  # strict XML first: yourdfpy silently recovers from broken XML
        root = ElementTree.fromstring(data)  # in one call (refuse_xml_entities)
    except ElementTree.ParseError as exc:
        raise RobotModelError(f"malformed URDF {path}: not well-formed XML ({exc})") from None
    _check_xml(path, root)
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
    _check_tree(path, robot)
    for link in robot.links:
        _check_inertial(path, link, warn_inertia)
    for j in robot.joints:
        _check_joint(path, j)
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


def pinocchio_ready_xml(path: str | Path) -> str:
    """The URDF text Pinocchio builds from: the XML absmc's checks read, patched.

    The file as an XML parser reads it (expat, like lxml, turns a tab or a line break
    written in an attribute into a space, as XML says; urdfdom's TinyXML2 does not, and
    would then read other numbers than :func:`read_urdf` checked), with what urdfdom
    refuses but the URDF spec allows filled in: urdfdom rejects a ``<limit>`` without
    ``effort`` or ``velocity``; absmc reads a missing effort limit as "no limit"
    (docs/design.md §7), so such attributes are set to 0, which
    :class:`~absmc.robot.Robot` treats as no limit.
    """
    root = ElementTree.fromstring(read_bounded(Path(path)))  # one call (refuse_xml_entities)
    for limit in root.iter("limit"):
        for attr in ("effort", "velocity"):
            if limit.get(attr) is None:
                limit.set(attr, "0")
    return ElementTree.tostring(root, encoding="unicode")
