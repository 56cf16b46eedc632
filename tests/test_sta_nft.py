"""The super-twisting and NFTSMC baselines (docs/design.md §12): plain numbers, paths, rules."""

import numpy as np
import pytest
from baselines import assert_plain_numbers, native_and_bindings, sinusoid

import absmc
import absmc.controllers.nftsmc
import absmc.controllers.super_twisting  # noqa: F401 (registers the law)
from absmc.controllers.nftsmc import NFTSMC, NFTSMCGains
from absmc.controllers.super_twisting import SuperTwisting, SuperTwistingGains
from absmc.errors import GainsError

LAWS = ("super_twisting", "nftsmc")



@pytest.mark.parametrize("name", LAWS)
def test_native_path_has_the_plain_versions_numbers(name, robot_copy):
    ctrl = assert_plain_numbers(name, robot_copy("ur5"))
    assert ctrl.s is not None and np.all(np.isfinite(ctrl.s))


@pytest.mark.parametrize("name", LAWS)
def test_bindings_path_equals_the_native_one(name, robot_copy, monkeypatch):
    native, bindings = native_and_bindings(name, robot_copy, monkeypatch, ("q", "tau"))
    np.testing.assert_allclose(native.s, bindings.s, rtol=0, atol=1e-10)


@pytest.mark.parametrize("arm", ["ur5", "paper"])
@pytest.mark.parametrize("name", LAWS)
def test_default_gains_converge(name, arm, robot_copy):
    robot = robot_copy(arm)
    res = absmc.simulate(absmc.make_controller(name, robot), sinusoid(robot),
                         duration=3.0, q0=robot.q_home + 0.05)
    error = np.abs(res.z1)
    assert np.all(np.isfinite(res.tau))
    assert error[-500:].max() < 0.01 * error[:50].max()


def test_the_gain_rules(ur5):
    sta = absmc.make_controller("super_twisting", ur5, absmc.Gains.for_robot(ur5))  # not its own
    assert isinstance(sta, SuperTwisting)
    assert sta.gains == SuperTwistingGains.for_robot(ur5)
    np.testing.assert_allclose([sta.gains.lam, sta.gains.k3], [10.0, 8.0])
    np.testing.assert_allclose([sta.gains.k1, sta.gains.k2], [1.5 * np.sqrt(8.0), 8.8])
    nft = absmc.make_controller("nftsmc", ur5)
    assert isinstance(nft, NFTSMC)
    g = nft.gains
    np.testing.assert_allclose([g.p1, g.p2, g.k, g.K, g.phi], [2.0, 5 / 3, 80.0, 8.0, 0.08])
    # the surface s = 0, ż1 = −(|z1| (1 + α|z1|)/β)^{1/p2}, is slowest at |z1| = φ, at rate λ
    z = np.geomspace(1e-4, 1.0, 2001)
    rate = (z * (1 + g.alpha * z) / g.beta) ** (1 / g.p2) / z
    assert rate.min() == pytest.approx(10.0, rel=1e-4)
    assert z[np.argmin(rate)] == pytest.approx(0.08, rel=1e-2)
    assert absmc.controllers.controller_label("super_twisting") == "super-twisting SMC"
    assert absmc.controllers.controller_label("nftsmc") == "nonsingular fast terminal SMC"


@pytest.mark.parametrize("cls, bad, match", [
    (SuperTwistingGains, dict(k2=-1.0), r"^gain k2 = -1.0 must be > 0 \(super-twisting integral"),
    (SuperTwistingGains, dict(lam=float("nan")), "^gain lam = nan is not finite$"),
    (NFTSMCGains, dict(p2=2.5, p1=3.0), r"^gain p2 = 2.5 must satisfy 1 < p2 < 2"),
    (NFTSMCGains, dict(p2=1.0), r"^gain p2 = 1.0 must satisfy 1 < p2 < 2"),
    (NFTSMCGains, dict(p1=1.5), r"^gain p1 = 1.5 must be > p2 = 1.66"),
    (NFTSMCGains, dict(p1=(3.0, 1.2), p2=(1.5, 1.5)), r"^gain p1 = \(3.0, 1.2\) .*joint index 1"),
    (NFTSMCGains, dict(phi=0.0), r"^gain phi = 0.0 must be > 0"),
])
def test_bad_gains_are_refused_by_name(cls, bad, match):
    with pytest.raises(GainsError, match=match) as err:
        cls(**bad)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name", LAWS)
def test_nonsingular_at_zero_error(name, robot_copy):
    robot = robot_copy("ur5")
    ctrl = absmc.make_controller(name, robot)
    q = robot.q_home.copy()
    ctrl.reset(q)
    tau = ctrl(q, np.zeros(robot.nv), q, np.zeros(robot.nv), np.zeros(robot.nv))
    np.testing.assert_allclose(tau, robot.gravity(q), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ctrl.s, 0.0)


@pytest.mark.parametrize("name", LAWS)
def test_runs_native_with_an_observer_behind_the_safety_layer(name, robot_copy):
    robot = robot_copy("ur5")
    cls = absmc.CONTROLLERS[name]
    ctrl = cls(robot, None, 1e-3, observer=absmc.MomentumObserver(10.0, 1e-3),
               safety=absmc.Safety(torque_rate_limit=2000.0))
    assert ctrl.path.name == "native", ctrl.path
    res = absmc.simulate(ctrl, sinusoid(robot), duration=0.5, q0=robot.q_home + 0.05)
    assert np.all(np.isfinite(res.tau))
    assert res.d_hat is not None and np.all(np.isfinite(res.d_hat))
    assert np.abs(res.z1[-100:]).max() < np.abs(res.z1[:10]).max()
