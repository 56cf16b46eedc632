"""absmc.trajectories: quintic and ruckig moves, splines, files, joining, closed loop."""

import re
from types import SimpleNamespace

import numpy as np
import pytest

import absmc
from absmc.errors import ConfigurationError, NonFiniteError, ShapeError
from absmc.trajectories import (
    JointChart,
    QuinticMove,
    RuckigMove,
    SplineReference,
    StoppedReference,
    TrajectoryFileError,
    joined,
    load_trajectory,
    load_waypoints,
    minimum_jerk,
    save_trajectory,
    stopped,
)
from absmc.trajectories.joining import blend_profile
from absmc.trajectories.stopping import stop_duration, stop_profile

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")


def kinova_pose(kinova, first_joint=None):
    """A Kinova configuration inside its limits (its SRDF home is not), joint 1 chosen."""
    chart = JointChart.of(kinova)
    theta = chart.angles(kinova.q_home)
    theta[2] = 3.0  # joint 3's limits are [0.33, 5.95] rad
    if first_joint is not None:
        theta[0] = first_joint
    return chart.configs(theta)


def first_joint_path(kinova, q):
    """Joint 1 of the Kinova (continuous) along configurations q (N, nq), unwrapped."""
    return JointChart.of(kinova).path_angles(q)[:, 0]


def moving_ends_csv(path, robot, amplitude=0.3, omega=np.pi / 4, duration=4.0, rows=81):
    """A positions-only CSV of q = home + A sin(ωt) on every joint: it starts and ends moving."""
    t = np.linspace(0.0, duration, rows)
    theta = JointChart.of(robot).angles(robot.q_home) + amplitude * np.sin(omega * t)[:, None]
    header = ",".join(["time", *JointChart.of(robot).names])
    np.savetxt(path, np.column_stack([t, theta]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    return path


def finite_difference(ref, t, nq, nv, robot, eps=1e-6):
    """Central differences of q_d (in joint coordinates) and q̇_d at times t: (dq/dt, dv/dt)."""
    chart = JointChart.of(robot)
    qp, vp, _ = ref.sample(t + eps, nq, nv)
    qm, vm, _ = ref.sample(t - eps, nq, nv)
    dq = [np.diff(chart.path_angles(np.stack([a, b])), axis=0)[0] for a, b in
          zip(qm, qp, strict=True)]
    return np.array(dq) / (2 * eps), (vp - vm) / (2 * eps)


# ---------------------------------------------------------------- the joint chart
def test_the_chart_agrees_with_pinocchio(kinova):
    chart = JointChart.of(kinova)
    assert chart.nq == kinova.nq == 9 and list(chart.circle) == [True, False, False, True,
                                                                   False, True]
    rng = np.random.default_rng(1)
    theta = rng.uniform(-3, 3, (5, 6))
    q = chart.configs(theta)
    dv = rng.uniform(-1, 1, (5, 6))
    for k in range(5):
        np.testing.assert_allclose(chart.integrate(q[k], dv[k]), kinova.integrate(q[k], dv[k]),
                                   atol=1e-15)
        np.testing.assert_allclose(chart.path_angles(q[[0, k]])[1] - chart.angles(q[0]),
                                   kinova.difference(q[0], q[k]), atol=1e-14)


def test_the_chart_refuses_multi_dof_joints():
    import pinocchio as pin

    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(ConfigurationError, match="'ball' is a JointModelSpherical"):
        JointChart.of(SimpleNamespace(model=model))


# ---------------------------------------------------------------- quintic
def test_minimum_jerk_profile_and_its_derivatives():
    tau = np.linspace(0, 1, 2001)
    s, ds, dds = minimum_jerk(tau)
    assert (s[0], ds[0], dds[0], s[-1], ds[-1], dds[-1]) == (0, 0, 0, 1, 0, 0)
    h = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=1e-4)
    assert ds.max() == pytest.approx(1.875)
    assert np.abs(dds).max() == pytest.approx(10 / np.sqrt(3), rel=1e-5)


def test_quintic_end_conditions_are_exact(ur5):
    q0 = np.array([0.1, -1.2, 1.0, -0.5, 0.3, 2.0])
    q1 = np.array([1.3, -0.2, -1.1, 0.7, -0.4, -1.0])
    move = QuinticMove(q0, q1, 2.0, ur5)
    q, v, a = move.sample(np.array([0.0, 2.0, 2.5, 100.0]), 6, 6)
    np.testing.assert_array_equal(q[0], q0)
    np.testing.assert_array_equal(q[1:], np.tile(q1, (3, 1)))
    assert not np.any(v) and not np.any(a)
    # the middle: s = ½, peak velocity 1.875 Δ/T, zero acceleration
    qm, vm, am = move(1.0)
    np.testing.assert_allclose(qm, (q0 + q1) / 2, atol=1e-15)
    np.testing.assert_allclose(vm, 1.875 * (q1 - q0) / 2.0, rtol=1e-14)
    np.testing.assert_allclose(am, 0.0, atol=1e-14)


def test_quintic_derivatives_are_consistent_and_the_call_matches_sample(ur5):
    move = QuinticMove(np.zeros(6), np.full(6, 0.5), 1.5, ur5)
    t = np.linspace(0, 1.5, 3001)
    q, v, a = move.sample(t, 6, 6)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, h, axis=0)[1:-1], v[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(v, h, axis=0)[1:-1], a[1:-1], atol=1e-5)
    for k in (0, 17, 1500, 3000):
        for row, x in zip((q, v, a), move(t[k]), strict=True):
            np.testing.assert_array_equal(row[k], x)


