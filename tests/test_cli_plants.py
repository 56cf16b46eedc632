"""`absmc track|paper --plant ...`: the same runs on MuJoCo plants, and one-line refusals."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from absmc.cli import main  # noqa: E402

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "mujoco"
ARM3 = str(FIXTURES / "arm3.urdf")


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "no message on stderr"
    return err[-1]


def test_track_ur5_on_mujoco_matches_pinocchio(tmp_path, track_ur5):
    # the Pinocchio side: `absmc track ur5 --duration 0.3`, run once for the files that
    # check it (conftest.py)
    assert track_ur5.code == 0
    runs = {}
    for name, out in (("mujoco", tmp_path / "mujoco"), ("pinocchio", track_ur5.folder)):
        if name == "mujoco":
            assert main(["track", "ur5", "--duration", "0.3", "--out", str(out),
                         "--plant", "mujoco"]) == 0
        runs[name] = (json.loads((out / "metrics.json").read_text()),
                      dict(np.load(out / "run.npz")))
    assert runs["mujoco"][0]["plant"] == "mujoco (same URDF)"
    assert runs["pinocchio"][0]["plant"] == "pinocchio"
    assert "plant: mujoco (same URDF)" in (tmp_path / "mujoco" / "summary.md").read_text()
    for key, value in runs["pinocchio"][1].items():
        if key.endswith("/z1"):
            np.testing.assert_allclose(runs["mujoco"][1][key], value, rtol=0, atol=1e-6)


def test_paper_on_mujoco(tmp_path):
    out = tmp_path / "paper"
    assert main(["paper", "--plant", "mujoco", "--duration", "0.3", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"]["plant"] == "mujoco (same URDF)"
    assert "Plant: mujoco (same URDF)." in (out / "comparison.md").read_text()


def test_mjcf_with_servos_needs_replace_actuators(tmp_path, capsys):
    args = ["track", ARM3, "--plant", str(FIXTURES / "arm3_servo.xml"), "--duration", "0.3",
            "--out", str(tmp_path / "servo")]
    assert main(args) == 2
    line = _error_line(capsys)
    assert "'shoulder_servo'" in line and "--replace-actuators" in line
    assert not (tmp_path / "servo").exists()
    assert main([*args, "--replace-actuators"]) == 0
    doc = json.loads((tmp_path / "servo" / "metrics.json").read_text())
    assert doc["plant"] == "mujoco (arm3_servo.xml)"
    assert "actuators replaced" in capsys.readouterr().err  # the plant's notes


def test_renamed_mjcf_runs_with_a_joint_map(tmp_path, capsys):
    args = ["track", ARM3, "--plant", str(FIXTURES / "arm3_renamed.xml"), "--duration", "0.3",
            "--out", str(tmp_path / "renamed")]
    assert main(args) == 2
    assert "--joint-map" in _error_line(capsys)
    assert main([*args, "--joint-map", "shoulder=j1,elbow=j2,wrist=j3"]) == 0


@pytest.mark.parametrize("extra,needle", [
    (["--plant", str(FIXTURES / "arm3_missing.xml")], "'wrist' is not in the MuJoCo model"),
    (["--plant", "mujoco", "--replace-actuators"], "--plant FILE.xml"),
    (["--joint-map", "a=b"], "--plant FILE.xml"),
    (["--plant", "model.urdf"], "'mujoco'"),
    (["--plant", "mujoco", "--mass-error", "5"], "not supported on a MuJoCo plant"),
])
def test_bad_plants_exit_2_in_one_line(tmp_path, capsys, extra, needle):
    assert main(["track", ARM3, "--duration", "0.3", "--out", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
