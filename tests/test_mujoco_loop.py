"""The compiled closed loop on a MuJoCo plant gives the Python loop's numbers, errors and faults.

Each case runs :func:`absmc.simulate` twice on fresh plants: once as it runs (the compiled
loop, absmc/plants/compiled_loop.py and mujoco_loop.py; checked to be taken), once with the plant's
``compiled_periods`` switched off (the Python loop of absmc/simulate.py).
"""

from pathlib import Path

import numpy as np
import pytest
from loops import GapReference, StateTerm, choose_loop

mujoco = pytest.importorskip("mujoco")

import absmc  # noqa: E402
from absmc.compiled import bridge  # noqa: E402
from absmc.plants import mujoco_loop, mujoco_private  # noqa: E402
from absmc.plants.mujoco import MujocoPlant  # noqa: E402
from absmc.safety import Safety  # noqa: E402
from absmc.sensors import Sensor  # noqa: E402
from absmc.track import track_setup  # noqa: E402

pytestmark = pytest.mark.skipif(not hasattr(bridge._native, "Loop"),
                                reason="absmc._native is not built")

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "mujoco"
ARM3_MAP = {"shoulder": "j1", "elbow": "j2", "wrist": "j3"}


@pytest.fixture(scope="module")
def robots(robot_copy):
    return {name: robot_copy(name) for name in ("ur5", "kinova")}


@pytest.fixture(scope="module")
def arm3():
    return absmc.Robot.from_urdf(FIXTURES / "arm3.urdf")


def run(make_plant, make_controller, reference, duration, compiled, taken=None, **options):
    """simulate() on a fresh plant, on the compiled loop or (compiled=False) the Python one.

    Returns the result and ``taken``, the list that gets True when the compiled loop ran.
    """
    plant = make_plant()
    taken = choose_loop(plant, compiled, taken)
    result = absmc.simulate(make_controller(), reference, duration=duration, plant=plant,
                            **options)
    return result, taken


def assert_same(compiled, python):
    for name in compiled.ARRAYS:
        np.testing.assert_array_equal(getattr(compiled, name), getattr(python, name),
                                      err_msg=name)
    assert compiled.torque_limit_violations == python.torque_limit_violations
    assert compiled.info == python.info
    if python.d_lumped is None:
        assert compiled.d_lumped is None
    else:  # M q̇ and Cᵀ q̇ − G from the compiled step against the bindings, over h
        scale = np.abs(python.d_lumped).max()
        np.testing.assert_allclose(compiled.d_lumped, python.d_lumped, rtol=0,
                                   atol=1e-10 * max(scale, 1.0))


def both(make_plant, make_controller, reference, duration, **options):
    fast, taken = run(make_plant, make_controller, reference, duration, True, **options)
    assert taken == [True], "the compiled loop was not taken"
    slow, _ = run(make_plant, make_controller, reference, duration, False, **options)
    assert_same(fast, slow)
    return fast


@pytest.mark.parametrize("controller", ["ndo_absmc", "absmc", "smc"])
def test_ur5_with_the_track_disturbance(robots, controller):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 1.0)
    result = both(lambda: MujocoPlant.from_robot(robot, 1e-3, disturbance=setup.disturbance,
                                                 substeps=2),
                  lambda: absmc.make_controller(controller, robot), setup.reference, 1.0,
                  q0=setup.q0)
    assert np.abs(result.d).max() > 0.1  # the disturbance was recorded


def test_kinova_continuous_joints_without_disturbance(robots):
    robot = robots["kinova"]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    both(lambda: MujocoPlant.from_robot(robot, 1e-3, substeps=2),
         lambda: absmc.NDOABSMC(robot), reference, 0.5)


