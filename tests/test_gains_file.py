"""The gains file (docs/design.md §7.1): its round trip, its refusals with their lines, and
``--gains-file`` in ``absmc track``, ``absmc paper`` and ``absmc montecarlo``."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import pickle
import re
from types import SimpleNamespace

import numpy as np
import pytest

import absmc
import absmc.cli
import absmc.montecarlo as montecarlo
from absmc.controllers import CONTROLLERS
from absmc.errors import ConfigurationError, GainsError, OutputError
from absmc.gains import Gains
from absmc.gains_file import (
    MARKER,
    _by_joint,
    _key,
    _per_joint_text,
    _toml,
    controller_gains_pairs,
    gains_text,
    parse_gains_text,
    read_gains_file,
    write_gains_file,
)
from absmc.montecarlo import MonteCarloConfig, Sweep, run_trial
from absmc.paper import PaperScenario, metrics_document, paper_controller
from absmc.track import TrackScenario, run_track

tomllib = _toml()  # the standard library's, or tomli on Python 3.10
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")


def odd_gains(name, robot):
    """Controller ``name``'s default gains moved off round numbers (one ULP past ×1.001),
    each gain per joint (distinct values) wherever the law takes it so."""
    law = CONTROLLERS[name].gains_class.for_robot(robot)
    for f in dataclasses.fields(law):
        value = np.atleast_1d(np.asarray(getattr(law, f.name), dtype=float)) * 1.001
        one = float(np.nextafter(value[0], np.inf))
        law = law.replace(**{f.name: one})
        per_joint = tuple(float(np.nextafter(one * (1 + 1e-3 * i), np.inf))
                          for i in range(robot.nv))
        try:
            law = law.replace(**{f.name: per_joint})
        except GainsError:  # a gain the law takes as one number
            pass
    return law


class CliRun:
    """An in-process ``absmc`` command's exit status and what it printed."""

    def __init__(self, argv):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            self.code = absmc.cli.main(argv)
        self.out, self.err = out.getvalue(), err.getvalue()


def run_cli(argv, folder):
    """``absmc ARGV --out FOLDER`` in this process."""
    return CliRun([*argv, "--out", str(folder)])


def one_line(argv, needle):
    """``absmc ARGV`` exits 2 with one error line holding ``needle``, no traceback."""
    run = CliRun(argv)
    errors = [line for line in run.err.splitlines() if line.startswith("absmc: error: ")]
    assert run.code == 2 and len(errors) == 1 and needle in errors[0], run.err
    assert "Traceback" not in run.err
    assert all(line.startswith(("absmc", "  ")) for line in run.err.strip().splitlines())
    return errors[0]


