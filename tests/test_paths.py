"""Which code runs a control step (docs/design.md §8.1): chosen once, visible, said out loud.

No timing here: scripts/benchmark.py measures what each path costs.
"""

import threading
import warnings

import numpy as np
import pytest

import absmc
from absmc.compiled import bridge
from absmc.compiled.step import SlowPathWarning


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


def _sample(robot, seed=0):
    rng = np.random.default_rng(seed)
    q = robot.q_home + rng.uniform(-0.1, 0.1, robot.nq)
    return q, rng.uniform(-0.5, 0.5, robot.nv), robot.q_home, np.zeros(robot.nv), np.zeros(
        robot.nv)


@pytest.mark.parametrize("name", ["smc", "absmc", "ndo_absmc"])
def test_the_built_in_controllers_run_native(ur5, name):
    ctrl = absmc.make_controller(name, ur5)
    assert bridge.enabled()
    assert ctrl.path.name == "native" and ctrl.path.reason == ""


def test_switched_off_extension_takes_the_bindings_and_says_why(monkeypatch):
    monkeypatch.setenv("ABSMC_NATIVE", "0")
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlowPathWarning)  # a choice of the user: no warning
        ctrl = absmc.NDOABSMC(absmc.load_robot("ur5"))
    assert ctrl.path.name == "bindings" and ctrl.path.reason == "ABSMC_NATIVE=0"
    assert str(ctrl.path) == "bindings (ABSMC_NATIVE=0)"


class OwnLaw(absmc.SMC):
    """Overrides the law without saying so: the python path, said once."""

    def law(self, z1, dz1, a_d, v, terms):
        return super().law(z1, dz1, a_d, v, terms) + 1.0


class DeclaredOwnLaw(absmc.SMC):
    compiled_law = None

    def law(self, z1, dz1, a_d, v, terms):
        return super().law(z1, dz1, a_d, v, terms) + 1.0


def test_an_overridden_law_runs_in_python_and_is_said_once(ur5):
    with pytest.warns(SlowPathWarning, match="OwnLaw overrides law"):
        ctrl = OwnLaw(ur5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlowPathWarning)
        again = OwnLaw(ur5)  # said once per process
        declared = DeclaredOwnLaw(ur5)  # declared: nothing to say
    for c in (ctrl, again, declared):
        assert c.path.name == "python"
    sample = _sample(ur5)
    base = absmc.SMC(ur5)
    for c in (ctrl, base):
        c.reset(sample[0])
    np.testing.assert_allclose(ctrl(*sample), base(*sample) + 1.0, rtol=0, atol=1e-9)


class SameNDO(absmc.NonlinearDisturbanceObserver):
    """A subclass that keeps the NDO's update: still compiled."""


class OwnUpdateNDO(absmc.NonlinearDisturbanceObserver):
    """Its own update: the observer is called, on the python path."""

    def update(self, v, terms, tau_prev):
        return super().update(v, terms, tau_prev)


def test_the_observer_declares_whether_it_runs_compiled(ur5):
    gains = absmc.Gains.for_robot(ur5)
    assert SameNDO.runs_compiled and not OwnUpdateNDO.runs_compiled
    assert absmc.MomentumObserver.runs_compiled
    same = absmc.NDOABSMC(ur5, gains, observer=SameNDO(gains.eps, 1e-3))
    own = absmc.NDOABSMC(ur5, gains, observer=OwnUpdateNDO(gains.eps, 1e-3))
    gmo = absmc.NDOABSMC(ur5, gains, observer=absmc.MomentumObserver(20.0, 1e-3))
    assert same.path.name == "native"
    assert own.path == ("python", "the observer OwnUpdateNDO has no compiled update")
    assert gmo.path.name == "native"  # any compiled observer with any compiled law
    plain = absmc.NDOABSMC(ur5, gains)
    sample = _sample(ur5, 1)
    for c in (plain, same, own):
        c.reset(sample[0])
    for _ in range(20):
        tau = plain(*sample)
        np.testing.assert_allclose(same(*sample), tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(own(*sample), tau, rtol=0, atol=1e-9)


def test_the_state_views_are_what_the_step_wrote(ur5):
    ctrl = absmc.NDOABSMC(ur5)
    sample = _sample(ur5, 2)
    ctrl.reset(sample[0])
    for _ in range(3):
        tau = ctrl(*sample)
    np.testing.assert_array_equal(ctrl.state.tau, tau)
    np.testing.assert_array_equal(ctrl.state.D_hat, ctrl.D_hat)
    np.testing.assert_array_equal(ctrl.state.observer.d_hat, ctrl.d_hat)
    np.testing.assert_array_equal(ctrl.state.z1, sample[0] - sample[2])
    assert np.any(ctrl.D_hat != 0) and np.any(ctrl.d_hat != 0)


@pytest.mark.parametrize("native", ["1", "0"])
def test_controllers_sharing_a_robot_run_in_threads(native, monkeypatch, robot_copy):
    """Each controller owns its working data: threads give the torques of a serial run."""
    monkeypatch.setenv("ABSMC_NATIVE", native)
    robot = robot_copy("ur5")  # its compiled model decided under this ABSMC_NATIVE
    samples = [_sample(robot, seed) for seed in range(2)]

    def run(ctrl, sample, out):
        ctrl.reset(sample[0])
        out.extend(ctrl(*sample) for _ in range(3000))

    serial = []
    for sample in samples:
        serial.append([])
        run(absmc.NDOABSMC(robot), sample, serial[-1])
    threaded = [[], []]
    threads = [threading.Thread(target=run, args=(absmc.NDOABSMC(robot), s, out))
               for s, out in zip(samples, threaded, strict=True)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(serial, threaded, strict=True):
        np.testing.assert_array_equal(np.array(a), np.array(b))
