"""Tests of absmc.robot: the Pinocchio wrapper, loading, and its error paths."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

import absmc
from absmc.errors import (
    AbsmcError,
    NonFiniteError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
)
from absmc.robot import PAPER_GRAVITY, ROBOTS_DIR, Robot, load_robot, suggest_robot_names

M1 = M2 = 1.0
L1 = L2 = 1.0
G0 = 9.8

INERTIAL = (
    '<inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)

# continuous joint without <limit>, revolute with effort 0, prismatic with effort 30
THREE_JOINTS_URDF = f"""<?xml version="1.0"?>
<robot name="three">
  <link name="base"/>
  <link name="a">{INERTIAL}</link>
  <link name="b">{INERTIAL}</link>
  <link name="c">{INERTIAL}</link>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="a"/><child link="b"/><origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.2" effort="0" velocity="3"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="b"/><child link="c"/><origin xyz="1 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.25" upper="0.5" effort="30" velocity="1"/>
  </joint>
</robot>
"""

FIXED_ONLY_URDF = """<?xml version="1.0"?>
<robot name="statue">
  <link name="base"/>
  <link name="top"/>
  <joint name="weld" type="fixed"><parent link="base"/><child link="top"/></joint>
</robot>
"""


# ----------------------------------------------------------------------------- helpers
def paper_closed_form(q, v):
    """M, C, G of the paper's 2-link arm (paper §4), m1 = m2 = 1, l1 = l2 = 1, g = 9.8."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = M1 * L1**2 + M2 * (L1**2 + L2**2) + 2 * M2 * L1 * L2 * c2
    m12 = M2 * L2**2 + M2 * L1 * L2 * c2
    M = np.array([[m11, m12], [m12, M2 * L2**2]])
    h = M2 * L1 * L2 * s2
    C = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    G = np.array([
        (M1 + M2) * G0 * L1 * np.cos(q[0]) + M2 * G0 * L2 * np.cos(q[0] + q[1]),
        M2 * G0 * L2 * np.cos(q[0] + q[1]),
    ])
    return M, C, G