def write(tmp_path, text, name="gains.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def refused(path, robot, pattern, base=None):
    """read_gains_file refuses ``path``; the message matches ``pattern``; returns it."""
    with pytest.raises(GainsError) as info:
        read_gains_file(path, robot, base=base)
    message = str(info.value)
    assert re.search(pattern, message), message
    return message


# ----------------------------------------------------------------------------- round trip
@pytest.mark.parametrize("robot_name", ["ur5", "paper"])
def test_every_controller_reads_back_bit_identical(tmp_path, robot_copy, robot_name):
    robot = robot_copy(robot_name)
    gains = {name: odd_gains(name, robot) for name in CONTROLLERS}
    per_joint = [n for n, g in gains.items()
                 if any(isinstance(getattr(g, f.name), tuple) for f in dataclasses.fields(g))]
    assert len(per_joint) == len(CONTROLLERS)  # every law has some per-joint gain here
    path = write_gains_file(tmp_path / "all.toml", robot, gains, header="from the test")
    back = read_gains_file(path, robot)
    assert list(back) == list(gains) and back == gains
    for name, law in gains.items():
        assert type(back[name]) is type(law)
        for f in dataclasses.fields(law):
            mine = np.atleast_1d(getattr(law, f.name))
            read = np.atleast_1d(getattr(back[name], f.name))
            assert [x.hex() for x in map(float, read)] == [x.hex() for x in map(float, mine)]
            assert not np.array_equal(mine, np.atleast_1d(getattr(
                CONTROLLERS[name].gains_class.for_robot(robot), f.name)))
    text = path.read_text(encoding="utf-8")
    assert text.startswith(f"{MARKER}: from the test\n")
    assert tomllib.loads(text)["robot"] == robot.name


def test_per_joint_gains_are_written_by_joint_name(tmp_path, ur5):
    law = Gains.for_robot(ur5).replace(eta=tuple(float(i + 1) for i in range(6)))
    path = write_gains_file(tmp_path / "g.toml", ur5, {"ndo_absmc": law})
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert data["ndo_absmc"]["eta"] == {j: float(i + 1) for i, j in enumerate(UR5_JOINTS)}
    assert data["ndo_absmc"]["c1"] == 4.0 and isinstance(data["ndo_absmc"]["eps"], float)


def test_a_header_of_several_lines_stays_comments(ur5):
    text = gains_text(ur5, {"smc": Gains.for_robot(ur5)},
                      header="absmc tune ur5\nsecond line\x00 with a NUL\r\nthird = 3")
    lines = text.splitlines()
    assert lines[:3] == [f"{MARKER}: absmc tune ur5", "# second line  with a NUL",
                         "# third = 3"]
    assert "third" not in tomllib.loads(text)


@pytest.mark.parametrize("name", ["plain_name", "with.dot", 'qu"ote', "back\\slash",
                                  "tab\there", "ünïcode", "new\nline", "sp ace"])
def test_a_key_of_any_name_reads_back(name):
    assert tomllib.loads(f"{_key(name)} = 1") == {name: 1}


def test_a_joint_of_several_degrees_of_freedom_takes_a_list():
    robot = SimpleNamespace(name="r", nv=4, joint_names=("a", "ball"),
                            dof_joint_names=("a", "ball", "ball", "ball"))
    assert _per_joint_text((1.0, 2.0, 3.0, 4.0), robot) == "{ a = 1.0, ball = [2.0, 3.0, 4.0] }"
    assert _by_joint({"a": 1, "ball": [2, 3, 4]}, robot, "x") == (1.0, 2.0, 3.0, 4.0)
    assert _by_joint({"ball": 5, "a": 1}, robot, "x") == (1.0, 5.0, 5.0, 5.0)
    with pytest.raises(GainsError, match="joint ball has 3 degree"):
        _by_joint({"a": 1, "ball": [2, 3]}, robot, "x")


def test_missing_gains_come_from_the_default_rule_or_the_base(tmp_path, ur5, paper):
    path = write(tmp_path, "[ndo_absmc]\nc1 = 5\n[super_twisting]\n[smc]\n")
    got = read_gains_file(path, ur5)
    assert got["ndo_absmc"] == Gains.for_robot(ur5).replace(c1=5.0)
    assert got["super_twisting"] == CONTROLLERS["super_twisting"].gains_class.for_robot(ur5)
    on_paper = read_gains_file(path, paper, base=Gains.paper())
    assert on_paper["ndo_absmc"] == Gains.paper().replace(c1=5.0)
    assert on_paper["smc"] == Gains.paper()
    assert on_paper["super_twisting"] == CONTROLLERS["super_twisting"].gains_class.for_robot(
        paper)  # the base is not of its class: its own rule


def test_a_per_joint_gain_may_be_one_number_a_list_or_a_dotted_table(tmp_path, ur5):
    text = ("[ndo_absmc]\neta = 2.5\nrho = [1, 2, 3, 4, 5, 6]\n"
            "[ndo_absmc.gamma]\n" + "".join(f"{j} = {i + 7}\n" for i, j in enumerate(UR5_JOINTS)))
    got = read_gains_file(write(tmp_path, text), ur5)["ndo_absmc"]
    assert got.eta == 2.5
    assert got.rho == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert got.gamma == tuple(float(i + 7) for i in range(6))


def test_a_byte_order_mark_and_comments_are_fine(tmp_path, paper):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf# made by hand\nrobot = 'paper'  # any name\n[smc]\nk1 = 7\n")
    assert read_gains_file(path, paper)["smc"].k1 == 7.0


# ----------------------------------------------------------------------------- refusals
def test_an_unknown_controller_names_its_line_and_the_known_ones(tmp_path, ur5):
    path = write(tmp_path, '# absmc gains file\nrobot = "ur5"\n\n[ndo_absmc]\nc1 = 4\n\n'
                 "[pid]\nkp = 3\n")
    message = refused(path, ur5, rf"^{re.escape(str(path))}:7: unknown controller \[pid\]")
    assert "ndo_absmc" in message and "super_twisting" in message


def test_an_unknown_gain_names_its_line_and_lists_the_known_ones(tmp_path, ur5):
    path = write(tmp_path, "[smc]\nc1 = 4\n\n[super_twisting]\nlam = 10\n  kp = 3\n")
    message = refused(path, ur5, rf"^{re.escape(str(path))}:6: unknown gain 'kp' of "
                                 "controller super_twisting")
    assert "its gains: lam, k1, k2, k3" in message


def test_a_joint_not_in_the_robot_names_its_line(tmp_path, ur5):
    path = write(tmp_path, "[smc]\nc1 = 4\neta = { shoulder_pan_joint = 1, joint7 = 2 }\n")
    message = refused(path, ur5, rf"^{re.escape(str(path))}:3: gain eta of smc: joint "
                                 "'joint7' is not a controlled joint of robot 'ur5'")
    assert "wrist_3_joint" in message


def test_a_missing_joint_names_its_line_and_the_joints(tmp_path, ur5):
    joints = ", ".join(f"{j} = 1" for j in UR5_JOINTS[:4])
    path = write(tmp_path, f"[absmc]\n\n\nrho = {{ {joints} }}\n")
    refused(path, ur5, rf"^{re.escape(str(path))}:4: gain rho of absmc: no value for joints "
                       "wrist_2_joint, wrist_3_joint")


def test_a_missing_joint_in_a_dotted_table_names_the_table(tmp_path, ur5):
    text = "[smc]\nc1 = 4\n[smc.eta]\n" + "".join(f"{j} = 1\n" for j in UR5_JOINTS[1:])
    refused(write(tmp_path, text), ur5, r":3: gain eta of smc: no value for joint "
                                        "shoulder_pan_joint")


@pytest.mark.parametrize("value, shown", [
    ("0", "0"), ("-1.5", "-1.5"), ("nan", "nan"), ("inf", "inf"), ("'4'", "'4'"),
    ("true", "True"), ("1" + "0" * 400, "1000"), ("{}", None), ("[1, 2, 3]", None),
])
def test_a_value_that_is_no_positive_finite_number_names_its_line(tmp_path, paper, value,
                                                                   shown):
    path = write(tmp_path, f"robot = 'paper'\n[tde]\nkp = 80\nkd = {value}\n")
    message = refused(path, paper, rf"^{re.escape(str(path))}:4: gain kd of tde")
    if shown is not None:
        assert shown in message


def test_a_bad_joint_value_names_the_joint(tmp_path, ur5):
    values = ", ".join(f"{j} = {-2 if j == 'elbow_joint' else 1}" for j in UR5_JOINTS)
    refused(write(tmp_path, f"[pd_gravity]\nkp = {{ {values} }}\n"), ur5,
            r":2: gain kp of pd_gravity, joint elbow_joint = -2 is not a positive finite number")


def test_a_list_of_the_wrong_length_is_refused(tmp_path, paper):
    refused(write(tmp_path, "[smc]\neta = [1, 2, 3]\n"), paper,
            r":2: gain eta of smc: a list of 3 numbers, the robot has nv = 2")


def test_a_condition_of_the_law_is_prefixed_with_the_file_and_line(tmp_path, ur5):
    path = write(tmp_path, "[ndo_absmc]\nc1 = 4\n[nftsmc]\nk = 80\np1 = 1.2\n")
    refused(path, ur5, rf"^{re.escape(str(path))}:5: nftsmc: gain p1 = 1.2 must be > p2")
    path = write(tmp_path, "[ndo_absmc]\nc1 = 0.01\nk1 = 0.01\ngamma = 0.1\n")
    refused(path, ur5, r":2: ndo_absmc: gains break Q ≻ 0")
    joints = ", ".join(f"{j} = 50" for j in UR5_JOINTS)
    path = write(tmp_path, f"[computed_torque_ndo]\nkp = 80\neps = {{ {joints} }}\n")
    refused(path, ur5, r":3: computed_torque_ndo: gain eps must be one number")


def test_a_toml_syntax_error_gives_the_file_and_tomllibs_line(tmp_path, ur5):
    path = write(tmp_path, "[ndo_absmc]\nc1 = 4\neps = = 80\n")
    refused(path, ur5, rf"^{re.escape(str(path))}: not a TOML file: .*line 3")
    path = write(tmp_path, "[ndo_absmc]\nc1 = 4\nc1 = 5\n")  # a gain twice: TOML's own error
    refused(path, ur5, r"line 3")


@pytest.mark.parametrize("text, pattern", [
    ("robot = 3\n[smc]\n", r":1: robot must be a string"),
    ("c1 = 4\n[smc]\n", r":1: c1 is outside any controller's table"),
    ("[smc]\nc1 = 4\n[[absmc]]\nc1 = 4\n", r":3: absmc must be a table \[absmc\]"),
    ("smc = 4\n", r":1: smc must be a table \[smc\]"),
])
def test_what_is_not_a_controller_table_is_refused(tmp_path, paper, text, pattern):
    refused(write(tmp_path, text), paper, pattern)


def test_a_file_that_cannot_be_read_is_one_clear_error(tmp_path, paper):
    refused(tmp_path / "nope.toml", paper, r"^gains file .*nope\.toml not found$")
    refused(tmp_path, paper, r"is not a regular file")
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"[smc]\n# caf\xe9\n")
    refused(path, paper, r"latin1\.toml:2: not UTF-8 text")


