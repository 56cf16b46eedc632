"""The library API under hostile input: no non-finite torque, no silent option, one error.

A controller never hands back a non-finite τ: it raises NonFiniteTorqueError and stays as
it was, on every path; inputs of the wrong type or shape are refused; a simulation's
options are checked before it runs.
"""

import numpy as np
import pytest

import absmc
from absmc.errors import ConfigurationError, NonFiniteTorqueError, ShapeError


class PythonLaw(absmc.NDOABSMC):
    """The built-in law on the python path."""

    compiled_law = None

    def law(self, z1, dz1, a_d, v, terms):
        return super().law(z1, dz1, a_d, v, terms)


def _controllers(robot):
    gains = absmc.Gains.for_robot(robot)
    return {
        "smc": lambda: absmc.SMC(robot, gains),
        "absmc": lambda: absmc.ABSMC(robot, gains),
        "ndo_absmc": lambda: absmc.NDOABSMC(robot, gains),
        "python path": lambda: PythonLaw(robot, gains),
        "momentum observer": lambda: absmc.NDOABSMC(
            robot, gains, observer=absmc.MomentumObserver(20.0, 1e-3)),
    }


@pytest.fixture(params=["1", "0"], ids=["native", "bindings"])
def ur5(request, monkeypatch, robot_copy):
    monkeypatch.setenv("ABSMC_NATIVE", request.param)
    return robot_copy("ur5")  # a copy: its compiled model is decided under this ABSMC_NATIVE


@pytest.mark.parametrize("which", ["smc", "absmc", "ndo_absmc", "python path",
                                   "momentum observer"])
@pytest.mark.parametrize("huge", [1e160, 1e300, -1e200])
def test_a_huge_velocity_raises_and_leaves_the_controller_as_it_was(ur5, which, huge):
    make = _controllers(ur5)[which]
    rng = np.random.default_rng(3)
    q_d, zero = ur5.q_home, np.zeros(6)
    steps = [(q_d + rng.uniform(-0.1, 0.1, 6), rng.uniform(-1, 1, 6)) for _ in range(8)]
    hit, twin = make(), make()
    for c in (hit, twin):
        c.reset(q_d)
    for k, (q, v) in enumerate(steps):
        if k == 4:
            before = (hit.tau.copy(), hit.s.copy(), hit.D_hat, hit.d_hat)
            with pytest.raises(NonFiniteTorqueError, match="as it was before the call") as info:
                hit(q, np.full(6, huge), q_d, zero, zero)
            assert info.value.joint in ur5.dof_joint_names
            after = (hit.tau, hit.s, hit.D_hat, hit.d_hat)
            for a, b in zip(before, after, strict=True):
                np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(hit(q, v, q_d, zero, zero), twin(q, v, q_d, zero, zero))


def test_a_simulation_names_the_time_and_joint_of_a_non_finite_torque():
    robot = absmc.load_robot("paper")

    class Blows(absmc.SMC):
        compiled_law = None

        def law(self, z1, dz1, a_d, v, terms):
            return super().law(z1, dz1, a_d, v, terms) * 1e308 * 1e308  # inf

    with pytest.raises(absmc.DivergenceError, match="controller torque is not finite"):
        absmc.simulate(Blows(robot), absmc.paper_reference(), duration=0.05)


@pytest.mark.parametrize("bad", [
    lambda x: x.astype(complex), lambda x: x > 0, lambda x: x.reshape(-1, 1),
    lambda x: x.reshape(1, -1), lambda x: [str(v) for v in x]],
    ids=["complex", "bool", "column", "row", "strings"])
@pytest.mark.parametrize("which", ["ndo_absmc", "python path"])
def test_inputs_of_the_wrong_type_or_shape_are_refused(ur5, which, bad):
    ctrl = _controllers(ur5)[which]()
    ctrl.reset(ur5.q_home)
    good = [ur5.q_home + 0.01, np.full(6, 0.1), ur5.q_home, np.zeros(6), np.zeros(6)]
    tau = ctrl.tau.copy()
    for i in range(5):
        args = list(good)
        args[i] = bad(np.asarray(good[i]))
        with pytest.raises(ShapeError):
            ctrl(*args)
    np.testing.assert_array_equal(ctrl.tau, tau)


