"""Hostile and bad input (issue 6, item 5): each refused with a clear absmc error.

Not-XML files, XML entity bombs and external entities, massless links that make M(q)
singular, NaN/inf in states, references and disturbances, wrong shapes and bad
settings, and output folders that cannot be written or hold an earlier run.
"""

from __future__ import annotations

import json
import resource
import sys
import warnings

import numpy as np
import pytest
from example_robot_data.robots_loader import ROBOTS

import absmc
from absmc import figures
from absmc.cli import main
from absmc.disturbances import Disturbance
from absmc.errors import (
    AbsmcError,
    ConfigurationError,
    DivergenceError,
    NonFiniteError,
    OutputError,
    RobotModelError,
    ShapeError,
)
from absmc.output import MANIFEST, RUN_FILES, run_folder
from absmc.references import FunctionReference
from absmc.robot import ROBOTS_DIR, Robot, load_robot
from absmc.track import TrackScenario, run_track, write_track_outputs
from absmc.urdf import read_urdf

PAPER_URDF = ROBOTS_DIR / "two_link_paper.urdf"


def inertial(mass="1", inertia="0.01", xyz="0.5 0 0"):
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f'<inertia ixx="{inertia}" iyy="{inertia}" izz="{inertia}" ixy="0" ixz="0" '
            'iyz="0"/></inertial>')


def two_link(l1=None, l2=None, j2_origin="1 0 0", head="", robot_name="arm"):
    """A planar 2-link arm; ``l1``/``l2`` replace a link's <inertial> ('' for none)."""
    l1 = inertial() if l1 is None else l1
    l2 = inertial() if l2 is None else l2
    limit = '<limit lower="-3" upper="3" effort="10" velocity="3"/>'
    return f"""<?xml version="1.0"?>
{head}<robot name="{robot_name}">
  <link name="base"/>
  <link name="l1">{l1}</link>
  <link name="l2">{l2}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/>{limit}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="{j2_origin}"/><axis xyz="0 0 1"/>{limit}</joint>
</robot>
"""


def write(tmp_path, name, text, encoding="utf-8"):
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


