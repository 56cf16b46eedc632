"""The compiled closed loop on the Pinocchio plant gives the Python loop's numbers and errors.

Each case runs :func:`absmc.simulate` twice on fresh plants: once as it runs (the compiled
loop of absmc/plants/compiled_loop.py and pinocchio_loop.py; checked to be taken), once
with the plant's ``compiled_periods`` switched off (the Python loop of absmc/simulate.py,
the plant's RK4 step one call at a time).
"""

import numpy as np
import pytest
import reference_impl as ref
from loops import GapReference, StateTerm, choose_loop

import absmc
from absmc import forcing
from absmc.compiled import bridge
from absmc.plants import PinocchioPlant, pinocchio_loop
from absmc.safety import Safety
from absmc.sensors import Sensor
from absmc.track import track_setup

pytestmark = pytest.mark.skipif(not hasattr(bridge._native, "Loop"),
                                reason="absmc._native is not built")


@pytest.fixture(scope="module")
def robots(robot_copy):
    return {name: robot_copy(name) for name in ("ur5", "kinova")}


def run(make_plant, make_controller, reference, duration, compiled, **options):
    """simulate() on a fresh plant; the result and whether the compiled loop ran."""
    plant = make_plant()
    taken = choose_loop(plant, compiled)
    result = absmc.simulate(make_controller(), reference, duration=duration, plant=plant,
                            **options)
    return result, taken


def both(make_plant, make_controller, reference, duration, **options):
    """Both loops' results, asserted equal bit for bit; the compiled loop's."""
    fast, taken = run(make_plant, make_controller, reference, duration, True, **options)
    assert taken == [True], "the compiled loop was not taken"
    slow, _ = run(make_plant, make_controller, reference, duration, False, **options)
    for name in fast.ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert fast.torque_limit_violations == slow.torque_limit_violations
    assert fast.info == slow.info
    assert (fast.d_lumped is None) == (slow.d_lumped is None)
    if fast.d_lumped is not None:
        np.testing.assert_array_equal(fast.d_lumped, slow.d_lumped)
    return fast


def errors_of(make_plant, make_controller, reference, duration, error, **options):
    """The messages of ``error`` raised by both loops (compiled first)."""
    out = []
    for compiled in (True, False):
        with pytest.raises(error) as info:
            run(make_plant, make_controller, reference, duration, compiled, **options)
        out.append(str(info.value))
    return out


@pytest.mark.parametrize("controller", ref.every_controller())
def test_ur5_with_the_track_disturbance(robots, controller):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.5)
    result = both(lambda: PinocchioPlant(robot.with_payload(1.0), 1e-3,
                                         disturbance=setup.disturbance, substeps=2),
                  lambda: absmc.make_controller(controller, robot), setup.reference, 0.5,
                  q0=setup.q0)
    assert np.abs(result.d).max() > 0.1  # the disturbance was recorded
    assert result.d_lumped is not None  # the payload is a mismatch


def test_kinova_continuous_joints_and_viscous_friction(robots):
    robot = robots["kinova"]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    result = both(lambda: PinocchioPlant(robot, 1e-3, disturbance=absmc.ViscousFriction(1.5)),
                  lambda: absmc.NDOABSMC(robot), reference, 0.3)
    np.testing.assert_array_equal(result.d, -1.5 * result.v)


@pytest.mark.parametrize("feed_applied", [True, False])
def test_clipping_and_the_applied_torque(robots, feed_applied):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.4)
    result = both(lambda: PinocchioPlant(robot, 1e-3, disturbance=setup.disturbance,
                                         torque_limit=np.array([40, 40, 20, 5, 5, 5.0])),
                  lambda: absmc.NDOABSMC(robot), setup.reference, 0.4, q0=setup.q0,
                  feed_applied=feed_applied)
    assert result.torque_limit_violations > 0
    assert not np.array_equal(result.tau, result.tau_applied)


