"""A controller is one file: any law × any compiled observer × the safety layer runs compiled.

The proof of docs/design.md §10.1's recipe is ``absmc/controllers/pd_gravity.py``: one file
(its gains and rule, its layout, one compiled stage, its class, one ``@register`` line),
and it runs native, with either observer and behind the safety layer, with the numbers of
its plain NumPy version (``tests/reference_impl.py``).
"""

import inspect

import numpy as np
import pytest
import reference_impl as ref

import absmc
from absmc.controllers.pd_gravity import PDGravity, PDGravityGains
from absmc.errors import ConfigurationError, GainsError

#: Every registered controller that runs compiled (a baseline joins when it registers).
LAWS = tuple(name for name, cls in absmc.CONTROLLERS.items()
             if issubclass(cls, absmc.controllers.CompiledController))
OBSERVERS = {"none": lambda dt: None,
             "ndo": lambda dt: absmc.NonlinearDisturbanceObserver(60.0, dt),
             "momentum": lambda dt: absmc.MomentumObserver(20.0, dt)}


def _reference(robot):
    return absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi, center=robot.q_home)


def _make(name, robot, observer, safety):
    """The controller with this observer (``None`` when its class fixes its own)."""
    cls = absmc.CONTROLLERS[name]
    kwargs = {"safety": absmc.Safety(torque_rate_limit=2000.0)} if safety else {}
    if observer != "none":
        if not _takes_observer(name):
            return None
        kwargs["observer"] = OBSERVERS[observer](1e-3)
    return cls(robot, None, 1e-3, **kwargs)


def _takes_observer(name):
    return "observer" in inspect.signature(absmc.CONTROLLERS[name]).parameters


#: Every law × observer × safety layer on or off; the fast suite runs each law once, with
#: the observer and the layer taking turns, the slow one the whole product.
_COMBINATIONS = [(name, observer, safety) for name in LAWS for observer in OBSERVERS
                 for safety in (False, True)]
_TURNS = {(name, list(OBSERVERS)[k % 3] if _takes_observer(name) else "none", k % 2 == 1)
          for k, name in enumerate(LAWS)}


@pytest.mark.parametrize("name, observer, safety", [
    c if c in _TURNS else pytest.param(*c, marks=pytest.mark.slow) for c in _COMBINATIONS],
    ids=[f"{n}-{o}-{'safety' if s else 'plain'}" for n, o, s in _COMBINATIONS])
def test_every_law_observer_and_safety_runs_native_as_on_the_bindings(name, observer, safety,
                                                                      robot_copy, monkeypatch):
    robot = robot_copy("ur5")
    native = _make(name, robot, observer, safety)
    if native is None:
        pytest.skip(f"{name}'s class fixes its observer")
    assert native.path.name == "native", native.path
    monkeypatch.setenv("ABSMC_NATIVE", "0")
    slow_robot = robot_copy("ur5")
    bindings = _make(name, slow_robot, observer, safety)
    assert bindings.path.name == "bindings"
    kw = dict(duration=0.3, q0=robot.q_home + 0.05, substeps=1)
    runs = [absmc.simulate(c, _reference(r), **kw)
            for c, r in ((native, robot), (bindings, slow_robot))]
    for field in ("q", "tau", "d_hat", "D_hat"):
        a, b = getattr(runs[0], field), getattr(runs[1], field)
        if a is None:
            assert b is None
            continue
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * max(1.0, np.abs(b).max()),
                                   err_msg=field)
    assert np.all(np.isfinite(runs[0].tau))


def test_pd_gravity_has_its_plain_versions_numbers(robot_copy):
    robot = robot_copy("ur5")
    gains = PDGravityGains.for_robot(robot)
    kw = dict(duration=0.5, q0=robot.q_home + 0.05, substeps=1)
    ctrl = absmc.make_controller("pd_gravity", robot, gains)
    lib = absmc.simulate(ctrl, _reference(robot), **kw)
    plain = ref.simulate("pd_gravity", robot, gains, _reference(robot), **kw)
    for name in ("q", "v", "tau"):
        scale = max(1.0, np.abs(plain[name]).max())
        np.testing.assert_allclose(getattr(lib, name), plain[name], rtol=0, atol=1e-12 * scale,
                                   err_msg=name)


def test_pd_gravity_is_registered_with_its_own_gain_rule(ur5):
    assert absmc.CONTROLLERS["pd_gravity"] is PDGravity
    ctrl = absmc.make_controller("pd_gravity", ur5, absmc.Gains.for_robot(ur5))  # not its gains
    m = np.diag(ur5.mass_matrix(ur5.q_home))
    np.testing.assert_allclose(ctrl.gains.kp, 80.0 * m)  # λγ M_ii: λ = 10 1/s, γ = 8 1/s
    np.testing.assert_allclose(ctrl.gains.kd, 18.0 * m)  # (λ + γ) M_ii
    assert absmc.controllers.controller_label("pd_gravity") == "PD + gravity"
    with pytest.raises(ConfigurationError, match="PDGravity takes PDGravityGains, got Gains"):
        PDGravity(ur5, absmc.Gains.for_robot(ur5))


@pytest.mark.parametrize("bad, match", [
    (dict(kp=-1.0), r"gain kp = -1.0 must be > 0 \(proportional gain K_p \[N·m/rad\]\)"),
    (dict(kd=float("nan")), "gain kd = nan is not finite"),
    (dict(kp=(1.0, 2.0), kd=(1.0, 2.0, 3.0)), "different lengths"),
])
def test_pd_gravity_gains_are_refused_by_name(bad, match):
    with pytest.raises(GainsError, match=match):
        PDGravityGains(**bad)


def test_pd_gravity_converges_on_the_ur5_with_its_default_gains(robot_copy):
    robot = robot_copy("ur5")
    res = absmc.simulate(absmc.make_controller("pd_gravity", robot), _reference(robot),
                         duration=3.0, q0=robot.q_home + 0.05)
    error = np.abs(res.z1)
    assert np.all(np.isfinite(res.tau))
    assert error[-500:].max() < 0.5 * error[:50].max()  # it lags the sinusoid, bounded
