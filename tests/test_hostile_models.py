"""Hostile models: size limits checked before any parser, impossible physics named.

A URDF too large is refused on its raw bytes with one line naming the limit; a model
no rigid body can be is refused with a message naming the link or joint and its fault
(not "joint … moves no mass"); the command line says it in one line and exits 2.
"""

from __future__ import annotations

import re
import resource
import time
import warnings

import pinocchio as pin
import pytest

import absmc
from absmc import urdf
from absmc.cli import main
from absmc.errors import RobotModelError
from absmc.robot import ROBOTS_DIR, Robot, load_robot
from absmc.urdf import ImpossibleInertiaWarning, read_urdf

LIMIT = '<limit lower="-3" upper="3" effort="10" velocity="3"/>'


def inertial(mass="1", ixx="0.01", iyy="0.01", izz="0.01", ixy="0", ixz="0", iyz="0"):
    return (f'<inertial><origin xyz="0.5 0 0"/><mass value="{mass}"/><inertia ixx="{ixx}" '
            f'iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/></inertial>')


def arm(l1=None, l2=None, l3=None, j2_limit=LIMIT, j2_axis="0 0 1", extra=""):
    """A 3-link arm base-j1-l1-j2-l2-j3-l3; an argument replaces one part."""
    l1, l2, l3 = (inertial() if x is None else x for x in (l1, l2, l3))
    return f"""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1">{l1}</link><link name="l2">{l2}</link><link name="l3">{l3}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/>{LIMIT}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="{j2_axis}"/>{j2_limit}</joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="1 0 0"/><axis xyz="0 1 0"/>{LIMIT}</joint>{extra}
</robot>
"""


def chain(n: int, movable: bool = True) -> str:
    """A chain of n links; revolute joints (alternating z, y), or fixed but the first."""
    parts = ['<?xml version="1.0"?>', f'<robot name="chain{n}">', '<link name="base"/>']
    for i in range(1, n + 1):
        kind = "revolute" if movable or i == 1 else "fixed"
        axis = "0 0 1" if i % 2 else "0 1 0"
        parts.append(f'<link name="l{i}">{inertial(mass="0.1", ixx="1e-4", iyy="1e-4", izz="1e-4")}'
                     f'</link><joint name="j{i}" type="{kind}"><parent link="'
                     f'{"base" if i == 1 else f"l{i - 1}"}"/><child link="l{i}"/>'
                     f'<origin xyz="0.1 0 0"/><axis xyz="{axis}"/>{LIMIT}</joint>')
    return "\n".join([*parts, "</robot>"])


