"""A sweep's trials run on the robot the command named: its --joints and --mount-fixed."""

import math

from absmc.montecarlo import MonteCarloConfig, _robot, run_trial


def test_trials_control_the_joints_the_sweep_was_given():
    joints = ("shoulder_lift_joint", "elbow_joint")
    config = MonteCarloConfig(robot="ur5", trials=1, duration=0.2, joints=joints)
    robot = _robot(config)
    assert robot.dof_joint_names == joints
    assert _robot(MonteCarloConfig(robot="ur5", trials=1)).nv == 6
    rows = run_trial(config, 0)
    assert [r["diverged"] for r in rows] == [False, False]
    assert all(math.isfinite(r["rms_error_rad"]) for r in rows)


def test_mount_fixed_reaches_the_trials():
    config = MonteCarloConfig(robot="solo12", trials=1, mount_fixed=True)
    robot = _robot(config)
    assert robot.nq == robot.nv == 12  # the free flyer fixed: only the legs' joints