def test_quintic_without_robot_and_bad_input():
    move = QuinticMove([0.0, 1.0], [1.0, -1.0], 1.0)
    assert (move.nq, move.nv) == (2, 2)
    np.testing.assert_array_equal(move(1.0)[0], [1.0, -1.0])
    with pytest.raises(ConfigurationError, match="duration"):
        QuinticMove([0.0], [1.0], 0.0)
    with pytest.raises(ShapeError):
        QuinticMove([0.0, 1.0], [1.0], 1.0)
    with pytest.raises(NonFiniteError):
        QuinticMove([0.0], [np.nan], 1.0)
    with pytest.raises(ShapeError, match="nq=2"):
        move.sample(np.zeros(3), 3, 3)


def test_quintic_continuous_joint_goes_the_short_way(kinova):
    q0, q1 = kinova_pose(kinova, 3.0), kinova_pose(kinova, -3.0)
    move = QuinticMove(q0, q1, 2.0, kinova)
    q, v, _ = move.sample(np.linspace(0, 2, 201), kinova.nq, kinova.nv)
    path = first_joint_path(kinova, q)
    assert path[-1] - path[0] == pytest.approx(2 * np.pi - 6.0)  # through π, not through 0
    assert np.all(np.diff(path) >= 0) and np.all(v[:, 0] >= 0)
    assert np.all(q[:, 0] < -0.98)  # cos θ stays near −1: never near θ = 0
    np.testing.assert_allclose(q[100], kinova.integrate(q0, 0.5 * kinova.difference(q0, q1)),
                               atol=1e-15)
    np.testing.assert_array_equal(q[-1], q1)


# ---------------------------------------------------------------- ruckig
def ruckig_ur5_move(ur5):
    waypoints = np.array([[0.0, -1.5, 1.5, -1.5, -1.5, 0.0],
                          [5.0, -0.8, 0.5, -1.0, -1.0, 1.5],
                          [0.5, -1.2, 1.8, -2.0, -1.4, -1.0]])
    return waypoints, RuckigMove(waypoints, ur5, max_acceleration=4.0, max_jerk=[40.0] * 3
                                 + [80.0] * 3)


def test_every_ruckig_sample_is_within_its_limits(ur5):
    waypoints, move = ruckig_ur5_move(ur5)
    np.testing.assert_array_equal(move.max_velocity, ur5.velocity_limit)  # URDF by default
    dt = 1e-3
    t = np.arange(0.0, move.duration + 0.2, dt)
    q, v, a = move.sample(t, 6, 6)
    assert np.all(np.abs(v) <= move.max_velocity * (1 + 1e-9))
    assert np.all(np.abs(a) <= move.max_acceleration * (1 + 1e-9))
    assert np.all(np.abs(move.jerk(t)) <= move.max_jerk * (1 + 1e-9))
    assert np.all(np.abs(np.diff(a, axis=0)) / dt <= move.max_jerk * (1 + 1e-6))
    # time-optimal: the limits are reached (but for the rounding of each segment's duration
    # up to whole periods), not merely respected
    assert np.abs(v[:, 0]).max() == pytest.approx(ur5.velocity_limit[0], rel=1e-3)
    assert np.abs(a[:, 0]).max() == pytest.approx(4.0, rel=1e-3)
    # at rest at each waypoint, reached at a control sample; the last one held
    for arrival, point in zip(move.arrival_times, waypoints, strict=True):
        assert arrival / dt == pytest.approx(round(arrival / dt), abs=1e-6)
        qk, vk, ak = move(arrival)
        np.testing.assert_allclose(qk, point, atol=1e-12)
        np.testing.assert_allclose(vk, 0.0, atol=1e-12)
    np.testing.assert_array_equal(q[-1], waypoints[-1])
    assert not np.any(v[-1]) and not np.any(a[-1])


