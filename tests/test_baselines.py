"""The baselines of docs/design.md §12: each one's numbers are its plain NumPy version's, it
converges with its default gains, and its gains are refused by name."""

import numpy as np
import pytest
import reference_impl as ref

import absmc
from absmc.errors import GainsError

#: The baselines checked here (each helper-written pair has its own test file too).
NAMES = ("pd_gravity", "computed_torque", "computed_torque_mo", "computed_torque_ndo",
         "smc_boundary")


def _reference(robot):
    return absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi, center=robot.q_home)


@pytest.mark.parametrize("name", NAMES)
def test_a_baseline_has_its_plain_versions_numbers(name, robot_copy):
    robot = robot_copy("ur5")
    ctrl = absmc.make_controller(name, robot)
    assert ctrl.path.name == "native"
    kw = dict(duration=0.5, q0=robot.q_home + 0.05, substeps=1)
    lib = absmc.simulate(ctrl, _reference(robot), **kw)
    plain = ref.simulate(name, robot, ctrl.gains, _reference(robot), **kw)
    for field in ("q", "v", "tau", "d_hat"):
        if getattr(lib, field) is None or np.isnan(plain[field]).all():
            continue
        scale = max(1.0, np.abs(plain[field]).max())
        np.testing.assert_allclose(getattr(lib, field), plain[field], rtol=0,
                                   atol=1e-12 * scale, err_msg=field)


@pytest.mark.parametrize("arm", ["paper", "ur5"])
@pytest.mark.parametrize("name", NAMES)
def test_a_baseline_converges_with_its_default_gains(name, arm, robot_copy):
    robot = robot_copy(arm)
    res = absmc.simulate(absmc.make_controller(name, robot), _reference(robot), duration=3.0,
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
