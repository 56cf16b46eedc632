"""Tests of absmc.urdf: reading joints, limits and mimic information with yourdfpy."""

from __future__ import annotations

import dataclasses
import math

import pytest

from absmc.errors import RobotModelError
from absmc.robot import ROBOTS_DIR
from absmc.urdf import MOVABLE_TYPES, UrdfInfo, UrdfJoint, read_urdf

INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)


def links(*names: str) -> str:
    return "".join(f'<link name="{n}">{INERTIAL}</link>' for n in names)


ALL_TYPES_URDF = f"""<?xml version="1.0"?>
<robot name="zoo">
  <link name="base"/>
  {links("l1", "l2", "l3", "l4", "l5", "finger_left", "finger_right")}
  <joint name="wheel" type="continuous">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="1.5" effort="87" velocity="2.5"/>
  </joint>
  <joint name="lift" type="prismatic">
    <parent link="l2"/><child link="l3"/><axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.4" effort="120" velocity="0.2"/>
  </joint>
  <joint name="bracket" type="fixed">
    <parent link="l3"/><child link="l4"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="l4"/><child link="l5"/><axis xyz="1 0 0"/>
    <limit effort="12" velocity="6"/>
  </joint>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="l5"/><child link="finger_left"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="l5"/><child link="finger_right"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>
</robot>
"""


def write(tmp_path, text: str, name: str = "robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def zoo(tmp_path) -> UrdfInfo:
    return read_urdf(write(tmp_path, ALL_TYPES_URDF))


def test_reads_name_path_and_joints_in_file_order(zoo, tmp_path):
    assert zoo.robot_name == "zoo"
    assert zoo.path == tmp_path / "robot.urdf"
    assert [j.name for j in zoo.joints] == [
        "wheel", "shoulder", "lift", "bracket", "wrist", "finger_left_joint",
        "finger_right_joint"]


def test_joint_types(zoo):
    types = {j.name: j.type for j in zoo.joints}
    assert types == {
        "wheel": "continuous", "shoulder": "revolute", "lift": "prismatic",
        "bracket": "fixed", "wrist": "continuous", "finger_left_joint": "prismatic",
        "finger_right_joint": "prismatic"}


def test_limits(zoo):
    shoulder = zoo.joint("shoulder")
    assert (shoulder.lower, shoulder.upper) == (-2.0, 1.5)
    assert (shoulder.velocity, shoulder.effort) == (2.5, 87.0)
    lift = zoo.joint("lift")
    assert (lift.lower, lift.upper, lift.velocity, lift.effort) == (0.0, 0.4, 0.2, 120.0)
    assert all(isinstance(x, float) for x in (lift.lower, lift.upper, lift.velocity, lift.effort))


def test_continuous_joint_without_limit_is_unbounded(zoo):
    wheel = zoo.joint("wheel")
    assert wheel.lower == -math.inf and wheel.upper == math.inf
    assert wheel.velocity is None and wheel.effort is None
    assert wheel.mimic is None


def test_continuous_joint_with_effort_only_keeps_it(zoo):
    wrist = zoo.joint("wrist")
    assert wrist.lower == -math.inf and wrist.upper == math.inf
    assert (wrist.velocity, wrist.effort) == (6.0, 12.0)


def test_fixed_joint_has_no_limits_and_is_not_movable(zoo):
    bracket = zoo.joint("bracket")
    assert not bracket.movable
    assert bracket.lower == -math.inf and bracket.upper == math.inf
    assert bracket.effort is None


def test_mimic_joint_is_not_movable(zoo):
    right = zoo.joint("finger_right_joint")
    assert right.mimic == "finger_left_joint"
    assert right.type in MOVABLE_TYPES
    assert not right.movable
    assert zoo.joint("finger_left_joint").movable
    assert [j.name for j in zoo.movable_joints] == [
        "wheel", "shoulder", "lift", "wrist", "finger_left_joint"]


def test_movable_property_by_type():
    def joint(kind, mimic=None):
        return UrdfJoint(name="j", type=kind, lower=-1.0, upper=1.0, velocity=None,
                         effort=None, mimic=mimic)

    assert set(MOVABLE_TYPES) == {"revolute", "continuous", "prismatic"}
    for kind in MOVABLE_TYPES:
        assert joint(kind).movable
        assert not joint(kind, mimic="other").movable
    for kind in ("fixed", "floating", "planar"):
        assert not joint(kind).movable


def test_joint_lookup_unknown_name(zoo):
    with pytest.raises(KeyError):
        zoo.joint("elbow")


def test_values_are_frozen(zoo):
    with pytest.raises(dataclasses.FrozenInstanceError):
        zoo.joints[0].lower = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        zoo.robot_name = "other"


def test_robot_without_name_attribute_is_refused(tmp_path):
    text = ALL_TYPES_URDF.replace('<robot name="zoo">', "<robot>")
    with pytest.raises(RobotModelError, match="malformed URDF"):
        read_urdf(write(tmp_path, text, "nameless.urdf"))


def test_non_numeric_limit_is_refused(tmp_path):
    text = ALL_TYPES_URDF.replace('velocity="2.5"', 'velocity="fast"')
    with pytest.raises(RobotModelError, match="malformed URDF.*fast"):
        read_urdf(write(tmp_path, text))


def test_accepts_str_path(tmp_path):
    path = write(tmp_path, ALL_TYPES_URDF)
    assert read_urdf(str(path)).joints == read_urdf(path).joints


def test_paper_urdf(tmp_path):
    info = read_urdf(ROBOTS_DIR / "two_link_paper.urdf")
    assert info.robot_name == "two_link_paper"
    assert [j.name for j in info.movable_joints] == ["joint1", "joint2"]
    assert info.joint("tool_joint").type == "fixed"
    for name in ("joint1", "joint2"):
        j = info.joint(name)
        assert (j.lower, j.upper, j.effort, j.velocity) == (-3.14159, 3.14159, 200.0, 10.0)


# ----------------------------------------------------------------------------- refusals
def test_only_fixed_and_mimic_joints_is_refused(tmp_path):
    text = f"""<robot name="stuck"><link name="a"/>{links("b", "c")}
      <joint name="weld" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="copy" type="revolute"><parent link="b"/><child link="c"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
        <mimic joint="weld"/></joint>
    </robot>"""
    with pytest.raises(RobotModelError, match="no movable joint"):
        read_urdf(write(tmp_path, text))


def test_missing_path(tmp_path):
    with pytest.raises(RobotModelError, match="not found"):
        read_urdf(tmp_path / "absent.urdf")


def test_directory(tmp_path):
    with pytest.raises(RobotModelError, match="not a file"):
        read_urdf(tmp_path)


@pytest.mark.parametrize("text", [
    "",
    "not xml at all",
    "<robot name='x'><link name='a'></robot>",
    ALL_TYPES_URDF[: len(ALL_TYPES_URDF) // 2],
])
def test_malformed(tmp_path, text):
    with pytest.raises(RobotModelError, match="malformed URDF"):
        read_urdf(write(tmp_path, text))


def test_robot_without_links(tmp_path):
    with pytest.raises(RobotModelError):
        read_urdf(write(tmp_path, '<robot name="ghost"></robot>'))