def one_line_error(capsys, argv, needle):
    """``absmc ARGV`` returns 2, its last stderr line holding ``needle``; returns stderr."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("absmc") and needle in last, err
    assert "Traceback" not in err
    return err


# ----------------------------------------------------------------------------- 1. not XML
@pytest.mark.parametrize("text", ["plain text, not XML", "", "\x00\x01binary", "<robot"])
def test_not_xml_is_a_robot_model_error(tmp_path, text):
    with pytest.raises(RobotModelError, match="malformed URDF"):
        load_robot(write(tmp_path, "that.urdf", text))


def test_not_xml_at_the_command_line(tmp_path, capsys):
    path = write(tmp_path, "that.urdf", "this is not XML at all\n")
    one_line_error(capsys, ["info", str(path)], "malformed URDF")


# ----------------------------------------------------------------------------- 2. entities
def billion_laughs(levels=9) -> str:
    lines = ['<?xml version="1.0"?>', "<!DOCTYPE robot [", ' <!ENTITY lol0 "lol">']
    for i in range(1, levels + 1):
        lines.append(f' <!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">')
    lines += ["]>", f'<robot name="&lol{levels};"><link name="a"/></robot>']
    return "\n".join(lines)


@pytest.fixture
def no_parsing(monkeypatch):
    """Fail the test if any full XML parse of the URDF starts."""
    import xml.etree.ElementTree as ElementTree

    import yourdfpy

    def forbidden(*args, **kwargs):
        raise AssertionError("the file reached a full XML parser")

    monkeypatch.setattr(ElementTree, "parse", forbidden)
    monkeypatch.setattr(ElementTree, "fromstring", forbidden)  # absmc.urdf parses bytes
    monkeypatch.setattr(yourdfpy.URDF, "load", forbidden)


def test_billion_laughs_is_refused_before_parsing(tmp_path, no_parsing):
    path = write(tmp_path, "bomb.urdf", billion_laughs())
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(RobotModelError, match=r"refused URDF .*XML entity 'lol0'"):
        read_urdf(path)
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # kB on Linux
    assert grown_kb < 200 * 1024


def test_billion_laughs_through_load_robot_and_cli(tmp_path, capsys):
    path = write(tmp_path, "bomb.urdf", billion_laughs())
    with pytest.raises(RobotModelError, match="entity"):
        load_robot(path)
    one_line_error(capsys, ["info", str(path)], "XML entity 'lol0'")


def test_quadratic_blowup_is_refused(tmp_path, no_parsing):
    big = "a" * 100_000
    text = (f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY a "{big}">]>\n'
            f'<robot name="r">{"&a;" * 20_000}</robot>')
    with pytest.raises(RobotModelError, match="XML entity 'a'"):
        read_urdf(write(tmp_path, "quadratic.urdf", text))


def test_utf16_bomb_is_refused(tmp_path, no_parsing):
    path = write(tmp_path, "bomb16.urdf", billion_laughs(), encoding="utf-16")
    with pytest.raises(RobotModelError, match="XML entity"):
        read_urdf(path)


@pytest.mark.parametrize("head,needle", [
    ('<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n',
     "external XML entity 'xxe' ('file:///etc/passwd')"),
    ('<!DOCTYPE robot [<!ENTITY % dtd SYSTEM "http://example.invalid/x.dtd"> %dtd;]>\n',
     "external XML entity 'dtd'"),
    ('<!DOCTYPE robot SYSTEM "file:///etc/passwd">\n', "external DTD 'file:///etc/passwd'"),
    ('<!DOCTYPE robot PUBLIC "-//x//y" "http://example.invalid/robot.dtd">\n',
     "external DTD 'http://example.invalid/robot.dtd'"),
])
def test_external_entities_and_dtds_are_refused(tmp_path, head, needle, no_parsing):
    text = two_link(head=head, robot_name="r&xxe;" if "xxe" in head else "arm")
    with pytest.raises(RobotModelError, match="refused URDF") as info:
        read_urdf(write(tmp_path, "xxe.urdf", text))
    assert needle in str(info.value)
    assert "root:" not in str(info.value)  # nothing of /etc/passwd was read into it


def test_external_entity_at_the_command_line(tmp_path, capsys):
    head = '<!DOCTYPE robot [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n'
    path = write(tmp_path, "xxe.urdf", two_link(head=head, robot_name="r&xxe;"))
    one_line_error(capsys, ["info", str(path)], "external XML entity 'xxe'")


@pytest.mark.parametrize("head", [
    "<!DOCTYPE robot>\n",
    '<!-- <!ENTITY lol "not a declaration, a comment"> -->\n',
    '<!DOCTYPE robot [<!ELEMENT robot ANY>]>\n',
])
def test_harmless_prologs_still_load(tmp_path, head):
    robot = load_robot(write(tmp_path, "ok.urdf", two_link(head=head)))
    assert robot.nv == 2


# ----------------------------------------------------------------------------- 3. masses
@pytest.mark.parametrize("l2", ["", inertial(mass="0", inertia="0")])
def test_massless_last_link_names_its_joint(tmp_path, l2):
    with pytest.raises(RobotModelError, match=r"joint 'j2' moves no mass") as info:
        load_robot(write(tmp_path, "massless.urdf", two_link(l2=l2)))
    assert "singular" in str(info.value)


def test_everything_massless_names_the_first_joint(tmp_path):
    with pytest.raises(RobotModelError, match=r"joint 'j1' moves no mass"):
        load_robot(write(tmp_path, "ghost.urdf", two_link(l1="", l2="")))


def test_point_mass_on_the_axis_is_massless_about_it(tmp_path):
    # all of l2's mass sits on j2's axis and it has no rotational inertia
    l2 = inertial(mass="1", inertia="0", xyz="0 0 0")
    with pytest.raises(RobotModelError, match=r"joint 'j2' moves no mass"):
        load_robot(write(tmp_path, "on_axis.urdf", two_link(l2=l2)))


def test_two_joints_on_one_axis_with_a_massless_link_between(tmp_path):
    # j2 sits on j1's axis with massless l1 between: M = [[a, a], [a, a]], M_22 > 0
    text = two_link(l1="", j2_origin="0 0 0")
    with pytest.raises(RobotModelError, match=r"singular at the home configuration: joint "
                       r"'j2' adds no inertia"):
        load_robot(write(tmp_path, "coaxial.urdf", text))


def test_massless_joint_can_be_locked(tmp_path):
    path = write(tmp_path, "massless.urdf", two_link(l2=""))
    robot = Robot.from_urdf(path, joints=["j1"])
    assert robot.joint_names == ("j1",) and "j2" in robot.locked_joints


@pytest.mark.parametrize("mass,inertia,needle", [  # urdfdom would drop the <inertial>
    ("nan", "0.01", "<mass> value='nan' is not a finite number"),
    ("-1", "0.01", "has mass -1 kg: not a physical mass"),
    ("1", "inf", "<inertia> ixx='inf' is not a finite number"),
    ("1", "nan", "<inertia> ixx='nan' is not a finite number"),
])
def test_non_finite_or_negative_mass_is_refused(tmp_path, mass, inertia, needle):
    text = two_link(l2=inertial(mass=mass, inertia=inertia))
    with pytest.raises(RobotModelError, match=rf"link 'l2'.*{needle}"):
        load_robot(write(tmp_path, "bad_mass.urdf", text))


def test_massless_urdf_at_the_command_line(tmp_path, capsys):
    path = write(tmp_path, "massless.urdf", two_link(l2=""))
    one_line_error(capsys, ["info", str(path)], "joint 'j2' moves no mass")


def test_robot_built_from_a_singular_model_is_refused(tmp_path):
    good = load_robot(write(tmp_path, "arm.urdf", two_link()))
    model = good.model.copy()
    model.inertias[2] = absmc.robot.pin.Inertia.Zero()
    with pytest.raises(RobotModelError, match="joint 'j2' moves no mass"):
        Robot(model, name="hand_made")
    with pytest.raises(ShapeError, match="q_home"):
        Robot(good.model, name="bad_home", q_home=np.zeros(3))


def test_paper_arm_with_point_masses_still_loads():
    robot = Robot.paper()
    M = robot.mass_matrix(robot.q_home)
    assert np.all(np.linalg.eigvalsh(M) > 0)


@pytest.mark.slow  # parses 20+ arms' URDFs and meshes: ~20 s of CPU
@pytest.mark.xdist_group("every_fixed_base_arm")  # each arm's URDF parsed once (conftest.py)
def test_every_fixed_base_example_robot_still_loads(robot_copy):
    names = [n for n, c in sorted(ROBOTS.items()) if not c.free_flyer and c.urdf_filename]
    assert len(names) >= 20
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in names:
            robot = robot_copy(name)  # load_robot(name), once per process
            assert np.all(np.linalg.eigvalsh(robot.mass_matrix(robot.q_home)) > 0), name


def test_massless_gripper_fingers_are_refused_only_when_controlled():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_robot("bravo7_gripper").nv == 6  # fingers locked by default
        with pytest.raises(RobotModelError, match="'bravo_finger1_joint' moves no mass"):
            load_robot("bravo7_gripper", joints="all")


# ----------------------------------------------------------------------------- 4. NaN, inf
class BadAfter(Disturbance):
    """Zero, then ``value`` on joint 2 from time ``t0`` [s] on."""

    def __init__(self, t0, value):
        self.t0, self.value = t0, value

    def __call__(self, t, q, v):
        d = np.zeros(2)
        if t >= self.t0:
            d[1] = self.value
        return d


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("controller", ["smc", "absmc", "ndo_absmc"])
def test_non_finite_disturbance_ends_in_divergence_error(controller, value):
    robot = absmc.load_robot("paper")
    ctrl = absmc.make_controller(controller, robot)
    with pytest.raises(DivergenceError) as info:
        absmc.simulate(ctrl, absmc.paper_reference(), duration=0.1,
                       disturbance=BadAfter(0.0205, value))
    err = info.value
    assert 0.0205 <= err.time <= 0.0205 + 2e-3  # the period the bad d entered
    assert err.joint in robot.joint_names
    assert "not finite" in str(err) and f"t = {err.time:.4f} s" in str(err)


def test_non_finite_plain_callable_disturbance():
    robot = absmc.load_robot("paper")
    with pytest.raises(DivergenceError, match="not finite"):
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), duration=0.05,
                       disturbance=lambda t, q, v: np.full(2, np.nan))


@pytest.mark.parametrize("which", [0, 1, 2])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_reference_mid_run(which, value):
    names = ("q_d", "v_d", "a_d")

    def part(i):
        return lambda t: np.array([0.0, value if (i == which and t > 0.01) else 0.0])

    ref = FunctionReference(part(0), part(1), part(2))
    robot = absmc.load_robot("paper")
    with pytest.raises(NonFiniteError, match=rf"{names[which]}\[1\] is"):
        absmc.simulate(absmc.NDOABSMC(robot), ref, duration=0.05)


@pytest.mark.parametrize("kwargs,needle", [
    ({"q0": [np.inf, 0.0]}, "q0"),
    ({"v0": [0.0, np.nan]}, "v0"),
])
def test_non_finite_initial_state(kwargs, needle):
    robot = absmc.load_robot("paper")
    with pytest.raises(NonFiniteError, match=needle):
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), duration=0.01, **kwargs)


# ----------------------------------------------------------------------------- 5. shapes
@pytest.mark.parametrize("sizes,needle", [
    ((3, 2, 2), "q_d.shape=(3,)"),
    ((2, 1, 2), "v_d.shape=(1,)"),
    ((2, 2, 4), "a_d.shape=(4,)"),
])
def test_reference_of_the_wrong_size(sizes, needle):
    ref = FunctionReference(*(lambda t, n=n: np.zeros(n) for n in sizes))
    robot = absmc.load_robot("paper")
    q0 = np.zeros(2)
    with pytest.raises(ShapeError) as info:
        absmc.simulate(absmc.SMC(robot), ref, duration=0.01, q0=q0)
    assert needle in str(info.value)


def test_disturbance_of_the_wrong_size_is_a_shape_error():
    robot = absmc.load_robot("paper")
    with pytest.raises(ShapeError, match="nv=2"):
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), duration=0.01,
                       disturbance=lambda t, q, v: np.zeros(3))


def test_nan_disturbance_names_its_joint_and_cause():
    robot = absmc.load_robot("paper")

    def d(t, q, v):
        return np.array([0.0, np.nan]) if t >= 0.02 else np.zeros(2)

    with pytest.raises(absmc.DivergenceError, match="disturbance is not finite") as info:
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), duration=0.1, disturbance=d)
    assert info.value.joint == "joint2" and info.value.time == pytest.approx(0.02)


@pytest.mark.parametrize("dt", [0.0, -1e-3, np.nan, np.inf])
@pytest.mark.parametrize("controller", ["smc", "absmc", "ndo_absmc"])
def test_non_positive_control_period(controller, dt):
    with pytest.raises(ConfigurationError, match="dt"):
        absmc.make_controller(controller, absmc.load_robot("paper"), dt=dt)


@pytest.mark.parametrize("gains", [{"c1": 0.0}, {"k1": -1.0}, {"eps": 0.0}, {"eps": -5.0},
                                   {"rho": 0.0}, {"gamma": np.nan}])
def test_bad_gains_are_absmc_errors(gains):
    with pytest.raises(AbsmcError):
        absmc.make_controller("ndo_absmc", absmc.load_robot("paper"), absmc.Gains(**gains))


@pytest.mark.parametrize("argv,needle", [
    (["track", str(PAPER_URDF), "--dt", "0.1", "--duration", "0.05"], "at most the duration"),
    (["track", str(PAPER_URDF), "--dt", "0"], "must be a finite number > 0"),
    (["track", str(PAPER_URDF), "--duration", "inf"], "must be a finite number > 0"),
    (["track", str(PAPER_URDF), "--gains", "eps=-1"], "eps"),
    (["track", str(PAPER_URDF), "--gains", "rho=0"], "rho"),
])
def test_bad_track_settings_at_the_command_line(tmp_path, capsys, argv, needle):
    one_line_error(capsys, [*argv, "--out", str(tmp_path / "out")], needle)


# ----------------------------------------------------------------------------- 6. --out
@pytest.fixture(scope="module")
def short_track():
    robot = load_robot(str(PAPER_URDF))
    scenario = TrackScenario(duration=0.05, controllers=("absmc",))  # no observer figure
    setup, gains, results = run_track(robot, scenario)
    return robot, scenario, setup, gains, results


def test_out_under_a_regular_file(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot write to output folder"):
        with run_folder(blocker / "sub", "paper"):
            pass
    err = one_line_error(capsys, ["paper", "--duration", "0.05", "--out",
                                  str(blocker / "sub")], "cannot write to output folder")
    assert "Not a directory" in err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc")
@pytest.mark.parametrize("where", ["/proc/absmc-out", "/proc/self/absmc-out"])
def test_out_in_proc_cannot_be_written(where, capsys):
    with pytest.raises(OutputError, match="cannot write to output folder"):
        with run_folder(where, "paper"):
            pass
    one_line_error(capsys, ["paper", "--duration", "0.05", "--out", where],
                   "cannot write to output folder")


def test_out_that_is_a_file_is_refused(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text("{}")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        with run_folder(path, "paper"):
            pass


def test_folder_with_other_files_and_no_run_is_refused(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("precious")
    (tmp_path / "data").mkdir()
    with pytest.raises(OutputError, match=r"not empty and holds no absmc run \(data, "
                       r"thesis.tex\)"):
        with run_folder(tmp_path, "paper"):
            pass
    err = one_line_error(capsys, ["paper", "--duration", "0.05", "--out", str(tmp_path)],
                         "holds no absmc run")
    assert len(err.strip().splitlines()) == 1  # refused before the runs started
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "thesis.tex"]
    assert (tmp_path / "thesis.tex").read_text() == "precious"


def test_empty_and_new_folders_are_fine(tmp_path):
    deep = tmp_path / "new" / "deep"
    with run_folder(deep, "paper") as run:
        assert run.target == deep.resolve() and run.path.parent == run.target.parent
        assert list(run.path.iterdir()) == []
    assert [p.name for p in deep.iterdir()] == [MANIFEST]  # a run that wrote nothing
    assert sorted(p.name for p in deep.parent.iterdir()) == ["deep"]  # nothing left beside


def test_a_folder_an_older_absmc_wrote_is_refused_untouched(tmp_path, capsys):
    """No manifest says absmc wrote them: files with absmc's names are kept, not replaced."""
    for name in ("metrics.json", "comparison.md"):
        (tmp_path / name).write_text("OLD")
    err = one_line_error(capsys, ["paper", "--duration", "0.05", "--out", str(tmp_path)],
                         "holds no absmc run")
    assert f"no {MANIFEST} lists them" in err
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == {
        "metrics.json": "OLD", "comparison.md": "OLD"}


