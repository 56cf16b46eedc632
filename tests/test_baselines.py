"""The baselines of docs/design.md §12: each one's numbers are its plain NumPy version's, it
converges with its default gains, and its gains are refused by name."""

import numpy as np
import pinocchio as pin
import pytest
from baselines import assert_plain_numbers, sinusoid

import absmc
from absmc.errors import GainsError

#: The baselines checked here (each helper-written pair has its own test file too).
NAMES = ("pd_gravity", "computed_torque", "computed_torque_mo", "computed_torque_ndo",
         "smc_boundary", "slotine_li")



@pytest.mark.parametrize("name", NAMES)
def test_a_baseline_has_its_plain_versions_numbers(name, robot_copy):
    assert_plain_numbers(name, robot_copy("ur5"), ("q", "v", "tau", "d_hat"))


@pytest.mark.parametrize("arm", ["paper", "ur5"])
@pytest.mark.parametrize("name", NAMES)
def test_a_baseline_converges_with_its_default_gains(name, arm, robot_copy):
    robot = robot_copy(arm)
    res = absmc.simulate(absmc.make_controller(name, robot), sinusoid(robot), duration=3.0,
                         q0=robot.q_home + 0.05)
    assert np.all(np.isfinite(res.tau))
    error = np.abs(res.z1)
    assert error[-500:].max() < 0.5 * error[:50].max()


def test_the_computed_torque_rule_is_the_absmc_rules_error_dynamics(ur5):
    gains = absmc.controllers.ComputedTorqueNDOGains.for_robot(ur5)
    assert (gains.kp, gains.kd) == (80.0, 18.0)  # z̈ + (λ + γ) ż + λγ z, λ = 10, γ = 8
    assert gains.eps == absmc.Gains.for_robot(ur5).eps  # the NDO's rule
    assert absmc.controllers.ComputedTorqueMOGains.for_robot(ur5).k_o == 10.0  # ω_o


@pytest.mark.parametrize("cls, bad, match", [
    ("ComputedTorqueGains", dict(kp=0.0), r"gain kp = 0.0 must be > 0 \(proportional gain"),
    ("ComputedTorqueMOGains", dict(k_o=-1.0), "gain k_o = -1.0 must be > 0 .momentum"),
    ("ComputedTorqueNDOGains", dict(eps=(1.0, 2.0)), "gain eps must be one number"),
])
def test_baseline_gains_are_refused_by_name(cls, bad, match):
    with pytest.raises(GainsError, match=match):
        getattr(absmc.controllers, cls)(**bad)


def test_the_slotine_li_regressor_is_the_model_at_the_reference_velocities(robot_copy):
    """Y(q, q̇, q̇_r, q̈_r) θ = M q̈_r + C q̇_r + G; at q̇_r = q̇ it is RNEA(q, q̇, q̈_r)."""
    robot = robot_copy("ur5")
    ctrl = absmc.make_controller("slotine_li", robot)
    rng = np.random.default_rng(4)
    q, v = robot.q_home + rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    v_r, a_r = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    from absmc.compiled.step import _regressor

    Y = np.zeros(ctrl.theta0.size * 6)
    data = robot.model.createData()
    _regressor(robot.model, data, v, a_r, Y)(q, v)  # q̇_r = q̇
    np.testing.assert_allclose(Y.reshape(-1, 6).T @ ctrl.theta0,
                               pin.rnea(robot.model, data, q, v, a_r), atol=1e-10)
    # symmetric in (q̇, q̇_r): C(q, q̇) q̇_r = C(q, q̇_r) q̇ for Christoffel symbols
    _regressor(robot.model, data, v_r, a_r, Y)(q, v)
    first = Y.reshape(-1, 6).T @ ctrl.theta0
    _regressor(robot.model, data, v, a_r, Y)(q, v_r)
    np.testing.assert_allclose(Y.reshape(-1, 6).T @ ctrl.theta0, first, atol=1e-10)


def test_slotine_li_reports_its_parameter_estimate(robot_copy):
    plant = robot_copy("ur5").with_payload(2.0)
    ctrl = absmc.make_controller("slotine_li", robot_copy("ur5"))
    assert ctrl.path.name == "native"
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta0)  # the model's, before a run
    absmc.simulate(ctrl, sinusoid(plant), duration=1.0,
                   plant=absmc.plants.PinocchioPlant(plant, 1e-3))
    assert np.all(np.isfinite(ctrl.theta_hat)) and np.any(ctrl.theta_hat != ctrl.theta0)


def test_slotine_li_gains_are_refused_by_name():
    with pytest.raises(GainsError, match="gain gamma_theta must be one number"):
        absmc.controllers.SlotineLiGains(gamma_theta=(1.0, 2.0))
    with pytest.raises(GainsError, match=r"gain kd = -2.0 must be > 0 \(damping K_D"):
        absmc.controllers.SlotineLiGains(kd=-2.0)
