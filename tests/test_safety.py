"""The safety layer (docs/design.md §8.5): saturation, rate limit, guards, holds, faults.

No timing here: scripts/benchmark.py measures what the layer costs per step.
"""

import numpy as np
import pytest

import absmc
from absmc import Safety


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


Q0 = np.array([0.0, -1.0, 2.5, 0.0, 0.5, 0.0])


def _hold(target):
    return absmc.FunctionReference(lambda t: target, lambda t: np.zeros(6), lambda t: np.zeros(6))


def _step_reference(jump):
    """Q0, then Q0 + jump from t = 0.5 s: a step that makes the raw τ jump."""
    return absmc.FunctionReference(lambda t: Q0 + (jump if t >= 0.5 else 0.0),
                                   lambda t: np.zeros(6), lambda t: np.zeros(6))


class PythonLaw(absmc.NDOABSMC):
    compiled_law = None

    def law(self, z1, dz1, a_d, v, terms):
        return super().law(z1, dz1, a_d, v, terms)


@pytest.mark.parametrize("cls", [absmc.NDOABSMC, PythonLaw], ids=["compiled", "python path"])
def test_a_step_in_the_reference_is_rate_limited_and_still_converges(ur5, cls):
    ref = _step_reference(np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]))
    raw = absmc.simulate(cls(ur5), ref, duration=1.5, q0=Q0, substeps=2)
    ctrl = cls(ur5, safety=Safety(torque_rate_limit=1000.0))
    sent = absmc.simulate(ctrl, ref, duration=1.5, q0=Q0, substeps=2)
    assert np.abs(np.diff(raw.tau[400:], axis=0)).max() > 5.0  # the raw law jumps
    rate = np.abs(np.diff(sent.tau, axis=0)) / 1e-3
    assert rate.max() <= 1000.0 * (1 + 1e-9)
    report = ctrl.safety_report()
    assert report["rate_limited"]["elbow_joint"] > 0 and report["fault"] is None
    limited = np.isclose(rate, 1000.0, rtol=1e-9).sum(axis=0)  # each one counted
    assert [report["rate_limited"][j] for j in ur5.dof_joint_names] == limited.tolist()
    assert np.abs(sent.z1[-1]).max() < 2e-3  # converged after the step all the same
    assert sent.info["safety"] == report


def test_driving_a_joint_toward_its_limit_is_stopped_inside_the_margin(ur5):
    target = Q0.copy()
    target[2] = 3.6  # beyond the elbow's π
    upper = ur5.upper_position_limit[2]
    ctrl = absmc.NDOABSMC(ur5, safety=Safety(position_margin=0.5, torque_rate_limit=1000.0))
    res = absmc.simulate(ctrl, _hold(target), duration=2.0, q0=Q0, substeps=2)
    assert res.info.get("safety_fault") is None and res.t[-1] == pytest.approx(2.0)
    assert upper - 0.5 < res.q[:, 2].max() < upper  # braked inside the margin
    assert ctrl.safety_report()["position_guard"]["elbow_joint"] > 0
    unguarded = absmc.simulate(absmc.NDOABSMC(ur5), _hold(target), duration=2.0, q0=Q0)
    assert unguarded.q[:, 2].max() > upper  # the law alone drives it past


def test_a_margin_too_narrow_for_the_speed_ends_in_a_position_fault(ur5):
    target = Q0.copy()
    target[2] = 3.6
    ctrl = absmc.NDOABSMC(ur5, safety=Safety(position_margin=0.2))
    res = absmc.simulate(ctrl, _hold(target), duration=2.0, q0=Q0, substeps=2)
    fault = ctrl.fault
    assert fault.joint == "elbow_joint" and fault.cause == "position limit reached"
    assert res.t[-1] == pytest.approx(fault.time) and res.t[-1] < 1.0  # the run ended there
    assert "safety fault" in res.info["safety_fault"]
    assert np.all(np.abs(res.tau[-1]) <= ur5.effort_limit)


@pytest.mark.parametrize("cls", [absmc.NDOABSMC, absmc.SMC, PythonLaw],
                         ids=["ndo_absmc", "smc", "python path"])
def test_a_nan_measurement_is_held_then_faulted(ur5, cls):
    ctrl = cls(ur5, safety=Safety(hold_periods=3))
    ctrl.reset(Q0)
    z = np.zeros(6)
    good = (Q0 + 0.01, np.full(6, 0.05), Q0, z, z)
    for _ in range(5):
        last = ctrl(*good)
    bad_v = good[1].copy()
    bad_v[3] = np.nan
    for _ in range(3):  # held: the last torque sent
        np.testing.assert_array_equal(ctrl(good[0], bad_v, *good[2:]), last)
        assert ctrl.fault is None
    tau = ctrl(good[0], bad_v, *good[2:])  # the fourth: a fault
    assert ctrl.fault.cause == "measurement not finite" and ctrl.fault.joint == "wrist_1_joint"
    assert ctrl.fault.time == pytest.approx(8e-3)
    G = ur5.gravity(good[0])
    np.testing.assert_allclose(tau, np.clip(G, -ur5.effort_limit, ur5.effort_limit), atol=1e-9)
    after = ctrl(*good)  # stays faulted: gravity plus damping, within the limits
    assert ctrl.fault is not None and np.all(np.isfinite(after))
    assert np.all(np.abs(after) <= ur5.effort_limit)
    assert ctrl.safety_report()["held"]["wrist_1_joint"] == 4
    ctrl.reset(Q0)
    assert ctrl.fault is None


def test_a_huge_velocity_faults_at_the_velocity_guard(ur5):
    ctrl = absmc.NDOABSMC(ur5, safety=Safety(velocity_limit=True))
    ctrl.reset(Q0)
    z = np.zeros(6)
    ctrl(Q0, z, Q0, z, z)
    v = np.zeros(6)
    v[1] = 1e160  # would overflow the law: the guard catches it first
    tau = ctrl(Q0, v, Q0, z, z)
    assert ctrl.fault.cause == "velocity above its guard"
    assert ctrl.fault.joint == "shoulder_lift_joint"
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= ur5.effort_limit)


def test_saturation_is_counted_and_the_observer_sees_the_sent_torque():
    robot = absmc.load_robot("paper")
    limits = np.array([40.0, 20.0])
    ctrl = absmc.NDOABSMC(robot, absmc.Gains.paper(), safety=Safety(effort_limit=limits))
    res = absmc.simulate(ctrl, absmc.paper_reference(), duration=2.0, q0=[0.1, 0.1],
                         disturbance=absmc.paper_disturbance(seed=0), substeps=2)
    assert np.all(np.abs(res.tau) <= limits)
    at_limit = np.isclose(np.abs(res.tau), limits, rtol=0, atol=0).sum(axis=0)
    report = ctrl.safety_report()["saturated"]
    assert [report[j] for j in robot.dof_joint_names] == at_limit.tolist() and at_limit[0] > 10
    after = res.t > 0.02  # fed the sent τ, d̂ estimates the injected d, not the clipping
    assert np.sqrt(np.mean((res.d[after] - res.d_hat[after]) ** 2)) < 1.0


@pytest.mark.parametrize("kw", [{"torque_rate_limit": 0.0}, {"torque_rate_limit": np.nan},
                                {"position_margin": -0.1}, {"hold_periods": 1.5},
                                {"velocity_limit": "fast"}, {"effort_limit": [1.0, 2.0]}])
def test_bad_safety_settings_are_refused(ur5, kw):
    with pytest.raises(absmc.ConfigurationError):
        absmc.NDOABSMC(ur5, safety=Safety(**kw))
