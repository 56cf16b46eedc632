"""Any-URDF handling: continuous joints (nq ≠ nv), locked fingers, mimic joints, missing
effort limits and meshes, floating bases (docs/design.md §7)."""

import warnings

import numpy as np
import pytest

import absmc
from absmc.robot import MissingMeshWarning

INERTIA = '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'


def _link(name, mass=1.0, extra=""):
    return (f'<link name="{name}"><inertial><origin xyz="0.2 0 0"/><mass value="{mass}"/>'
            f'{INERTIA}</inertial>{extra}</link>')


def _joint(name, kind, parent, child, limit='<limit lower="-2" upper="2" effort="50" '
           'velocity="3"/>', axis="0 1 0", extra=""):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0.4 0 0"/><axis xyz="{axis}"/>{limit}{extra}</joint>')


def _write(tmp_path, body, name="arm"):
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="{name}"><link name="base"/>{body}</robot>')
    return path


@pytest.fixture
def continuous_arm(tmp_path):
    body = (_joint("j1", "continuous", "base", "l1", limit="") + _link("l1")
            + _joint("j2", "revolute", "l1", "l2") + _link("l2"))
    return absmc.Robot.from_urdf(_write(tmp_path, body))


@pytest.fixture
def gripper_arm(tmp_path):
    mimic = '<mimic joint="left_finger_joint" multiplier="-1" offset="0.01"/>'
    flim = '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
    body = (_joint("shoulder", "revolute", "base", "l1") + _link("l1")
            + _joint("elbow", "revolute", "l1", "l2") + _link("l2")
            + _joint("left_finger_joint", "prismatic", "l2", "f1", limit=flim) + _link("f1", 0.1)
            + _joint("right_finger_joint", "prismatic", "l2", "f2", limit=flim, extra=mimic)
            + _link("f2", 0.1))
    return _write(tmp_path, body, "gripper_arm")


# ------------------------------------------------------------------ nq ≠ nv
def test_continuous_joint_has_two_coordinates_and_one_velocity(continuous_arm):
    assert (continuous_arm.nq, continuous_arm.nv) == (3, 2)
    assert continuous_arm.dof_joint_names == ("j1", "j2")


def test_error_goes_through_the_manifold_not_q_minus_qd(continuous_arm):
    r = continuous_arm
    q_d = r.integrate(r.neutral(), np.array([np.pi - 0.05, 0.0]))
    q = r.integrate(r.neutral(), np.array([-np.pi + 0.05, 0.0]))  # 0.1 rad across ±π
    ctrl = absmc.NDOABSMC(r)
    ctrl.reset(q)
    ctrl(q, np.zeros(2), q_d, np.zeros(2), np.zeros(2))
    g = ctrl.gains
    # s = ż1 + (c1 + k1) z1 with z1 = +0.1 on joint 1 (not 2π − 0.1)
    assert ctrl.s[0] == pytest.approx((g.c1 + g.k1) * 0.1, rel=1e-6)
    np.testing.assert_allclose(r.difference(q_d, q), [0.1, 0.0], atol=1e-12)


def test_controller_refuses_a_velocity_sized_configuration(continuous_arm):
    ctrl = absmc.NDOABSMC(continuous_arm)
    with pytest.raises(absmc.ShapeError, match="nq=3"):
        ctrl.reset(np.zeros(2))


def test_simulation_on_a_continuous_joint_tracks_and_stays_on_the_circle(continuous_arm):
    r = continuous_arm
    ref = absmc.SinusoidReference(0.2, 1.1, robot=r)
    res = absmc.simulate(absmc.NDOABSMC(r), ref, duration=1.0,
                         q0=r.integrate(ref(0)[0], np.array([0.1, 0.1])))
    np.testing.assert_allclose(res.q[:, 0] ** 2 + res.q[:, 1] ** 2, 1.0, atol=1e-9)
    assert np.abs(res.z1[-1]).max() < 5e-3


# ------------------------------------------------------------------ locked joints
def test_fingers_and_mimic_joints_are_locked_by_default(gripper_arm):
    r = absmc.Robot.from_urdf(gripper_arm)
    assert r.joint_names == ("shoulder", "elbow")
    assert set(r.locked_joints) == {"left_finger_joint", "right_finger_joint"}
    # the mimic follower is held where its leader's locked position puts it
    assert r.locked_joints["right_finger_joint"][0] == pytest.approx(
        -1 * r.locked_joints["left_finger_joint"][0] + 0.01)


def test_all_controls_fingers_but_never_a_mimic_joint(gripper_arm):
    r = absmc.Robot.from_urdf(gripper_arm, joints="all")
    assert r.joint_names == ("shoulder", "elbow", "left_finger_joint")
    with pytest.raises(absmc.RobotModelError, match="mimics"):
        absmc.Robot.from_urdf(gripper_arm, joints=["shoulder", "right_finger_joint"])