def test_ruckig_closed_form_matches_ruckig_itself(ur5):
    from ruckig import DurationDiscretization, InputParameter, Ruckig, Trajectory

    waypoints, move = ruckig_ur5_move(ur5)
    inp = InputParameter(6)
    inp.current_position, inp.target_position = waypoints[0].tolist(), waypoints[1].tolist()
    inp.max_velocity = ur5.velocity_limit.tolist()
    inp.max_acceleration, inp.max_jerk = [4.0] * 6, [40.0] * 3 + [80.0] * 3
    inp.duration_discretization = DurationDiscretization.Discrete
    traj = Trajectory(6)
    Ruckig(6, 1e-3).calculate(inp, traj)
    assert traj.duration == pytest.approx(move.arrival_times[1])
    for t in np.linspace(0, traj.duration, 41):
        for ours, theirs in zip(move(t), traj.at_time(t), strict=True):
            np.testing.assert_allclose(ours, theirs, atol=1e-12)


def test_ruckig_refuses_a_bad_limit(ur5):
    with pytest.raises(ConfigurationError, match="max_jerk of joint 'elbow_joint'"):
        RuckigMove(np.zeros((2, 6)), ur5, max_acceleration=1.0, max_jerk=[1, 1, 0, 1, 1, 1])
    with pytest.raises(ShapeError, match="K ≥ 2"):
        RuckigMove(np.zeros((1, 6)), ur5, max_acceleration=1.0, max_jerk=1.0)


def test_ruckig_continuous_joint_goes_the_short_way(kinova):
    waypoints = np.stack([kinova_pose(kinova, 3.0), kinova_pose(kinova, -3.0)])
    move = RuckigMove(waypoints, kinova, max_acceleration=1.0, max_jerk=5.0)
    q, _, _ = move.sample(np.linspace(0, move.duration, 101), kinova.nq, kinova.nv)
    path = first_joint_path(kinova, q)
    assert path[-1] - path[0] == pytest.approx(2 * np.pi - 6.0)
    assert np.all(np.diff(path) >= -1e-15)


# ---------------------------------------------------------------- splines
@pytest.mark.parametrize("bc_type", ["not-a-knot", "clamped", "natural"])
def test_spline_passes_through_its_waypoints_and_is_c2(ur5, bc_type):
    rng = np.random.default_rng(3)
    times = np.array([0.0, 0.7, 1.5, 2.0, 3.2])
    points = rng.uniform(-1, 1, (5, 6))
    spline = SplineReference(times, points, ur5, bc_type)
    q, v, a = spline.sample(times, 6, 6)
    np.testing.assert_allclose(q, points, atol=1e-14)
    eps = 1e-7
    for ti in times[1:-1]:
        left = spline.sample(np.array([ti - eps]), 6, 6)
        right = spline.sample(np.array([ti + eps]), 6, 6)
        for x, y, tol in zip(left, right, (1e-6, 1e-5, 1e-4), strict=True):
            np.testing.assert_allclose(x, y, atol=tol)
    if bc_type == "not-a-knot":  # the third derivative is continuous at t_1 and t_{N-1}
        for ti in times[[1, -2]]:
            jerks = [np.diff(spline.sample(ti + np.array([-2e-3, -1e-3]) * side, 6, 6)[2],
                             axis=0)[0] / 1e-3 * -side for side in (1, -1)]
            np.testing.assert_allclose(jerks[0], jerks[1], rtol=1e-6, atol=1e-6)
    else:
        end = v if bc_type == "clamped" else a
        np.testing.assert_allclose(end[[0, -1]], 0.0, atol=1e-12)
    assert np.abs(a).max() > 0.1  # not trivially flat


def test_the_default_end_conditions_follow_the_data_where_it_moves(ur5, tmp_path):
    # 0.3 sin(πt/4) over 4 s: at both ends q̇ = ±0.3 π/4 and q̈ = 0
    path = moving_ends_csv(tmp_path / "moving.csv", ur5)
    true_v, ends = 0.3 * np.pi / 4, np.array([0.0, 4.0])
    _, v, a = load_trajectory(path, ur5, end="exact").sample(ends, 6, 6)
    np.testing.assert_allclose(v[:, 0], [true_v, -true_v], rtol=1e-5)
    assert np.abs(a).max() < 1e-4  # 0.185 rad/s² at the peak: the ends' 0 is followed
    _, v, a = load_trajectory(path, ur5, bc_type="clamped", end="exact").sample(ends, 6, 6)
    assert not np.any(v) and np.abs(a).min() > 10.0  # the jolt the clamped ends invent
    _, v, a = load_trajectory(path, ur5, bc_type="natural", end="exact").sample(ends, 6, 6)
    np.testing.assert_allclose(v[:, 0], [true_v, -true_v], rtol=1e-5)
    with pytest.raises(ConfigurationError, match="bc_type = 'periodic'"):
        load_trajectory(path, ur5, bc_type="periodic")
    with pytest.raises(ConfigurationError, match="end = 'hold'.*stop, exact"):
        load_trajectory(path, ur5, end="hold")


