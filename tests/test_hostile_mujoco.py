"""Hostile MJCFs (issue 21): MuJoCo's warnings, its log file, bad time steps, joint maps.

MuJoCo's default log handler appends every warning to MUJOCO_LOG.TXT in the working
directory; absmc writes only inside the folder it is given (its handler keeps them). Every
MuJoCo warning ends a run with an AbsmcError, in the Python loop and the compiled loop
alike (the same message): a bad control (MuJoCo then zeroes every control), a bad state, a
singular inertia, full memory; and so does a torque MuJoCo applied otherwise than sent.
"""

import warnings
from pathlib import Path

import numpy as np
import pytest
from loops import choose_loop

mujoco = pytest.importorskip("mujoco")

import absmc  # noqa: E402
from absmc import cli  # noqa: E402
from absmc.compiled import bridge  # noqa: E402
from absmc.plants import mujoco_log  # noqa: E402
from absmc.plants.mujoco import MAX_SUBSTEPS, MujocoPlant, MujocoWarning  # noqa: E402

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "mujoco"
EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"
ARM3_MAP = {"shoulder": "j1", "elbow": "j2", "wrist": "j3"}
COMPILED = hasattr(bridge._native, "Loop")
LOOPS = [pytest.param(True, id="compiled", marks=pytest.mark.skipif(
    not COMPILED, reason="absmc._native is not built")), pytest.param(False, id="python")]


@pytest.fixture(scope="module")
def arm3():
    return absmc.Robot.from_urdf(FIXTURES / "arm3.urdf")


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty working directory, for MuJoCo's default MUJOCO_LOG.TXT to land in."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def arm3_variant(tmp_path: Path, name: str, old: str, new: str, source="arm3_renamed.xml"):
    """arm3_renamed.xml (or ``source``) with one piece of text replaced, as a file."""
    text = (FIXTURES / source).read_text()
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def tiny_gain(tmp_path: Path) -> Path:
    """arm3 whose elbow motor has gain 1e-300: ctrl = τ / 1e-301 is beyond MuJoCo's 1e10."""
    return arm3_variant(tmp_path, "tiny_gain.xml",
                        '<motor name="m2" joint="j2" gear="10" ctrlrange="-5 5" '
                        'forcerange="-0.6 0.6"/>',
                        '<general name="m2" joint="j2" gear="10" gainprm="1e-300"/>')


def run(plant, robot, compiled: bool, duration=0.05, **options):
    """simulate() of NDO-ABSMC on ``plant``, on the compiled loop or the Python one."""
    taken = choose_loop(plant, compiled)
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    try:
        return absmc.simulate(absmc.NDOABSMC(robot), reference, duration=duration,
                              plant=plant, **options)
    finally:
        assert taken == ([True] if compiled else []), "the compiled loop was not taken"


def errors_of_both(make_plant, robot, error=absmc.AbsmcError, **options) -> str:
    """The one error message both loops end with (they must agree), on fresh plants."""
    messages = []
    for compiled in (True, False) if COMPILED else (False,):
        with pytest.raises(error) as info:
            run(make_plant(), robot, compiled, **options)
        messages.append(str(info.value))
    assert len(set(messages)) == 1, messages
    return messages[0]


# ---------------------------------------------------------------- 3: MUJOCO_LOG.TXT
@pytest.mark.parametrize("compiled", LOOPS)
def test_a_bad_control_writes_nothing_into_the_working_directory(arm3, tmp_path, workdir,
                                                                 compiled):
    plant = MujocoPlant.from_mjcf(tiny_gain(tmp_path), arm3, 1e-3, joint_map=ARM3_MAP)
    with pytest.raises(absmc.PlantError):
        run(plant, arm3, compiled)
    assert list(workdir.iterdir()) == []
    assert not mujoco_log.pending()  # taken into the error, not left for the next run


@pytest.mark.parametrize("compiled", LOOPS)
def test_an_unstable_mjcf_writes_nothing_into_the_working_directory(arm3, tmp_path, workdir,
                                                                    compiled):
    stiff = arm3_variant(tmp_path, "stiff.xml", '<joint name="j2" axis="0 1 0"/>',
                         '<joint name="j2" axis="0 1 0" stiffness="1e12"/>')
    plant = MujocoPlant.from_mjcf(stiff, arm3, 1e-3, joint_map=ARM3_MAP, integrator="Euler")
    with pytest.raises(absmc.DivergenceError, match="MuJoCo found a non-finite or huge"):
        run(plant, arm3, compiled, q0=arm3.q_home + 0.3)
    assert list(workdir.iterdir()) == []


