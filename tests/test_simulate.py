"""Tests of absmc.simulate: the closed loop, saturation, mismatch, divergence, RK4."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import absmc
from absmc import (
    ABSMC,
    NDOABSMC,
    SMC,
    ConfigurationError,
    ConstantDisturbance,
    Controller,
    DivergenceError,
    NonFiniteError,
    Robot,
    ShapeError,
    SimulationResult,
    SinusoidDisturbance,
    SinusoidReference,
    paper_disturbance,
    paper_reference,
    simulate,
)
from absmc.robot import ROBOTS_DIR

Q0 = np.array([0.1, 0.1])  # the paper's initial state (docs/design.md §5)

SLIDER_MASS = 2.5
SLIDER_URDF = f"""<?xml version="1.0"?>
<robot name="slider">
  <link name="rail"/>
  <link name="cart">
    <inertial><mass value="{SLIDER_MASS}"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="rail"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="50" velocity="100"/>
  </joint>
</robot>
"""


class ZeroTorque(Controller):
    """τ = 0: the plant moves freely."""

    name = "zero"

    def _reset_state(self) -> None:
        pass

    def law(self, z1, dz1, a_d, v, terms):
        return np.zeros(self.robot.nv)


class RampTorque(Controller):
    """τ_k = F k: piecewise constant under the zero-order hold."""

    name = "ramp"
    F = 0.3

    def _reset_state(self) -> None:
        self.k = 0

    def law(self, z1, dz1, a_d, v, terms):
        tau = np.full(self.robot.nv, self.F * self.k)
        self.k += 1
        return tau


class NanAtStep(SMC):
    """SMC that returns NaN on joint index 1 at step 5."""

    compiled_law = None  # its own law, on the python path (said, so no SlowPathWarning)

    def _reset_state(self) -> None:
        self.k = 0

    def law(self, z1, dz1, a_d, v, terms):
        tau = super().law(z1, dz1, a_d, v, terms)
        if self.k == 5:
            tau[1] = np.nan
        self.k += 1
        return tau


@pytest.fixture(scope="module")
def paper():
    return Robot.paper()


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "slider.urdf"
    path.write_text(SLIDER_URDF)
    return Robot.from_urdf(path, gravity=9.81)


@pytest.fixture(scope="module")
def ndo_run(paper):
    return simulate(NDOABSMC(paper), paper_reference(), duration=0.5,
                    disturbance=paper_disturbance(seed=0), q0=Q0)


def heavier_paper_arm(tmp_path, mass: float) -> Robot:
    text = (ROBOTS_DIR / "two_link_paper.urdf").read_text()
    assert text.count('<mass value="1.0"/>') == 2
    path = tmp_path / "two_link_heavy.urdf"
    path.write_text(text.replace('<mass value="1.0"/>', f'<mass value="{mass}"/>'))
    return Robot.from_urdf(path, name="heavy", gravity=9.8)


def energy(robot: Robot, q, v) -> float:
    kinetic = 0.5 * v @ robot.mass_matrix(q) @ v
    return kinetic + pin.computePotentialEnergy(robot.model, robot.data, q)


# ----------------------------------------------------------------------------- the result
def test_result_shapes_and_time_grid(ndo_run, paper):
    r = ndo_run
    assert isinstance(r, SimulationResult)
    n = 500
    assert r.t.shape == (n + 1,)
    np.testing.assert_allclose(r.t, 1e-3 * np.arange(n + 1), rtol=0, atol=1e-15)
    assert r.t[0] == 0.0 and r.duration == pytest.approx(0.5)
    for name in ("q", "q_ref"):
        assert getattr(r, name).shape == (n + 1, paper.nq), name
    for name in ("v", "v_ref", "a_ref", "z1", "tau", "tau_applied", "d", "d_hat", "D_hat"):
        assert getattr(r, name).shape == (n + 1, paper.nv), name
    assert r.dz1.shape == (n + 1, paper.nv)
    assert set(r.arrays("run_")) == {"run_" + a for a in SimulationResult.ARRAYS}
    assert r.controller == "ndo_absmc" and r.robot == "paper"
    assert r.joint_names == ("joint1", "joint2") and r.dt == 1e-3


def test_result_records_are_consistent(ndo_run):
    r = ndo_run
    ref, dist = paper_reference(), paper_disturbance(seed=0)
    np.testing.assert_array_equal(r.q[0], Q0)
    np.testing.assert_array_equal(r.v[0], [0.0, 0.0])
    for k in (0, 1, 250, 500):
        q_d, v_d, a_d = ref(r.t[k])
        np.testing.assert_allclose(r.q_ref[k], q_d, atol=1e-15)
        np.testing.assert_allclose(r.v_ref[k], v_d, atol=1e-15)
        np.testing.assert_allclose(r.a_ref[k], a_d, atol=1e-15)
        np.testing.assert_allclose(r.d[k], dist(r.t[k], r.q[k], r.v[k]), atol=1e-12)
    np.testing.assert_allclose(r.z1, r.q - r.q_ref, atol=1e-15)  # revolute: q ⊖ q_d = q − q_d
    np.testing.assert_allclose(r.dz1, r.v - r.v_ref)
    np.testing.assert_array_equal(r.tau, r.tau_applied)  # no limit by default
    assert r.torque_limit_violations == 0
    for name in ("q", "v", "tau", "d", "d_hat", "D_hat"):
        assert np.all(np.isfinite(getattr(r, name))), name
    assert r.info["observer_condition_held"] is True
    assert r.info["mdot_norm_sup"] >= 0.0


def test_ndo_absmc_tracks_the_paper_reference(ndo_run):
    z1 = np.abs(ndo_run.z1)
    assert np.all(z1[0] == pytest.approx(0.1))
    assert np.all(z1[-1] < 0.004)  # from 0.1 rad into the 2 % band (docs/design.md §6) in 0.5 s
    assert np.all(np.abs(ndo_run.tau) < 200.0)


def test_estimates_are_nan_where_a_method_has_none(paper):
    kw = dict(duration=0.05, disturbance=paper_disturbance(), q0=Q0)
    smc = simulate(SMC(paper), paper_reference(), **kw)
    assert smc.controller == "smc"
    assert np.all(np.isnan(smc.d_hat)) and np.all(np.isnan(smc.D_hat))
    absmc_run = simulate(ABSMC(paper), paper_reference(), **kw)
    assert np.all(np.isnan(absmc_run.d_hat)) and np.all(np.isfinite(absmc_run.D_hat))
    assert "observer_condition_held" not in smc.info


def test_control_period_sets_the_grid(paper):
    r = simulate(SMC(paper, dt=2e-3), paper_reference(), duration=0.1)
    assert r.t.shape == (51,) and r.dt == 2e-3
    assert r.t[-1] == pytest.approx(0.1)


def test_q0_defaults_to_the_reference_start(paper):
    ref = SinusoidReference([0.2, -0.3], 1.0, center=[0.4, 0.1], phase=[0.5, 1.0])
    r = simulate(SMC(paper), ref, duration=0.02)
    q_d0, _, _ = ref(0.0)
    np.testing.assert_array_equal(r.q[0], q_d0)
    np.testing.assert_array_equal(r.z1[0], [0.0, 0.0])
    np.testing.assert_array_equal(r.v[0], [0.0, 0.0])


def test_q0_and_v0_are_used(paper):
    r = simulate(SMC(paper), paper_reference(), duration=0.02, q0=[0.3, -0.2], v0=[0.5, 0.1])
    np.testing.assert_array_equal(r.q[0], [0.3, -0.2])
    np.testing.assert_array_equal(r.v[0], [0.5, 0.1])


def test_runs_are_deterministic(paper):
    kw = dict(duration=0.1, disturbance=paper_disturbance(seed=3), q0=Q0)
    a = simulate(NDOABSMC(paper), paper_reference(), **kw)
    ctrl = NDOABSMC(paper)
    b = simulate(ctrl, paper_reference(), **kw)
    c = simulate(ctrl, paper_reference(), **kw)  # the controller is reset by simulate
    for name in SimulationResult.ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(getattr(b, name), getattr(c, name), err_msg=name)


def test_progress_is_reported(paper):
    seen = []
    simulate(SMC(paper), paper_reference(), duration=0.2, progress=seen.append)
    assert seen[0] == 0.0 and seen[-1] == 1.0
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False))
    assert 50 <= len(seen) <= 210


# ----------------------------------------------------------------------------- saturation
def test_torque_saturation_clips_the_applied_torque(paper):
    limit = np.array([5.0, 4.0])
    kw = dict(duration=0.3, disturbance=paper_disturbance(), q0=Q0)
    sat = simulate(SMC(paper), paper_reference(), torque_limit=limit, **kw)
    free = simulate(SMC(paper), paper_reference(), **kw)
    assert np.all(np.abs(sat.tau_applied) <= limit + 1e-12)
    assert np.any(np.abs(sat.tau) > limit)  # the command itself exceeds the limit
    np.testing.assert_array_equal(sat.tau_applied, np.clip(sat.tau, -limit, limit))
    over = np.any(np.abs(sat.tau) > limit, axis=1)[:-1]  # the last sample is never applied
    assert sat.torque_limit_violations == int(over.sum()) > 0
    # the clipped run is a different run
    assert np.abs(sat.q - free.q).max() > 1e-4
    assert free.torque_limit_violations == 0
    assert np.all(np.isfinite(sat.q))


def test_scalar_torque_limit_broadcasts(paper):
    r = simulate(SMC(paper), paper_reference(), duration=0.05, q0=Q0, torque_limit=3.0)
    assert np.all(np.abs(r.tau_applied) <= 3.0)
    assert r.torque_limit_violations > 0


def test_torque_limit_true_uses_the_plant_effort_limits(paper):
    r = simulate(SMC(paper), paper_reference(), duration=0.05, q0=Q0, torque_limit=True)
    assert r.torque_limit_violations == 0  # the paper arm allows 200 N·m
    np.testing.assert_array_equal(r.tau, r.tau_applied)
    low = paper.copy()
    low.model.effortLimit = np.array([2.0, 1.0])
    r = simulate(SMC(paper), paper_reference(), duration=0.05, q0=Q0, plant=low,
                 torque_limit=True)
    assert r.torque_limit_violations > 0
    assert np.all(np.abs(r.tau_applied) <= [2.0, 1.0])


@pytest.mark.parametrize("limit", [0.0, -1.0, np.array([1.0, 0.0]), np.nan])
def test_non_positive_torque_limit_is_refused(paper, limit):
    with pytest.raises(ConfigurationError, match="torque limits"):
        simulate(SMC(paper), paper_reference(), duration=0.01, torque_limit=limit)


# ----------------------------------------------------------------------------- mismatch
def test_model_mismatch(paper, tmp_path):
    heavy = heavier_paper_arm(tmp_path, 1.2)
    q = np.array([0.3, 0.4])
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.2 * paper.mass_matrix(q))
    np.testing.assert_allclose(heavy.gravity(q), 1.2 * paper.gravity(q))
    kw = dict(duration=1.0, disturbance=paper_disturbance(seed=0), q0=Q0)
    matched = simulate(NDOABSMC(paper), paper_reference(), **kw)
    mismatched = simulate(NDOABSMC(paper), paper_reference(), plant=heavy, **kw)
    assert np.abs(mismatched.q - matched.q).max() > 1e-4
    assert np.abs(mismatched.tau - matched.tau).max() > 1e-2
    # the result names the controller's model, and the loop still holds the arm
    assert mismatched.robot == "paper"
    assert np.all(np.isfinite(mismatched.q))
    assert np.abs(mismatched.z1).max() <= 0.1 + 1e-9
    assert np.all(np.abs(mismatched.z1[-1]) < 0.01)
    # the observer takes up the 20 % model error as part of d
    assert np.abs(mismatched.d_hat[-1] - matched.d_hat[-1]).max() > 0.1
    # the controller's own model is untouched by the run
    np.testing.assert_allclose(paper.mass_matrix(q)[1, 1], 1.0)


def test_plant_with_another_size_is_refused(paper, robot_copy):
    ur5 = robot_copy("ur5")
    with pytest.raises(ShapeError, match="nv=6.*nv=2"):
        simulate(SMC(paper), paper_reference(), duration=0.01, plant=ur5)


def test_bad_initial_state(paper):
    with pytest.raises(ShapeError):
        simulate(SMC(paper), paper_reference(), duration=0.01, q0=[0.1, 0.1, 0.1])
    with pytest.raises(ShapeError):
        simulate(SMC(paper), paper_reference(), duration=0.01, v0=[0.0])
    with pytest.raises(NonFiniteError):
        simulate(SMC(paper), paper_reference(), duration=0.01, q0=[np.nan, 0.1])


# ----------------------------------------------------------------------------- divergence
def test_huge_disturbance_diverges(paper):
    with pytest.raises(DivergenceError) as info:
        simulate(SMC(paper), paper_reference(), duration=1.0,
                 disturbance=ConstantDisturbance(1e9))
    err = info.value
    assert isinstance(err, absmc.AbsmcError)
    assert err.joint in paper.joint_names
    assert 0.0 < err.time <= 0.01  # found at the first control period or soon after
    assert f"t = {err.time:.4f} s" in str(err)
    assert repr(err.joint) in str(err)


def test_divergence_names_the_joint_that_left_the_bound(paper):
    with pytest.raises(DivergenceError) as info:
        simulate(SMC(paper), paper_reference(), duration=1.0,
                 disturbance=ConstantDisturbance([0.0, 1e5]))
    err = info.value
    assert err.joint == "joint2"
    assert err.time == pytest.approx(round(err.time / 1e-3) * 1e-3)  # a sample time
    assert "joint2" in str(err) and "exceeds the bound" in str(err)


def test_velocity_bound(paper):
    # the reference moves at up to 0.22 rad/s, so a 0.05 rad/s bound must trip
    with pytest.raises(DivergenceError, match=r"exceeds the bound 0\.05") as info:
        simulate(SMC(paper), paper_reference(), duration=1.0, velocity_bound=0.05)
    assert info.value.joint in paper.joint_names
    assert 0.0 < info.value.time < 1.0


def test_non_finite_controller_torque(paper):
    with pytest.raises(DivergenceError, match="controller torque is not finite") as info:
        simulate(NanAtStep(paper), paper_reference(), duration=0.1, q0=Q0)
    assert info.value.joint == "joint2"
    assert info.value.time == pytest.approx(0.005, abs=1e-12)
    assert "t = 0.0050 s" in str(info.value)


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize("duration", [0.0, -1.0, np.nan, np.inf])
def test_bad_duration(paper, duration):
    with pytest.raises(ConfigurationError, match="duration"):
        simulate(SMC(paper), paper_reference(), duration=duration)


def test_period_longer_than_the_run(paper):
    with pytest.raises(ConfigurationError, match="longer than the run"):
        simulate(SMC(paper, dt=1e-2), paper_reference(), duration=5e-3)
    r = simulate(SMC(paper, dt=1e-2), paper_reference(), duration=1e-2)  # one period is fine
    assert r.t.shape == (2,)


@pytest.mark.parametrize("substeps", [0, -3])
def test_bad_substeps(paper, substeps):
    with pytest.raises(ConfigurationError, match="substeps"):
        simulate(SMC(paper), paper_reference(), duration=0.01, substeps=substeps)


# ----------------------------------------------------------------------------- integrator
def test_rk4_free_motion_converges_in_substeps(paper):
    kw = dict(duration=1.0, q0=[0.3, -0.2], v0=[0.0, 0.5])
    coarse = simulate(ZeroTorque(paper), paper_reference(), substeps=4, **kw)
    fine = simulate(ZeroTorque(paper), paper_reference(), substeps=16, **kw)
    assert np.all(coarse.tau == 0.0)
    # the arm really falls: a test of a resting arm would prove nothing
    assert np.abs(fine.q[-1] - fine.q[0]).max() > 0.5
    np.testing.assert_allclose(coarse.q, fine.q, rtol=0, atol=1e-8)
    np.testing.assert_allclose(coarse.v, fine.v, rtol=0, atol=1e-8)
    # no torque, no disturbance, no friction: energy is conserved
    e = np.array([energy(paper, q, v) for q, v in zip(fine.q, fine.v, strict=True)])
    assert np.abs(e - e[0]).max() < 1e-8 * max(1.0, abs(e[0]))


def test_rk4_against_the_exact_solution_with_a_disturbance(slider):
    # m q̈ = a sin(ω t): q(t) = q0 + v0 t + a/(m ω²) (ω t − sin ω t)
    a, w, q0, v0 = 1.7, 9.0, 0.2, -0.4
    dist = SinusoidDisturbance(a, w)
    r = simulate(ZeroTorque(slider), SinusoidReference(0.0, 1.0), duration=0.5,
                 disturbance=dist, q0=[q0], v0=[v0], substeps=8)
    t = r.t
    exact_q = q0 + v0 * t + a / (SLIDER_MASS * w**2) * (w * t - np.sin(w * t))
    exact_v = v0 + a / (SLIDER_MASS * w) * (1 - np.cos(w * t))
    np.testing.assert_allclose(r.q[:, 0], exact_q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.v[:, 0], exact_v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.d[:, 0], a * np.sin(w * t), atol=1e-12)


def test_zero_order_hold_of_the_torque(slider):
    # τ_k = F k held over [t_k, t_k+1): v_k+1 = v_k + τ_k h / m, q_k+1 = q_k + v_k h + τ_k h²/2m
    h, n = 1e-3, 200
    r = simulate(RampTorque(slider), SinusoidReference(0.0, 1.0), duration=n * h, q0=[0.0])
    tau = RampTorque.F * np.arange(n + 1)
    np.testing.assert_allclose(r.tau[:, 0], tau)
    q = v = 0.0
    for k in range(n):
        q, v = q + v * h + tau[k] * h**2 / (2 * SLIDER_MASS), v + tau[k] * h / SLIDER_MASS
    np.testing.assert_allclose(r.q[-1, 0], q, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r.v[-1, 0], v, rtol=1e-12, atol=1e-15)