@pytest.mark.parametrize("kw,needle", [
    ({"substeps": 2.5}, "substeps"), ({"substeps": 0}, "substeps"),
    ({"substeps": True}, "substeps"), ({"velocity_bound": np.nan}, "velocity_bound"),
    ({"velocity_bound": -1.0}, "velocity_bound"),
    ({"torque_limit": np.array([1.0, 2.0, 3.0])}, "torque_limit"),
    ({"duration": 1e9}, "GiB"),
])
def test_simulation_options_are_checked(kw, needle):
    robot = absmc.load_robot("paper")
    with pytest.raises(ConfigurationError, match=needle):
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), **{"duration": 0.01, **kw})


def test_a_disturbance_of_another_length_is_a_shape_error():
    robot = absmc.load_robot("paper")
    with pytest.raises(ShapeError, match="nv=2"):
        absmc.simulate(absmc.SMC(robot), absmc.paper_reference(), duration=0.01,
                       disturbance=absmc.ConstantDisturbance([1.0, 2.0, 3.0]))


# ----------------------------------------------------------------------------- applied τ
def _saturated_run(feed_applied, robot, ctrl):
    limit = np.array([40.0, 20.0])  # clips the paper arm's first swing (max |τ| 54 / 26)
    return absmc.simulate(ctrl, absmc.paper_reference(), duration=3.0, q0=[0.1, 0.1],
                          disturbance=absmc.paper_disturbance(seed=0), torque_limit=limit,
                          substeps=2, feed_applied=feed_applied)


@pytest.mark.parametrize("make", [lambda r: absmc.NDOABSMC(r, absmc.Gains.paper()),
                                  lambda r: PythonLaw(r, absmc.Gains.paper())],
                         ids=["compiled", "python path"])
def test_fed_the_applied_torque_the_observer_no_longer_books_the_clipping(make):
    robot = absmc.load_robot("paper")
    fed = _saturated_run(True, robot, make(robot))
    commanded = _saturated_run(False, robot, make(robot))
    assert 100 < fed.torque_limit_violations < commanded.torque_limit_violations
    after = fed.t > 0.02

    def error(r):  # against the disturbance really injected into the plant
        return np.sqrt(np.mean((r.d[after] - r.d_hat[after]) ** 2))

    # booked as disturbance, the clipping winds the estimate up (17 N·m RMS here, 0.09 fed)
    assert error(fed) < 0.1 * error(commanded)
    assert np.all(np.abs(fed.z1[fed.t > 2.0]) < 1e-3)  # and the arm still tracks
    assert fed.d_lumped is None  # nothing but d to estimate: same model, clipping fed back
    assert np.all(np.abs(fed.tau_applied) <= [40.0, 20.0])


def test_applied_torque_of_the_wrong_shape_or_not_finite_is_refused(ur5):
    ctrl = absmc.NDOABSMC(ur5)
    ctrl.reset(ur5.q_home)
    args = (ur5.q_home, np.zeros(6), ur5.q_home, np.zeros(6), np.zeros(6))
    twin = absmc.NDOABSMC(ur5)
    twin.reset(ur5.q_home)
    for c in (ctrl, twin):
        c(*args)
    with pytest.raises(ShapeError, match="tau_applied"):
        ctrl(*args, tau_applied=np.zeros(5))
    with pytest.raises(absmc.NonFiniteError, match="tau_applied"):
        ctrl(*args, tau_applied=np.full(6, np.nan))
    # nothing of the refused calls stays behind: the next steps are the twin's
    for _ in range(3):
        np.testing.assert_array_equal(ctrl(*args), twin(*args))
    tau = twin.tau.copy()
    np.testing.assert_array_equal(ctrl(*args, tau_applied=tau), twin(*args))