# ----------------------------------------------------------------------------- writing
def test_writing_refuses_a_file_absmc_did_not_write(tmp_path, paper):
    path = write(tmp_path, "[smc]\nc1 = 4\n", name="mine.toml")
    with pytest.raises(OutputError, match="is not an absmc gains file"):
        write_gains_file(path, paper, {"smc": Gains.paper()})
    assert path.read_text() == "[smc]\nc1 = 4\n"
    with pytest.raises(OutputError, match="is not a file"):
        write_gains_file(tmp_path, paper, {"smc": Gains.paper()})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.toml"]  # no temporary file


def test_writing_replaces_its_own_gains_file(tmp_path, paper):
    path = tmp_path / "g.toml"
    write_gains_file(path, paper, {"smc": Gains.paper()})
    write_gains_file(path, paper, {"absmc": Gains.paper().replace(k1=9.0)})
    assert read_gains_file(path, paper) == {"absmc": Gains.paper().replace(k1=9.0)}
    assert [p.name for p in tmp_path.iterdir()] == ["g.toml"]


@pytest.mark.parametrize("gains, pattern", [
    ({"pid": Gains.paper()}, "unknown controller 'pid'"),
    ({"super_twisting": Gains.paper()}, "must be a SuperTwistingGains, got Gains"),
    ({"smc": Gains.paper().replace(eta=(1.0, 2.0, 3.0))}, "gain eta has 3 entries"),
])
def test_bad_gains_are_refused_and_nothing_written(tmp_path, paper, gains, pattern):
    with pytest.raises(GainsError, match=pattern):
        write_gains_file(tmp_path / "g.toml", paper, gains)
    assert list(tmp_path.iterdir()) == []