def test_spline_with_derivatives_matches_them(paper):
    times = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0, 0.1], [0.5, -0.2], [0.2, 0.3]])
    v = np.array([[0.0, 0.0], [0.3, -0.1], [0.0, 0.0]])
    a = np.array([[0.0, 0.1], [-0.2, 0.0], [0.0, 0.0]])
    spline = SplineReference(times, q, paper, velocities=v, accelerations=a)
    for got, want in zip(spline.sample(times, 2, 2), (q, v, a), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-13)
    with pytest.raises(ConfigurationError, match="both"):
        SplineReference(times, q, paper, velocities=v)


def test_spline_refuses_bad_times(paper):
    with pytest.raises(ConfigurationError, match="must increase"):
        SplineReference([0.0, 1.0, 1.0], np.zeros((3, 2)), paper)
    with pytest.raises(ConfigurationError, match="bc_type"):
        SplineReference([0.0, 1.0], np.zeros((2, 2)), paper, bc_type="periodic")


def test_a_continuous_joints_waypoints_from_3_to_minus_3_go_the_short_way(kinova):
    points = np.stack([kinova_pose(kinova, x) for x in (3.0, -3.0, 3.0)])
    spline = SplineReference([0.0, 1.0, 2.0], points, kinova)
    q, v, _ = spline.sample(np.linspace(0, 2, 401), kinova.nq, kinova.nv)
    path = first_joint_path(kinova, q)
    assert path.min() >= 3.0 - 1e-9 and path.max() <= 2 * np.pi - 3.0 + 0.1
    assert np.abs(v[:, 0]).max() < 1.0  # 0.28 rad in 1 s, not 6 rad
    np.testing.assert_allclose(spline(1.0)[0], points[1], atol=1e-14)


# ---------------------------------------------------------------- files
def test_csv_round_trip(ur5, tmp_path):
    move = QuinticMove(np.zeros(6), [0.4, -0.3, 0.5, 0.2, -0.6, 1.0], 2.0, ur5)
    nodes = np.linspace(0, 2, 11)
    t = np.linspace(0, 2.5, 501)
    path = save_trajectory(tmp_path / "move.csv", move, ur5, nodes)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:7] == ["time", *UR5_JOINTS] and header[7] == "shoulder_pan_joint.velocity"
    loaded = load_trajectory(path, ur5)
    assert loaded.duration == 2.0
    for got, want in zip(loaded.sample(t, 6, 6), move.sample(t, 6, 6), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-11)  # a quintic Hermite is exact
    # positions only: the clamped spline goes through every written point
    path = save_trajectory(tmp_path / "q.csv", move, ur5, nodes, derivatives=False)
    np.testing.assert_allclose(load_trajectory(path, ur5).sample(nodes, 6, 6)[0],
                               move.sample(nodes, 6, 6)[0], atol=1e-15)


def test_npz_round_trip_with_a_continuous_joint(kinova, tmp_path):
    move = QuinticMove(kinova_pose(kinova, 3.0), kinova_pose(kinova, -3.0), 1.0, kinova)
    path = save_trajectory(tmp_path / "move.npz", move, kinova, np.linspace(0, 1, 6))
    loaded = load_trajectory(path, kinova)
    t = np.linspace(0, 1, 101)
    for got, want in zip(loaded.sample(t, 9, 6), move.sample(t, 9, 6), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-11)


def write_csv(tmp_path, body: str):
    path = tmp_path / "trajectory.csv"
    path.write_text("# exported by a planner\n" + body)
    return path


GOOD_HEADER = "time," + ",".join(UR5_JOINTS) + "\n"
ROW = "{},0,0,0,0,0,0\n"