def test_viscous_friction_alone_is_mujocos_damping(robots):
    robot = robots["ur5"]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    result = both(lambda: MujocoPlant.from_robot(robot, 1e-3, substeps=2,
                                                 disturbance=absmc.ViscousFriction(1.5)),
                  lambda: absmc.NDOABSMC(robot), reference, 0.5)
    np.testing.assert_array_equal(result.d, -1.5 * result.v)


@pytest.mark.parametrize("feed_applied", [True, False])
def test_motors_clipping_and_the_applied_torque(arm3, feed_applied):
    reference = absmc.SinusoidReference(0.2, 0.35 * np.pi, center=arm3.q_home, robot=arm3)
    result = both(lambda: MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3,
                                                joint_map=ARM3_MAP),
                  lambda: absmc.NDOABSMC(arm3), reference, 1.0, q0=arm3.q_home + 0.5,
                  feed_applied=feed_applied)
    assert result.torque_limit_violations > 0
    assert not np.array_equal(result.tau, result.tau_applied)


def test_a_safety_fault_ends_both_runs_at_the_same_sample(robots):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.3)
    result = both(lambda: MujocoPlant.from_robot(robot, 1e-3, disturbance=setup.disturbance,
                                                 substeps=2),
                  lambda: absmc.NDOABSMC(robot, safety=Safety(velocity_limit=0.01)),
                  setup.reference, 0.3, q0=setup.q0)
    assert "safety_fault" in result.info and result.t[-1] < 0.3


def test_a_sample_the_compiled_step_refuses_goes_to_the_python_loop(robots):
    robot = robots["ur5"]
    errors = []
    for compiled in (True, False):
        with pytest.raises(absmc.NonFiniteError) as info:
            run(lambda: MujocoPlant.from_robot(robot, 1e-3, substeps=2),
                lambda: absmc.NDOABSMC(robot), GapReference(robot), 0.5, compiled)
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_a_held_measurement_is_the_safety_layers_in_both(robots):
    """With a safety layer the bad reference sample is held; the runs then go on alike."""
    robot = robots["ur5"]
    result = both(lambda: MujocoPlant.from_robot(robot, 1e-3, substeps=2),
                  lambda: absmc.NDOABSMC(robot, safety=Safety()), GapReference(robot), 0.5)
    assert result.t[-1] == pytest.approx(0.5)


@pytest.mark.parametrize("safety", [None, Safety()])
def test_a_sensor_measures_alike_in_both_loops(robots, safety):
    """Encoder counts, noise and delay; with a safety layer, a refused sample held too."""
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.4)
    reference = setup.reference if safety is None else GapReference(robot)
    sensor = Sensor(q_noise_std=1e-5, v_noise_std=1e-4, encoder_counts=2**16, delay_steps=1,
                    seed=3)
    both(lambda: MujocoPlant.from_robot(robot.with_payload(1.0), 1e-3,
                                        disturbance=setup.disturbance, substeps=2),
         lambda: absmc.NDOABSMC(robot, safety=safety), reference, 0.4,
         q0=setup.q0 if safety is None else None, sensor=sensor)


def test_divergence_is_the_same_error(robots):
    robot = robots["ur5"]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    errors = []
    for compiled in (True, False):
        with pytest.raises(absmc.DivergenceError) as info:
            run(lambda: MujocoPlant.from_robot(robot, 1e-3, substeps=2, velocity_bound=0.05),
                lambda: absmc.NDOABSMC(robot), reference, 0.5, compiled,
                q0=robot.q_home + 0.1)
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_a_mujoco_error_is_a_plant_error_not_the_end_of_the_process(arm3):
    """MuJoCo's default for mju_error is to print and exit; the loop turns it into an error."""
    def plant():
        p = MujocoPlant.from_mjcf(FIXTURES / "arm3_renamed.xml", arm3, 1e-3, joint_map=ARM3_MAP)
        p.model.opt.integrator = 77  # mj_step's mju_error "invalid integrator"
        return p
    reference = absmc.SinusoidReference(0.2, 1.0, center=arm3.q_home, robot=arm3)
    errors, taken = [], []
    for compiled in (True, False):
        with pytest.raises(absmc.PlantError, match="MuJoCo: mj_step: invalid integrator") as info:
            run(plant, lambda: absmc.NDOABSMC(arm3), reference, 0.2, compiled, taken)
        errors.append(str(info.value))
    assert taken == [True]  # in mj_step inside the compiled loop
    assert errors[0] == errors[1]


