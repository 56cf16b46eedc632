"""absmc._native, the compiled step: it is built, its dynamics are Pinocchio's, and both
paths compute the same runs, controller and plant (issue 5).

No timing: scripts/benchmark.py measures speed.
"""

import os

import numpy as np
import pinocchio as pin
import pytest
import reference_impl as ref
from example_robot_data.robots_loader import ROBOTS

import absmc
from absmc.compiled import bridge

FIXED_BASE = sorted(name for name, loader in ROBOTS.items()
                    if not loader.free_flyer and loader.urdf_filename)
FIELDS = ("q", "v", "z1", "tau", "d_hat", "D_hat")


def test_the_extension_is_built():
    # CI installs with a C++ compiler: a missing extension there is a broken build, not a skip
    if os.environ.get("ABSMC_NATIVE") == "0":
        assert not bridge.enabled()
    else:
        assert bridge.enabled(), "absmc._native was not built: reinstall with a C++ compiler"


@pytest.fixture
def bindings_only(monkeypatch):
    """Robots made inside the test take Pinocchio's bindings, not the extension."""
    monkeypatch.setenv("ABSMC_NATIVE", "0")


@pytest.mark.xdist_group("every_fixed_base_arm")  # each arm's URDF parsed once (conftest.py)
@pytest.mark.parametrize("name", ["paper", "double_pendulum_continuous", *FIXED_BASE])
def test_compiled_dynamics_are_pinocchios(name, robot_copy):
    robot = robot_copy(name)
    model = robot.native_model()
    assert model is not None, "every arm absmc loads has joint kinds the extension knows"
    assert (model.nq, model.nv) == (robot.nq, robot.nv)
    rng = np.random.default_rng(11)
    data = robot.model.createData()
    for _ in range(5):
        q = pin.integrate(robot.model, robot.q_home, rng.uniform(-2, 2, robot.nv))
        v = rng.uniform(-2, 2, robot.nv)
        for ours, theirs in zip(bridge.compiled_dynamics(model, q, v),
                                bridge.bindings_dynamics(robot.model, data, q, v), strict=True):
            np.testing.assert_allclose(ours, theirs, rtol=0,
                                       atol=1e-12 * max(1.0, np.abs(theirs).max()))


def test_a_joint_kind_it_lacks_keeps_the_bindings():
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(joint, pin.Inertia.Random(), pin.SE3.Identity())
    assert bridge.flatten(model) is None
    assert bridge.native_model(model) is None


def test_a_model_that_does_not_match_is_refused_with_a_warning(monkeypatch, robot_copy):
    robot = robot_copy("ur5")
    flatten = bridge.flatten

    def heavier(model):
        flat = flatten(model)
        flat["inertias"][2, 0] *= 1.01  # a body 1 % heavier than Pinocchio's
        return flat

    monkeypatch.setattr(bridge, "flatten", heavier)
    with pytest.warns(bridge.NativeMismatchWarning, match="ur5"):
        assert bridge.native_model(robot.model, "ur5") is None


def test_switched_off_by_the_environment(bindings_only):
    assert not bridge.enabled()
    assert absmc.load_robot("paper").native_model() is None


def test_extension_refuses_malformed_model_arrays():
    flat = bridge.flatten(absmc.load_robot("paper").model)
    with pytest.raises(ValueError, match="placements"):
        bridge._native.Model(**{**flat, "placements": flat["placements"][:, :9].copy()})
    with pytest.raises(ValueError, match="kinds"):
        bridge._native.Model(**{**flat, "kinds": list(flat["kinds"])})  # not a tuple
    with pytest.raises(ValueError, match="kind 'JointModelSpherical'"):  # by name
        bridge._native.Model(**{**flat, "kinds": ("JointModelSpherical",) + flat["kinds"][1:]})
    with pytest.raises(ValueError, match="kind 3"):
        bridge._native.Model(**{**flat, "kinds": (3,) + flat["kinds"][1:]})
    with pytest.raises(ValueError, match="parent"):
        bridge._native.Model(**{**flat, "parents": np.array([0, 5])})
    model = bridge._native.Model(**flat)
    with pytest.raises(TypeError, match="once"):  # a Step may hold it
        model.__init__(**flat)


class Spring(absmc.Disturbance):
    """d = −q: depends on the state, so the plant's stages call it from Python."""

    def __call__(self, t, q, v):
        return -np.asarray(q, float)


DISTURBANCES = {
    "none": lambda nv: None,
    "paper": lambda nv: absmc.paper_disturbance(0, nv),
    "paper+viscous": lambda nv: absmc.paper_disturbance(0, nv) + absmc.ViscousFriction(0.5),
    "viscous+spring": lambda nv: absmc.ViscousFriction(0.5) + Spring(),
    "light arm": lambda nv: (absmc.paper_disturbance(0, nv, scale=0.01)
                             + absmc.ViscousFriction(0.01)),
}


def _runs(monkeypatch, robot_copy, name, robot_name, disturbance, **kw):
    """The same run on the extension and on the bindings (ABSMC_NATIVE=0)."""
    results = []
    for flag in ("1", "0"):
        monkeypatch.setenv("ABSMC_NATIVE", flag)
        robot = robot_copy(robot_name)  # a copy: its compiled model is decided under this flag
        gains = absmc.Gains.paper() if robot_name == "paper" else absmc.Gains.for_robot(robot)
        reference = (absmc.paper_reference() if robot_name == "paper" else
                     absmc.SinusoidReference(0.2, 0.35 * np.pi, robot=robot))
        ctrl = absmc.make_controller(name, robot, gains)
        results.append(absmc.simulate(ctrl, reference,
                                      disturbance=DISTURBANCES[disturbance](robot.nv), **kw))
        assert (robot.native_model() is not None) == (flag == "1")
    return results


