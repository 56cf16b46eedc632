"""The generalised momentum observer (docs/design.md §3, "Alternative observer") behind the NDO's
interface: exact discrete map, e^{−K_O t} convergence on the UR5 in closed loop, gains
checked, and the fourth curve of ``absmc paper --momentum-observer``."""

import json

import numpy as np
import pytest

import absmc
from absmc import MomentumObserver
from absmc.cli import main
from absmc.observers.base import DisturbanceObserver
from absmc.paper import GMO_CONTROLLER, PaperScenario, scenario_momentum_gain
from absmc.robot import DynamicsTerms

H = 1e-3


def _terms(M, C=None, G=None):
    n = M.shape[0]
    C = np.zeros((n, n)) if C is None else C
    G = np.zeros(n) if G is None else G
    return DynamicsTerms(M=M, Minv=np.linalg.inv(M), C=C, G=G, nle=C @ np.zeros(n) + G)


def _feed(obs, M, C, G, ys, tau):
    """Drive ``obs`` with states whose one-step estimate y_k is ``ys[k]`` exactly.

    With constant M, C and G and p_k = M q̇_k, y_k = (p_{k+1} − p_k)/h − τ − Cᵀq̇_k + G; pick
    p_{k+1} = p_k + h (y_k + τ + Cᵀ q̇_k − G). Returns d̂ after each sample from k = 1.
    """
    n = M.shape[0]
    terms = _terms(M, C, G)
    v = np.linalg.solve(M, np.ones(n))
    out = []
    obs.reset(n)
    obs.update(v, terms, None)
    for y in ys:
        p = M @ v + H * (y + tau + C.T @ v - G)
        v = np.linalg.solve(M, p)
        out.append(obs.update(v, terms, tau))
    return np.array(out)


def _ode(K, ys, substeps=2000):
    """ṙ = K (y − r) with y held over each period, integrated by fine RK4 (not the map)."""
    r = np.zeros_like(ys[0])
    dt = H / substeps
    out = []
    for y in ys:
        for _ in range(substeps):
            k1 = K * (y - r)
            k2 = K * (y - (r + 0.5 * dt * k1))
            k3 = K * (y - (r + 0.5 * dt * k2))
            k4 = K * (y - (r + dt * k3))
            r = r + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(r.copy())
    return np.array(out)


def test_is_a_disturbance_observer_exported_from_absmc():
    assert issubclass(MomentumObserver, DisturbanceObserver)
    assert absmc.observers.MomentumObserver is MomentumObserver
    assert "MomentumObserver" in absmc.__all__


@pytest.mark.parametrize("K_O", [0.5, 20.0, 1e3, 1e5, (1.0, 30.0, 400.0)])
def test_discrete_map_is_exact_for_a_constant_one_step_estimate(K_O):
    rng = np.random.default_rng(1)
    n = 3
    A = rng.normal(size=(n, n))
    M = A @ A.T + 0.5 * np.eye(n)
    C, G = rng.normal(size=(n, n)), rng.normal(size=n)
    y = np.array([2.0, -1.0, 0.5])
    steps = 200
    d_hat = _feed(MomentumObserver(K_O, H), M, C, G, [y] * steps, tau=np.array([0.3, 0.1, -2]))
    K = np.broadcast_to(np.asarray(K_O, dtype=float), (n,))
    t = H * np.arange(1, steps + 1)[:, None]
    exact = y * (1.0 - np.exp(-K * t))  # ṙ = K (y − r), r(0) = 0, at t_k
    np.testing.assert_allclose(d_hat, exact, rtol=1e-9, atol=1e-9)


def test_discrete_map_is_the_zero_order_hold_solution_for_held_samples():
    rng = np.random.default_rng(2)
    n = 2
    M = np.array([[2.0, 0.3], [0.3, 0.5]])
    ys = list(rng.normal(size=(30, n)) * 5)
    K = np.array([40.0, 700.0])
    d_hat = _feed(MomentumObserver(K, H), M, np.zeros((n, n)), np.zeros(n), ys, np.zeros(n))
    np.testing.assert_allclose(d_hat, _ode(K, ys), rtol=1e-8, atol=1e-8)


def test_gain_and_decay_per_joint():
    obs = MomentumObserver([1.0, 10.0, 100.0], H)
    obs.reset(3)
    np.testing.assert_allclose(obs.gains_per_joint, [1.0, 10.0, 100.0])
    np.testing.assert_allclose(obs.gain(), np.diag(1 - np.exp(-H * np.array([1, 10, 100.0]))))
    assert np.all((obs.decay > 0) & (obs.decay < 1))
    scalar = MomentumObserver(5.0, H)
    scalar.reset(6)
    np.testing.assert_allclose(scalar.gains_per_joint, np.full(6, 5.0))
    assert scalar.d_hat.shape == (6,) and not scalar.d_hat.any()


def _ur5_case(robot_copy):
    robot = robot_copy("ur5")
    center = np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0])
    ref = absmc.SinusoidReference(np.full(6, 0.2), 0.35 * np.pi, center=center)
    return robot, ref, np.array([5.0, 5.0, 3.0, 1.0, 1.0, 0.5])


@pytest.mark.parametrize("K_O", [1.0, 10.0, 100.0, 1000.0, 1e4,
                                 (2.0, 5.0, 10.0, 20.0, 50.0, 100.0)],
                         ids=lambda k: "per_joint" if isinstance(k, tuple) else f"{k:g}")
