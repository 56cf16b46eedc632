"""`absmc track`: every fixed-base arm example-robot-data ships, and the UR5 targets."""

import json
import warnings

import numpy as np
import pytest
from example_robot_data.robots_loader import ROBOTS

import absmc
from absmc.cli import main
from absmc.track import (
    DEFAULT_SAFETY,
    EffortLimitWarning,
    TrackScenario,
    check_reference_within_limits,
    run_track,
    track_metrics,
)

FIXED_BASE = sorted(name for name, loader in ROBOTS.items() if not loader.free_flyer)


def test_the_sweep_is_discovered_not_hard_coded():
    assert len(FIXED_BASE) >= 20 and "ur5" in FIXED_BASE and "panda" in FIXED_BASE


@pytest.mark.slow
@pytest.mark.xdist_group("every_fixed_base_arm")  # each arm's URDF parsed once (conftest.py)
@pytest.mark.parametrize("name", FIXED_BASE)
def test_short_track_on_every_fixed_base_arm(name, robot_copy):
    if not ROBOTS[name].urdf_filename:
        pytest.skip(f"{name} ships only an SDF model; absmc reads URDF")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = robot_copy(name)
        setup, _, results = run_track(robot, TrackScenario(duration=0.6,
                                                           controllers=tuple(absmc.CONTROLLERS)))
    failed = set()
    for controller, res in results.items():
        try:
            _check_short_track(robot, controller, res, caught)
        except AssertionError:
            failed.add(controller)
    known = {c for c, arms in SHORT_TRACK_SHORTFALLS.items() if name in arms}
    assert failed == known, f"{name}: fails {sorted(failed)}, known {sorted(known)}"


#: Controllers that do not converge on an arm within the sweep's 0.6 s (max |z1| ≤ 0.3 rad
#: and |z1| < 0.05 rad at the end, ndo_absmc < 0.02), measured; the test fails when one
#: of them does converge (then delete it here) or another does not. Reasons: the paper's
#: SMC and ABSMC have no observer and lose Tiago's arm to the track disturbance at its
#: effort limits (so do NFTSMC, which diverges there, and TDE); PD + gravity has no
#: feedforward and lags the sinusoid on the light hands; linear ADRC's diagonal b0
#: (docs/design.md §12.8) mismatches strongly coupled arms; Slotine–Li's untuned adaptation
#: gain (§12.9) drifts its estimate.
_TIAGOS = {"tiago", "tiago_dual", "tiago_no_hand", "tiago_pro"}
_HANDS = {"alex_nub_hands", "alex_psyonic_hands", "alex_sake_hands"}
SHORT_TRACK_SHORTFALLS: dict[str, set[str]] = {
    "smc": _TIAGOS, "absmc": _TIAGOS, "pd_gravity": _HANDS | {"tiago", "tiago_no_hand"},
    "computed_torque": {"tiago_dual"}, "nftsmc": {"tiago"}, "tde": {"tiago"},
    "adrc": _HANDS | _TIAGOS | {"allegro_left_hand", "allegro_right_hand", "kinova",
                                "ur3_gripper", "ur3_limited", "xarm7"},
    "slotine_li": _HANDS | {"panda_collision", "tiago_no_hand", "tiago_pro", "ur3_gripper",
                            "ur3_limited"},
}


def _check_short_track(robot, controller, res, caught):
    """Finite, within the URDF's limits, bounded and converging (or said too weak)."""
    assert np.all(np.isfinite(res.tau)) and np.all(np.isfinite(res.q)), controller
    limit = robot.effort_limit
    assert np.all(np.abs(res.tau_applied) <= limit + 1e-9), controller  # saturated at limits
    too_weak = any(issubclass(w.category, EffortLimitWarning) and "cannot hold" in
                   str(w.message) for w in caught)
    if too_weak:  # the URDF's own limits cannot hold the arm up: we said so
        assert res.torque_limit_violations > 0
        return
    # bounded (saturation at small URDF limits may swing it past the initial 0.1 rad)
    assert np.abs(res.z1).max() <= 0.3, controller
    assert np.abs(res.z1[-1]).max() < (0.02 if controller == "ndo_absmc" else 0.05), controller
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    m = robot.model
    for i in range(1, m.njoints):
        j = m.joints[i]
        if j.nq == 1 and hi[j.idx_q] > lo[j.idx_q]:
            assert np.all(res.q[:, j.idx_q] >= lo[j.idx_q] - 1e-6), (controller, m.names[i])
            assert np.all(res.q[:, j.idx_q] <= hi[j.idx_q] + 1e-6), (controller, m.names[i])


