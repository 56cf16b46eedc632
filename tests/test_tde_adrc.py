"""The TDE and ADRC baselines (absmc/controllers/tde.py, adrc.py; docs/design.md §12).

Each runs native with its plain NumPy version's numbers (tests/reference_tde_adrc.py), the
bindings path equals the native one, its default gains converge on the UR5 and the paper's
arm, a bad gain is refused naming it, and it runs native behind the safety layer.
"""

import numpy as np
import pytest
from baselines import assert_plain_numbers, native_and_bindings, sinusoid

import absmc
import absmc.controllers.adrc
import absmc.controllers.tde
from absmc.controllers.adrc import ADRC, ADRCGains
from absmc.controllers.tde import TDE, TDEGains
from absmc.errors import GainsError

NAMES = ("tde", "adrc")



@pytest.mark.parametrize("name", NAMES)
def test_native_has_the_plain_versions_numbers(name, robot_copy):
    assert_plain_numbers(name, robot_copy("ur5"))


@pytest.mark.parametrize("name", NAMES)
def test_bindings_path_equals_the_native_one(name, robot_copy, monkeypatch):
    native_and_bindings(name, robot_copy, monkeypatch, ("q", "v", "tau"))


@pytest.mark.parametrize("robot_name", ["ur5", "paper"])
@pytest.mark.parametrize("name", NAMES)
def test_default_gains_converge_and_stay_bounded(name, robot_name, robot_copy):
    robot = robot_copy(robot_name)
    ctrl = absmc.make_controller(name, robot)
    run = absmc.simulate(ctrl, sinusoid(robot), duration=3.0, q0=robot.q_home + 0.05)
    assert np.all(np.isfinite(run.tau))
    z, t = np.abs(np.asarray(run.z1)), np.asarray(run.t)
    start = z[0].max()
    assert start == pytest.approx(0.05, rel=0.1)
    assert z[t >= 2.5].max() < 0.1 * start, z[t >= 2.5].max()
    assert np.abs(run.tau).max() < 500.0


@pytest.mark.parametrize("make, gain", [
    (lambda r: TDEGains.for_robot(r, kp=-80.0), "kp"),
    (lambda r: TDEGains.for_robot(r, m_bar=0.0), "m_bar"),
    (lambda r: TDEGains.for_robot(r, omega_f=float("nan")), "omega_f"),
    (lambda r: ADRCGains.for_robot(r, b0=-1.0), "b0"),
    (lambda r: ADRCGains.for_robot(r, omega_o=5.0), "omega_o"),  # slower than ω_c ≈ 8.9
    (lambda r: ADRC(r, ADRCGains.for_robot(r, omega_c=100.0, omega_o=2500.0)), "omega_o"),
])
def test_a_bad_gain_is_refused_by_name(make, gain, ur5):
    with pytest.raises(GainsError) as err:
        make(ur5)
    message = str(err.value)
    assert gain in message and "\n" not in message, message


def test_default_rules(ur5):
    m = np.diag(ur5.mass_matrix(ur5.q_home))
    tde = TDEGains.for_robot(ur5)
    assert (tde.kp, tde.kd, tde.omega_f) == (80.0, 18.0, 100.0)
    np.testing.assert_allclose(tde.m_bar, m / 8.0)  # the largest 2⁻ʲ with M̄ ≺ 2M at home
    adrc = ADRCGains.for_robot(ur5)
    assert adrc.omega_c == pytest.approx(np.sqrt(80.0))
    assert adrc.omega_o == pytest.approx(10.0 * np.sqrt(80.0))
    np.testing.assert_allclose(adrc.b0, 2.0 / m)
    assert absmc.CONTROLLERS["tde"] is TDE and absmc.CONTROLLERS["adrc"] is ADRC


@pytest.mark.parametrize("name", NAMES)
def test_runs_native_behind_the_safety_layer(name, robot_copy):
    robot = robot_copy("ur5")
    ctrl = absmc.make_controller(name, robot, safety=absmc.Safety(torque_rate_limit=2000.0))
    assert ctrl.path.name == "native", ctrl.path
    run = absmc.simulate(ctrl, sinusoid(robot), duration=0.5, q0=robot.q_home + 0.05)
    assert np.all(np.isfinite(run.tau))
    assert np.abs(np.asarray(run.z1))[-1].max() < 0.05
