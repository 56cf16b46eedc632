"""A 10-minute simulated UR5 run stays bounded: no drift of the error or of D̂ (issue 6)."""

import warnings

import numpy as np
import pytest

import absmc
from absmc.track import DEFAULT_SAFETY, track_setup


@pytest.mark.slow
def test_ten_minutes_on_the_ur5_without_drift(robot_copy):
    robot = robot_copy("ur5")
    setup = track_setup(robot, seed=0, duration=600.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = absmc.NDOABSMC(robot, safety=DEFAULT_SAFETY)  # as absmc track runs it
        res = absmc.simulate(ctrl, setup.reference, duration=600.0,
                             disturbance=setup.disturbance, q0=setup.q0, substeps=1,
                             torque_limit=True)
    n = len(res.t)
    early, late = slice(n // 10, n // 5), slice(9 * n // 10, n)
    rms = lambda sl: np.sqrt(np.mean(res.z1[sl] ** 2, axis=0))  # noqa: E731
    assert np.all(rms(late) <= 1.2 * rms(early))  # the error does not creep up
    assert np.all(rms(late) < 1e-3)
    # the adaptive estimate does not wander inside the boundary layer
    assert np.abs(res.D_hat[late]).max() <= 2 * np.abs(res.D_hat[early]).max() + 0.05
    assert res.torque_limit_violations == 0
