"""The sensor's noise is drawn in blocks; the stream a seed gives does not depend on them."""

import numpy as np
import pytest

import absmc.sensors as sensors
from absmc.sensors import Sensor


def _measurements(robot, sensor, n=300):
    stream = sensor.stream(robot)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        q = robot.q_home + rng.normal(0.0, 0.1, robot.nq)
        out.append(np.concatenate(stream.measure(q, rng.normal(0.0, 1.0, robot.nv))))
    return np.array(out)


@pytest.mark.parametrize("options", [
    dict(q_noise_std=1e-3, v_noise_std=1e-2), dict(v_noise_std=1e-2), dict(q_noise_std=1e-3),
    dict(q_noise_std=1e-3, v_noise_std=1e-2, encoder_counts=4096, delay_steps=3)])
def test_noise_stream_is_the_per_sample_draw_whatever_the_block(ur5, monkeypatch, options):
    sensor = Sensor(seed=7, **options)
    blocked = _measurements(ur5, sensor)
    monkeypatch.setattr(sensors, "NOISE_BLOCK", 1)  # one draw per sample, in q, q̇ order
    per_sample = _measurements(ur5, sensor)
    np.testing.assert_array_equal(blocked, per_sample)
    rng = np.random.default_rng(7)  # the first sample's noise is the generator's first draws
    nv = ur5.nv
    first = _measurements(ur5, sensor, 1)[0]
    q0 = ur5.q_home + np.random.default_rng(0).normal(0.0, 0.1, ur5.nq)
    if options.get("q_noise_std") and not options.get("encoder_counts"):
        np.testing.assert_allclose(first[:nv] - q0, 1e-3 * rng.standard_normal(nv), atol=1e-15)


def test_measurement_does_not_alias_the_plant_state(ur5):
    stream = Sensor().stream(ur5)
    q, v = ur5.q_home.copy(), np.ones(ur5.nv)
    q_m, v_m = stream.measure(q, v)
    q[:] = 0.0
    v[:] = 0.0
    np.testing.assert_array_equal(q_m, ur5.q_home)
    np.testing.assert_array_equal(v_m, np.ones(ur5.nv))
