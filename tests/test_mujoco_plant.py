"""The MuJoCo plant: the controller's URDF in MuJoCo equals Pinocchio's model, and users' MJCF.

Fixtures in tests/fixtures/mujoco/ are ours: arm3.urdf and MJCF variants of the same arm.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from example_robot_data.robots_loader import ROBOTS

mujoco = pytest.importorskip("mujoco")

import absmc  # noqa: E402
from absmc.disturbances import Disturbance  # noqa: E402
from absmc.metrics import rms, steady_mask  # noqa: E402
from absmc.plants.mujoco import MujocoPlant, parse_joint_map  # noqa: E402

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "mujoco"
ARM3_MAP = {"shoulder": "j1", "elbow": "j2", "wrist": "j3"}
FIXED_BASE = sorted(name for name, loader in ROBOTS.items()
                    if not loader.free_flyer and loader.urdf_filename)


@pytest.fixture(scope="module")
def robots(robot_copy):
    return {name: robot_copy(name) for name in ("paper", "ur5", "kinova")}


@pytest.fixture(scope="module")
def arm3():
    return absmc.Robot.from_urdf(FIXTURES / "arm3.urdf")


def mujoco_terms(plant, q, v):
    """MuJoCo's M (mj_mulM on unit vectors) and C q̇ + G (qfrc_bias) in the controller's order."""
    plant.reset(q, v)
    m, d = plant.model, plant.data
    M = np.zeros((m.nv, m.nv))
    unit, column = np.zeros(m.nv), np.zeros(m.nv)
    for i in range(m.nv):
        unit[:] = 0.0
        unit[i] = 1.0
        mujoco.mj_mulM(m, d, column, unit)
        M[:, i] = column
    dof = plant.dof_index
    return M[np.ix_(dof, dof)], d.qfrc_bias[dof].copy()


def worst_relative_errors(plant, robot, states=10, seed=0):
    """Largest relative errors of M and of C q̇ + G over random states (max-norm relative)."""
    rng = np.random.default_rng(seed)
    worst_M = worst_b = 0.0
    for _ in range(states):
        q = robot.integrate(robot.q_home, rng.uniform(-np.pi, np.pi, robot.nv))
        v = rng.uniform(-2.0, 2.0, robot.nv)
        M, b = mujoco_terms(plant, q, v)
        M_ref, b_ref = robot.mass_matrix(q), robot.nonlinear_effects(q, v)
        worst_M = max(worst_M, np.abs(M - M_ref).max() / np.abs(M_ref).max())
        worst_b = max(worst_b, np.abs(b - b_ref).max() / np.abs(b_ref).max())
    return worst_M, worst_b


def one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text
    return text


# ---------------------------------------------------------------------- the same URDF
@pytest.mark.parametrize("name", ["paper", "ur5", "kinova"])
def test_same_urdf_has_pinocchios_dynamics(robots, name):
    robot = robots[name]
    plant = MujocoPlant.from_robot(robot, 1e-3)
    assert plant.nq == robot.nq and plant.nv == robot.nv
    assert plant.joint_names == robot.dof_joint_names
    m = plant.model
    assert not m.jnt_limited.any() and not m.dof_damping.any() and not m.dof_frictionloss.any()
    assert not m.dof_armature.any() and m.ngeom == 0  # no contacts
    np.testing.assert_array_equal(m.opt.gravity, robot.model.gravity.linear)
    worst_M, worst_b = worst_relative_errors(plant, robot)
    assert worst_M < 1e-9 and worst_b < 1e-9


def test_kinova_continuous_joints_convert_both_ways(robots):
    robot = robots["kinova"]
    assert robot.nq > robot.nv  # continuous joints: (cos, sin) in Pinocchio, an angle in MuJoCo
    plant = MujocoPlant.from_robot(robot, 1e-3)
    q0 = robot.integrate(robot.q_home, np.full(robot.nv, 2.5))
    plant.reset(q0, np.zeros(robot.nv))
    for _ in range(50):
        plant.advance(robot.gravity(plant.q) + 1.0)
    pinocchio = absmc.plants.PinocchioPlant(robot, 1e-3)
    pinocchio.reset(q0, np.zeros(robot.nv))
    for _ in range(50):
        pinocchio.advance(robot.gravity(pinocchio.q) + 1.0)
    assert np.abs(robot.difference(pinocchio.q, plant.q)).max() < 1e-10
    model = robot.model
    for i in range(1, model.njoints):
        j = model.joints[i]
        if j.nq == 2:  # on the unit circle
            assert np.hypot(*plant.q[j.idx_q:j.idx_q + 2]) == pytest.approx(1.0, abs=1e-15)


def test_paper_point_masses_are_written_exactly(robots):
    plant = MujocoPlant.from_robot(robots["paper"], 1e-3)
    assert any("link1, link2" in note for note in plant.notes)
    m = plant.model
    for link in ("link1", "link2"):
        body = m.body(link).id
        assert m.body_mass[body] == 1.0 and not m.body_inertia[body].any()


@pytest.mark.slow
@pytest.mark.xdist_group("every_fixed_base_arm")  # each arm's URDF parsed once (conftest.py)
@pytest.mark.parametrize("name", FIXED_BASE)
def test_every_fixed_base_arm_has_pinocchios_dynamics(name, robot_copy):
    try:
        robot = robot_copy(name)
    except absmc.AbsmcError as exc:
        pytest.skip(f"absmc cannot load {name}: {exc}")
    plant = MujocoPlant.from_robot(robot, 1e-3)
    assert set(plant.held_joints) == set(robot.locked_joints)
    worst_M, worst_b = worst_relative_errors(plant, robot, states=5)
    assert worst_M < 1e-9 and worst_b < 1e-9


def test_the_sweep_is_discovered_not_hard_coded():
    assert len(FIXED_BASE) >= 20 and {"ur5", "kinova", "panda"} <= set(FIXED_BASE)


def reference_for(name, robot):
    if name == "paper":
        return absmc.paper_reference(), np.array([0.1, 0.1])
    return absmc.SinusoidReference(0.2, 0.35 * np.pi, center=robot.q_home, robot=robot), None


@pytest.mark.parametrize("name", ["paper", "ur5", "kinova"])
def test_closed_loop_agrees_with_the_pinocchio_plant(robots, name):
    robot = robots[name]
    reference, q0 = reference_for(name, robot)
    pinocchio = absmc.simulate(absmc.NDOABSMC(robot), reference, duration=2.0, q0=q0,
                               substeps=2)
    plant = MujocoPlant.from_robot(robot, 1e-3, substeps=2)
    run = absmc.simulate(absmc.NDOABSMC(robot), reference, duration=2.0, q0=q0, plant=plant)
    dq = max(np.abs(robot.difference(a, b)).max() for a, b in zip(pinocchio.q, run.q, strict=True))
    assert dq <= 1e-6


class _Spring(Disturbance):
    """A state-dependent term that is not viscous friction: evaluated per substep."""

    def __call__(self, t, q, v):
        return -2.0 * np.sin(q) - 0.3 * v * np.abs(v)


@pytest.mark.parametrize("disturbance", [absmc.paper_disturbance(0), _Spring()],
                         ids=["paper", "state"])
def test_closed_loop_agrees_with_a_disturbance(robots, disturbance):
    # friction as MuJoCo damping, the time-only part at its Simpson mean per substep, other
    # state terms at each substep's start
    robot = robots["paper"]
    reference, q0 = reference_for("paper", robot)
    pinocchio = absmc.simulate(absmc.NDOABSMC(robot), reference, duration=2.0, q0=q0,
                               substeps=2, disturbance=disturbance)
    plant = MujocoPlant.from_robot(robot, 1e-3, substeps=2, disturbance=disturbance)
    run = absmc.simulate(absmc.NDOABSMC(robot), reference, duration=2.0, q0=q0, plant=plant)
    assert np.abs(pinocchio.q - run.q).max() <= 1e-6
    np.testing.assert_allclose(run.d[0], pinocchio.d[0], rtol=0, atol=1e-15)


def test_same_urdf_payload_is_robot_with_payload(robots):
    robot = robots["ur5"]
    plant = MujocoPlant.from_robot(robot, 1e-3, payload=2.0)
    worst_M, worst_b = worst_relative_errors(plant, robot.with_payload(2.0), states=5)
    assert worst_M < 1e-9 and worst_b < 1e-9


def test_same_urdf_torque_limit(robots):
    robot = robots["ur5"]
    plant = MujocoPlant.from_robot(robot, 1e-3, torque_limit=True)
    np.testing.assert_array_equal(plant.effort_limit, robot.effort_limit)
    tau = 2 * robot.effort_limit
    np.testing.assert_array_equal(plant.saturate(tau), robot.effort_limit)
    within = 0.5 * robot.effort_limit
    assert plant.saturate(within) is within
    assert np.isinf(MujocoPlant.from_robot(robot, 1e-3).effort_limit).all()


def test_divergence_names_time_and_joint(robots):
    robot = robots["ur5"]
    plant = MujocoPlant.from_robot(robot, 1e-3)
    plant.reset(robot.q_home, np.zeros(robot.nv))
    with pytest.raises(absmc.DivergenceError, match="exceeds the bound 1000") as info:
        for _ in range(100):
            plant.advance(np.full(robot.nv, 1e4))
    assert info.value.joint in robot.dof_joint_names and info.value.time > 0
    plant = MujocoPlant.from_robot(robot, 1e-3, velocity_bound=np.inf)
    plant.reset(robot.q_home, np.zeros(robot.nv))
    with pytest.raises(absmc.DivergenceError, match="MuJoCo found"):  # it resets; we do not
        for _ in range(100):
            plant.advance(np.full(robot.nv, 1e7))


@pytest.mark.parametrize("kwargs,needle", [
    (dict(dt=0.0), "dt = 0.0"),
    (dict(substeps=0), "substeps = 0"),
    (dict(integrator="RK45"), "integrator 'RK45'"),
    (dict(payload=-1.0), "payload mass"),
    (dict(velocity_bound=float("nan")), "velocity_bound"),
])
def test_invalid_options_are_refused(robots, kwargs, needle):
    args = dict(dt=1e-3) | kwargs
    dt = args.pop("dt")
    with pytest.raises(absmc.ConfigurationError, match=needle):
        MujocoPlant.from_robot(robots["paper"], dt, **args)


def test_a_robot_without_urdf_is_refused(robots):
    bare = absmc.Robot(robots["paper"].model, name="bare")
    with pytest.raises(absmc.RobotModelError, match="not loaded from a URDF"):
        MujocoPlant.from_robot(bare, 1e-3)


def test_missing_mujoco_says_how_to_install(robots, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(absmc.ConfigurationError) as info:
        MujocoPlant.from_robot(robots["paper"], 1e-3)
    assert str(info.value) == ("MuJoCo plants need the mujoco package: "
                               "pip install 'absmc[mujoco]'")


def test_import_absmc_does_not_import_mujoco():
    code = ("import sys, absmc, absmc.plants; assert 'mujoco' not in sys.modules; "
            "absmc.plants.MujocoPlant; assert 'mujoco' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------- users' MJCF
def test_servos_are_refused_with_the_fix(arm3):
    with pytest.raises(absmc.ConfigurationError) as info:
        MujocoPlant.from_mjcf(FIXTURES / "arm3_servo.xml", arm3, 1e-3)
    text = one_line(info)
    assert "'shoulder_servo' on joint 'shoulder' is a position servo (kp=100, kv=10)" in text
    assert "replace_actuators=True (--replace-actuators)" in text


def test_replaced_servos_keep_the_mjcfs_physics(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_servo.xml", arm3, 1e-3,
                                  replace_actuators=True)
    m = plant.model
    assert m.nu == 0 and m.nsensor == 0 and m.nkey == 0
    np.testing.assert_array_equal(plant.effort_limit, [60.0, 40.0, 20.0])  # the servos' ranges
    # the plant's own, unknown to the controller
    assert (m.dof_armature == 0.05).all() and (m.dof_damping == 0.5).all()
    assert (m.dof_frictionloss == 0.1).all() and m.jnt_limited.all()
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the MJCF's
    assert plant.substeps == 4 and m.opt.timestep == pytest.approx(2.5e-4)
    assert "wrist_servo" in plant.notes[-1] and "kp=50" in plant.notes[-1]


def test_ndo_absmc_tracks_on_the_servo_stripped_arm(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_servo.xml", arm3, 1e-3,
                                  replace_actuators=True)
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, center=arm3.q_home, robot=arm3)
    run = absmc.simulate(absmc.NDOABSMC(arm3), reference, duration=10.0, plant=plant)
    steady = steady_mask(run.t)
    assert rms(run.z1[steady]).max() <= 1e-3  # through damping, friction loss and armature
    assert np.abs(run.z1[steady]).max() <= 5e-3  # friction loss's stick-slip at reversals
    assert run.torque_limit_violations == 0


def test_renamed_joints_are_refused_then_mapped(arm3):
    with pytest.raises(absmc.RobotModelError) as info:
        MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3)
    text = one_line(info)
    assert "'shoulder' is not in the MuJoCo model (its joints: j1, j2, j3)" in text
    assert "--joint-map shoulder=mjcf_name" in text
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                                  joint_map=parse_joint_map("shoulder=j1, elbow=j2,wrist=j3"))
    assert plant.mujoco_joint_names == ("j1", "j2", "j3")
    # its base is turned 90° about the vertical: the same dynamics
    worst_M, worst_b = worst_relative_errors(plant, arm3)
    assert worst_M < 1e-12 and worst_b < 1e-12


def test_motors_take_ctrl_through_their_gear(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP)
    np.testing.assert_allclose(plant.effort_limit, [10.0, 6.0, 1.0])  # gear 10 × force range
    plant.reset(arm3.q_home, np.zeros(3))
    tau = np.array([0.5, 3.0, -0.2])
    plant.advance(tau)
    np.testing.assert_allclose(plant.data.ctrl, tau / 10.0)
    np.testing.assert_allclose(plant.tau_applied, tau, rtol=1e-14)
    assert not plant.saturated
    plant.advance(np.array([0.5, 30.0, -0.2]))
    assert plant.saturated
    np.testing.assert_allclose(plant.tau_applied, [0.5, 6.0, -0.2], rtol=1e-14)


def test_force_range_clipping_counts_as_violations(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP)
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, center=arm3.q_home, robot=arm3)
    run = absmc.simulate(absmc.NDOABSMC(arm3), reference, duration=1.0, plant=plant,
                         q0=arm3.q_home + 0.5)
    assert run.torque_limit_violations > 0
    assert np.abs(run.tau).max(axis=0)[1] > 6.0
    assert np.all(np.abs(run.tau_applied) <= plant.effort_limit * (1 + 1e-12))


@pytest.mark.parametrize("text,needle", [("shoulder", "not ctrl_name=mjcf_name"),
                                         ("a=b,a=c", "twice")])
def test_joint_map_syntax(text, needle):
    with pytest.raises(absmc.ConfigurationError, match=needle):
        parse_joint_map(text)


def test_joint_map_of_an_unknown_joint_is_refused(arm3):
    with pytest.raises(absmc.ConfigurationError, match="'knee', which is not a joint"):
        MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                              joint_map={"knee": "j1"})


@pytest.mark.parametrize("fixture,needle", [
    ("arm3_missing.xml", "controlled joint 'wrist' is not in the MuJoCo model"),
    ("arm3_ball.xml", "MJCF joint 'elbow' is a ball joint but the controller's 'elbow' is "
                      "revolute"),
    ("arm3_axis.xml", "MuJoCo joint 'elbow' turns about another axis than the controller's "
                      "'elbow': (0, 0, 1) against (0, 1, 0)"),
    ("arm3_free.xml", "MJCF joint 'root' of arm3_free.xml is a free joint at the arm's root"),
])
def test_mismatched_mjcf_is_refused_in_one_line(arm3, fixture, needle):
    with pytest.raises(absmc.RobotModelError) as info:
        MujocoPlant.from_mjcf(FIXTURES / fixture, arm3, 1e-3)
    assert needle in one_line(info)


def test_free_root_mounted_fixed(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_free.xml", arm3, 1e-3, mount_fixed=True)
    assert plant.model.njnt == 3 and "free joint 'root' removed" in plant.notes[0]
    worst_M, worst_b = worst_relative_errors(plant, arm3, states=5)
    assert worst_M < 1e-12 and worst_b < 1e-12


def test_gripper_joints_are_held_and_reported(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_gripper.xml", arm3, 1e-3)
    assert set(plant.held_joints) == {"finger_left_joint", "finger_right_joint"}
    for held in plant.held_joints.values():
        assert held.value == pytest.approx([0.01])
        assert held.source == "the MJCF's reference position"
    m = plant.model
    assert (m.njnt, m.ntendon, m.neq, m.nu) == (3, 0, 0, 0)
    assert "tendon 'grip'" in plant.notes[-1] and "actuator 'gripper'" in plant.notes[-1]
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, center=arm3.q_home, robot=arm3)
    run = absmc.simulate(absmc.NDOABSMC(arm3), reference, duration=3.0, plant=plant)
    assert np.abs(run.z1[run.t > 1.5]).max() < 1e-3  # 0.1 kg of fingers it does not know of


def test_a_joint_the_controller_locks_is_held_at_its_locked_value():
    robot = absmc.Robot.from_urdf(FIXTURES / "arm3.urdf", joints=["shoulder", "elbow"],
                                  q_home=np.array([0.0, 0.0, 0.3]))
    assert robot.locked_joints.keys() == {"wrist"}
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", robot, 1e-3,
                                  joint_map=ARM3_MAP)
    assert plant.held_joints["j3"].value == pytest.approx([0.3])
    assert plant.held_joints["j3"].source == "locked in the controller's model"
    assert plant.model.nu == 2  # its motor went with it
    worst_M, worst_b = worst_relative_errors(plant, robot, states=5)
    assert worst_M < 1e-12 and worst_b < 1e-12
    same = MujocoPlant.from_robot(robot, 1e-3)  # the URDF locked as a fixed joint
    assert same.held_joints["wrist"].value == pytest.approx([0.3])
    worst_M, worst_b = worst_relative_errors(same, robot, states=5)
    assert worst_M < 1e-12 and worst_b < 1e-12


def test_mjcf_payload_sits_at_the_tool(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP,
                                  payload=1.0)
    worst_M, worst_b = worst_relative_errors(plant, arm3.with_payload(1.0), states=5)
    assert worst_M < 1e-12 and worst_b < 1e-12


def test_an_unreadable_mjcf_is_refused(arm3, tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='hinge'/></body></mujoco>")
    with pytest.raises(absmc.RobotModelError, match="MuJoCo cannot read bad.xml"):
        MujocoPlant.from_mjcf(bad, arm3, 1e-3)
    with pytest.raises(absmc.RobotModelError, match="no MJCF file"):
        MujocoPlant.from_mjcf(tmp_path / "none.xml", arm3, 1e-3)


def test_observer_error_on_a_mismatched_plant_is_measured_against_the_lumped_disturbance(
        robot_copy):
    """d_lumped for a plant without Pinocchio's dynamics: the one-step estimate from its state."""
    from absmc.track import track_setup

    repo = Path(__file__).resolve().parent.parent
    robot = robot_copy("ur5")
    setup = track_setup(robot, 0, 1.5)
    plant = MujocoPlant.from_mjcf(repo / "docs" / "examples" / "ur5_mismatched.xml", robot,
                                  1e-3, disturbance=setup.disturbance)
    res = absmc.simulate(absmc.NDOABSMC(robot), setup.reference, duration=1.5, q0=setup.q0,
                         plant=plant)
    assert res.d_lumped is not None
    late = res.t > 0.75

    def relative(target):
        return (np.sqrt(np.mean((target[late] - res.d_hat[late]) ** 2, axis=0))
                / np.sqrt(np.mean(target[late] ** 2, axis=0)))

    # the unmodelled armature, damping and friction are in d_lumped, and the NDO tracks them
    assert np.all(relative(res.d_lumped) < 0.1)
    assert relative(res.d).max() > 1.0  # against the injected d alone they look like error
