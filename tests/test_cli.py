"""The command line: outputs of `absmc paper`, and one-line errors with exit status 2."""

import json
import subprocess
import sys

import pytest

from absmc.cli import main

KEYS = {"settling_time_s", "velocity_settling_time_s", "chatter_amplitude_Nm",
        "torque_variation_Nm_per_s", "rms_error_rad", "max_abs_torque_Nm",
        "observer_rms_error_Nm", "gains"}


def _absmc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "absmc.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_paper_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["paper", "--out", str(out), "--duration", "1.0"]) == 0
    for name in ("metrics.json", "comparison.md", "fig2_tracking.png", "fig3_torques.png",
                 "fig4_observer.png", "run.npz"):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["controllers"]) == {"smc", "absmc", "ndo_absmc"}
    gains = [doc["controllers"][c]["gains"] for c in doc["controllers"]]
    assert gains[0] == gains[1] == gains[2]
    for name, entry in doc["controllers"].items():
        assert KEYS <= set(entry), name
        assert len(entry["settling_time_s"]) == 2
    assert doc["controllers"]["smc"]["observer_rms_error_Nm"] is None
    assert len(doc["controllers"]["ndo_absmc"]["observer_rms_error_Nm"]) == 2
    assert doc["scenario"]["duration_s"] == 1.0
    text = (out / "comparison.md").read_text()
    assert "4.8 / 4.9" in text and "ours" in text
    printed = capsys.readouterr().out
    assert "| NDO + adaptive backstepping SMC |" in printed


def test_paper_default_out_is_reported(tmp_path):
    r = _absmc("paper", "--duration", "0.2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "absmc-out" / "paper" / "metrics.json").exists()
    assert "absmc-out/paper" in r.stdout


@pytest.mark.parametrize("args,needle", [
    (["paper", "--duration", "-1"], "must be a finite number > 0"),
    (["paper", "--dt", "nan"], "must be a finite number > 0"),
    (["paper", "--duration", "0.001", "--dt", "0.01"], "longer than"),
    (["nosuchcommand"], "invalid choice"),
])
def test_bad_arguments_give_one_line_and_exit_2(args, needle):
    r = _absmc(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_unwritable_out_gives_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _absmc("paper", "--duration", "0.05", "--out", str(blocker))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("absmc: error: output path")
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("text,needle", [
    ("this is not XML\n", "malformed URDF that.urdf: not well-formed XML"),
    ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aa">]><robot name="&a;"/>',
     "refused URDF that.urdf: its DOCTYPE declares the XML entity 'a'"),
])
def test_info_on_a_bad_urdf_gives_one_line(tmp_path, text, needle):
    (tmp_path / "that.urdf").write_text(text)
    r = _absmc("info", "that.urdf", cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("absmc: error: ") and needle in lines[0], \
        r.stderr
    assert "Traceback" not in r.stderr


def test_out_holding_other_files_gives_one_line(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    r = _absmc("paper", "--duration", "0.05", "--out", str(tmp_path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "holds no absmc run (keep.txt)" in lines[0], r.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def _progress_lines(interval_s):
    import io

    from absmc.cli import Progress

    stream = io.StringIO()
    progress = Progress(stream, interval_s=interval_s)
    for k in range(101):
        progress("run", k / 100)
    return stream.getvalue().splitlines()


def test_progress_into_a_log_writes_whole_lines_not_one_per_percent():
    quick = _progress_lines(10.0)
    assert quick[0].strip() == "run           running ..." and "100%" in quick[-1]
    assert len(quick) == 2  # a quick run: start and end only
    every = _progress_lines(0.0)  # a slow run: a line whenever the interval has passed
    assert len(every) > 90 and "100%" in every[-1] and "\r" not in "".join(every)