def test_the_disturbance_sampled_in_blocks_the_loop_crosses(robots, monkeypatch):
    """Runs longer than forcing.WHOLE_RUN are sampled BLOCK periods at a time."""
    monkeypatch.setattr(forcing, "WHOLE_RUN", 10)
    monkeypatch.setattr(forcing, "BLOCK", 37)  # the blocks straddle the loop's 1 % chunks
    robot = robots["ur5"]
    setup = track_setup(robot, 3, 0.3)
    both(lambda: PinocchioPlant(robot, 1e-3, disturbance=setup.disturbance, substeps=3),
         lambda: absmc.SMC(robot), setup.reference, 0.3, q0=setup.q0)


def test_a_safety_fault_ends_both_runs_at_the_same_sample(robots):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.3)
    result = both(lambda: PinocchioPlant(robot, 1e-3, disturbance=setup.disturbance),
                  lambda: absmc.NDOABSMC(robot, safety=Safety(velocity_limit=0.01)),
                  setup.reference, 0.3, q0=setup.q0)
    assert "safety_fault" in result.info and result.t[-1] < 0.3


def test_a_refused_sample_goes_to_the_python_loop(robots):
    robot = robots["ur5"]
    errors = errors_of(lambda: PinocchioPlant(robot, 1e-3), lambda: absmc.NDOABSMC(robot),
                       GapReference(robot), 0.5, absmc.NonFiniteError)
    assert errors[0] == errors[1]
    # with a safety layer the sample is held; the runs then go on alike
    result = both(lambda: PinocchioPlant(robot, 1e-3, torque_limit=True),
                  lambda: absmc.NDOABSMC(robot, safety=Safety()), GapReference(robot), 0.5)
    assert result.t[-1] == pytest.approx(0.5)


#: A sensor of all it models: encoder counts, noise on q and q̇, a delay of two periods.
SENSOR = Sensor(q_noise_std=1e-4, v_noise_std=1e-3, encoder_counts=2**14, delay_steps=2, seed=3)


@pytest.mark.parametrize("sensor", [SENSOR, Sensor(delay_steps=1),
                                    Sensor(v_noise_std=1e-2, seed=1)])
def test_a_sensor_measures_alike_in_both_loops(robots, sensor):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.4)

    def plant():
        return PinocchioPlant(robot.with_payload(1.0), 1e-3, disturbance=setup.disturbance,
                              torque_limit=np.array([150, 150, 150, 28, 28, 28.0]))
    result = both(plant, lambda: absmc.NDOABSMC(robot), setup.reference, 0.4, q0=setup.q0,
                  sensor=sensor)
    exact, _ = run(plant, lambda: absmc.NDOABSMC(robot), setup.reference, 0.4, True,
                   q0=setup.q0)
    assert np.abs(result.tau - exact.tau).max() > 1e-6  # the controller saw the measurement


def test_a_sensor_on_continuous_joints_measures_on_the_circle(robots):
    robot = robots["kinova"]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    both(lambda: PinocchioPlant(robot, 1e-3, disturbance=absmc.ViscousFriction(1.5)),
         lambda: absmc.NDOABSMC(robot), reference, 0.3,
         sensor=Sensor(q_noise_std=1e-3, encoder_counts=4096, delay_steps=1, seed=2))


def test_a_sensed_sample_refused_goes_to_the_python_loop_and_back(robots):
    """The measurement is of the sample, whichever loop runs it: the held run is the same."""
    robot = robots["ur5"]
    result = both(lambda: PinocchioPlant(robot, 1e-3, torque_limit=True),
                  lambda: absmc.NDOABSMC(robot, safety=Safety()), GapReference(robot), 0.5,
                  sensor=SENSOR)
    assert result.t[-1] == pytest.approx(0.5)


@pytest.mark.parametrize("robot_name", ["ur5", "kinova"])
def test_divergence_is_the_same_error(robots, robot_name):
    robot = robots[robot_name]
    reference = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)
    errors = errors_of(lambda: PinocchioPlant(robot, 1e-3, velocity_bound=0.05),
                       lambda: absmc.NDOABSMC(robot), reference, 0.5, absmc.DivergenceError,
                       q0=robot.integrate(robot.q_home, np.full(robot.nv, 0.1)))
    assert errors[0] == errors[1]
    assert "exceeds the bound" in errors[0]


