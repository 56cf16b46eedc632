"""`absmc track --to/--waypoints/--trajectory`, the feasibility refusal, and `absmc check`."""

import json

import numpy as np
import pytest

from absmc.cli import main
from absmc.trajectories import QuinticMove, save_trajectory


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


def _move_file(tmp_path, ur5, speed):
    """A quintic move of the shoulder from home whose peak velocity is ``speed`` × its limit."""
    limit = ur5.velocity_limit[1]
    duration = 0.5
    distance = speed * limit * duration / 1.875  # a quintic's peak velocity: 1.875 d / T
    target = ur5.q_home.copy()
    target[1] += distance
    move = QuinticMove(ur5.q_home, target, duration, robot=ur5)
    return save_trajectory(tmp_path / f"move{speed:g}.csv", move, ur5,
                           np.linspace(0.0, duration, 51))


def test_to_runs_a_move_from_home_and_tracks(tmp_path, ur5):
    out = tmp_path / "to"
    assert main(["track", "ur5", "--to", "0.1,-0.1,0.1,0,0,0", "--controller", "ndo_absmc",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"]["reference"].startswith("RuckigMove")
    assert doc["scenario"]["duration_s"] < 3.0  # the move's duration + 1 s
    run = np.load(out / "run.npz")
    assert np.abs(run["ndo_absmc/z1"][-100:]).max() < 1e-3
    assert np.abs(run["ndo_absmc/q_ref"][0] - ur5.q_home).max() < 1e-12


def test_to_with_the_wrong_count_exits_2(tmp_path, capsys):
    assert main(["track", "ur5", "--to", "0.1,0.1,0.1,0,0", "--out", str(tmp_path / "x")]) == 2
    assert "6 controlled joints" in capsys.readouterr().err


def test_trajectory_file_runs(tmp_path, ur5):
    path = _move_file(tmp_path, ur5, 0.5)
    out = tmp_path / "traj"
    assert main(["track", "ur5", "--trajectory", str(path), "--duration", "1",
                 "--controller", "ndo_absmc", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["scenario"]["duration_s"] == 1.0


def test_waypoints_file_runs(tmp_path, ur5):
    path = tmp_path / "waypoints.csv"
    names = ",".join(ur5.dof_joint_names)
    path.write_text(f"{names}\n0,0,0,0,0,0\n0.1,-0.1,0,0,0,0\n0.1,0,0.1,0,0,0\n")
    assert main(["track", "ur5", "--waypoints", str(path), "--controller", "ndo_absmc",
                 "--duration", "1", "--out", str(tmp_path / "wp")]) == 0


def test_too_fast_a_move_is_refused_unless_allowed(tmp_path, ur5, capsys):
    path = _move_file(tmp_path, ur5, 2.0)
    args = ["track", "ur5", "--trajectory", str(path), "--duration", "0.6",
            "--controller", "ndo_absmc", "--out", str(tmp_path / "fast")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "shoulder_lift_joint" in err[0] and "velocity" in err[0]
    assert main([*args, "--allow-infeasible"]) == 0
    assert "--allow-infeasible" in capsys.readouterr().err


def test_check_prints_the_report_and_writes_the_figure(tmp_path, ur5, capsys):
    ok, fast = _move_file(tmp_path, ur5, 0.5), _move_file(tmp_path, ur5, 2.0)
    assert main(["check", "ur5", str(ok), "--out", str(tmp_path / "ok")]) == 0
    assert capsys.readouterr().out.startswith("feasible")
    assert (tmp_path / "ok" / "feasibility.png").stat().st_size > 0
    assert main(["check", "ur5", str(fast), "--out", str(tmp_path / "fast")]) == 1
    assert capsys.readouterr().out.startswith("infeasible")
    assert (tmp_path / "fast" / "feasibility.png").exists()
    assert main(["check", "ur5", str(tmp_path / "none.csv"), "--out", str(tmp_path / "n")]) == 2


def _moving_ends_file(tmp_path, ur5):
    """q = home + 0.3 sin(πt/4) on every joint over 4 s, 81 rows, positions only."""
    t = np.linspace(0.0, 4.0, 81)
    theta = ur5.q_home + 0.3 * np.sin(np.pi * t / 4)[:, None]  # the UR5's q is θ
    path = tmp_path / "moving.csv"
    header = ",".join(["time", *ur5.dof_joint_names])
    np.savetxt(path, np.column_stack([t, theta]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    return path


@pytest.mark.slow  # each `absmc check` draws its figure: several seconds
@pytest.mark.parametrize("extra, status, first", [
    ([], 0, "feasible"),
    (["--end", "exact"], 1, "infeasible: at t = 4.000 s joint 'shoulder_pan_joint' ends moving "
                            "at -0.23562 rad/s"),
    (["--bc", "clamped"], 1, "infeasible: at t = 0.025 s joint 'shoulder_lift_joint' needs "
                             "torque rate"),
    (["--bc", "clamped", "--torque-rate-limit", "none"], 0, "feasible"),
])
def test_check_takes_the_end_conditions_the_end_and_the_rate_limit(tmp_path, ur5, capsys,
                                                                   extra, status, first):
    path = _moving_ends_file(tmp_path, ur5)
    assert main(["check", "ur5", str(path), "--out", str(tmp_path / "c"), *extra]) == status
    out = capsys.readouterr().out
    assert out.startswith(first)
    assert ("torque-rate limit none" in out) == ("none" in extra)


def test_track_refuses_a_file_that_must_end_exactly_but_ends_moving(tmp_path, ur5, capsys):
    path = _moving_ends_file(tmp_path, ur5)
    args = ["track", "ur5", "--trajectory", str(path), "--controller", "ndo_absmc",
            "--out", str(tmp_path / "t")]
    assert main([*args, "--end", "exact"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ends moving at -0.23562 rad/s" in err[0]
    assert main([*args, "--bc", "clamped"]) == 2  # the default layer's 1000 N·m/s
    assert "needs torque rate" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main([*args, "--bc", "periodic"])
    assert stop.value.code == 2 and "invalid choice: 'periodic'" in capsys.readouterr().err