def test_a_parser_warning_is_a_python_warning_not_a_file(arm3, tmp_path, workdir):
    odd = arm3_variant(tmp_path, "nan.xml", '<joint name="j3" axis="0 1 0"/>',
                       '<joint name="j3" axis="0 1 0" springref="nan"/>')  # no spring: unused
    with pytest.warns(MujocoWarning, match="NaN"):
        MujocoPlant.from_mjcf(odd, arm3, 1e-3, joint_map=ARM3_MAP)
    assert list(workdir.iterdir()) == []


def test_the_cli_writes_only_into_its_output_folder(tmp_path, workdir, capsys):
    src = (EXAMPLES / "ur5_mismatched.xml").read_text()
    motors = "".join(f'<motor joint="{j}"/>' for j in (
        "shoulder_pan_joint", "shoulder_lift_joint"))
    motors += '<general joint="elbow_joint" gainprm="1e-300"/>'
    xml = tmp_path / "stiff.xml"
    xml.write_text(src.replace("</mujoco>", f"<actuator>{motors}</actuator></mujoco>"))
    out = tmp_path / "out"
    status = cli.main(["track", "ur5", "--plant", str(xml), "--duration", "0.05",
                       "--controller", "ndo_absmc", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err[-1].startswith("absmc: error: the plant's simulator stopped at t = 0.0010 s: "
                              "MuJoCo refused the control ")
    assert "of actuator #2 " in err[-1]
    assert "zeroed every control" in err[-1]
    assert list(workdir.iterdir()) == []


# ---------------------------------------------------------------- 8: every warning ends a run
def test_a_zeroed_control_is_an_error_not_full_torque(arm3, tmp_path):
    """The issue's case: MuJoCo zeroed every control while absmc recorded the torque."""
    path = tiny_gain(tmp_path)
    message = errors_of_both(
        lambda: MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP), arm3,
        absmc.PlantError)
    ctrl = message.split("the control ")[1].split()[0]
    assert abs(float(ctrl)) > 1e10
    assert message == (
        f"the plant's simulator stopped at t = 0.0010 s: MuJoCo refused the control {ctrl} of "
        "actuator 'm2' (not finite or beyond 1e+10; ctrl = τ / (gear · gain), gear · gain = "
        "1e-299) and zeroed every control of the step: the torque was not applied")


WARNINGS = [w for w in mujoco.mjtWarning.__members__ if w.startswith("mjWARN_")]


@pytest.mark.parametrize("kind", WARNINGS)
def test_every_mujoco_warning_ends_both_loops_alike(arm3, kind, monkeypatch):
    """A warning counted in mjData ends the run at the period it came in."""
    index = int(getattr(mujoco.mjtWarning, kind))
    original = MujocoPlant.reset

    def reset(self, *args, **kwargs):  # as if MuJoCo had warned in the first period
        original(self, *args, **kwargs)
        self.data.warning.number[index] = 1
        self.data.warning.lastinfo[index] = 1
    monkeypatch.setattr(MujocoPlant, "reset", reset)
    message = errors_of_both(
        lambda: MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                                      joint_map=ARM3_MAP), arm3)
    assert message.startswith("simulation diverged at t = 0.0010 s on joint 'elbow'"
                              if kind in ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS")
                              else "the plant's simulator stopped at t = 0.0010 s: MuJoCo")


def test_a_warning_without_a_count_ends_both_loops_alike(arm3, workdir):
    """A message MuJoCo logs inside mj_step without counting it (mju_warning) ends the run."""
    library = mujoco_log.library()

    def control(model, data):  # MuJoCo calls it inside mj_step
        if data.time > 0:  # not in reset's mj_forward
            library.mju_warning(b"%s", b"a warning of its own")

    def plant():
        mujoco.set_mjcb_control(None)
        built = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                                      joint_map=ARM3_MAP)
        mujoco.set_mjcb_control(control)  # global: after MuJoCo's compilation
        return built
    try:
        message = errors_of_both(plant, arm3, absmc.PlantError)
    finally:
        mujoco.set_mjcb_control(None)
    assert message == ("the plant's simulator stopped at t = 0.0010 s: MuJoCo warned: a "
                       "warning of its own")
    assert list(workdir.iterdir()) == []


def test_a_torque_mujoco_did_not_apply_ends_both_loops_alike(arm3):
    def plant():
        p = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                                  joint_map=ARM3_MAP)
        p.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)  # after build
        return p
    message = errors_of_both(plant, arm3, absmc.PlantError)
    assert "MuJoCo applied 0 N·m on joint 'shoulder' where absmc sent" in message


OPTION = '<option timestep="0.002"/>'