def write(tmp_path, text: str, name: str = "robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def no_parsing(monkeypatch):
    """Fail the test if a parser (ElementTree, yourdfpy, Pinocchio) reads the file."""
    import xml.etree.ElementTree as ElementTree

    import yourdfpy

    def forbidden(*args, **kwargs):
        raise AssertionError("the file reached a parser")

    for owner, name in ((ElementTree, "parse"), (ElementTree, "fromstring"),
                        (yourdfpy.URDF, "load"), (pin, "buildModelFromXML"),
                        (pin, "buildModelFromUrdf")):
        monkeypatch.setattr(owner, name, forbidden)


@pytest.fixture
def no_pinocchio(monkeypatch):
    """Fail the test if Pinocchio builds a model from the file."""
    def forbidden(*args, **kwargs):
        raise AssertionError("the file reached Pinocchio")

    monkeypatch.setattr(pin, "buildModelFromXML", forbidden)
    monkeypatch.setattr(pin, "buildModelFromUrdf", forbidden)


def one_line_error(capsys, path, pattern: str) -> None:
    """``absmc info PATH`` exits 2 with one stderr line matching ``pattern``."""
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("absmc: error: ") and re.search(pattern, err), err


# ----------------------------------------------------------------------------- size
def test_5000_link_chain_is_refused_before_parsing_and_fast(tmp_path, no_parsing):
    path = write(tmp_path, chain(5000))  # Pinocchio's parser crashes (SIGSEGV) on it
    start = time.perf_counter()
    with pytest.raises(RobotModelError, match=r"5,000 <joint> tags, more than absmc's limit "
                       r"of 256 \(absmc.urdf.MAX_JOINT_TAGS\)"):
        read_urdf(path)
    assert time.perf_counter() - start < 1.0


def test_500_link_chain_is_refused(tmp_path, capsys):
    path = write(tmp_path, chain(500))  # took 55 s and 16 GB in `absmc info`
    with pytest.raises(RobotModelError, match=r"500 <joint> tags.*MAX_JOINT_TAGS"):
        load_robot(path)
    one_line_error(capsys, path, "500 <joint> tags")


def test_200_mb_comment_is_refused_by_size(tmp_path, no_parsing):
    path = tmp_path / "comment.urdf"
    with path.open("w") as f:
        f.write('<?xml version="1.0"?>\n<!--')
        block = "x" * (1 << 20)
        for _ in range(200):
            f.write(block)
        f.write("-->\n" + arm())
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    with pytest.raises(RobotModelError, match=r"209,71\d,\d+ bytes, more than absmc's limit "
                       r"of 10,000,000 \(absmc.urdf.MAX_URDF_BYTES\)"):
        read_urdf(path)
    assert time.perf_counter() - start < 1.0
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # kB on Linux
    assert grown_kb < 50 * 1024  # at most MAX_URDF_BYTES + 1 bytes read


def test_size_refusal_at_the_command_line(tmp_path, capsys):
    path = write(tmp_path, arm().replace("<robot", "<!--" + "x" * 10_000_000 + "-->\n<robot"))
    one_line_error(capsys, path, "MAX_URDF_BYTES")


def test_utf16_chain_is_counted_too(tmp_path, no_parsing):
    path = tmp_path / "utf16.urdf"
    path.write_bytes(chain(300).replace('encoding="utf-8"', "").encode("utf-16"))
    with pytest.raises(RobotModelError, match="300 <joint> tags"):
        read_urdf(path)


@pytest.mark.parametrize("text,needle", [
    (arm(l1=inertial() + '<visual><geometry><sphere radius="1"/></geometry></visual>' * 300),
     "300 <visual> tags, more than absmc's limit of 256 (absmc.urdf.MAX_VISUAL_TAGS)"),
    (arm(extra='<foo a="1"/>' * 60_000), "more than absmc's limit of 50,000 "
                                         "(absmc.urdf.MAX_XML_TAGS)"),
])
def test_tag_limits_are_checked_before_parsing(tmp_path, no_parsing, text, needle):
    with pytest.raises(RobotModelError) as info:
        read_urdf(write(tmp_path, text))
    assert needle in str(info.value)


@pytest.mark.parametrize("text,needle", [
    (arm(extra="<a>" * 40 + "</a>" * 40), "elements nested more than 32 deep "
                                          "(absmc.urdf.MAX_XML_DEPTH), at <a>"),
    (arm(extra="<a " + " ".join(f'x{i}="1"' for i in range(100)) + "/>"),
     "<a> has 100 attributes, more than absmc's limit of 32 (absmc.urdf.MAX_XML_ATTRIBUTES)"),
])
def test_xml_shape_limits_are_checked_before_yourdfpy(tmp_path, monkeypatch, text, needle):
    import yourdfpy

    monkeypatch.setattr(yourdfpy.URDF, "load", lambda *a, **k: pytest.fail("parsed"))
    with pytest.raises(RobotModelError) as info:
        read_urdf(write(tmp_path, text))
    assert needle in str(info.value)


def test_too_many_degrees_of_freedom_is_refused_before_pinocchio(tmp_path, no_pinocchio):
    with pytest.raises(RobotModelError, match=r"200 degrees of freedom, more than absmc's "
                       r"limit of 128 \(absmc.urdf.MAX_DEGREES_OF_FREEDOM\)"):
        load_robot(write(tmp_path, chain(200)))


def test_models_at_the_limits_load(tmp_path):
    assert load_robot(write(tmp_path, chain(urdf.MAX_DEGREES_OF_FREEDOM))).nv == 128
    fixed = load_robot(write(tmp_path, chain(urdf.MAX_JOINT_TAGS, movable=False), "fixed.urdf"))
    assert fixed.nv == 1


def test_example_robot_data_fits_the_limits():
    from example_robot_data.robots_loader import ROBOTS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tiago_dual = ROBOTS["tiago_dual"]()  # the largest
    data = open(tiago_dual.df_path, "rb").read()
    assert len(data) < urdf.MAX_URDF_BYTES / 40
    assert data.count(b"<joint") <= urdf.MAX_JOINT_TAGS
    assert data.count(b"<link") <= urdf.MAX_LINK_TAGS
    assert data.count(b"<visual") <= urdf.MAX_VISUAL_TAGS
    assert tiago_dual.robot.model.nv <= urdf.MAX_DEGREES_OF_FREEDOM


# ----------------------------------------------------------------------------- physics
IMPOSSIBLE = {
    "not_positive_definite": (
        arm(l2=inertial(ixy="0.1")),
        r"link 'l2': inertia is not positive semi-definite \(eigenvalues -0.09 0.01 0.11 "
        r"kg·m²\)"),
    "triangle_inequality": (
        arm(l1=inertial(izz="0.5")),
        r"link 'l1': inertia breaks the triangle inequality \(eigenvalues 0.01 \+ 0.01 < 0.5 "
        r"kg·m²\)"),
    "lower_above_upper": (
        arm(j2_limit='<limit lower="1.2" upper="0.5" effort="10" velocity="3"/>'),
        r"joint 'j2': lower limit 1.2 > upper limit 0.5"),
    "two_parents": (
        arm(extra=f'<joint name="b" type="revolute"><parent link="l1"/><child link="l3"/>'
                  f'<axis xyz="0 0 1"/>{LIMIT}</joint>'),
        r"link 'l3' has two parent joints: 'j3' and 'b'"),
    "zero_axis": (
        arm(j2_axis="0 0 0"),
        r"joint 'j2': axis 0 0 0 has no direction"),
    "negative_diagonal": (
        arm(l2=inertial(ixx="-0.01")),
        r"link 'l2': inertia ixx = -0.01 kg·m² is negative"),
    "huge_mass": (
        arm(l2=inertial(mass="1e300")),
        r"link 'l2' has mass 1e\+300 kg: not a physical mass \(a mass must be ≥ 0 and ≤ "
        r"1e\+06 kg\)"),
    "cycle": (
        arm(extra=f'<link name="c1"/><link name="c2"/><joint name="x" type="revolute"><parent '
                  f'link="c1"/><child link="c2"/><axis xyz="0 0 1"/>{LIMIT}</joint><joint '
                  f'name="y" type="revolute"><parent link="c2"/><child link="c1"/><axis '
                  f'xyz="0 0 1"/>{LIMIT}</joint>'),
        r"link 'c1' is not connected to the root link 'base': its joints form a cycle"),
    "far_origin": (
        arm().replace('<origin xyz="1 0 0"/>', '<origin xyz="1e308 0 0"/>', 1),
        r"joint 'j2': origin xyz 1e\+308 0 0 is not a physical placement"),
    "negative_friction": (
        arm(j2_limit=LIMIT + '<dynamics damping="0.1" friction="-1"/>'),
        r"joint 'j2': friction -1 is negative"),
}


@pytest.mark.parametrize("case", sorted(IMPOSSIBLE))
def test_impossible_model_is_refused_naming_element_and_fault(tmp_path, case, no_pinocchio):
    text, needle = IMPOSSIBLE[case]
    path = write(tmp_path, text)
    with pytest.raises(RobotModelError, match=needle) as info:
        load_robot(path)
    assert str(path) in str(info.value) and "moves no mass" not in str(info.value)


@pytest.mark.parametrize("case", sorted(IMPOSSIBLE))
def test_impossible_model_at_the_command_line(tmp_path, capsys, case):
    text, needle = IMPOSSIBLE[case]
    one_line_error(capsys, write(tmp_path, text), needle)


@pytest.mark.parametrize("mass", ["1 ", "1_0", "0x10", "1e400"])
def test_a_mass_urdfdom_cannot_read_is_refused(tmp_path, mass, no_pinocchio):
    # urdfdom would drop the <inertial> and build l2 massless: another model than checked
    with pytest.raises(RobotModelError, match=rf"link 'l2': <inertial> <mass> "
                       rf"value='{mass}' is not a finite number"):
        load_robot(write(tmp_path, arm(l2=inertial(mass=mass))))


def test_an_inertia_without_all_six_entries_is_refused(tmp_path, no_pinocchio):
    text = arm(l2=inertial().replace(' izz="0.01"', ""))  # yourdfpy would read izz = 1
    with pytest.raises(RobotModelError, match=r"link 'l2': its <inertial> has no inertia izz"):
        load_robot(write(tmp_path, text))


def test_a_line_break_in_an_attribute_reaches_pinocchio_as_checked(tmp_path):
    text = arm(l2=inertial().replace('<origin xyz="0.5 0 0"/>', '<origin xyz="0.5\n0 0"/>'))
    robot = load_robot(write(tmp_path, text))  # urdfdom alone would drop l2's <inertial>
    assert robot.model.inertias[2].mass == 1.0


def test_still_allowed_zero_and_missing_limits_point_masses_and_massless_tips(tmp_path):
    text = arm(j2_limit='<limit lower="-1" upper="1" effort="0" velocity="0"/>',
               l3=inertial(ixx="0", iyy="0", izz="0"))  # a point mass off j3's axis
    text = text.replace("</robot>", '<link name="tool"/><joint name="t" type="fixed">'
                        '<parent link="l3"/><child link="tool"/></joint></robot>')
    robot = load_robot(write(tmp_path, text))
    assert robot.nv == 3 and robot.effort_limit[1] == float("inf")
    assert Robot.paper().nv == 2  # point masses, massless links
    assert read_urdf(ROBOTS_DIR / "two_link_paper.urdf").robot_name == "two_link_paper"


def test_a_joint_that_moves_no_mass_keeps_its_message(tmp_path):
    with pytest.raises(RobotModelError, match=r"joint 'j3' moves no mass"):
        load_robot(write(tmp_path, arm(l3="")))


def test_shipped_models_with_impossible_inertias_load_with_a_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = absmc.load_robot("allegro_left_hand")  # its fingertips break the inequality
    said = [str(w.message) for w in caught if w.category is ImpossibleInertiaWarning]
    assert robot.nv == 16 and len(said) == 4
    assert any("link 'link_3.0': inertia breaks the triangle inequality" in m
               and m.endswith("loaded all the same (a shipped model)") for m in said)