@pytest.fixture(scope="module")
def ur5_runs(robot_copy):
    robot = robot_copy("ur5")
    out = {}
    for payload in (0.0, 2.0):  # as `absmc track ur5` runs: behind its default layer
        setup, _, res = run_track(robot, TrackScenario(payload_kg=payload,
                                                       safety=DEFAULT_SAFETY))
        out[payload] = (track_metrics(setup, res), res)
    return out


@pytest.mark.slow
@pytest.mark.xdist_group("ur5_runs")  # one worker computes the module's ur5_runs
def test_ur5_meets_the_issue_targets(ur5_runs):
    metrics, results = ur5_runs[0.0]
    m = metrics["ndo_absmc"]
    assert max(m.rms_error_rad) <= 1e-3
    assert all(m.settled) and max(m.settling_time_s) <= 1.0
    assert results["ndo_absmc"].torque_limit_violations == 0


@pytest.mark.slow
@pytest.mark.xdist_group("ur5_runs")  # one worker computes the module's ur5_runs
def test_ur5_with_a_2kg_payload_still_converges(ur5_runs):
    metrics, results = ur5_runs[2.0]
    m = metrics["ndo_absmc"]
    assert all(m.settled) and max(m.rms_error_rad) <= 1e-3
    # the plant differs from the model, so the runs differ from the nominal ones
    nominal = ur5_runs[0.0][1]["ndo_absmc"]
    assert np.abs(results["ndo_absmc"].tau - nominal.tau).max() > 1.0


def test_reference_outside_the_limits_is_refused(robot_copy):
    robot = robot_copy("ur5")
    ref = absmc.SinusoidReference(np.full(6, 4.0), 1.1, center=np.array([0, 0, 0, 0, 0, 0.0]))
    with pytest.raises(absmc.ReferenceLimitError, match="elbow_joint") as info:
        check_reference_within_limits(robot, ref, 10.0)
    assert info.value.upper == pytest.approx(np.pi)


def test_track_command_writes_the_documented_keys(track_ur5):
    # `absmc track ur5 --duration 0.3`, run once for the files that check it (conftest.py)
    out = track_ur5.folder
    assert track_ur5.code == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["robot"] == "ur5" and doc["nq"] == doc["nv"] == 6
    assert len(doc["controlled_joints"]) == 6
    assert set(doc["torque_limit_violations"]) == {"ndo_absmc", "absmc"}
    for entry in doc["controllers"].values():
        assert {"settling_time_s", "chatter_amplitude_Nm", "rms_error_rad", "gains",
                "max_abs_torque_Nm", "observer_rms_error_Nm",
                "torque_variation_Nm_per_s", "velocity_settling_time_s"} <= set(entry)
    assert (out / "run.npz").exists() and (out / "replay.html").exists()
    assert "| shoulder_pan_joint | ndo_absmc |" in track_ur5.out


def test_track_command_gains_and_controller_options(tmp_path):
    out = tmp_path / "p"
    assert main(["track", "panda", "--out", str(out), "--duration", "0.2", "--controller",
                 "smc", "--gains", "c1=3"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["controllers"]) == ["smc"]
    assert doc["controllers"]["smc"]["gains"]["c1"] == 3.0
    assert "panda_finger_joint1" in doc["locked_joints"]


@pytest.mark.parametrize("args,needle", [
    (["track", "ur55"], "did you mean ur5"),
    (["track", "go1"], "--mount-fixed"),
    (["track", "ur5", "--controller", "pid"], "choose from"),
    (["track", "ur5", "--gains", "c1=0"], "must be > 0"),
    (["track", "ur5", "--payload", "-2"], "≥ 0"),
    (["info", "nowhere/arm.urdf"], "not found"),
])
def test_track_and_info_errors_are_one_line(args, needle, capsys, tmp_path):
    try:
        code = main([*args, "--out", str(tmp_path)] if args[0] == "track" else args)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1] and "Traceback" not in "".join(err)


def test_info_lists_joints_limits_and_default_gains(capsys):
    assert main(["info", "panda"]) == 0
    text = capsys.readouterr().out
    assert "panda_joint4" in text and "-3.072" in text and "default gains" in text
    assert "locked" in text and "panda_finger_joint1" in text
    assert "control step: native: absmc._native" in text


def test_info_says_when_the_step_runs_on_the_bindings(capsys, monkeypatch):
    monkeypatch.setenv("ABSMC_NATIVE", "0")
    assert main(["info", "ur5"]) == 0
    assert ("control step: bindings: Pinocchio's Python bindings, then the compiled stages "
            "(ABSMC_NATIVE=0)") in capsys.readouterr().out