@pytest.mark.parametrize("edits, needle", [
    ({OPTION: '<option timestep="0.002"><flag actuation="disable"/></option>'},
     'MuJoCo does not apply (<flag actuation="disable"/>)'),
    ({OPTION: '<option timestep="0.002" actuatorgroupdisable="3"/>',
      '<motor name="m1"': '<motor group="3" name="m1"'}, "its group 3 is disabled"),
    ({'<joint name="j1" axis="0 0 1"/>': '<joint name="j1" axis="0 0 1" '
                                         'actuatorgravcomp="true"/>'}, "gravity compensation"),
    ({'<motor name="m1" joint="j1" gear="10" ctrlrange="-5 5" forcerange="-1 1"/>':
      '<general name="m1" joint="j1" gear="1e-160" gainprm="1e-160"/>'},
     "cannot scale a torque"),
], ids=["actuation-disabled", "group-disabled", "gravcomp", "gain-underflow"])
def test_actuators_mujoco_would_not_apply_are_refused(arm3, tmp_path, edits, needle):
    text = (FIXTURES / "arm3_renamed.xml").read_text()
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "unapplied.xml"
    path.write_text(text)
    with pytest.raises(absmc.ConfigurationError, match="replace_actuators") as info:
        MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP)
    assert needle in str(info.value)
    plant = MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP,
                                  replace_actuators=True)  # τ as generalised force
    assert np.isfinite(run(plant, arm3, COMPILED).q).all()


def test_the_applied_torque_is_what_mujoco_applied(arm3):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP)
    result = run(plant, arm3, COMPILED, duration=0.2, q0=arm3.q_home + 0.5)
    assert result.torque_limit_violations > 0
    np.testing.assert_allclose(plant.tau_applied, plant.data.qfrc_actuator[plant.dof_index],
                               rtol=0, atol=0)


def test_a_warning_at_the_start_is_refused_at_reset(arm3, monkeypatch):
    plant = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP)
    library, real = mujoco_log.library(), mujoco.mj_forward

    def forward(model, data):  # mj_forward as if it had warned
        real(model, data)
        library.mju_warning(b"%s", b"a bad start")
    monkeypatch.setattr(mujoco, "mj_forward", forward)
    with pytest.raises(absmc.PlantError, match=r"t = 0.0000 s: MuJoCo warned: a bad start"):
        plant.reset(arm3.q_home, np.zeros(3))


# ---------------------------------------------------------------- 6: the MJCF's time step
@pytest.mark.parametrize("value", ["0", "nan", "-0.001", "inf"])
def test_a_time_step_that_is_not_a_positive_number_is_refused(arm3, tmp_path, value):
    path = arm3_variant(tmp_path, "step.xml", 'timestep="0.002"', f'timestep="{value}"')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MujocoWarning)  # "XML contains a 'NaN'"
        with pytest.raises(absmc.RobotModelError,
                           match=r'step.xml: <option timestep="[^"]+"> must be a finite '
                                 r"number > 0 \[s\]"):
            MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP)
        with pytest.raises(absmc.RobotModelError, match="timestep"):  # even with substeps
            MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP, substeps=2)


def test_a_time_step_too_small_to_run_is_refused(arm3, tmp_path):
    path = arm3_variant(tmp_path, "step.xml", 'timestep="0.002"', 'timestep="1e-300"')
    with pytest.raises(absmc.RobotModelError, match=f"at most {MAX_SUBSTEPS}"):
        MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP)
    with pytest.raises(absmc.ConfigurationError, match="substeps"):
        MujocoPlant.from_mjcf(path, arm3, 1e-3, joint_map=ARM3_MAP, substeps=MAX_SUBSTEPS + 1)


def test_a_zero_time_step_at_the_command_line(tmp_path, capsys):
    xml = tmp_path / "zero.xml"
    xml.write_text((EXAMPLES / "ur5_mismatched.xml").read_text().replace(
        'timestep="0.0005"', 'timestep="0"'))
    status = cli.main(["track", "ur5", "--plant", str(xml), "--duration", "0.05",
                       "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert err[0] == ('absmc: error: zero.xml: <option timestep="0"> must be a finite number '
                      '> 0 [s]')


# ---------------------------------------------------------------- 17: two joints onto one
def test_two_controller_joints_onto_one_mjcf_joint_are_refused(arm3):
    with pytest.raises(absmc.ConfigurationError,
                       match="controller joints 'elbow' and 'wrist' both map to MuJoCo joint "
                             "'j2'"):
        MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                              joint_map={"shoulder": "j1", "elbow": "j2", "wrist": "j2"})


def test_the_issues_joint_map_at_the_command_line(tmp_path, capsys):
    status = cli.main(["track", "ur5", "--plant", str(EXAMPLES / "ur5_mismatched.xml"),
                       "--joint-map", "wrist_1_joint=elbow_joint", "--duration", "0.05",
                       "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert err[0] == ("absmc: error: controller joints 'elbow_joint' and 'wrist_1_joint' both "
                      "map to MuJoCo joint 'elbow_joint': map each to a joint of its own "
                      "(joint_map, --joint-map)")