def test_the_text_parses_as_written(ur5):
    gains = {"slotine_li": odd_gains("slotine_li", ur5), "adrc": odd_gains("adrc", ur5)}
    assert parse_gains_text(gains_text(ur5, gains), ur5) == gains


# ----------------------------------------------------------------------------- scenarios
def test_scenarios_keep_controller_gains_as_sorted_pairs(paper):
    smc, st = Gains.paper().replace(k1=7.0), odd_gains("super_twisting", paper)
    scenario = TrackScenario(controller_gains={"smc": smc, "super_twisting": st})
    assert scenario.controller_gains == (("smc", smc), ("super_twisting", st))
    again = TrackScenario(controller_gains=[("super_twisting", st), ("smc", smc)])
    assert again == scenario and hash(again) == hash(scenario)
    assert pickle.loads(pickle.dumps(scenario)) == scenario
    assert scenario.law_gains("smc", paper) is smc
    assert scenario.law_gains("absmc", paper) == Gains.for_robot(paper)
    assert scenario.law_gains("absmc", paper, Gains.paper()) == Gains.paper()
    config = MonteCarloConfig(robot="paper", controller_gains={"smc": smc})
    assert pickle.loads(pickle.dumps(config)) == config
    assert config.controller_gains == (("smc", smc),)
    sc = PaperScenario(controller_gains={"smc": smc})
    assert sc.law_gains("smc", paper) is smc and sc.law_gains("absmc", paper) == Gains.paper()


@pytest.mark.parametrize("value, error, pattern", [
    ({"pid": Gains.paper()}, ConfigurationError, "unknown controller 'pid'"),
    ({"tde": Gains.paper()}, GainsError, "must be a TDEGains"),
    ([("smc", Gains.paper()), ("smc", Gains.paper())], ConfigurationError, "given twice"),
    (["smc"], ConfigurationError, "not a \\(name, gains\\) pair"),
])
def test_scenarios_refuse_bad_controller_gains(value, error, pattern):
    with pytest.raises(error, match=pattern):
        controller_gains_pairs(value)
    with pytest.raises(error, match=pattern):
        TrackScenario(controller_gains=value)
    with pytest.raises(error, match=pattern):
        MonteCarloConfig(robot="paper", controller_gains=value)


