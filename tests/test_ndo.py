"""The discrete NDO (docs/design.md §3): a contraction for every ε, convergent in closed loop."""

import warnings

import numpy as np
import pytest

import absmc
from absmc.observers.ndo import convergence_rate_bound, lower_triangular_ones

H = 1e-3
EPSILONS = [1.0, 10.0, 100.0, 1000.0, 10000.0]


def _random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.05 * np.eye(n)


def test_error_map_is_a_contraction_in_the_inverse_inertia_norm_for_every_eps():
    rng = np.random.default_rng(0)
    for n in (2, 6, 7):
        X = lower_triangular_ones(n)
        for _ in range(20):
            M = _random_spd(rng, n)
            w, U = np.linalg.eigh(M)
            Mh, Mih = U @ np.diag(np.sqrt(w)) @ U.T, U @ np.diag(1 / np.sqrt(w)) @ U.T
            for eps in np.logspace(-2, 5, 15):
                E = M @ np.linalg.inv(M + H * eps * X)  # (I + hL)⁻¹, L = ε X M⁻¹
                weighted = np.linalg.norm(Mih @ E @ Mh, 2)
                assert weighted < 1.0
                # and the guaranteed per-step factor (1 + hε/λmax)^(-1/2) holds
                assert weighted <= (1 + H * eps / w[-1]) ** -0.5 + 1e-12


def test_forward_euler_would_be_unstable_on_the_ur5_where_ours_is_not():
    ur5 = absmc.load_robot("ur5")
    q = np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0])
    M, Minv = ur5.mass_matrix(q), ur5.inverse_mass_matrix(q)
    X = lower_triangular_ones(6)
    eps = 1000.0
    euler = np.eye(6) - H * eps * X @ Minv
    ours = M @ np.linalg.inv(M + H * eps * X)
    assert np.max(np.abs(np.linalg.eigvals(euler))) > 1.0
    assert np.max(np.abs(np.linalg.eigvals(ours))) < 1.0


def test_gain_matches_definition():
    ur5 = absmc.load_robot("ur5")
    M = ur5.mass_matrix(np.array([0.3, -1.0, 1.2, 0.1, 0.5, -0.2]))
    ndo = absmc.NonlinearDisturbanceObserver(eps=50.0, dt=H)
    ndo.reset(6)
    L = 50.0 * lower_triangular_ones(6) @ np.linalg.inv(M)
    expected = np.linalg.solve(np.eye(6) + H * L, H * L)
    np.testing.assert_allclose(ndo.gain(M), expected, atol=1e-10)


def _case(name):
    if name == "paper":
        robot = absmc.load_robot("paper")
        return robot, absmc.paper_reference(), np.array([3.0, -2.0]), absmc.Gains.paper()
    robot = absmc.load_robot("ur5")
    center = np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0])
    ref = absmc.SinusoidReference(np.full(6, 0.2), 0.35 * np.pi, center=center)
    # The adaptive law's loop gain scales like η/M²; on the UR5's light wrist the paper's
    # scalar η is too stiff for 1 kHz, so scale η with the joint inertia.
    eta = tuple((3.0 * np.diag(robot.mass_matrix(center))) ** 2)
    return robot, ref, np.array([5.0, 5.0, 3.0, 1.0, 1.0, 0.5]), absmc.Gains(eta=eta)


