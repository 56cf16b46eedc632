"""absmc.feasibility: position, velocity and torque limits along a reference, before a run."""

import struct

import numpy as np
import pytest

import absmc
from absmc.errors import ConfigurationError
from absmc.feasibility import QUANTITIES, check, feasibility_figure
from absmc.track import trajectory_setup
from absmc.trajectories import (
    JointChart,
    QuinticMove,
    RuckigMove,
    SplineReference,
    load_trajectory,
)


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


def test_violations_are_by_kind_then_in_time_order(ur5):
    q1 = ur5.q_home.copy()
    q1[0], q1[4] = 4.0, 3.0
    report = check(ur5, QuinticMove(ur5.q_home, q1, 1.0, ur5), torque_rate_limit=100.0)
    keys = [(QUANTITIES.index(v.quantity), v.time) for v in report.violations]
    assert keys == sorted(keys) and len({k for k, _ in keys}) >= 2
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


# ---------------------------------------------------------------- the run as tracked
def _timed_csv(path, robot, t, theta):
    """A positions-only trajectory file of joint coordinates theta (N, nv) at times t."""
    header = ",".join(["time", *JointChart.of(robot).names])
    np.savetxt(path, np.column_stack([t, theta]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    return path


def _moving_ends(tmp_path, ur5):
    """q = home + 0.3 sin(πt/4) on every joint over 4 s, 81 rows: it starts and ends moving."""
    t = np.linspace(0.0, 4.0, 81)
    theta = JointChart.of(ur5).angles(ur5.q_home) + 0.3 * np.sin(np.pi * t / 4)[:, None]
    return _timed_csv(tmp_path / "moving.csv", ur5, t, theta)


def test_the_default_times_run_one_period_into_the_held_end(ur5):
    report = check(ur5, shoulder_move(ur5, 0.5))
    assert len(report.t) == 1002 and report.t[-1] == pytest.approx(1.001)
    np.testing.assert_allclose(np.diff(report.t), 1e-3, rtol=1e-9)
    assert np.isinf(report.torque_rate_limit)  # not asked for: not checked


def test_the_torque_rate_is_each_periods_change_from_the_arm_at_rest(ur5, tmp_path):
    spline = load_trajectory(_moving_ends(tmp_path, ur5), ur5, bc_type="clamped", end="exact")
    report = check(ur5, spline, torque_rate_limit=1000.0)
    np.testing.assert_allclose(report.tau_rate[1:], np.diff(report.tau, axis=0) / 1e-3,
                               rtol=1e-12)
    # before it starts the spline holds its first point: the arm holds gravity there
    np.testing.assert_allclose(report.tau_rate[0],
                               (report.tau[0] - ur5.gravity(spline.q_start)) / 1e-3, rtol=1e-9)
    rate = [v for v in report.violations if v.quantity == "torque rate"]
    assert rate and rate[0].unit == "N·m/s" and abs(rate[0].needed) > 1000.0
    assert abs(rate[0].limit) == 1000.0 and report.torque_rate_peak.max() > 1e4
    assert not any(v.quantity == "torque rate" for v in check(ur5, spline).violations)
    with pytest.raises(ConfigurationError, match="torque_rate_limit"):
        check(ur5, spline, torque_rate_limit=0.0)


def test_a_file_that_must_end_exactly_is_refused_naming_its_end_velocity(ur5, tmp_path):
    path = _moving_ends(tmp_path, ur5)
    exact = trajectory_setup(ur5, load_trajectory(path, ur5, end="exact")).reference
    report = check(ur5, exact, torque_rate_limit=1000.0)
    v = report.violation
    assert (v.quantity, v.time, v.unit, v.limit) == ("end velocity", 4.0, "rad/s", 0.0)
    assert v.needed == pytest.approx(-0.3 * np.pi / 4, rel=1e-5)
    assert report.headline().startswith(f"infeasible: at t = 4.000 s joint "
                                        f"'shoulder_pan_joint' ends moving at {v.needed:.6g} "
                                        "rad/s")
    # stopped after its end (the default), the whole run is feasible: blend, file, stop
    stopped = load_trajectory(path, ur5)
    report = check(ur5, trajectory_setup(ur5, stopped).reference, torque_rate_limit=1000.0)
    assert report.ok, report.text()
    assert report.t[-1] > stopped.duration > 4.0
    assert report.torque_rate_peak.max() < 250.0  # ≈ M · 20 rad/s³ in the stop and blend


def test_a_refusal_names_the_files_own_violations_first_each_kind_once(ur5, tmp_path):
    # the elbow at 1.5 × its velocity limit from the first point; the clamped ends invent a
    # shoulder torque far over its limit (the case)
    t = np.linspace(0.0, 0.6, 31)
    theta = np.zeros((31, 6))
    theta[:, 2] = 1.5 * ur5.velocity_limit[2] * t
    path = _timed_csv(tmp_path / "elbow.csv", ur5, t, theta)
    for bc in ("clamped", "not-a-knot"):
        ref = trajectory_setup(ur5, load_trajectory(path, ur5, bc_type=bc)).reference
        report = check(ur5, ref, torque_rate_limit=1000.0)
        kinds = [v.quantity for v in report.first_of_each_kind()]
        assert kinds == [q for q in QUANTITIES if q in kinds] and len(set(kinds)) == len(kinds)
        assert report.violation.quantity in ("position", "velocity"), bc
        velocity = next(v for v in report.violations if v.quantity == "velocity")
        assert velocity.joint == "elbow_joint"
        headline = report.headline()
        assert headline.count("needs velocity") == 1 and "\n" not in headline
        assert headline.index("needs velocity") < headline.find("needs torque") or (
            "needs torque" not in headline)
        order = [QUANTITIES.index(v.quantity) for v in report.violations]
        assert order == sorted(order)
    assert "torque" in kinds or "torque rate" in kinds  # the model's faults still listed


def test_a_reference_with_nan_samples_is_never_feasible(paper):
    def q_d(t):
        return np.array([0.1 * t, np.nan if t > 0.5 else 0.0])

    ref = absmc.FunctionReference(q_d, lambda t: np.array([0.1, 0.0]), lambda t: np.zeros(2))
    report = check(paper, ref, np.linspace(0.0, 1.0, 101))
    assert not report.ok
    v = report.violation
    assert (v.joint, v.quantity) == (paper.dof_joint_names[1], "position") and np.isnan(v.needed)
    assert v.time == pytest.approx(0.51)