def test_explicit_joint_list_and_unknown_names(gripper_arm):
    r = absmc.Robot.from_urdf(gripper_arm, joints=["elbow"])
    assert r.joint_names == ("elbow",) and r.nv == 1
    with pytest.raises(absmc.RobotModelError, match="shoulder, elbow"):
        absmc.Robot.from_urdf(gripper_arm, joints=["wrist"])
    with pytest.raises(absmc.RobotModelError, match="no joint left"):
        absmc.Robot.from_urdf(gripper_arm, joints=[])


def test_locked_fingers_change_the_arms_inertia_as_rigid_bodies(gripper_arm):
    locked = absmc.Robot.from_urdf(gripper_arm)
    full = absmc.Robot.from_urdf(gripper_arm, joints="all")
    q_full = np.array([0.3, -0.4, locked.locked_joints["left_finger_joint"][0]])
    M_full = full.mass_matrix(q_full)
    # locking = the arm block of the full inertia (the mimic finger is rigid in both)
    np.testing.assert_allclose(locked.mass_matrix(np.array([0.3, -0.4])), M_full[:2, :2],
                               atol=1e-12)


def test_panda_fingers_locked_and_ur5_untouched():
    panda = absmc.load_robot("panda")
    assert panda.nv == 7 and all("finger" in n for n in panda.locked_joints)
    assert absmc.load_robot("ur5").locked_joints == {}


# ------------------------------------------------------------------ limits and meshes
def test_missing_or_zero_effort_means_no_limit(tmp_path):
    body = (_joint("a", "revolute", "base", "l1", limit='<limit lower="-1" upper="1" '
                   'velocity="1"/>') + _link("l1")
            + _joint("b", "revolute", "l1", "l2", limit='<limit lower="-1" upper="1" '
                     'effort="0" velocity="1"/>') + _link("l2")
            + _joint("c", "revolute", "l2", "l3") + _link("l3"))
    r = absmc.Robot.from_urdf(_write(tmp_path, body))
    np.testing.assert_array_equal(r.effort_limit, [np.inf, np.inf, 50.0])


def test_missing_meshes_warn_once_and_the_controller_still_runs(tmp_path):
    vis = '<visual><geometry><mesh filename="package://nowhere/arm.stl"/></geometry></visual>'
    body = _joint("a", "revolute", "base", "l1") + _link("l1", extra=vis)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = absmc.Robot.from_urdf(_write(tmp_path, body))
    mesh = [w for w in caught if issubclass(w.category, MissingMeshWarning)]
    assert len(mesh) == 1 and "viewer" in str(mesh[0].message)
    assert r.visual_model is None
    res = absmc.simulate(absmc.NDOABSMC(r), absmc.SinusoidReference([0.2], 1.1), duration=0.2)
    assert np.all(np.isfinite(res.tau))


def test_floating_base_refused_with_the_fix_or_mounted_fixed():
    with pytest.raises(absmc.RobotModelError, match="mount_fixed=True"):
        absmc.load_robot("go1")
    go1 = absmc.load_robot("go1", mount_fixed=True)
    assert go1.nq == go1.nv == 12


# ------------------------------------------------------------------ default gains
@pytest.mark.parametrize("name", ["paper", "ur5", "kinova", "panda"])
def test_default_gains_rule(name):
    robot = absmc.load_robot(name)
    g = absmc.Gains.for_robot(robot)
    M = robot.mass_matrix(robot.q_home)
    Minv = np.linalg.inv(M)
    rates = np.sqrt(np.linalg.eigvalsh(Minv @ np.diag(g.eta) @ Minv))
    assert rates.max() == pytest.approx(3.0, rel=1e-9)  # the fastest adaptive mode: ω_η
    assert g.eps == pytest.approx(20.0 * np.linalg.eigvalsh(M)[-1])
    assert (g.c1, g.k1, g.gamma, g.delta, g.rho) == (4.0, 6.0, 8.0, 1.0, 0.8)
    assert absmc.Gains.for_robot(robot, eps=5.0).eps == 5.0


def test_gains_parse():
    g = absmc.Gains.parse("c1=3, eta=1:2", absmc.Gains.paper())
    assert g.c1 == 3.0 and g.eta == (1.0, 2.0)
    with pytest.raises(absmc.GainsError, match="name=value"):
        absmc.Gains.parse("zeta=1", absmc.Gains.paper())
    with pytest.raises(absmc.GainsError, match="not a number"):
        absmc.Gains.parse("c1=x", absmc.Gains.paper())
    with pytest.raises(absmc.GainsError, match="> 0"):
        absmc.Gains.parse("c1=-1", absmc.Gains.paper())
