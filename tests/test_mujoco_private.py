"""MuJoCo's private API as absmc uses it (absmc/plants/mujoco_private.py) is still MuJoCo's.

These fail loudly when a mujoco release changes what absmc reaches past the package's
public API: re-check the uses (mujoco_private's docstring lists them), then add the
release to ``TESTED_VERSIONS``.
"""

import copy
import ctypes
import re
from pathlib import Path

import numpy as np
import pytest

import absmc
from absmc.plants import mujoco_log, mujoco_private

PACKAGE = Path(__file__).resolve().parent.parent / "absmc"
ARM3 = Path(__file__).resolve().parent / "fixtures" / "mujoco" / "arm3.urdf"

#: Modules that still name MuJoCo's private API themselves (to move behind mujoco_private).

_CACHED = (mujoco_private.unsupported, mujoco_private.log_hook, mujoco_private.loop_functions)


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


@pytest.fixture
def model(mujoco):
    xml = ('<mujoco><worldbody><body name="b"><joint name="hinge" axis="0 1 0"/>'
           '<geom size="0.1" pos="0.2 0 0" mass="1"/></body></worldbody></mujoco>')
    return mujoco.MjModel.from_xml_string(xml)


def test_the_private_api_is_named_in_one_module_only():
    pattern = re.compile(r"\._address\b|_mjPRIVATE_")
    users = sorted(p.name for p in PACKAGE.rglob("*.py") if pattern.search(p.read_text()))
    assert users == ["mujoco_private.py"]


def test_the_installed_mujoco_is_one_the_private_api_was_tested_on(mujoco):
    why = mujoco_private.unsupported()
    assert why == "", (f"{why}: check absmc/plants/mujoco_private.py's uses against this "
                       "release, then add it to TESTED_VERSIONS")


def test_the_loop_functions_are_the_library_symbols(mujoco):
    lib = mujoco_private.library()
    assert lib is not None
    addresses = mujoco_private.loop_functions()
    assert addresses == tuple(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
                              for name in ("mj_step", "_mjPRIVATE_setTlsLogHandler"))
    assert all(addresses)


def test_the_log_hook_swaps_handlers_and_absmc_s_reads_the_message(mujoco):
    hook = mujoco_private.log_hook()
    mujoco_log.take()
    previous = hook(mujoco_log.HANDLER)
    try:
        mujoco_private.library().mju_warning(b"%s", b"a round trip")
    finally:
        assert hook(previous) == mujoco_log.HANDLER  # it returns the handler it replaces
    assert mujoco_log.take() == ["a round trip"]  # mjLogMessage's level and subject


def test_raw_pointers_are_the_bindings_own_model_and_data(mujoco, model):
    data = mujoco.MjData(model)
    data.qpos[0], data.qvel[0] = 0.3, -0.7
    twin = copy.copy(data)
    m, d = mujoco_private.raw_pointers(model, data)
    lib = mujoco_private.library()
    name2id = lib.mj_name2id
    name2id.restype, name2id.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int,
                                                       ctypes.c_char_p]
    assert name2id(m, int(mujoco.mjtObj.mjOBJ_JOINT), b"hinge") == model.joint("hinge").id
    assert name2id(m, int(mujoco.mjtObj.mjOBJ_BODY), b"b") == model.body("b").id
    step = lib.mj_step
    step.restype, step.argtypes = None, [ctypes.c_void_p, ctypes.c_void_p]
    for _ in range(3):
        step(m, d)  # through the raw pointers, as the compiled loop steps
        mujoco.mj_step(model, twin)  # through the bindings
    assert data.time == twin.time > 0
    np.testing.assert_array_equal(data.qpos, twin.qpos)
    np.testing.assert_array_equal(data.qvel, twin.qvel)


@pytest.fixture
def untested(mujoco, monkeypatch):
    """The mujoco package as if it were a release the private API was not tested on."""
    monkeypatch.setattr(mujoco, "__version__", "99.0.0")
    for function in _CACHED:
        function.cache_clear()
    yield
    for function in _CACHED:
        function.cache_clear()


def test_an_untested_release_falls_back_to_the_public_api(untested, model, mujoco):
    assert "mujoco 99.0.0 is not a release" in mujoco_private.unsupported()
    assert mujoco_private.log_hook() is None
    assert mujoco_private.loop_functions() is None
    with pytest.raises(absmc.PlantError, match="mujoco 99.0.0 is not a release"):
        mujoco_private.raw_pointers(model, mujoco.MjData(model))


def test_a_plant_runs_the_same_numbers_on_the_fallback(mujoco, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # MuJoCo's own handler writes its log here, if anything
    robot = absmc.Robot.from_urdf(ARM3)

    def run():
        plant = absmc.plants.MujocoPlant.from_robot(robot, 1e-3, substeps=2)
        plant.compiled_periods = lambda *args, **kwargs: None  # the Python loop
        reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, center=robot.q_home,
                                            robot=robot)
        return absmc.simulate(absmc.NDOABSMC(robot), reference, duration=0.05, plant=plant)
    expected = run()
    monkeypatch.setattr(mujoco, "__version__", "99.0.0")
    for function in _CACHED:
        function.cache_clear()
    try:
        fallback = run()
    finally:
        monkeypatch.undo()
        for function in _CACHED:
            function.cache_clear()
    np.testing.assert_array_equal(fallback.q, expected.q)
    np.testing.assert_array_equal(fallback.tau, expected.tau)
    assert list(tmp_path.iterdir()) == []