@pytest.mark.parametrize("robot_name", ["paper", "ur5"])
@pytest.mark.parametrize("eps", EPSILONS)
def test_constant_disturbance_estimate_converges_in_closed_loop(robot_name, eps):
    robot, ref, d0, gains = _case(robot_name)
    ctrl = absmc.NDOABSMC(robot, gains.replace(eps=eps), dt=H)
    res = absmc.simulate(ctrl, ref, duration=3.0, disturbance=absmc.ConstantDisturbance(d0),
                         substeps=2)
    err = np.linalg.norm(res.d - res.d_hat, axis=1)
    e0 = np.linalg.norm(d0)
    # never diverges: the error never grows above its initial value
    assert np.all(np.isfinite(err))
    assert err.max() <= 1.0001 * e0
    # exponential convergence at least at the rate of docs/design.md's bound
    obs = ctrl.observer
    assert obs.mdot_norm_sup < eps  # the bound's condition holds on these runs
    eig = np.array([np.linalg.eigvalsh(robot.mass_matrix(q))[[0, -1]] for q in res.q[::50]])
    kappa = np.sqrt(eig[:, 1].max() / eig[:, 0].min())
    rate = convergence_rate_bound(eps, obs.mdot_norm_sup, eig[:, 1].max())
    floor = 1e-3 * e0  # one-step (O(h)) bias of the momentum estimate
    assert np.all(err <= kappa * e0 * np.exp(-rate * res.t) + floor)
    if eps >= 10:
        assert err[-1] < 1e-2 * e0


def test_warns_when_eps_is_below_the_inertia_rate_bound():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.paper().replace(eps=0.01))
    with pytest.warns(absmc.ObserverConditionWarning, match="below sup"):
        res = absmc.simulate(ctrl, absmc.paper_reference(), duration=0.5, q0=[0.1, 0.1])
    assert res.info["observer_condition_held"] is False
    assert res.info["mdot_norm_sup"] > 0.01


def test_no_warning_when_condition_holds():
    robot = absmc.load_robot("paper")
    ctrl = absmc.NDOABSMC(robot)
    with warnings.catch_warnings():
        warnings.simplefilter("error", absmc.ObserverConditionWarning)
        res = absmc.simulate(ctrl, absmc.paper_reference(), duration=0.5, q0=[0.1, 0.1])
    assert res.info["observer_condition_held"] is True


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_eps_or_dt_refused(bad):
    with pytest.raises(absmc.GainsError):
        absmc.NonlinearDisturbanceObserver(eps=bad, dt=H)
    with pytest.raises(absmc.ConfigurationError):
        absmc.NonlinearDisturbanceObserver(eps=1.0, dt=bad)


def test_eigenvalue_checks_skip_only_what_cannot_raise_the_sups():
    n, rng = 6, np.random.default_rng(2)
    obs = absmc.NonlinearDisturbanceObserver(eps=10.0, dt=H, mdot_check_every=1)
    obs.reset(n)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    M0 = Q @ np.diag([10.0, 5, 4, 3, 2, 1]) @ Q.T
    skew = rng.normal(size=(n, n))
    C0 = 0.5 * Q @ np.diag([8.0, -3, 2, 1, -1, 0.5]) @ Q.T + (skew - skew.T)
    uu = np.outer(Q[:, 0], Q[:, 0])  # moving along the top eigenvector: the sups rise in bursts
    mdot_sup = m_max_sup = 0.0
    rises = 0
    zero = np.zeros(n)
    for i in range(600):
        a = 2 * (1 + i / 600) * np.sin(0.1 * i)  # swings, each a little wider than the last
        M, C = M0 + a * uu, C0 + 0.5 * a * uu
        obs.update(zero, absmc.DynamicsTerms(M, np.linalg.inv(M), C, zero, zero), zero)
        mdot, m_max = np.abs(np.linalg.eigvalsh(C + C.T)).max(), np.linalg.eigvalsh(M)[-1]
        rises += int(mdot > mdot_sup) + int(m_max > m_max_sup)
        mdot_sup, m_max_sup = max(mdot_sup, mdot), max(m_max_sup, m_max)
        assert obs.mdot_norm_sup == pytest.approx(mdot_sup, rel=1e-12)
        assert obs.m_max_sup == pytest.approx(m_max_sup, rel=1e-12)
    # an eigenvalue problem is solved only where a sup rose (to rounding): most are skipped
    assert obs.state.eigenproblems_solved <= rises + 5
    assert obs.state.eigenproblems_solved < 300  # of 1200 (two sups, 600 samples)
