"""The safety flags of `absmc track` and `absmc paper`: defaults, reports, faults, --realtime.

`absmc track` runs behind effort saturation and a 1000 N·m/s rate limit unless
--no-safety; `absmc paper` has no layer unless a flag asks for one. Interventions go into
metrics.json, the summary and the last lines; a fault still writes the outputs, names the
fault on the last line and exits 3.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import absmc
from absmc.cli import FAULT_STATUS, _paper_safety, _track_safety, build_parser, main
from absmc.controllers import make_controller
from absmc.disturbances import paper_disturbance
from absmc.gains import Gains
from absmc.metrics import compute_metrics
from absmc.references import paper_reference
from absmc.track import DEFAULT_SAFETY

KINDS = ("saturated", "rate_limited", "position_guard", "held")


def _run(capsys, argv):
    """``absmc ARGV`` in-process: (exit status, stdout lines)."""
    code = main(argv)
    return code, capsys.readouterr().out.strip().splitlines()


def _doc(out):
    return json.loads((out / "metrics.json").read_text())


def _safety_lines(lines):
    return [line for line in lines if ": safety: " in line]


@pytest.mark.parametrize("argv,expected", [
    (["track", "ur5"], DEFAULT_SAFETY),
    (["track", "ur5", "--no-safety"], None),
    (["track", "ur5", "--torque-rate-limit", "none"],
     absmc.Safety(effort_limit=True, torque_rate_limit=None)),
    (["track", "ur5", "--no-torque-limit"],
     absmc.Safety(effort_limit=False, torque_rate_limit=1000.0)),
    (["track", "ur5", "--torque-rate-limit", "500", "--position-margin", "0.05",
      "--velocity-guard", "--hold-periods", "2"],
     absmc.Safety(effort_limit=True, torque_rate_limit=500.0, position_margin=0.05,
                  velocity_limit=True, hold_periods=2)),
    (["paper"], None),
    (["paper", "--torque-rate-limit", "none"], None),
    (["paper", "--torque-rate-limit", "1000"],
     absmc.Safety(effort_limit=False, torque_rate_limit=1000.0)),
    (["paper", "--velocity-limit", "3", "--hold-periods", "0"],
     absmc.Safety(effort_limit=False, velocity_limit=3.0, hold_periods=0)),
])
def test_the_flags_build_the_layer(argv, expected):
    args = build_parser().parse_args(argv)
    layer = _track_safety(args) if argv[0] == "track" else _paper_safety(args)
    assert layer == expected


def test_track_defaults_count_rate_limits_in_metrics_and_last_lines(track_ur5):
    # `absmc track ur5 --duration 0.3`, run once for the files that check it (conftest.py)
    out, code, lines = track_ur5.folder, track_ur5.code, track_ur5.lines
    assert code == 0
    doc = _doc(out)
    assert doc["scenario"]["safety"]["torque_rate_limit"] == 1000.0
    assert doc["scenario"]["safety"]["effort_limit"] is True
    shown = _safety_lines(lines)
    assert [line.split(":")[0] for line in shown] == ["ndo_absmc", "absmc"]
    assert lines[-2:] == shown  # the last lines
    for line, (name, entry) in zip(shown, doc["controllers"].items(), strict=True):
        report = entry["safety"]
        assert set(report) == {*KINDS, "fault"} and report["fault"] is None
        assert "safety_fault" not in entry and "rms_error_rad" in entry
        rate = sum(report["rate_limited"].values())
        assert rate > 0
        worst = max(report["rate_limited"], key=report["rate_limited"].get)
        saturated = sum(report["saturated"].values())
        most = max(report["saturated"], key=report["saturated"].get)
        assert line.startswith(f"{name}: safety: {rate} rate-limited ({worst} "
                               f"{report['rate_limited'][worst]}), {saturated} saturated"
                               + (f" ({most} {report['saturated'][most]}), " if saturated
                                  else ", "))
        assert line.endswith("0 position guard, 0 held; no fault")
    summary = (out / "summary.md").read_text()
    assert "## Safety layer" in summary and "torque rate ≤ 1000.0 N·m/s" in summary
    assert "| ndo_absmc | " in summary.split("## Safety layer")[1]


def test_no_safety_has_no_safety_key(tmp_path, capsys):
    out = tmp_path / "ur5"
    code, lines = _run(capsys, ["track", "ur5", "--duration", "0.2", "--no-safety",
                                "--out", str(out)])
    assert code == 0
    doc = _doc(out)
    assert doc["scenario"]["safety"] is None
    assert all("safety" not in entry for entry in doc["controllers"].values())
    assert not _safety_lines(lines) and lines[-1].startswith("wrote ")
    assert "Safety layer" not in (out / "summary.md").read_text()


def test_rate_limit_none_keeps_saturation_only(tmp_path, capsys):
    out = tmp_path / "ur5"
    code, lines = _run(capsys, ["track", "ur5", "--duration", "0.3", "--payload", "10",
                                "--controller", "ndo_absmc", "--torque-rate-limit", "none",
                                "--out", str(out)])
    assert code == 0
    doc = _doc(out)
    assert doc["scenario"]["safety"]["torque_rate_limit"] is None
    report = doc["controllers"]["ndo_absmc"]["safety"]
    assert sum(report["saturated"].values()) > 0  # 10 kg at the tool: the layer saturates
    assert sum(report["rate_limited"].values()) == 0
    assert "0 rate-limited, " in lines[-1] and " saturated (" in lines[-1]


def test_paper_has_no_layer_by_default_and_the_numbers_of_a_plain_simulate(tmp_path, capsys):
    out = tmp_path / "paper"
    code, lines = _run(capsys, ["paper", "--duration", "0.3", "--out", str(out)])
    assert code == 0 and not _safety_lines(lines)
    doc = _doc(out)
    assert "safety" not in doc["scenario"]
    robot = absmc.Robot.paper()
    for name, entry in doc["controllers"].items():
        assert "safety" not in entry and "safety_fault" not in entry
        ctrl = make_controller(name, robot, Gains.paper(), 1e-3)
        res = absmc.simulate(ctrl, paper_reference(), duration=0.3,
                             disturbance=paper_disturbance(0, nv=2), q0=np.array([0.1, 0.1]),
                             substeps=2)
        for key, value in compute_metrics(res).to_dict().items():
            if value is None:
                assert entry[key] is None, key
            else:
                np.testing.assert_allclose(entry[key], value, rtol=0, atol=1e-12, err_msg=key)


def test_paper_with_a_rate_limit_counts_interventions(tmp_path, capsys):
    out = tmp_path / "paper"
    code, lines = _run(capsys, ["paper", "--duration", "0.3", "--torque-rate-limit", "1000",
                                "--out", str(out)])
    assert code == 0
    doc = _doc(out)
    assert doc["scenario"]["safety"]["effort_limit"] is False
    assert doc["scenario"]["safety"]["torque_rate_limit"] == 1000.0
    for entry in doc["controllers"].values():
        assert sum(entry["safety"]["rate_limited"].values()) > 0
        assert sum(entry["safety"]["saturated"].values()) == 0
    assert [line.split(":")[0] for line in _safety_lines(lines)] == ["smc", "absmc",
                                                                     "ndo_absmc"]
    assert "## Safety layer" in (out / "comparison.md").read_text()


def test_a_fault_writes_the_outputs_names_it_last_and_exits_3(tmp_path, capsys):
    out = tmp_path / "ur5"
    code, lines = _run(capsys, ["track", "ur5", "--duration", "0.3", "--velocity-limit",
                                "0.01", "--out", str(out)])
    assert code == FAULT_STATUS == 3
    assert lines[-1].startswith("absmc: exit status 3: ndo_absmc: safety fault at t = ")
    assert "velocity above its guard" in lines[-1] and "outputs written" in lines[-1]
    doc = _doc(out)
    for name, entry in doc["controllers"].items():
        fault = entry["safety"]["fault"]
        assert fault["cause"] == "velocity above its guard" and fault["time"] < 0.3
        assert entry["safety_fault"].startswith("safety fault at t = ")
        assert "rms_error_rad" not in entry  # the run ended at the fault: no §6 metrics
        assert f"{name}: safety: " in "\n".join(lines)
    summary = (out / "summary.md").read_text()
    assert "velocity above its guard" in summary and "the run ended there" in summary
    assert (out / "run.npz").exists() and (out / "replay.html").exists()


def test_paper_fault_also_exits_3_with_its_outputs(tmp_path, capsys):
    out = tmp_path / "paper"
    code, lines = _run(capsys, ["paper", "--duration", "0.2", "--velocity-limit", "0.01",
                                "--out", str(out)])
    assert code == 3 and lines[-1].startswith("absmc: exit status 3: smc: safety fault")
    doc = _doc(out)
    assert all("safety_fault" in entry for entry in doc["controllers"].values())
    assert "velocity above its guard" in (out / "comparison.md").read_text()


def test_realtime_prints_the_jitter_and_writes_nothing_more(tmp_path, capsys):
    out = tmp_path / "paper"
    code, lines = _run(capsys, ["track", "paper", "--duration", "0.2", "--realtime",
                                "--out", str(out)])
    text = "\n".join(lines)
    assert "realtime rehearsal of ndo_absmc through absmc.loop (not written):" in text
    assert "1 kHz loop, " in text and "jitter p50 " in text and "compute p50 " in text
    if code == 3:  # a loaded machine: late periods in a row stopped the loop
        assert "late periods in a row" in lines[-1]
    else:
        assert code == 0 and lines[-1].startswith("ndo_absmc (realtime): safety: ")
    manifest = {p.name for p in out.iterdir()}
    assert "metrics.json" in manifest and not any("realtime" in n for n in manifest)


@pytest.mark.parametrize("argv,needle", [
    (["track", "paper", "--torque-rate-limit", "-5"], "argument --torque-rate-limit: '-5'"),
    (["track", "paper", "--torque-rate-limit", "fast"], "'fast' must be a finite number > 0 or"),
    (["track", "paper", "--position-margin", "abc"], "argument --position-margin: 'abc'"),
    (["track", "paper", "--velocity-limit", "0"], "argument --velocity-limit: '0'"),
    (["track", "paper", "--hold-periods", "-1"], "argument --hold-periods: '-1'"),
    (["track", "paper", "--velocity-guard", "--velocity-limit", "2"], "not allowed with"),
    (["paper", "--torque-rate-limit", "-5"], "argument --torque-rate-limit: '-5'"),
    (["paper", "--position-margin", "abc"], "argument --position-margin: 'abc'"),
    (["track", "paper", "--no-safety", "--position-margin", "0.1"],
     "--no-safety turns the safety layer off; drop --position-margin"),
])
def test_bad_values_exit_2_with_one_line(tmp_path, capsys, argv, needle):
    try:
        code = main([*argv, "--out", str(tmp_path / "out")])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "out").exists()