def test_new_run_replaces_the_earlier_one_without_mixing(tmp_path, short_track):
    write_track_outputs(tmp_path, *short_track)
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    manifest["files"].append("observer.png")  # as if the earlier run had an observer
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    (tmp_path / "observer.png").write_text("OLD")
    paths = write_track_outputs(tmp_path, *short_track)
    names = {p.name for p in tmp_path.iterdir()}
    assert names == set(paths) | {MANIFEST}  # only this run's files
    assert "observer.png" not in names  # this run has no observer: the old one is gone
    assert json.loads((tmp_path / "metrics.json").read_text())["controllers"].keys() == {
        "absmc"}
    assert set(paths) <= RUN_FILES
    assert all(p == tmp_path.resolve() / p.name for p in paths.values())


def test_crash_mid_write_keeps_the_earlier_run(tmp_path, short_track, monkeypatch):
    out = tmp_path / "out"
    write_track_outputs(out, *short_track)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def crash(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(figures, "torque_figure", crash)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_track_outputs(out, *short_track)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the whole earlier run
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging folder, no lock


def test_paper_command_twice_into_one_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["paper", "--duration", "0.05", "--momentum-observer", "--out", str(out)]) == 0
    assert (out / "fig4_observer_gmo.png").exists()
    assert main(["paper", "--duration", "0.05", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert "fig4_observer_gmo.png" not in names  # the earlier run's file is gone
    assert names == set(json.loads((out / MANIFEST).read_text())["files"]) | {MANIFEST}


def test_output_error_is_an_absmc_error():
    assert issubclass(OutputError, AbsmcError) and issubclass(OutputError, OSError)