@pytest.mark.parametrize(("body", "line", "reason"), [
    (GOOD_HEADER + ROW.format(0) + ROW.format(0.5) + ROW.format(0.5), "line 5",
     "non-increasing time: 0.5 s after 0.5 s"),
    (GOOD_HEADER + ROW.format(0) + "0.5,0,nan,0,0,0,0\n", "line 4",
     "joint 'shoulder_lift_joint' is nan"),
    ("time,shoulder_pan_jiont," + ",".join(UR5_JOINTS[1:]) + "\n" + ROW.format(0)
     + ROW.format(1), "line 2 (header)",
     "column 'shoulder_pan_jiont': unknown joint.*did you mean 'shoulder_pan_joint'"),
    ("time," + ",".join(UR5_JOINTS[:5]) + "\n" + "0,0,0,0,0,0\n1,0,0,0,0,0\n",
     "line 2 (header)", "missing joint: no column for 'wrist_3_joint'"),
    (GOOD_HEADER + ROW.format(0) + ROW.format(1) + "2,0,0,3.3,0,0,0\n", "line 5",
     r"joint 'elbow_joint' at 3.3 rad is outside its limits \[-3.14159, 3.14159\] rad"),
    (GOOD_HEADER + ROW.format(0) + "1,0,0,zero,0,0,0\n", "line 4",
     "column 'elbow_joint': 'zero' is not a number"),
    (",".join(UR5_JOINTS) + "\n" + "0,0,0,0,0,0\n" * 2, "line 2 (header)", "no time column"),
])
def test_each_bad_file_is_refused_with_line_and_reason(ur5, tmp_path, body, line, reason):
    path = write_csv(tmp_path, body)
    with pytest.raises(TrajectoryFileError, match=f": {re.escape(line)}: {reason}") as info:
        load_trajectory(path, ur5)
    assert info.value.where == line
    assert isinstance(info.value, absmc.AbsmcError)


def test_a_bad_npz_is_refused_with_array_row_and_reason(ur5, tmp_path):
    path = tmp_path / "bad.npz"
    q = np.zeros((3, 6))
    np.savez(path, t=np.array([0.0, 1.0, 0.5]), q=q, joint_names=np.array(UR5_JOINTS))
    with pytest.raises(TrajectoryFileError, match="array 't' row 2: non-increasing time"):
        load_trajectory(path, ur5)
    q[1, 2] = -4.0
    np.savez(path, t=np.array([0.0, 1.0, 2.0]), q=q, joint_names=np.array(UR5_JOINTS))
    with pytest.raises(TrajectoryFileError, match="array 'q' row 1: joint 'elbow_joint' at -4"):
        load_trajectory(path, ur5)
    np.savez(path, t=np.array([0.0, 1.0]), q=np.zeros((2, 5)),
             joint_names=np.array(UR5_JOINTS[:5]))
    with pytest.raises(TrajectoryFileError, match="missing joint.*'wrist_3_joint'"):
        load_trajectory(path, ur5)


def test_waypoint_files(kinova, tmp_path):
    chart = JointChart.of(kinova)
    theta = chart.angles(kinova_pose(kinova))
    path = tmp_path / "waypoints.csv"
    rows = [theta.copy(), theta.copy()]
    rows[0][0], rows[1][0] = 3.0, -3.0
    path.write_text(",".join(chart.names) + "\n"
                    + "\n".join(",".join(repr(float(x)) for x in row) for row in rows) + "\n")
    with pytest.warns(absmc.trajectories.TrajectoryWarning, match="short way, [+]0.2832 rad"):
        waypoints = load_waypoints(path, kinova)
    np.testing.assert_allclose(waypoints[1], kinova_pose(kinova, -3.0), atol=1e-15)
    move = RuckigMove(waypoints, kinova, max_acceleration=1.0, max_jerk=5.0)
    path_angles = first_joint_path(kinova, move.sample(np.linspace(0, move.duration, 51),
                                                       9, 6)[0])
    assert path_angles[-1] - path_angles[0] == pytest.approx(2 * np.pi - 6.0)
    path.write_text("time," + ",".join(chart.names) + "\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n")
    with pytest.raises(TrajectoryFileError, match="waypoints have no times"):
        load_waypoints(path, kinova)


# ---------------------------------------------------------------- joining
def test_the_blend_bases_have_their_hermite_end_values():
    tau = np.array([0.0, 1.0])
    h0, dh0, ddh0, h1, dh1, ddh1, h2, dh2, ddh2 = blend_profile(tau)
    np.testing.assert_array_equal(np.stack([h0, dh0, ddh0, h1, dh1, ddh1, h2, dh2, ddh2]),
                                  [[1, 0], [0, 0], [0, 0], [0, 0], [1, 0], [0, 0],
                                   [0, 0], [0, 0], [1, 0]])
    grid, eps = np.linspace(0.01, 0.99, 50), 1e-6
    plus, minus, mid = blend_profile(grid + eps), blend_profile(grid - eps), blend_profile(grid)
    for base in range(3):  # each derivative is the difference quotient of the one before
        for order in range(2):
            k = 3 * base + order
            np.testing.assert_allclose((plus[k] - minus[k]) / (2 * eps), mid[k + 1], atol=1e-7)