def test_runs_it_does_not_know_take_the_python_loop(robots):
    robot = robots["ur5"]

    class Logged(absmc.NDOABSMC):
        def __call__(self, *args, **kwargs):
            return super().__call__(*args, **kwargs)

    def reset(plant, ctrl):
        plant.reset(robot.q_home, np.zeros(robot.nv))
        ctrl.reset(robot.q_home, np.zeros(robot.nv))
        return plant, ctrl

    plain = PinocchioPlant(robot, 1e-3)
    cases = {
        "overrides __call__": (plain, Logged(robot)),
        "state-dependent": (PinocchioPlant(robot, 1e-3, disturbance=absmc.ViscousFriction(1.0)
                                           + StateTerm()), absmc.NDOABSMC(robot)),
    }
    for needle, (plant, ctrl) in cases.items():
        assert needle in pinocchio_loop.why_not(*reset(plant, ctrl))
    assert pinocchio_loop.why_not(*reset(plain, absmc.NDOABSMC(robot))) == ""


def test_the_loop_refuses_what_does_not_fit(robots):
    robot = robots["ur5"]
    setup = track_setup(robot, 0, 0.1)
    plant = PinocchioPlant(robot, 1e-3, disturbance=setup.disturbance)
    ctrl = absmc.NDOABSMC(robot)
    q0, v0 = setup.q0, np.zeros(robot.nv)
    plant.reset(q0, v0, periods=10)
    ctrl.reset(q0, v0)
    rows = 11
    rec = {name: np.zeros((rows, robot.nq if name in ("q", "q_ref") else robot.nv))
           for name in ("q", "v", "tau", "tau_applied", "d", "d_hat", "D_hat", "q_ref",
                        "v_ref", "a_ref")}
    loop = pinocchio_loop.PinocchioPeriods(plant, ctrl, rec, feed_applied=True, momentum=None)
    first, block = plant._forcing.block(0)
    native = bridge._native
    with pytest.raises(ValueError, match="does not cover"):
        loop._loop.run(0, 10, False, block[:5], first)  # periods 5 … 9 not in it
    assert loop.run(0, 10, False)[0] == 10  # as built, it runs
    sizes = (rows, plant.substeps, True, True, 0, 0, 0)
    buffers = {**loop.buffers, "limit": np.ones(robot.nv)}
    with pytest.raises(ValueError, match="'limit' holds"):
        native.Loop(ctrl.native_step, plant._native.plant, {**buffers, "limit": np.ones(3)},
                    sizes, 1e3, 1e-3)
    with pytest.raises(ValueError, match="no buffer is named 'qpos'"):  # the other plant's
        native.Loop(ctrl.native_step, plant._native.plant, {**buffers, "qpos": None},
                    sizes, 1e3, 1e-3)
    other = PinocchioPlant(robots["kinova"], 1e-3)  # nq = 9: not the controller's
    other.reset(robots["kinova"].q_home, np.zeros(6))
    with pytest.raises(ValueError, match="do not fit"):
        native.Loop(ctrl.native_step, other._native.plant, buffers, sizes, 1e3, 1e-3)
    assert native.Loop(ctrl.native_step, plant._native.plant, buffers, sizes, 1e3, 1e-3)
    # the sensor's: a delay the run is too short for, an index past q, momentum records of
    # the true state while the step sees a measurement
    with pytest.raises(ValueError, match="inconsistent"):
        native.Loop(ctrl.native_step, plant._native.plant, buffers, sizes[:-1] + (rows,), 1e3,
                    1e-3)
    with pytest.raises(ValueError, match="out of range"):
        native.Loop(ctrl.native_step, plant._native.plant,
                    {**buffers, "quantised": np.array([robot.nq]), "resolution": np.ones(1)},
                    sizes, 1e3, 1e-3)
    p, beta = np.zeros((rows, robot.nv)), np.zeros((rows, robot.nv))
    with pytest.raises(ValueError, match="inconsistent"):
        native.Loop(ctrl.native_step, plant._native.plant,
                    {**buffers, "rec_p": p, "rec_beta": beta}, sizes[:-1] + (1,), 1e3, 1e-3)
    assert native.Loop(ctrl.native_step, plant._native.plant,
                       {**buffers, "rec_p": p, "rec_beta": beta}, sizes, 1e3, 1e-3)
