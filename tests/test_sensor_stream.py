"""A run's sensor noise is drawn in blocks; the noise a seed gives does not depend on them."""

import numpy as np
import pytest

import absmc.sensors as sensors
from absmc.sensors import Sensor


def _measurements(robot, sensor, n=300):
    """Every sample's measurement of n random states, as one array (n, nq + nv)."""
    rng = np.random.default_rng(0)
    rec_q = robot.q_home + rng.normal(0.0, 0.1, (n, robot.nq))
    rec_v = rng.normal(0.0, 1.0, (n, robot.nv))
    stream = sensor.stream(robot, n)
    return np.array([np.concatenate(stream.measure(k, rec_q, rec_v)) for k in range(n)]), rec_q


@pytest.mark.parametrize("options", [
    dict(q_noise_std=1e-3, v_noise_std=1e-2), dict(v_noise_std=1e-2), dict(q_noise_std=1e-3),
    dict(q_noise_std=1e-3, v_noise_std=1e-2, encoder_counts=4096, delay_steps=3)])
def test_noise_is_the_per_sample_draw_whatever_the_block(ur5, monkeypatch, options):
    sensor = Sensor(seed=7, **options)
    blocked, rec_q = _measurements(ur5, sensor)
    monkeypatch.setattr(sensors, "NOISE_BLOCK", 1)  # one draw per sample, in q, q̇ order
    per_sample, _ = _measurements(ur5, sensor)
    np.testing.assert_array_equal(blocked, per_sample)
    monkeypatch.setattr(sensors, "NOISE_BLOCK", 7)  # a block the run is no multiple of
    np.testing.assert_array_equal(blocked, _measurements(ur5, sensor)[0])
    rng = np.random.default_rng(7)  # the first sample's noise is the generator's first draws
    nv = ur5.nv
    if options.get("q_noise_std") and not options.get("encoder_counts"):
        np.testing.assert_allclose(blocked[0, :nv] - rec_q[0], 1e-3 * rng.standard_normal(nv),
                                   atol=1e-15)


def test_measurement_does_not_alias_the_records(ur5):
    stream = Sensor(delay_steps=1).stream(ur5, 2)
    rec_q, rec_v = np.tile(ur5.q_home, (2, 1)), np.ones((2, ur5.nv))
    q_m, v_m = stream.measure(1, rec_q, rec_v)
    rec_q[:] = 0.0
    rec_v[:] = 0.0
    np.testing.assert_array_equal(q_m, ur5.q_home)
    np.testing.assert_array_equal(v_m, np.ones(ur5.nv))