def test_joined_starts_at_the_measured_state_and_blends_into_the_trajectory(kinova):
    move = QuinticMove(kinova_pose(kinova, 3.0), kinova_pose(kinova, -3.0), 2.0, kinova)
    q_m = kinova.integrate(move(0.0)[0], np.array([0.05, -0.04, 0.03, -0.3, 0.02, 0.1]))
    v_m = np.array([0.1, 0.0, -0.2, 0.05, 0.0, 0.3])
    ref = joined(move, q_m, v_m, kinova, blend=0.5)
    assert ref.duration == 2.0
    q, v, a = ref.sample(np.array([0.0]), 9, 6)
    np.testing.assert_array_equal(q[0], q_m)  # no step in q_d at t = 0
    np.testing.assert_array_equal(v[0], v_m)
    np.testing.assert_array_equal(a[0], 0.0)  # nor in q̈_d: the arm's, 0 by default
    t = np.array([0.5, 0.9, 2.0, 3.0])
    for got, want in zip(ref.sample(t, 9, 6), move.sample(t, 9, 6), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-15)
    eps = 1e-7
    left, right = ref.sample(np.array([0.5 - eps]), 9, 6), ref.sample(np.array([0.5 + eps]), 9, 6)
    for x, y, tol in zip(left, right, (1e-6, 1e-5, 1e-4), strict=True):
        np.testing.assert_allclose(x, y, atol=tol)
    inside = np.linspace(0.01, 0.49, 25)
    dq, dv = finite_difference(ref, inside, 9, 6, kinova)
    _, vd, ad = ref.sample(inside, 9, 6)
    np.testing.assert_allclose(dq, vd, atol=1e-6)
    np.testing.assert_allclose(dv, ad, atol=1e-5)
    # the last point is held
    q, v, a = ref.sample(np.array([2.0, 10.0]), 9, 6)
    np.testing.assert_array_equal(q[1], move.q_end)
    assert not np.any(v[1]) and not np.any(a[1])


def test_joined_matches_a_given_acceleration_and_needs_the_held_torque_at_rest(ur5, tmp_path):
    trajectory = load_trajectory(moving_ends_csv(tmp_path / "m.csv", ur5), ur5)
    a_m = np.array([0.3, -0.2, 0.1, 0.0, 0.5, -0.4])
    ref = joined(trajectory, ur5.q_home, np.zeros(6), ur5, a_measured=a_m)
    np.testing.assert_array_equal(ref.sample(np.zeros(1), 6, 6)[2][0], a_m)
    _, v, a = trajectory.sample(np.zeros(1), 6, 6)
    assert np.abs(v).min() > 0.2  # the file starts moving, the arm at rest
    q, v, a = joined(trajectory, ur5.q_home, np.zeros(6), ur5).sample(np.zeros(1), 6, 6)
    tau0 = ur5.mass_matrix(q[0]) @ a[0] + ur5.coriolis_matrix(q[0], v[0]) @ v[0]
    np.testing.assert_allclose(tau0 + ur5.gravity(q[0]), ur5.gravity(ur5.q_home), atol=1e-12)
    with pytest.raises(ShapeError):
        joined(trajectory, ur5.q_home, np.zeros(6), ur5, a_measured=np.zeros(5))
    with pytest.raises(NonFiniteError):
        joined(trajectory, ur5.q_home, np.zeros(6), ur5, a_measured=np.full(6, np.nan))


def test_the_track_sinusoids_are_joined_from_rest_at_their_centre(ur5):
    from absmc.feasibility import check
    from absmc.track import SINUSOID_BLEND, track_setup

    setup = track_setup(ur5, duration=2.0)
    q, v, a = setup.reference.sample(np.zeros(1), 6, 6)
    np.testing.assert_array_equal(q[0], setup.center)  # the sinusoids' own start
    assert not np.any(v) and not np.any(a)  # at rest, as the arm: no step in q̇_d, q̈_d
    np.testing.assert_allclose(np.abs(setup.q0 - q[0]), 0.1)  # the error left to remove
    bare = track_setup(ur5, duration=2.0, blend=None).reference
    assert isinstance(bare, absmc.SinusoidReference)
    assert np.abs(bare(0.0)[1]).max() > 0.2  # what the arm at rest met before: Aω
    after = np.linspace(SINUSOID_BLEND, 2.0, 7)
    for got, want in zip(setup.reference.sample(after, 6, 6), bare.sample(after, 6, 6),
                         strict=True):
        np.testing.assert_allclose(got, want, atol=1e-14)
    report = check(ur5, setup.reference, 1e-3 * np.arange(1001), torque_rate_limit=1000.0)
    assert report.ok and report.torque_rate_peak.max() < 250.0  # 154 N·m/s (shoulder lift)
    assert "joined from rest" in setup.description


