"""The lumped disturbance the observer metric compares d̂ with, against its definitions."""

import numpy as np

import absmc
from absmc.plants import PinocchioPlant, Plant


def _mismatched_run(robot):
    plant = robot.perturbed(0.2, seed=3)
    ctrl = absmc.NDOABSMC(robot, dt=1e-3)
    ref = absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi, center=robot.q_home)
    res = absmc.simulate(ctrl, ref, duration=0.3, plant=plant, q0=robot.q_home,
                         disturbance=absmc.paper_disturbance(0, robot.nv))
    return plant, res


def test_lumped_disturbance_is_the_model_s_dynamics_of_the_plant_s_acceleration(ur5):
    plant, res = _mismatched_run(ur5)
    assert res.d_lumped is not None
    rec = res.arrays()
    expected = np.array([
        ur5.mass_matrix(q) @ plant.forward_dynamics(q, v, ta + d) + ur5.nonlinear_effects(q, v)
        - ta for q, v, ta, d in zip(res.q, res.v, res.tau_applied, res.d, strict=True)])
    np.testing.assert_allclose(res.d_lumped, expected, rtol=1e-10, atol=1e-10)
    exact = PinocchioPlant(plant, res.dt).lumped_disturbance(ur5, rec, res.tau_applied, res.dt)
    np.testing.assert_allclose(exact, expected, rtol=1e-10, atol=1e-10)


def test_one_step_disturbance_is_the_ndo_s_one_step_estimate(ur5):
    _, res = _mismatched_run(ur5)
    rec, h = res.arrays(), res.dt
    p = np.array([ur5.mass_matrix(q) @ v for q, v in zip(res.q, res.v, strict=True)])
    beta = np.array([ur5.coriolis_matrix(q, v).T @ v - ur5.gravity(q)
                     for q, v in zip(res.q, res.v, strict=True)])
    expected = (p[1:] - p[:-1]) / h - res.tau_applied[:-1] - beta[:-1]
    # the default of the Plant interface, which PinocchioPlant overrides with the exact one
    got = Plant.lumped_disturbance(PinocchioPlant(ur5, h), ur5, rec, res.tau_applied, h)
    np.testing.assert_allclose(got[:-1], expected, rtol=1e-9, atol=1e-8)
    np.testing.assert_array_equal(got[-1], got[-2])
