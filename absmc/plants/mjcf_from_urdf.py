"""Converting the controller's URDF for MuJoCo: the same model, another simulator (§9).

MuJoCo's URDF reader gets the robot's URDF with visuals, collisions, limits, dynamics and
mimic tags removed, every body kept (no fusion), inertias from the URDF (never from geoms),
the joints the controller's model locks fixed at their locked value and a payload as a
massive link at the tool. MuJoCo refuses some inertias that Pinocchio takes (a moving body
with zero mass or a zero principal inertia, as the paper's point masses have; inertias
that break the triangle inequality or have a negative principal moment): such a link
compiles with a stand-in inertia and then gets the URDF's exact one written into the
compiled model (mass, centre, principal moments and axes), so M and C q̇ + G stay
Pinocchio's to round-off. Used by :meth:`~absmc.plants.mujoco.MujocoPlant.from_robot`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from absmc.errors import RobotModelError
from absmc.plants.mujoco_binding import HeldJoint, _tool
from absmc.robot import Robot

#: Smallest mass [kg] or principal inertia [kg·m²] left for MuJoCo to read from a URDF on a
#: moving link; below it (MuJoCo's own floor is 1e-15) the exact value is written after
#: compilation.
_TINY = 1e-12


def complete_urdf_model(mj, model, robot: Robot,
                        exact: dict[str, _Inertial]) -> tuple[dict[str, HeldJoint], list[str]]:
    """Make a model MuJoCo compiled from :func:`_urdf_for_mujoco`'s URDF the controller's.

    Writes the inertias MuJoCo refused to read and the controller's gravity; no damping,
    friction loss, joint limits or armature (the plant sets the model's own armature).

    Args:
        mj: The mujoco module.
        model: The compiled ``mujoco.MjModel``, changed in place.
        robot: The controller's model, loaded from a URDF.
        exact: The inertias to write, by link (:func:`_urdf_for_mujoco`'s).

    Returns:
        The joints held as the controller's model locks them, {name: HeldJoint}, and
        one-line notes on how the model was built.

    Raises:
        RobotModelError: MuJoCo's model moves a joint that the controller's has not.
    """
    extra = [model.joint(j).name for j in range(model.njnt)
             if model.joint(j).name not in robot.joint_names]
    if extra:  # a joint MuJoCo's URDF reader moves that Pinocchio's does not
        raise RobotModelError(f"MuJoCo's model of {robot.urdf.path.name} moves joint "
                              f"{extra[0]!r}, which the controller's model has not")
    for link, inertial in exact.items():
        inertial.write(mj, model, link)
    model.opt.gravity[:] = robot.model.gravity.linear
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.jnt_limited[:] = 0
    model.dof_armature[:] = 0.0
    notes = []
    if exact:
        notes.append(f"inertias MuJoCo refuses to read, written exactly after compiling: "
                     f"{', '.join(exact)}")
    held = {name: HeldJoint(np.array([math.atan2(value[1], value[0]) if len(value) == 2
                                      else value[0]]), "locked in the controller's model")
            for name, value in _held_urdf_joints(robot).items()}
    if held:
        notes.append(f"held as the controller's model locks them: {', '.join(held)}")
    return held, notes


@dataclass(frozen=True)
class _Inertial:
    """A link's inertia as the URDF gives it, to write into a compiled MuJoCo model.

    Attributes:
        mass: [kg].
        com: Centre of mass in the link frame (3,) [m].
        moments: Principal moments (3,) [kg·m²], any sign.
        axes: Principal axes as columns of a rotation (3, 3) in the link frame.
    """

    mass: float
    com: np.ndarray
    moments: np.ndarray
    axes: np.ndarray

    def write(self, mj, model, link: str) -> None:
        """Set the body of ``link`` to this inertia in a compiled model."""
        b = model.body(link).id
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, self.axes.reshape(9))
        model.body_mass[b] = self.mass
        model.body_ipos[b] = self.com
        model.body_iquat[b] = quat
        model.body_inertia[b] = self.moments


def _read_inertial(element) -> _Inertial:
    """A URDF ``<inertial>`` element (or ``None``: no mass) as an :class:`_Inertial`."""
    if element is None:
        return _Inertial(0.0, np.zeros(3), np.zeros(3), np.eye(3))
    xyz, R = _origin(element.find("origin"))
    mass_el, tensor = element.find("mass"), element.find("inertia")
    mass = float(mass_el.get("value", 0)) if mass_el is not None else 0.0
    get = (lambda k: float(tensor.get(k, 0))) if tensor is not None else (lambda k: 0.0)
    inertia = np.array([[get("ixx"), get("ixy"), get("ixz")],
                        [get("ixy"), get("iyy"), get("iyz")],
                        [get("ixz"), get("iyz"), get("izz")]])
    moments, axes = np.linalg.eigh(R @ inertia @ R.T)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    return _Inertial(mass, xyz, moments, axes)


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, rotation) of a URDF ``<origin>`` element (identity when absent)."""
    if element is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array([float(x) for x in element.get("xyz", "0 0 0").split()])
    rpy = np.array([float(x) for x in element.get("rpy", "0 0 0").split()])
    return xyz, pin.rpy.rpyToMatrix(rpy)


def _mujoco_reads(inertial: _Inertial, moving: bool, present: bool) -> bool:
    """Whether MuJoCo accepts a URDF inertia as it is (else it is written after compiling)."""
    lo, mid, hi = inertial.moments
    if moving and (inertial.mass <= _TINY or lo <= _TINY):
        return False
    if not present or not np.any(inertial.moments):
        return True
    return lo > _TINY and lo + mid >= hi * (1 + 1e-9)


def _urdf_for_mujoco(robot: Robot, payload: float) -> tuple[str, dict[str, _Inertial]]:
    """The robot's URDF as MuJoCo should compile it, and the inertias to write after.

    Visuals, collisions, limits, dynamics and mimic tags go; the joints the controller's
    model locks become fixed joints at their locked value; a payload is a massive link on a
    fixed joint at the tool.

    Raises:
        RobotModelError: A locked joint is neither revolute, continuous nor prismatic.
    """
    root = ElementTree.parse(robot.urdf.path).getroot()
    for old in root.findall("mujoco"):
        root.remove(old)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in _held_urdf_joints(robot).items():
        _fix_joint(joints[name], value, name)
    for joint in root.findall("joint"):
        for tag in ("limit", "dynamics", "mimic", "safety_controller", "calibration"):
            for child in joint.findall(tag):
                joint.remove(child)
    moving = {j.find("child").get("link") for j in root.findall("joint")
              if j.get("type") != "fixed"}
    exact = {}
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for child in link.findall(tag):
                link.remove(child)
        element = link.find("inertial")
        inertial = _read_inertial(element)
        if not _mujoco_reads(inertial, link.get("name") in moving, element is not None):
            exact[link.get("name")] = inertial
            _stand_in(link, element)
    if payload > 0:
        _add_payload_link(root, robot, payload)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", discardvisual="true", fusestatic="false",
                           inertiafromgeom="false", balanceinertia="false", angle="radian")
    return ElementTree.tostring(root, encoding="unicode"), exact


def _held_urdf_joints(robot: Robot) -> dict[str, np.ndarray]:
    """{URDF joint: its held value (Pinocchio's nq convention)}, every joint not controlled.

    The controller's locked joints at their locked values; a joint with a degree of freedom
    that its model neither controls nor lists as locked (a mimic joint removed when a
    floating base was mounted fixed) where Pinocchio's neutral configuration holds it: a
    mimic joint at its offset (its leader at 0), any other at 0.
    """
    held = {name: np.asarray(value, dtype=float) for name, value in robot.locked_joints.items()}
    for joint in robot.urdf.joints:
        if (joint.type not in ("revolute", "continuous", "prismatic")
                or joint.name in held or joint.name in robot.joint_names):
            continue
        value = joint.mimic_offset if joint.mimic is not None else 0.0
        held[joint.name] = (np.array([math.cos(value), math.sin(value)])
                            if joint.type == "continuous" else np.array([value]))
    return held


def _stand_in(link, element) -> None:
    """Give a link an inertia MuJoCo accepts (replaced by the exact one after compiling)."""
    if element is None:
        element = ElementTree.SubElement(link, "inertial")
    for child in list(element):
        if child.tag != "origin":
            element.remove(child)
    ElementTree.SubElement(element, "mass", value="1")
    ElementTree.SubElement(element, "inertia", ixx="1", iyy="1", izz="1", ixy="0", ixz="0",
                           iyz="0")


def _fix_joint(joint, value: np.ndarray, name: str) -> None:
    """Turn a URDF joint into a fixed joint at ``value`` (Pinocchio's nq convention)."""
    kind = joint.get("type")
    xyz, R = _origin(joint.find("origin"))
    axis_el = joint.find("axis")
    axis = np.array([float(x) for x in (axis_el.get("xyz", "1 0 0") if axis_el is not None
                                        else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    if kind in ("revolute", "continuous"):
        angle = math.atan2(value[1], value[0]) if kind == "continuous" else float(value[0])
        R = R @ pin.exp3(axis * angle)
    elif kind == "prismatic":
        xyz = xyz + R @ (axis * float(value[0]))
    else:
        raise RobotModelError(f"locked joint {name!r} is {kind}: a MuJoCo plant holds only "
                              "revolute, continuous and prismatic joints")
    for child in joint.findall("origin"):
        joint.remove(child)
    ElementTree.SubElement(joint, "origin", xyz=_numbers(xyz),
                           rpy=_numbers(pin.rpy.matrixToRpy(R)))
    joint.set("type", "fixed")


def _numbers(x) -> str:
    return " ".join(repr(float(c)) for c in x)


def _add_payload_link(root, robot: Robot, mass: float) -> None:
    """A point-mass link on a fixed joint at the tool of a URDF tree."""
    joint_name, point = _tool(robot)
    parent = next(j for j in root.findall("joint") if j.get("name") == joint_name)
    link = ElementTree.SubElement(root, "link", name="absmc_payload")
    inertial = ElementTree.SubElement(link, "inertial")
    ElementTree.SubElement(inertial, "mass", value=repr(mass))
    ElementTree.SubElement(inertial, "inertia", ixx="0", iyy="0", izz="0", ixy="0", ixz="0",
                           iyz="0")
    joint = ElementTree.SubElement(root, "joint", name="absmc_payload_joint", type="fixed")
    ElementTree.SubElement(joint, "parent", link=parent.find("child").get("link"))
    ElementTree.SubElement(joint, "child", link="absmc_payload")
    ElementTree.SubElement(joint, "origin", xyz=_numbers(point), rpy="0 0 0")