# ---------------------------------------------------------------- stopping
def test_the_stop_profile_meets_its_end_conditions():
    v0, a0, T = np.array([0.4, -0.3, 0.0]), np.array([0.0, 0.5, -1.0]), 0.7
    x, v, a = stop_profile(np.array([0.0, 1.0]), v0, a0, T)
    np.testing.assert_array_equal(x[0], 0.0)
    np.testing.assert_allclose(v[0], v0, atol=1e-15)
    np.testing.assert_allclose(a[0], a0, atol=1e-15)
    np.testing.assert_allclose(v[1], 0.0, atol=1e-15)
    np.testing.assert_allclose(a[1], 0.0, atol=1e-15)
    np.testing.assert_allclose(x[1], v0 * T / 2 + a0 * T**2 / 12, atol=1e-15)
    tau, eps = np.linspace(0.02, 0.98, 30), 1e-7
    (xp, vp, _), (xm, vm, _) = (stop_profile(tau + s * eps, v0, a0, T) for s in (1, -1))
    _, v, a = stop_profile(tau, v0, a0, T)
    np.testing.assert_allclose((xp - xm) / (2 * eps * T), v, atol=1e-7)
    np.testing.assert_allclose((vp - vm) / (2 * eps * T), a, atol=1e-6)


def test_the_stop_duration_keeps_the_limits_and_does_not_reverse():
    v0 = np.array([0.5, -0.2])
    T = stop_duration(v0, np.zeros(2), max_acceleration=2.0, max_jerk=20.0)
    assert T == pytest.approx(max(np.sqrt(6 * 0.5 / 20.0), 1.5 * 0.5 / 2.0))
    tau = np.linspace(0.0, 1.0, 2001)
    _, v, a = stop_profile(tau, v0, np.zeros(2), T)
    jerk = np.diff(a, axis=0) / (T * np.diff(tau)[:, None])
    assert np.abs(a).max() <= 2.0 + 1e-12 and np.abs(jerk).max() <= 20.0 * (1 + 1e-3)
    assert np.all(np.abs(v) <= np.abs(v0) + 1e-15)  # it only slows down
    # a joint already braking hard is stopped before it would turn back
    v0, a0 = np.array([1.0]), np.array([-5.0])
    T = stop_duration(v0, a0)
    assert T == pytest.approx(3 * 1.0 / 5.0)
    assert np.all(stop_profile(tau, v0, a0, T)[1] >= -1e-15)
    assert stop_duration(np.zeros(3), np.zeros(3)) == 0.05  # the shortest stop
    with pytest.raises(ConfigurationError, match="max_jerk"):
        stop_duration(v0, a0, max_jerk=0.0)


def test_a_file_that_ends_moving_is_stopped_smoothly_to_rest(ur5, tmp_path):
    spline = load_trajectory(moving_ends_csv(tmp_path / "m.csv", ur5), ur5, end="exact")
    ref = load_trajectory(tmp_path / "m.csv", ur5)
    assert isinstance(ref, StoppedReference) and ref.end_time == 4.0
    assert ref.duration == pytest.approx(4.0 + ref.stop_time) and 0.05 <= ref.stop_time < 1.0
    before = np.linspace(0.0, 4.0, 41)
    for got, want in zip(ref.sample(before, 6, 6), spline.sample(before, 6, 6), strict=True):
        np.testing.assert_array_equal(got, want)  # the file itself, untouched
    eps = 1e-7
    left = ref.sample(np.array([4.0 - eps, ref.duration - eps]), 6, 6)
    right = ref.sample(np.array([4.0 + eps, ref.duration + eps]), 6, 6)
    for x, y, tol in zip(left, right, (1e-6, 1e-6, 1e-4), strict=True):
        np.testing.assert_allclose(x, y, atol=tol)  # continuous at both ends of the stop
    q, v, a = ref.sample(np.array([ref.duration, ref.duration + 5.0]), 6, 6)
    np.testing.assert_array_equal(q[1], ref.q_end)
    assert not np.any(v) and not np.any(a)
    inside = np.linspace(4.0, ref.duration, 400)
    dq, dv = finite_difference(ref, inside[1:-1], 6, 6, ur5)
    _, vd, ad = ref.sample(inside[1:-1], 6, 6)
    np.testing.assert_allclose(dq, vd, atol=1e-6)
    np.testing.assert_allclose(dv, ad, atol=1e-5)
    _, v, a = ref.sample(inside, 6, 6)
    assert np.abs(a).max() <= 2.0 and np.abs(v).max() <= np.abs(ref.end_velocity).max() + 1e-15