def test_run_track_gives_a_controller_its_own_gains(paper):
    own = Gains.paper().replace(k1=3.0, eps=40.0)
    short = dict(duration=0.1, controllers=("ndo_absmc", "absmc"))
    _, _, by_file = run_track(paper, TrackScenario(**short, controller_gains={"ndo_absmc": own}))
    _, _, shared = run_track(paper, TrackScenario(**short, gains=own))
    _, _, default = run_track(paper, TrackScenario(**short))
    assert np.array_equal(by_file["ndo_absmc"].tau, shared["ndo_absmc"].tau)
    assert not np.array_equal(by_file["ndo_absmc"].tau, default["ndo_absmc"].tau)
    assert np.array_equal(by_file["absmc"].tau, default["absmc"].tau)  # no entry: its rule


def test_a_trial_runs_with_the_configs_gains(paper):
    own = Gains.for_robot(paper).replace(c1=1.0, k1=1.5)
    base = MonteCarloConfig(robot="paper", trials=1, duration=0.2, controllers=("ndo_absmc",))
    (tuned,) = run_trial(dataclasses.replace(base, controller_gains={"ndo_absmc": own}), 0)
    (default,) = run_trial(base, 0)
    assert not tuned["diverged"] and tuned["rms_error_rad"] != default["rms_error_rad"]


def test_the_paper_run_uses_and_records_its_own_gains(paper):
    own = Gains.paper().replace(delta=0.5)
    scenario = PaperScenario(duration=0.05, controller_gains={"smc": own})
    assert paper_controller("smc", paper, scenario).gains == own
    assert paper_controller("absmc", paper, scenario).gains == Gains.paper()
    from absmc.paper import paper_metrics, run_paper

    results = run_paper(scenario, ("smc", "absmc"))
    doc = metrics_document(scenario, results, paper_metrics(results))
    assert doc["controllers"]["smc"]["gains"] == own.to_dict()
    assert doc["controllers"]["absmc"]["gains"] == Gains.paper().to_dict()


# ----------------------------------------------------------------------------- command line
def test_track_runs_and_records_the_files_gains(tmp_path, ur5):
    own = odd_gains("ndo_absmc", ur5)
    path = write_gains_file(tmp_path / "tuned.toml", ur5, {
        "ndo_absmc": own, "super_twisting": odd_gains("super_twisting", ur5)})
    run = run_cli(["track", "ur5", "--gains-file", str(path), "--duration", "0.2"],
                  tmp_path / "out")
    assert run.code == 0, run.err
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["controllers"]["ndo_absmc"]["gains"] == own.to_dict()
    assert doc["controllers"]["absmc"]["gains"] == Gains.for_robot(ur5).to_dict()
    assert "super_twisting" not in doc["controllers"]
    assert (f"absmc: warning: gains file {path}: super_twisting not run (--controller), its "
            "gains not used") in run.err.splitlines()
    assert (tmp_path / "out" / "summary.md").exists()


def test_track_applies_gains_on_top_of_the_file(tmp_path, paper):
    path = write_gains_file(tmp_path / "g.toml", paper, {
        "ndo_absmc": Gains.for_robot(paper).replace(k1=7.0, eps=60.0),
        "tde": odd_gains("tde", paper)})
    run = run_cli(["track", "paper", "--gains-file", str(path), "--gains", "eps=70",
                   "--controller", "ndo_absmc,absmc,tde", "--duration", "0.1"], tmp_path / "out")
    assert run.code == 0, run.err
    got = json.loads((tmp_path / "out" / "metrics.json").read_text())["controllers"]
    assert got["ndo_absmc"]["gains"] == Gains.for_robot(paper).replace(
        k1=7.0, eps=70.0).to_dict()
    assert got["absmc"]["gains"] == Gains.for_robot(paper).replace(eps=70.0).to_dict()
    assert got["tde"]["gains"] == odd_gains("tde", paper).to_dict()


