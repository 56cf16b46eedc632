"""The safety layer's transitions (docs/design.md §8.5): bumpless start, fault, no wind-up.

The rate limit holds from the first period after reset (from the torque the arm holds),
through held measurements and into the fault state; whatever the layer changes, the
adaptive law integrates only the part of s the law itself caused (ξ, the hedge).
"""

import numpy as np
import pytest

import absmc
from absmc import Safety
from absmc.metrics import compute_metrics
from absmc.track import DEFAULT_SAFETY, track_setup

STEP = 1000.0 * 1e-3  # the largest change of τ in one period at 1000 N·m/s [N·m]
Z = np.zeros(6)


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


def _limited(ur5, **options):
    return absmc.NDOABSMC(ur5, safety=Safety(torque_rate_limit=1000.0, **options))


def _first(ctrl, ur5, v=Z):
    """The first torque with the arm 0.1 rad off home on every joint."""
    q0 = ur5.q_home + 0.1
    return ctrl(q0, v, ur5.q_home, Z, Z)


def test_the_first_torque_moves_at_most_one_step_from_the_models_holding_torque(ur5):
    q0 = ur5.q_home + 0.1
    raw = absmc.NDOABSMC(ur5)
    raw.reset(q0)
    assert np.abs(_first(raw, ur5) - ur5.gravity(q0)).max() > 20.0  # the law alone jumps
    ctrl = _limited(ur5)
    ctrl.reset(q0)
    tau = _first(ctrl, ur5)
    assert np.abs(tau - ur5.gravity(q0)).max() <= STEP * (1 + 1e-12)


def test_the_first_torque_starts_from_a_measured_tau0(ur5):
    q0 = ur5.q_home + 0.1
    held = ur5.gravity(q0) + np.array([5.0, -3.0, 2.0, 0.5, 0.0, -0.5])
    ctrl = _limited(ur5)
    ctrl.reset(q0, tau0=held)
    assert np.abs(_first(ctrl, ur5) - held).max() <= STEP * (1 + 1e-12)
    with pytest.raises(absmc.ShapeError):
        ctrl.reset(q0, tau0=np.zeros(5))
    with pytest.raises(absmc.NonFiniteError):
        ctrl.reset(q0, tau0=np.full(6, np.nan))


def test_a_nan_first_measurement_holds_the_starting_torque(ur5):
    q0 = ur5.q_home + 0.1
    ctrl = _limited(ur5)
    ctrl.reset(q0)
    v = Z.copy()
    v[2] = np.nan
    np.testing.assert_allclose(_first(ctrl, ur5, v), ur5.gravity(q0), atol=1e-12)
    assert np.abs(_first(ctrl, ur5) - ur5.gravity(q0)).max() <= STEP * (1 + 1e-12)


def _rates(taus, start):
    return np.abs(np.diff(np.vstack([start, taus]), axis=0)).max(axis=1)


def test_entering_the_fault_state_on_overspeed_is_rate_limited(ur5):
    q0 = ur5.q_home + 0.1
    ctrl = _limited(ur5, velocity_limit=0.5)
    ctrl.reset(q0)
    taus = [_first(ctrl, ur5) for _ in range(20)]  # the law's torque, limited
    v = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # the elbow past its guard
    taus += [ctrl(q0, v, ur5.q_home, Z, Z) for _ in range(300)]
    assert ctrl.fault.cause == "velocity above its guard" and ctrl.fault.joint == "elbow_joint"
    assert _rates(taus, ur5.gravity(q0)).max() <= STEP * (1 + 1e-12)
    damping = 10.0 * np.diag(ur5.mass_matrix(ur5.q_home))
    target = np.clip(ur5.gravity(q0) - damping * v, -ur5.effort_limit, ur5.effort_limit)
    np.testing.assert_allclose(taus[-1], target, atol=1e-9)  # reached, at the rate


def test_entering_the_fault_state_on_nan_is_rate_limited(ur5):
    q0 = ur5.q_home + 0.1
    ctrl = _limited(ur5, hold_periods=3)
    ctrl.reset(q0)
    taus = [_first(ctrl, ur5) for _ in range(50)]
    bad = Z.copy()
    bad[0] = np.nan
    taus += [ctrl(q0, bad, ur5.q_home, Z, Z) for _ in range(200)]
    assert ctrl.fault.cause == "measurement not finite"
    assert _rates(taus, ur5.gravity(q0)).max() <= STEP * (1 + 1e-12)
    np.testing.assert_allclose(taus[-1], ur5.gravity(q0), atol=1e-9)