def test_runs_it_does_not_know_take_the_python_loop(robots):
    robot = robots["ur5"]

    class Logged(absmc.NDOABSMC):
        def __call__(self, *args, **kwargs):
            return super().__call__(*args, **kwargs)

    plant = MujocoPlant.from_robot(robot, 1e-3, substeps=2)
    plant.reset(robot.q_home, np.zeros(robot.nv))
    ctrl = Logged(robot)
    ctrl.reset(robot.q_home, np.zeros(robot.nv))
    assert "overrides __call__" in mujoco_loop.why_not(plant, ctrl)
    state_dependent = MujocoPlant.from_robot(
        robot, 1e-3, substeps=2,
        disturbance=absmc.ViscousFriction(1.0) + StateTerm())
    state_dependent.reset(robot.q_home, np.zeros(robot.nv))
    ctrl = absmc.NDOABSMC(robot)
    ctrl.reset(robot.q_home, np.zeros(robot.nv))
    assert "state-dependent" in mujoco_loop.why_not(state_dependent, ctrl)


def test_the_loop_refuses_buffers_it_would_write_past(robots):
    robot = robots["ur5"]
    plant = MujocoPlant.from_robot(robot, 1e-3, substeps=2)
    ctrl = absmc.NDOABSMC(robot)
    q0, v0 = robot.q_home, np.zeros(robot.nv)
    ctrl.reset(q0, v0)
    plant.reset(q0, v0)
    rows = 11
    rec = {name: np.zeros((rows, robot.nq if name in ("q", "q_ref") else robot.nv))
           for name in ("q", "v", "tau", "tau_applied", "d", "d_hat", "D_hat", "q_ref",
                        "v_ref", "a_ref")}
    loop = mujoco_loop.MujocoPeriods(plant, ctrl, rec, feed_applied=True, momentum=None)
    assert loop.run(0, 10, False)[0] == 10  # as built, it runs
    buffers = loop.buffers
    args = (ctrl.native_step, (mujoco_private.loop_functions(), plant.model, plant.data,
                               mujoco_private.raw_pointers(plant.model, plant.data)))
    sizes = (rows, 2, True, False, 0, 0, 0)
    rest = (1e3, 1e-3)
    for name, bad, says in (("dof", np.array([0, 1, 2, 3, 4, 99]), "index maps"),  # past qvel
                            ("rec_tau", np.zeros((rows - 1, robot.nv)), "'rec_tau' holds"),
                            ("warnings", np.zeros(3), "'warnings' has the wrong type")):
        with pytest.raises(ValueError, match=says):
            bridge._native.Loop(*args, {**buffers, name: bad}, sizes, *rest)
    # by name: a missing buffer and an unknown one are named, whatever the order
    without = {k: v for k, v in reversed(buffers.items()) if k != "gear"}
    with pytest.raises(ValueError, match="no buffer 'gear'"):
        bridge._native.Loop(*args, without, sizes, *rest)
    with pytest.raises(ValueError, match="no buffer is named 'gears'"):
        bridge._native.Loop(*args, {**without, "gears": buffers["gear"]}, sizes, *rest)
    assert bridge._native.Loop(*args, dict(reversed(buffers.items())), sizes, *rest)
    with pytest.raises(ValueError, match="no buffer is named 'limit'"):  # the other plant's
        bridge._native.Loop(*args, {**buffers, "limit": None}, sizes, *rest)
    with pytest.raises(ValueError, match="periods"):
        loop.run(5, 11, False)  # past the records