def _assert_same(compiled, bindings):
    for field in FIELDS:
        a, b = getattr(compiled, field), getattr(bindings, field)
        np.testing.assert_allclose(a, b, rtol=0, atol=ref.agreement(compiled.controller, b),
                                   err_msg=field)


@pytest.mark.parametrize("name", ref.every_controller())
@pytest.mark.parametrize("robot_name", ["paper", "ur5", "double_pendulum_continuous"])
def test_both_paths_compute_the_same_run(name, robot_name, monkeypatch, robot_copy):
    _assert_same(*_runs(monkeypatch, robot_copy, name, robot_name, "paper", duration=1.0,
                        substeps=2))


@pytest.mark.parametrize("disturbance", [d for d in DISTURBANCES if d != "light arm"])
def test_both_plants_compute_the_same_run_under_every_kind_of_disturbance(disturbance,
                                                                          monkeypatch, robot_copy):
    _assert_same(*_runs(monkeypatch, robot_copy, "ndo_absmc", "ur5", disturbance, duration=0.5,
                        substeps=3))


class StridedTorque(absmc.NDOABSMC):
    """Returns τ as a strided view, which the compiled plant does not take as it is."""

    def __call__(self, *args):
        return np.repeat(super().__call__(*args), 2)[::2]


def test_a_torque_of_another_layout_is_copied_for_the_compiled_plant(robot_copy):
    robot = robot_copy("ur5")
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, robot=robot)
    runs = [absmc.simulate(cls(robot), reference, duration=0.2)
            for cls in (absmc.NDOABSMC, StridedTorque)]
    _assert_same(*runs)


def test_step_refuses_state_buffers_of_the_wrong_size(robot_copy):
    robot = robot_copy("ur5")
    model = robot.native_model()
    state = absmc.NDOABSMC(robot).state
    state.frame.w = state.frame.w[:-1]
    with pytest.raises(ValueError, match=r"frame.w holds \d+ float64 values, the layout needs"):
        bridge.step(model, True, state)
    with pytest.raises(ValueError, match="nv = 2"):
        bridge.step(model, True, absmc.NDOABSMC(absmc.load_robot("paper")).state)
    good = absmc.NDOABSMC(robot).state
    stages = {name: (piece.address, own.args) for name, (piece, own) in good.stages().items()}
    frame = good.frame.args

    def make(z1=good.frame.z1, frame=frame, stages=stages):
        return bridge._native.Step(model, True, z1, frame, stages, 2)
    make()
    with pytest.raises(ValueError, match="z1 must hold 6 values"):
        make(z1=np.zeros(5))
    with pytest.raises(ValueError, match="float64"):
        make(frame=(*frame[:-1], np.zeros(8, np.float32)))
    with pytest.raises(ValueError, match="no stage 'lawn'"):
        make(stages={**stages, "lawn": stages["law"]})
    with pytest.raises(ValueError, match="stage 'law' is required"):
        make(stages={k: v for k, v in stages.items() if k != "law"})
    with pytest.raises(ValueError, match="address 0"):
        make(stages={**stages, "guard": (0, stages["law"][1])})


def test_plant_refuses_buffers_of_the_wrong_size(robot_copy):
    model = robot_copy("kinova").native_model()  # nq = 9, nv = 6
    with pytest.raises(ValueError, match="9 and 6"):
        bridge.native_plant(model, np.zeros(6), np.zeros(6), 1e3)
    q, v = np.zeros(9), np.zeros(6)
    step = bridge.native_plant(model, q, v, 1e3).step
    q0 = pin.neutral(robot_copy("kinova").model)
    assert step(np.zeros(6), v, v, 1e-3, None, None, None) is None
    assert step(q0, v, v, 1e-3, None, None, None) is True
    assert np.all(np.isfinite(q)) and np.any(v != 0)  # it fell under gravity


@pytest.mark.parametrize("disturbance", ["none", "light arm"])
def test_both_plants_compute_the_same_run_on_continuous_joints(disturbance, monkeypatch,
                                                                robot_copy):
    _assert_same(*_runs(monkeypatch, robot_copy, "ndo_absmc", "kinova", disturbance, duration=0.5,
                        substeps=2))


@pytest.mark.parametrize("convert", [
    lambda a: a.astype(np.float32), list, lambda a: np.repeat(a, 2)[::2],
    lambda a: np.asfortranarray(np.stack([a, a]))[0]])
def test_inputs_the_extension_refuses_are_converted(convert, robot_copy):
    robot = robot_copy("ur5")
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (5, 6)).astype(np.float32).astype(float)  # exact in float32
    a, b = absmc.NDOABSMC(robot), absmc.NDOABSMC(robot)
    a.reset(x[0])
    b.reset(x[0])
    for _ in range(3):
        np.testing.assert_array_equal(a(*(convert(r) for r in x)), b(*x))


def test_bad_inputs_raise_the_usual_errors_on_the_extension(robot_copy):
    robot = robot_copy("ur5")
    assert robot.native_model() is not None
    ctrl = absmc.ABSMC(robot)
    ctrl.reset(robot.q_home)
    good = [robot.q_home, np.zeros(6), robot.q_home, np.zeros(6), np.zeros(6)]
    with pytest.raises(absmc.ShapeError):
        ctrl(np.zeros(5), *good[1:])
    with pytest.raises(absmc.NonFiniteError):
        ctrl(good[0], np.full(6, np.inf), *good[2:])
    with pytest.raises(absmc.NonFiniteError):
        ctrl(*good[:4], np.full(6, np.nan))