def random_states(robot: Robot, n: int, seed: int, vmax: float = 3.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = robot.integrate(robot.neutral(), rng.uniform(-np.pi, np.pi, robot.nv))
        yield q, rng.uniform(-vmax, vmax, robot.nv), rng.uniform(-10, 10, robot.nv)


def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def paper():
    return Robot.paper()


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


# ----------------------------------------------------------------------------- paper arm
def test_paper_arm_sizes_and_gravity(paper):
    assert (paper.nq, paper.nv) == (2, 2)
    assert paper.joint_names == ("joint1", "joint2")
    assert paper.dof_joint_names == ("joint1", "joint2")
    assert paper.gravity_magnitude == pytest.approx(PAPER_GRAVITY)
    assert PAPER_GRAVITY == G0
    np.testing.assert_array_equal(paper.model.gravity.linear, [0.0, 0.0, -9.8])


def test_shipped_urdf_is_the_repository_one():
    repo_copy = ROBOTS_DIR.parent.parent / "robots" / "two_link_paper.urdf"
    if not repo_copy.exists():
        pytest.skip("not running from a source checkout")
    assert (ROBOTS_DIR / "two_link_paper.urdf").read_text() == repo_copy.read_text()


def test_paper_arm_matches_closed_form(paper):
    rng = np.random.default_rng(20220512)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.uniform(-5.0, 5.0, 2)
        M, C, G = paper_closed_form(q, v)
        np.testing.assert_allclose(paper.mass_matrix(q), M, rtol=0, atol=1e-9)
        np.testing.assert_allclose(paper.coriolis_matrix(q, v), C, rtol=0, atol=1e-9)
        np.testing.assert_allclose(paper.gravity(q), G, rtol=0, atol=1e-9)
        np.testing.assert_allclose(paper.nonlinear_effects(q, v), C @ v + G, rtol=0, atol=1e-9)


def test_paper_arm_gravity_at_known_poses(paper):
    # arm horizontal: both masses at full lever arm; arm vertical: no gravity torque
    np.testing.assert_allclose(paper.gravity(np.zeros(2)), [3 * 9.8, 9.8], atol=1e-12)
    np.testing.assert_allclose(paper.gravity(np.array([np.pi / 2, 0.0])), [0.0, 0.0],
                               atol=1e-12)


def test_dynamics_terms_are_consistent(paper):
    rng = np.random.default_rng(1)
    q, v = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    terms = paper.dynamics(q, v)
    M, C, G = paper_closed_form(q, v)
    np.testing.assert_allclose(terms.M, M, atol=1e-9)
    np.testing.assert_allclose(terms.C, C, atol=1e-9)
    np.testing.assert_allclose(terms.G, G, atol=1e-9)
    np.testing.assert_allclose(terms.nle, paper.nonlinear_effects(q, v), atol=1e-9)
    np.testing.assert_allclose(terms.Minv @ terms.M, np.eye(2), atol=1e-9)


# ----------------------------------------------------------------------------- properties
@pytest.mark.parametrize("name", ["paper", "ur5"])
def test_nle_mass_inverse_symmetry_and_forward_dynamics(name, paper, ur5):
    robot = {"paper": paper, "ur5": ur5}[name]
    for q, v, tau in random_states(robot, 25, seed=7):
        M = robot.mass_matrix(q)
        Minv = robot.inverse_mass_matrix(q)
        C = robot.coriolis_matrix(q, v)
        G = robot.gravity(q)
        np.testing.assert_array_equal(M, M.T)
        np.testing.assert_array_equal(Minv, Minv.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        np.testing.assert_allclose(Minv @ M, np.eye(robot.nv), atol=1e-9)
        np.testing.assert_allclose(robot.nonlinear_effects(q, v), C @ v + G, atol=1e-9)
        a = robot.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(M @ a + C @ v + G, tau, atol=1e-8)
        np.testing.assert_allclose(a, Minv @ (tau - C @ v - G), atol=1e-8)


def test_mass_matrix_derivative_is_c_plus_ct_on_ur5(ur5):
    h = 1e-6
    for q, v, _ in random_states(ur5, 20, seed=11, vmax=2.0):
        M_plus = ur5.mass_matrix(ur5.integrate(q, h * v))
        M_minus = ur5.mass_matrix(ur5.integrate(q, -h * v))
        Mdot = (M_plus - M_minus) / (2 * h)
        C = ur5.coriolis_matrix(q, v)
        np.testing.assert_allclose(Mdot, C + C.T, rtol=0, atol=1e-6)
        # and not trivially: the UR5's M does change along the motion
        assert np.abs(Mdot).max() > 1e-3


def test_results_are_copies_not_views_of_pinocchio_data(paper):
    q1, q2 = np.array([0.1, 0.2]), np.array([-0.7, 1.1])
    v = np.array([0.3, -0.4])
    G1, C1, n1 = paper.gravity(q1), paper.coriolis_matrix(q1, v), paper.nonlinear_effects(q1, v)
    G1c, C1c, n1c = G1.copy(), C1.copy(), n1.copy()
    paper.gravity(q2)
    paper.coriolis_matrix(q2, -v)
    paper.nonlinear_effects(q2, -v)
    np.testing.assert_array_equal(G1, G1c)
    np.testing.assert_array_equal(C1, C1c)
    np.testing.assert_array_equal(n1, n1c)


def test_deprecated_data_views_still_fill_in_place(ur5):
    with pytest.warns(DeprecationWarning, match="dynamics_views"):
        M, C, G = ur5.dynamics_views()
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, v = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
        with pytest.warns(DeprecationWarning, match="update_dynamics"):
            ur5.update_dynamics(q, v)
        np.testing.assert_allclose(np.triu(M), np.triu(ur5.mass_matrix(q)), atol=1e-12)
        np.testing.assert_allclose(C, ur5.coriolis_matrix(q, v), atol=1e-12)
        np.testing.assert_allclose(G, ur5.gravity(q), atol=1e-12)


def test_copy_is_independent(paper):
    other = paper.copy()
    assert other.model is not paper.model and other.data is not paper.data
    assert other.joint_names == paper.joint_names and other.name == paper.name
    q = np.array([0.4, -0.3])
    np.testing.assert_allclose(other.mass_matrix(q), paper.mass_matrix(q))
    other.model.gravity.linear = np.zeros(3)
    assert paper.gravity_magnitude == pytest.approx(9.8)


def test_robot_copies_the_model_it_is_given(paper):
    model = paper.model.copy()
    robot = Robot(model, name="mine")
    model.gravity.linear = np.zeros(3)
    assert robot.gravity_magnitude == pytest.approx(9.8)


# ----------------------------------------------------------------------------- loading
def test_load_robot_paper():
    robot = load_robot("paper")
    assert robot.name == "paper"
    assert (robot.nq, robot.nv) == (2, 2)
    assert robot.gravity_magnitude == pytest.approx(9.8)
    np.testing.assert_array_equal(robot.effort_limit, [200.0, 200.0])
    np.testing.assert_allclose(robot.lower_position_limit, [-3.14159, -3.14159])
    np.testing.assert_allclose(robot.upper_position_limit, [3.14159, 3.14159])
    np.testing.assert_allclose(robot.velocity_limit, [10.0, 10.0])
    assert load_robot(robot) is robot


UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")


def test_load_robot_ur5(ur5):
    assert ur5.name == "ur5"
    assert (ur5.nq, ur5.nv) == (6, 6)
    assert ur5.joint_names == UR5_JOINTS
    assert ur5.dof_joint_names == UR5_JOINTS
    assert ur5.q_home.shape == (6,)
    assert np.all(np.isfinite(ur5.effort_limit)) and np.all(ur5.effort_limit > 0)
    assert ur5.gravity_magnitude == pytest.approx(9.81)
    assert ur5.urdf is not None
    assert [j.name for j in ur5.urdf.movable_joints] == list(UR5_JOINTS)


def test_from_example_robot_data_matches_load_robot(ur5):
    direct = Robot.from_example_robot_data("ur5")
    assert direct.joint_names == ur5.joint_names
    q = np.random.default_rng(3).uniform(-1, 1, 6)
    np.testing.assert_allclose(direct.mass_matrix(q), ur5.mass_matrix(q), atol=1e-12)
    np.testing.assert_array_equal(direct.effort_limit, ur5.effort_limit)


def test_load_robot_from_path(tmp_path):
    path = write(tmp_path, "three.urdf", THREE_JOINTS_URDF)
    for spec in (path, str(path)):
        robot = load_robot(spec)
        assert robot.name == "three"
        assert robot.joint_names == ("spin", "elbow", "slide")
        assert (robot.nq, robot.nv) == (4, 3)  # the continuous joint is (cos, sin)
        assert robot.dof_joint_names == ("spin", "elbow", "slide")
        assert robot.gravity_magnitude == pytest.approx(9.81)


def test_from_urdf_name_and_gravity(tmp_path):
    path = write(tmp_path, "three.urdf", THREE_JOINTS_URDF)
    robot = Robot.from_urdf(path, name="custom", gravity=3.5)
    assert robot.name == "custom"
    np.testing.assert_allclose(robot.model.gravity.linear, [0.0, 0.0, -3.5])


def test_limits_from_inline_urdf(tmp_path):
    robot = load_robot(write(tmp_path, "three.urdf", THREE_JOINTS_URDF))
    # spin: no <limit> -> inf; elbow: effort 0 -> inf; slide: 30 N
    np.testing.assert_array_equal(robot.effort_limit, [np.inf, np.inf, 30.0])
    assert robot.velocity_limit[1:].tolist() == [3.0, 1.0]
    # position limits are per configuration coordinate: spin has two (cos, sin)
    np.testing.assert_allclose(robot.lower_position_limit[2:], [-1.5, -0.25])
    np.testing.assert_allclose(robot.upper_position_limit[2:], [1.2, 0.5])
    # the accessors hand out copies
    robot.effort_limit[2] = 1.0
    robot.lower_position_limit[2] = 0.0
    assert robot.effort_limit[2] == 30.0
    assert robot.lower_position_limit[2] == pytest.approx(-1.5)


def test_difference_is_pin_difference(tmp_path, paper):
    q0, q1 = np.array([0.3, -0.2]), np.array([-0.1, 0.5])
    np.testing.assert_allclose(paper.difference(q0, q1), q1 - q0)  # q1 ⊖ q0, not q0 ⊖ q1
    robot = load_robot(write(tmp_path, "three.urdf", THREE_JOINTS_URDF))
    rng = np.random.default_rng(5)
    for _ in range(10):
        a = robot.integrate(robot.neutral(), rng.uniform(-3, 3, robot.nv))
        b = robot.integrate(robot.neutral(), rng.uniform(-3, 3, robot.nv))
        d = robot.difference(a, b)
        assert d.shape == (robot.nv,)
        np.testing.assert_allclose(d, pin.difference(robot.model, a, b))
        np.testing.assert_allclose(robot.integrate(a, d), b, atol=1e-12)
    # across ±π the continuous joint takes the short way round
    a = robot.integrate(robot.neutral(), np.array([np.pi - 0.1, 0.0, 0.0]))
    b = robot.integrate(robot.neutral(), np.array([-np.pi + 0.1, 0.0, 0.0]))
    np.testing.assert_allclose(robot.difference(a, b), [0.2, 0.0, 0.0], atol=1e-12)


def test_neutral_and_q_home(tmp_path):
    robot = load_robot(write(tmp_path, "three.urdf", THREE_JOINTS_URDF))
    np.testing.assert_array_equal(robot.neutral(), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(robot.q_home, robot.neutral())


# ----------------------------------------------------------------------------- errors
def test_unknown_robot_name_suggests():
    with pytest.raises(UnknownRobotError) as info:
        load_robot("ur55")
    err = info.value
    assert isinstance(err, RobotModelError) and isinstance(err, AbsmcError)
    assert err.name == "ur55"
    assert "ur5" in err.suggestions
    assert "ur5" in str(err) and "ur55" in str(err)
    assert "ur5" in suggest_robot_names("ur55")
    assert "paper" in suggest_robot_names("papr")


def test_unknown_robot_without_suggestion():
    with pytest.raises(UnknownRobotError) as info:
        Robot.from_example_robot_data("qqqqqqqqqqqq")
    assert info.value.suggestions == []
    assert "did you mean" not in str(info.value)


def test_floating_base_robot_is_refused():
    with pytest.raises(RobotModelError, match="floating base") as info:
        load_robot("go1")
    assert not isinstance(info.value, UnknownRobotError)


def test_missing_file(tmp_path):
    with pytest.raises(RobotModelError, match="not found"):
        load_robot(tmp_path / "nowhere.urdf")


def test_directory_is_not_a_urdf(tmp_path):
    folder = tmp_path / "arm.urdf"
    folder.mkdir()
    with pytest.raises(RobotModelError, match="not a file"):
        load_robot(folder)
    with pytest.raises(RobotModelError, match="not a file"):
        load_robot(str(tmp_path) + "/")


def test_unreadable_file(tmp_path):
    path = write(tmp_path, "secret.urdf", THREE_JOINTS_URDF)
    path.chmod(0)
    try:
        try:
            path.open("rb").close()
        except PermissionError:
            pass
        else:  # root reads anything: the chmod does not bite (os.geteuid() == 0)
            pytest.skip(f"file stays readable with chmod 000 (euid {os.geteuid()})")
        with pytest.raises(RobotModelError, match="cannot read"):
            load_robot(path)
    finally:
        path.chmod(0o644)


def test_unreadable_file_even_as_root(tmp_path, monkeypatch):
    path = write(tmp_path, "secret.urdf", THREE_JOINTS_URDF)
    real_open = type(path).open

    def deny(self, *args, **kwargs):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(type(path), "open", deny)
    with pytest.raises(RobotModelError, match="cannot read .*Permission denied"):
        load_robot(path)


@pytest.mark.parametrize("text", [
    "",
    "this is plain text, not XML",
    "{\"robot\": \"json\"}",
    "\x00\x01\x02binary",
])
def test_not_xml(tmp_path, text):
    with pytest.raises(RobotModelError, match="malformed URDF"):
        load_robot(write(tmp_path, "junk.urdf", text))


@pytest.mark.parametrize("text", [
    THREE_JOINTS_URDF.replace("</robot>", ""),                      # truncated
    THREE_JOINTS_URDF.replace("</joint>", "</joynt>", 1),            # mismatched tag
    THREE_JOINTS_URDF.replace('name="elbow"', 'name="elbow'),        # unclosed quote
])
def test_malformed_xml(tmp_path, text):
    with pytest.raises(RobotModelError, match="malformed URDF .*not well-formed XML"):
        load_robot(write(tmp_path, "broken.urdf", text))


def test_xml_that_is_not_a_robot(tmp_path):
    with pytest.raises(RobotModelError):
        load_robot(write(tmp_path, "empty_robot.urdf", '<robot name="nothing"/>'))


def test_only_fixed_joints(tmp_path):
    with pytest.raises(RobotModelError, match="no movable joint"):
        load_robot(write(tmp_path, "statue.urdf", FIXED_ONLY_URDF))


def test_limit_without_effort_builds_with_no_effort_limit(tmp_path):
    # urdfdom refuses a <limit> without effort; absmc fills it in as "no limit" (docs/design.md §7)
    text = THREE_JOINTS_URDF.replace('effort="30" ', "")
    robot = load_robot(write(tmp_path, "no_effort.urdf", text))
    assert np.isinf(robot.effort_limit).any()


def test_model_without_dof_is_refused():
    with pytest.raises(RobotModelError, match="no movable joint"):
        Robot(pin.Model(), name="empty")


# ----------------------------------------------------------------------------- validation
def test_check_q_and_check_v_accept_and_convert(paper, tmp_path):
    q = paper.check_q([0, 1])
    assert q.dtype == float and q.shape == (2,)
    robot = load_robot(write(tmp_path, "three.urdf", THREE_JOINTS_URDF))
    assert robot.check_q(robot.neutral()).shape == (4,)
    assert robot.check_v((1, 2, 3)).shape == (3,)


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], [1.0], [[1.0, 2.0]], 0.5, "ab", None,
                                 {"q": 1}])
def test_check_shape_errors(paper, bad):
    with pytest.raises(ShapeError):
        paper.check_q(bad)
    with pytest.raises(ShapeError):
        paper.check_v(bad)


def test_shape_error_names_sizes(paper, tmp_path):
    robot = load_robot(write(tmp_path, "three.urdf", THREE_JOINTS_URDF))
    with pytest.raises(ShapeError, match=r"q0\.shape=\(3,\).*nq=4"):
        robot.check_q(np.zeros(3), "q0")
    with pytest.raises(ShapeError, match=r"v\.shape=\(4,\).*nv=3"):
        robot.check_v(np.zeros(4))


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_check_non_finite(paper, bad):
    with pytest.raises(NonFiniteError, match="finite"):
        paper.check_q(bad)
    with pytest.raises(NonFiniteError, match="finite"):
        paper.check_v(bad, "v_d")
    assert issubclass(NonFiniteError, AbsmcError)


def test_repr_names_the_robot(paper):
    text = repr(paper)
    assert "paper" in text and "nv=2" in text and "joint2" in text


def test_load_robot_is_exported():
    assert absmc.load_robot is load_robot and absmc.Robot is Robot