BAD_FILES = {
    "unknown controller": ("[pid]\nkp = 1\n", "bad.toml:1: unknown controller [pid]"),
    "unknown gain": ("[smc]\n\nkp = 1\n", "bad.toml:3: unknown gain 'kp' of controller smc"),
    "bad value": ("[smc]\nc1 = -4\n", "bad.toml:2: gain c1 of smc = -4 is not a positive"),
    "syntax": ("[smc\n", "bad.toml: not a TOML file:"),
    "condition": ("[absmc]\nk1 = 0.001\nc1 = 0.001\ngamma = 0.01\n", "bad.toml:3: absmc: gains "
                  "break Q"),
}


@pytest.mark.parametrize("command", [["track", "paper"], ["paper"], ["montecarlo", "paper"]])
@pytest.mark.parametrize("case", list(BAD_FILES))
def test_a_bad_gains_file_is_one_line_and_nothing_written(tmp_path, command, case):
    text, needle = BAD_FILES[case]
    path = write(tmp_path, text, name="bad.toml")
    line = one_line([*command, "--gains-file", str(path), "--controller"
                             if command[0] != "paper" else "--controllers", "smc,absmc",
                             "--out", str(tmp_path / "out")], needle)
    assert line.startswith("absmc: error: ") and str(path) in line
    assert not (tmp_path / "out").exists()


def test_a_missing_gains_file_is_one_line(tmp_path):
    one_line(["track", "paper", "--gains-file", str(tmp_path / "no.toml"), "--out",
                      str(tmp_path / "out")], f"gains file {tmp_path / 'no.toml'} not found")
    assert not (tmp_path / "out").exists()


def test_montecarlo_passes_the_files_gains_to_its_trials(tmp_path, paper, monkeypatch):
    own = Gains.for_robot(paper).replace(c1=2.0)
    path = write_gains_file(tmp_path / "g.toml", paper, {"ndo_absmc": own})
    seen = []

    def here(config, scheduler=None, workers=2, progress=None):  # the trials in this process
        seen.append(config)
        return Sweep([row for i in range(config.trials) for row in run_trial(config, i)], 0)

    monkeypatch.setattr(montecarlo, "run_sweep", here)
    run = run_cli(["montecarlo", "paper", "-n", "1", "--duration", "0.1", "--gains-file",
                   str(path), "--controller", "ndo_absmc,smc"], tmp_path / "mc")
    assert run.code == 0, run.err
    assert seen[0].controller_gains == (("ndo_absmc", own),)
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["config"]["controller_gains"] == {"ndo_absmc": own.to_dict()}


def test_paper_reads_missing_gains_from_the_papers(tmp_path, paper):
    path = write(tmp_path, "[ndo_absmc]\neps = 60\n[tde]\nkp = 50\n")
    run = run_cli(["paper", "--gains-file", str(path), "--duration", "0.05",
                   "--controllers", "tde"], tmp_path / "out")
    assert run.code == 0, run.err
    got = json.loads((tmp_path / "out" / "metrics.json").read_text())["controllers"]
    assert got["ndo_absmc"]["gains"] == Gains.paper().replace(eps=60.0).to_dict()
    assert got["smc"]["gains"] == Gains.paper().to_dict()
    assert math.isclose(got["tde"]["gains"]["kp"], 50.0)
    comparison = (tmp_path / "out" / "comparison.md").read_text()
    assert "Each method's own gains for ndo_absmc, tde (from a gains file" in comparison


@pytest.mark.slow
@pytest.mark.xdist_group("dask")  # one Dask cluster at a time
def test_montecarlo_on_dask_runs_the_files_gains_on_its_workers(tmp_path, paper):
    own = Gains.for_robot(paper).replace(c1=2.0, eps=45.0)
    path = write_gains_file(tmp_path / "g.toml", paper, {"ndo_absmc": own})
    run = run_cli(["montecarlo", "paper", "-n", "2", "--duration", "0.2", "--workers", "1",
                   "--gains-file", str(path), "--controller", "ndo_absmc"], tmp_path / "mc")
    assert run.code == 0, run.err
    config = MonteCarloConfig(robot="paper", trials=2, duration=0.2,
                              controllers=("ndo_absmc",), controller_gains={"ndo_absmc": own})
    here = [run_trial(config, i)[0]["rms_error_rad"] for i in range(2)]
    default = run_trial(dataclasses.replace(config, controller_gains=()), 0)[0]
    with open(tmp_path / "mc" / "trials.csv", newline="") as f:
        there = [float(row["rms_error_rad"]) for row in csv.DictReader(f)]
    assert there == pytest.approx(here, rel=1e-12)
    assert there[0] != pytest.approx(default["rms_error_rad"], rel=1e-6)
