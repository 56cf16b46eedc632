"""Realism options: sensor noise, encoder quantisation, delay, perturbed plant (issue 6)."""

import numpy as np
import pytest

import absmc
from absmc.sensors import IDEAL, Sensor

UR5_CENTER = np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


def _run(robot, **kw):
    ref = absmc.SinusoidReference(np.full(6, 0.2), 1.1, center=UR5_CENTER)
    return absmc.simulate(absmc.NDOABSMC(robot), ref, duration=0.5, substeps=1,
                          disturbance=absmc.ConstantDisturbance(2.0), **kw)


def test_ideal_sensor_is_the_clean_case_bit_for_bit(ur5):
    a, b = _run(ur5), _run(ur5, sensor=IDEAL)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_noise_is_seeded(ur5):
    s = Sensor(q_noise_std=1e-4, v_noise_std=1e-3, seed=4)
    a, b = _run(ur5, sensor=s), _run(ur5, sensor=s)
    c = _run(ur5, sensor=Sensor(q_noise_std=1e-4, v_noise_std=1e-3, seed=5))
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.abs(a.tau - c.tau).max() > 1e-6
    assert np.abs(a.tau - _run(ur5).tau).max() > 1e-6


def _measure(stream, q, v, k=0):
    """Sample k's measurement, every recorded state up to k being (q, v)."""
    return stream.measure(k, np.tile(q, (k + 1, 1)), np.tile(v, (k + 1, 1)))


def test_quantisation_rounds_revolute_angles_to_encoder_counts(ur5):
    stream = Sensor(encoder_counts=4096).stream(ur5, 1)
    q = np.array([0.1234, -1.0, 2.0, 0.3, 0.0001, 3.0])
    q_m, v_m = _measure(stream, q, np.ones(6))
    res = 2 * np.pi / 4096
    np.testing.assert_allclose(q_m / res, np.round(q / res), atol=1e-9)
    assert np.abs(q_m - q).max() <= res / 2 + 1e-15
    np.testing.assert_array_equal(v_m, np.ones(6))


def test_delay_returns_the_sample_of_the_previous_period(ur5):
    stream = Sensor(delay_steps=1).stream(ur5, 4)
    samples = np.repeat(np.arange(4.0)[:, None], 6, axis=1)
    seen = [stream.measure(k, samples, samples)[0][0] for k in range(4)]
    assert seen == [0.0, 0.0, 1.0, 2.0]


def test_noise_on_a_continuous_joint_stays_on_the_circle():
    r = absmc.load_robot("double_pendulum_continuous")
    q_m, _ = _measure(Sensor(q_noise_std=0.1, seed=1).stream(r, 1), r.neutral(), np.zeros(r.nv))
    np.testing.assert_allclose(q_m[0::2] ** 2 + q_m[1::2] ** 2, 1.0, atol=1e-12)


@pytest.mark.parametrize("bad", [dict(q_noise_std=-1.0), dict(v_noise_std=np.nan),
                                 dict(encoder_counts=-1), dict(delay_steps=0.5)])
def test_bad_sensor_settings(bad):
    with pytest.raises(absmc.ConfigurationError):
        Sensor(**bad)


def test_perturbed_plant_scales_each_body_within_the_spread(ur5):
    p = ur5.perturbed(0.2, seed=3)
    masses = np.array([ur5.model.inertias[i].mass for i in range(1, ur5.model.njoints)])
    scaled = np.array([p.model.inertias[i].mass for i in range(1, p.model.njoints)])
    ratio = scaled / masses
    assert np.all((ratio >= 0.8) & (ratio <= 1.2)) and np.ptp(ratio) > 0.01
    np.testing.assert_array_equal(ratio, [p2.mass for p2 in ur5.perturbed(0.2, 3).model.inertias
                                          ][1:] / masses)
    with pytest.raises(absmc.ConfigurationError):
        ur5.perturbed(1.5)


def test_ndo_absmc_tracks_a_perturbed_noisy_delayed_ur5(ur5):
    res = _run(ur5, plant=ur5.perturbed(0.2, 1),
               sensor=Sensor(q_noise_std=1e-5, v_noise_std=1e-4, encoder_counts=2**18,
                             delay_steps=1, seed=2))
    assert res.d_lumped is not None
    assert np.abs(res.z1[-100:]).max() < 5e-3
