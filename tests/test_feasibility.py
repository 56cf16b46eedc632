"""absmc.feasibility: position, velocity and torque limits along a reference, before a run."""

import struct

import numpy as np
import pytest

import absmc
from absmc.errors import ConfigurationError
from absmc.feasibility import check, feasibility_figure
from absmc.trajectories import JointChart, QuinticMove, RuckigMove, SplineReference


def shoulder_move(ur5, speed_factor: float) -> QuinticMove:
    """A 1 s quintic move of the shoulder pan whose peak speed is ``speed_factor`` × its limit."""
    q1 = ur5.q_home.copy()
    q1[0] += speed_factor * ur5.velocity_limit[0] / 1.875  # peak q̇ = 1.875 Δ / T
    return QuinticMove(ur5.q_home, q1, 1.0, ur5)


def test_a_move_at_twice_the_shoulders_velocity_limit_is_caught(ur5):
    report = check(ur5, shoulder_move(ur5, 2.0))
    assert not report.ok
    v = report.violation
    assert (v.joint, v.quantity, v.unit) == ("shoulder_pan_joint", "velocity", "rad/s")
    assert v.limit == ur5.velocity_limit[0] and v.needed > v.limit
    # the first sample over the limit: the one before is within it
    k = int(np.flatnonzero(report.t == v.time)[0])
    assert abs(report.v[k - 1, 0]) <= v.limit < abs(report.v[k, 0]) == v.needed
    assert report.velocity_peak[0] == pytest.approx(2 * ur5.velocity_limit[0], rel=1e-6)
    assert report.velocity_margin[0] == pytest.approx(-ur5.velocity_limit[0], rel=1e-5)
    first = report.text().splitlines()[0]
    assert first == (f"infeasible: at t = {v.time:.3f} s joint 'shoulder_pan_joint' needs "
                     f"velocity {v.needed:.6g} rad/s, limit 3.15 rad/s")
    assert check(ur5, shoulder_move(ur5, 0.9)).text().splitlines()[0] == "feasible"


def test_a_payload_too_heavy_for_the_ur5_is_caught(ur5):
    hold = QuinticMove(ur5.q_home, ur5.q_home, 1.0, ur5)
    assert check(ur5, hold, payload=5.0).ok
    report = check(ur5, hold, payload=50.0)
    assert not report.ok
    v = report.violation
    assert (v.time, v.joint, v.quantity, v.unit) == (0.0, "shoulder_lift_joint", "torque", "N·m")
    assert abs(v.needed) > ur5.effort_limit[1] == abs(v.limit)
    text = report.text()
    assert "shoulder_lift_joint" in text.splitlines()[0] and "torque" in text.splitlines()[0]
    assert "payload 50 kg" in text
    # at rest the torque needed is the loaded arm's gravity
    np.testing.assert_allclose(report.tau[0], ur5.with_payload(50.0).gravity(ur5.q_home),
                               atol=1e-9)
    assert {x.joint for x in report.violations} == {"shoulder_lift_joint", "elbow_joint"}


def test_the_torque_is_the_models_inverse_dynamics(paper):
    move = QuinticMove([0.0, 0.0], [0.8, -0.5], 1.0, paper)
    t = np.array([0.0, 0.3, 0.7])
    report = check(paper, move, t)
    for k in range(3):
        q, v, a = move(t[k])
        want = (paper.mass_matrix(q) @ a + paper.coriolis_matrix(q, v) @ v + paper.gravity(q))
        np.testing.assert_allclose(report.tau[k], want, atol=1e-10)


def test_a_position_outside_the_limits_is_caught(ur5):
    points = np.zeros((3, 6))
    points[1:, 2] = 3.0  # the elbow's limit is π; the spline overshoots between waypoints
    report = check(ur5, SplineReference([0.0, 2.0, 4.0], points, ur5))
    v = report.violation
    assert (v.joint, v.quantity, v.limit) == ("elbow_joint", "position",
                                              ur5.upper_position_limit[2])
    assert v.needed > np.pi and report.position_margin[2] < 0
    assert report.position_max[2] > 3.3
    assert check(ur5, QuinticMove(points[0], points[1], 2.0, ur5)).ok


def test_continuous_joints_have_no_position_limit(kinova):
    chart = JointChart.of(kinova)
    theta = chart.angles(kinova.q_home)
    theta[2] = 3.0  # inside joint 3's limits (the SRDF home is not)
    a, b = theta.copy(), theta.copy()
    a[0], b[0] = 3.0, -3.0
    move = RuckigMove(np.stack([chart.configs(a), chart.configs(b)]), kinova,
                      max_acceleration=1.0, max_jerk=5.0)
    report = check(kinova, move)
    assert report.ok, report.text()
    assert np.isinf(report.lower[0]) and np.isinf(report.position_margin[0])
    assert report.theta[-1, 0] - report.theta[0, 0] == pytest.approx(2 * np.pi - 6.0)
    bad = check(kinova, QuinticMove(kinova.q_home, kinova.q_home, 1.0, kinova))
    assert (bad.violation.joint, bad.violation.quantity) == ("j2s6s200_joint_3", "position")


def test_violations_are_in_time_order(ur5):
    q1 = ur5.q_home.copy()
    q1[0], q1[4] = 4.0, 3.0
    report = check(ur5, QuinticMove(ur5.q_home, q1, 1.0, ur5))
    times = [v.time for v in report.violations]
    assert times == sorted(times) and len(report.violations) >= 2
    assert report.violation == report.violations[0]


def test_the_figure_is_written_on_a_grid_of_at_most_three_columns(ur5, tmp_path):
    report = check(ur5, shoulder_move(ur5, 2.0))
    path = feasibility_figure(report, tmp_path / "feasibility.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    # three 5-inch columns at 110 dpi; two rows of 7.5-inch blocks for six joints
    assert (width, height) == (3 * 5 * 110, 2 * 7.5 * 110)


def test_check_needs_times_for_a_reference_that_never_ends(paper):
    sinusoid = absmc.SinusoidReference([0.1, 0.1], 1.0)
    with pytest.raises(ConfigurationError, match="give the times"):
        check(paper, sinusoid)
    assert check(paper, sinusoid, np.linspace(0, 2, 201)).ok
    with pytest.raises(ConfigurationError, match="payload"):
        check(paper, sinusoid, np.linspace(0, 2, 201), payload=-1.0)