def _track_run(ur5, safety, duration=3.0):
    setup = track_setup(ur5, duration=duration)
    ctrl = absmc.NDOABSMC(ur5, safety=safety)
    result = absmc.simulate(ctrl, setup.reference, duration=duration, q0=setup.q0,
                            disturbance=setup.disturbance, substeps=2, torque_limit=True)
    return ctrl, result, compute_metrics(result, setup.amplitude, setup.velocity_amplitude)


def test_behind_the_default_layer_ndo_absmc_keeps_its_precision(ur5):
    _, raw, raw_metrics = _track_run(ur5, None)
    ctrl, sent, metrics = _track_run(ur5, DEFAULT_SAFETY)
    assert ctrl.safety_report()["rate_limited"]["shoulder_lift_joint"] > 0  # it did act
    assert max(metrics.settling_time_s) <= 1.2 * max(raw_metrics.settling_time_s)
    assert max(metrics.rms_error_rad) <= 1.5 * max(raw_metrics.rms_error_rad)
    # no wind-up: D̂ ends where the unconstrained run's does (wound up, it was −0.24 N·m
    # off on the shoulder lift at 3 s, against a largest |D̂| of 0.03 N·m here)
    assert np.abs(sent.D_hat[-1] - raw.D_hat[-1]).max() <= 0.05 * np.abs(raw.D_hat).max()


def test_the_hedge_couples_the_joints_and_decays(ur5):
    """ξ takes what one joint's limit does to the others (through M⁻¹), then decays."""
    limits = (np.inf, 1000.0, np.inf, np.inf, np.inf, np.inf)  # the shoulder lift only
    q0 = ur5.q_home + 0.1
    ctrl = absmc.NDOABSMC(ur5, safety=Safety(torque_rate_limit=limits))
    ctrl.reset(q0)
    xis = []
    plant = absmc.plants.PinocchioPlant(ur5.copy(), 1e-3)
    plant.reset(q0, Z)
    for _ in range(1500):
        plant.advance(ctrl(plant.q, plant.v, ur5.q_home, Z, Z))
        xis.append(ctrl.state.xi.copy())
    xis = np.array(xis)
    report = ctrl.safety_report()["rate_limited"]
    assert report["shoulder_lift_joint"] > 0 and report["elbow_joint"] == 0
    assert np.abs(xis[:200, 2]).max() > 1e-3  # the elbow's s moved by the shoulder's limit
    assert np.abs(xis[-1]).max() < 1e-3 * np.abs(xis).max()  # and ξ decays once it ends


def test_a_plant_that_cannot_say_its_holding_torque_is_named_at_the_start(ur5):
    class Broken(absmc.plants.PinocchioPlant):
        def holding_torque(self):
            held = super().holding_torque()
            held[3] = np.nan
            return held

    plant = Broken(ur5.copy(), 1e-3)
    ref = absmc.FunctionReference(lambda t: ur5.q_home, lambda t: Z, lambda t: Z)
    ctrl = absmc.NDOABSMC(ur5, safety=DEFAULT_SAFETY)
    with pytest.raises(absmc.DivergenceError, match="wrist_1_joint.*hold its start") as info:
        absmc.simulate(ctrl, ref, duration=0.01, plant=plant)
    assert info.value.time == 0.0


def test_without_a_layer_the_holding_torque_changes_nothing(ur5):
    setup = track_setup(ur5, duration=0.2)
    runs = []
    for tau0 in (None, np.full(6, 7.0)):
        ctrl = absmc.NDOABSMC(ur5)
        ctrl.reset(setup.q0, tau0=tau0)
        q_d, v_d, a_d = setup.reference(0.0)
        runs.append(ctrl(setup.q0, Z, q_d, v_d, a_d))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_measurement_fault_names_the_joint_whose_position_is_not_finite(ur5):
    ctrl = _limited(ur5, hold_periods=0)
    q0 = ur5.q_home + 0.1
    ctrl.reset(q0)
    bad = q0.copy()
    bad[2] = np.nan  # the velocity is finite: the elbow's position is what is bad
    ctrl(bad, Z, ur5.q_home, Z, Z)
    assert ctrl.fault.cause == "measurement not finite" and ctrl.fault.joint == "elbow_joint"