def test_stopped_leaves_a_trajectory_that_ends_at_rest_and_stops_a_continuous_joint(kinova):
    move = QuinticMove(kinova_pose(kinova, 3.0), kinova_pose(kinova, -3.0), 1.0, kinova)
    assert stopped(move, kinova) is move
    chart = JointChart.of(kinova)
    theta = np.stack([chart.angles(kinova_pose(kinova, x)) for x in (2.8, 3.0, -3.1)])
    spline = SplineReference([0.0, 0.5, 1.0], chart.configs(theta), kinova)  # past π
    ref = stopped(spline, kinova)
    assert isinstance(ref, StoppedReference)
    path = first_joint_path(kinova, ref.sample(np.linspace(0.0, ref.duration, 301), 9, 6)[0])
    assert np.all(np.diff(path) > -1e-12)  # on through π, never back the long way
    assert path[-1] > 2 * np.pi - 3.1
    with pytest.raises(ConfigurationError, match="finite duration"):
        StoppedReference(joined(absmc.SinusoidReference([0.1] * 6, 1.0, robot=kinova,
                                                        center=kinova_pose(kinova)),
                                kinova_pose(kinova), np.zeros(6), kinova), kinova)


# ---------------------------------------------------------------- closed loop
def test_the_controller_tracks_a_quintic_move(ur5):
    move = QuinticMove(ur5.q_home, ur5.q_home + [0.5, -0.4, 0.6, 0.3, -0.2, 0.4], 1.0, ur5)
    result = absmc.simulate(absmc.NDOABSMC(ur5), move, duration=1.2)
    assert np.abs(result.z1).max() < 1e-3
    np.testing.assert_allclose(result.q[-1], move.q_end, atol=1e-3)


def test_the_controller_tracks_a_joined_file_trajectory(ur5, tmp_path):
    move = QuinticMove(ur5.q_home, ur5.q_home + [0.5, -0.4, 0.6, 0.3, -0.2, 0.4], 1.0, ur5)
    path = save_trajectory(tmp_path / "planned.csv", move, ur5, np.linspace(0, 1, 21),
                           derivatives=False)
    trajectory = load_trajectory(path, ur5)
    q_m = ur5.q_home + 0.05  # the arm is not where the file starts
    ref = joined(trajectory, q_m, np.zeros(6), ur5, blend=0.5)
    result = absmc.simulate(absmc.NDOABSMC(ur5), ref, duration=1.2, q0=q_m)
    assert np.abs(result.z1).max() < 1e-3  # without joining it starts 0.05 rad off
    np.testing.assert_allclose(result.q[-1], move.q_end, atol=1e-3)


@pytest.mark.slow
def test_a_file_that_starts_and_ends_moving_is_tracked_as_well_as_its_function(ur5, tmp_path):
    # the target: behind absmc track's default layer, steady RMS ≤ 2 × the same shape
    # given as a function, and no jolt at the ends (per-period |Δτ| within what the file's
    # own acceleration needs); docs/examples/track_moving_ends.py prints the same figures
    from absmc.track import DEFAULT_SAFETY, TrackScenario, run_track, track_metrics

    trajectory = load_trajectory(moving_ends_csv(tmp_path / "m.csv", ur5), ur5)
    shape = absmc.SinusoidReference(0.3, np.pi / 4, center=ur5.q_home, robot=ur5)
    rms, runs = {}, {}
    for name, reference in (("file", trajectory), ("function", shape)):
        scenario = TrackScenario(duration=trajectory.duration + 1.0, safety=DEFAULT_SAFETY,
                                 controllers=("ndo_absmc",), trajectory=reference)
        setup, _, results = run_track(ur5, scenario)
        rms[name] = max(track_metrics(setup, results)["ndo_absmc"].rms_error_rad)
        runs[name] = results["ndo_absmc"]
    assert rms["file"] <= 2 * rms["function"]
    res = runs["file"]
    assert sum(res.info["safety"]["rate_limited"].values()) == 0
    q, _, a = trajectory.sample(np.linspace(0.0, 4.0, 401), 6, 6)
    needs = max(np.abs(ur5.mass_matrix(qk) @ ak).max() for qk, ak in zip(q, a, strict=True))
    step, t = np.abs(np.diff(res.tau, axis=0)).max(axis=1), res.t[1:]
    ends = (t <= 0.6) | (t >= 3.9)
    assert step[ends].max() <= needs  # 0.19 N·m against 1.07 N·m (a 35–45 N·m step before)
    assert np.abs(res.z1[-1]).max() < 1e-3
