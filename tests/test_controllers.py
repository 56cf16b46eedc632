"""The three control laws against docs/design.md §2 and §4 written out by hand, and their errors."""

import numpy as np
import pytest
import reference_impl as ref

import absmc

H = 1e-3


def _state(rng, robot):
    q = rng.uniform(-1, 1, robot.nq)
    v = rng.uniform(-1, 1, robot.nv)
    q_d = rng.uniform(-1, 1, robot.nq)
    v_d = rng.uniform(-1, 1, robot.nv)
    a_d = rng.uniform(-1, 1, robot.nv)
    return q, v, q_d, v_d, a_d


def _reference_absmc(robot, g, q, v, q_d, v_d, a_d, switch, D_hat):
    """docs/design.md §2 term by term (slow, plain)."""
    M = robot.mass_matrix(q)
    nle = robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
    z1 = q - q_d
    dz1 = v - v_d
    z2 = dz1 + g.c1 * z1
    s = g.k1 * z1 + z2
    sw = np.clip(s / g.rho, -1, 1) if switch == "sat" else np.sign(s)
    tau = nle - D_hat + M @ (-g.k1 * (z2 - g.c1 * z1) + a_d - g.c1 * dz1 - g.gamma * s
                             - g.delta * g.gamma * sw)
    return tau, s, M


@pytest.mark.parametrize("name,switch", [("absmc", "sgn"), ("ndo_absmc", "sat")])
def test_adaptive_backstepping_law_matches_spec(name, switch):
    robot = absmc.load_robot("paper")
    g = absmc.Gains(c1=3.0, k1=5.0, gamma=7.0, delta=0.7, eta=11.0, rho=0.3, eps=40.0)
    ctrl = absmc.make_controller(name, robot, g, H)
    rng = np.random.default_rng(1)
    q, v, q_d, v_d, a_d = _state(rng, robot)
    ctrl.reset(q, v)
    tau = ctrl(q, v, q_d, v_d, a_d)
    expected, s, M = _reference_absmc(robot, g, q, v, q_d, v_d, a_d, switch, np.zeros(2))
    np.testing.assert_allclose(tau, expected, atol=1e-10)  # d̂_0 = 0, D̂_0 = 0
    # the adaptive law dD̂/dt = η M⁻ᵀ s, one forward-Euler period
    np.testing.assert_allclose(ctrl.D_hat, H * 11.0 * np.linalg.solve(M.T, s), atol=1e-10)
    # second step uses that D̂ (and, with the observer, d̂ from the momentum update)
    q2, v2, q_d2, v_d2, a_d2 = _state(rng, robot)
    D1 = ctrl.D_hat
    tau2 = ctrl(q2, v2, q_d2, v_d2, a_d2)
    expected2, _, _ = _reference_absmc(robot, g, q2, v2, q_d2, v_d2, a_d2, switch, D1)
    if name == "absmc":
        np.testing.assert_allclose(tau2, expected2, atol=1e-10)
        assert ctrl.d_hat is None
    else:
        np.testing.assert_allclose(tau2, expected2 - ctrl.d_hat, atol=1e-10)
        assert np.any(ctrl.d_hat != 0)


def test_smc_law_matches_spec():
    robot = absmc.load_robot("paper")
    g = absmc.Gains(c1=3.0, k1=5.0, gamma=7.0, delta=0.7)
    ctrl = absmc.SMC(robot, g, H)
    q, v, q_d, v_d, a_d = _state(np.random.default_rng(2), robot)
    ctrl.reset(q, v)
    lam, K = 8.0, 0.7 * 7.0
    s = (v - v_d) + lam * (q - q_d)
    expected = robot.mass_matrix(q) @ (a_d - lam * (v - v_d) - K * np.sign(s)) + \
        robot.nonlinear_effects(q, v)
    np.testing.assert_allclose(ctrl(q, v, q_d, v_d, a_d), expected, atol=1e-10)
    assert ctrl.d_hat is None and ctrl.D_hat is None


#: Largest |z1| [rad] over the last 0.5 s of a 2 s undisturbed paper run, per controller:
#: 4e-3 for the model-based laws; PD + gravity has no feedforward of M q̈_d + C q̇_d and lags
#: the sinusoid by about 9e-3 rad (docs/design.md §12.1), its bound is its own.
TRACKING_BOUND = {"pd_gravity": 1.2e-2}


@pytest.mark.parametrize("name", ref.every_controller())
def test_closed_loop_tracks_without_disturbance(name):
    robot = absmc.load_robot("paper")
    ctrl = absmc.make_controller(name, robot)
    res = absmc.simulate(ctrl, absmc.paper_reference(), duration=2.0, q0=[0.1, 0.1])
    assert np.abs(res.z1[-500:]).max() < TRACKING_BOUND.get(name, 4e-3)
    assert np.abs(res.z1[0]).max() == pytest.approx(0.1)


def test_same_sequence_of_calls_gives_same_torques_after_reset():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot)
    rng = np.random.default_rng(3)
    states = [_state(rng, robot) for _ in range(5)]
    runs = []
    for _ in range(2):
        ctrl.reset(states[0][0], states[0][1])
        runs.append([ctrl(*s) for s in states])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_controller_errors():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot)
    good = ([0.1, 0.1], [0, 0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(absmc.ControllerStateError, match="reset"):
        ctrl(*good)
    ctrl.reset([0.1, 0.1])
    with pytest.raises(absmc.ShapeError, match="nq=2"):
        ctrl([0.1, 0.1, 0.1], *good[1:])
    with pytest.raises(absmc.ShapeError, match="v_d"):
        ctrl(good[0], good[1], good[2], [0.0], good[4])
    with pytest.raises(absmc.NonFiniteError):
        ctrl([np.nan, 0.1], *good[1:])
    with pytest.raises(absmc.NonFiniteError, match="a_d"):
        ctrl(*good[:4], [0.0, np.inf])
    with pytest.raises(absmc.ConfigurationError):
        absmc.NDOABSMC(robot, dt=0.0)
    with pytest.raises(absmc.ConfigurationError, match="choose from"):
        absmc.make_controller("pid", robot)
    with pytest.raises(absmc.ShapeError):
        absmc.SMC(robot, absmc.Gains(c1=(1.0, 2.0, 3.0)))
    for exc in (absmc.ControllerStateError, absmc.ShapeError, absmc.NonFiniteError):
        assert issubclass(exc, absmc.AbsmcError)