def test_constant_disturbance_error_decays_like_exp_minus_K_O_t_on_the_ur5(K_O, robot_copy):
    robot, ref, d0 = _ur5_case(robot_copy)
    obs = MomentumObserver(K_O, H)
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.for_robot(robot), dt=H, observer=obs)
    assert ctrl.observer is obs and ctrl.path.name == "native"  # its compiled stages
    res = absmc.simulate(ctrl, ref, duration=3.0, disturbance=absmc.ConstantDisturbance(d0),
                         substeps=2)
    D = res.d - res.d_hat
    assert np.all(np.isfinite(D))
    K = obs.gains_per_joint
    # d̂_k uses the samples up to k (it lags one period: d̂_k is the estimate of d over the
    # period that just ended), so for constant d the error at t_k is d e^{−K_O t_k} per joint.
    predicted = d0 * np.exp(-np.outer(res.t, K))
    # Floor: the one-step estimate y_k is biased by O(h) (Cᵀq̇ − G held at its value at t_k
    # over the period); measured ≤ 4.3e-3 N·m (gravity-loaded shoulder) on these runs.
    floor = 1e-3 * np.linalg.norm(d0)  # ≈ 7.9e-3 N·m
    assert np.all(np.abs(D - predicted) <= floor)
    # never grows, per joint, and settles to the floor
    assert np.all(np.abs(D) <= np.abs(d0) + floor)
    settled = res.t > 10.0 / K.min()
    if settled.any():
        assert np.all(np.abs(D[settled]) <= floor)


def test_closed_loop_tracking_with_the_momentum_observer_matches_the_ndo_on_the_ur5(robot_copy):
    robot, ref, d0 = _ur5_case(robot_copy)
    gains = absmc.Gains.for_robot(robot)
    z1 = {}
    for name, obs in (("gmo", MomentumObserver(50.0, H)), ("ndo", None)):
        ctrl = absmc.NDOABSMC(robot, gains, dt=H, observer=obs)
        res = absmc.simulate(ctrl, ref, duration=2.0, disturbance=absmc.ConstantDisturbance(d0),
                             substeps=2)
        z1[name] = np.abs(res.z1[res.t > 1.0]).max()
    assert z1["gmo"] < 1e-2 and z1["gmo"] < 3 * z1["ndo"] + 1e-4


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), (1.0, -2.0),
                                 (1.0, float("nan")), (), [[1.0, 2.0]], "fast", None])
def test_bad_gains_refused(bad):
    with pytest.raises(absmc.GainsError):
        MomentumObserver(bad, H)


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_dt_refused(bad):
    with pytest.raises(absmc.ConfigurationError):
        MomentumObserver(10.0, bad)


def test_per_joint_gain_of_the_wrong_length_refused_with_the_controller(robot_copy):
    robot, ref, _ = _ur5_case(robot_copy)
    with pytest.raises(absmc.ConfigurationError, match="2 entries"):
        absmc.NDOABSMC(robot, dt=H, observer=MomentumObserver([1.0, 2.0], H))
    obs = MomentumObserver([1.0, 2.0], H)
    with pytest.raises(absmc.ConfigurationError, match="2 entries"):
        obs.reset(6)


def test_paper_gain_matches_the_ndo_slowest_mode():
    sc = PaperScenario()
    k_o = scenario_momentum_gain(sc)
    robot = absmc.load_robot("paper")
    from absmc.observers.ndo import lower_triangular_ones

    # q2 = 0 (the reference's centre) is where the NDO's slowest mode is slowest
    lam = np.linalg.eigvals(sc.gains.eps * lower_triangular_ones(2)
                            @ robot.inverse_mass_matrix(np.zeros(2)))
    assert k_o == pytest.approx(np.log(1 + sc.dt * lam.real.min()) / sc.dt, rel=1e-9)
    assert 20.0 < k_o < lam.real.min()


def test_paper_momentum_observer_option_writes_a_fourth_controller(tmp_path, capsys):
    out = tmp_path / "gmo"
    assert main(["paper", "--momentum-observer", "--duration", "0.5", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["controllers"]) == ["smc", "absmc", "ndo_absmc", GMO_CONTROLLER]
    entry = doc["controllers"][GMO_CONTROLLER]
    assert entry["gains"] == doc["controllers"]["ndo_absmc"]["gains"]
    assert entry["paper_reported"] is None
    k_o = entry["observer"]["K_O_per_s"]
    assert len(k_o) == 2 and k_o[0] == pytest.approx(scenario_momentum_gain(PaperScenario()))
    assert len(entry["observer_rms_error_Nm"]) == 2
    assert len(entry["settling_time_s"]) == 2
    text = (out / "comparison.md").read_text()
    row = next(line for line in text.splitlines()
               if line.startswith("| momentum observer + adaptive backstepping SMC |"))
    assert row.count("| — |") >= 2
    assert "not in the paper" in text
    with np.load(out / "run.npz") as z:
        assert f"{GMO_CONTROLLER}/d_hat" in z.files and "ndo_absmc/d_hat" in z.files
        assert not np.all(np.isnan(z[f"{GMO_CONTROLLER}/d_hat"]))
    for name in ("fig2_tracking.png", "fig3_torques.png", "fig4_observer.png",
                 "fig4_observer_gmo.png", "errors.png"):
        assert (out / name).stat().st_size > 0, name
    assert "| momentum observer + adaptive backstepping SMC |" in capsys.readouterr().out
