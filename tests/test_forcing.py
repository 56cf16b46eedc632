"""absmc.forcing: the time-only part sampled ahead at the RK4 stage times."""

from __future__ import annotations

import numpy as np
import pytest

from absmc.disturbances import (
    Disturbance,
    SinusoidDisturbance,
    SmoothRandomDisturbance,
    ViscousFriction,
    paper_disturbance,
)
from absmc.errors import DivergenceError
from absmc.forcing import BLOCK, Forcing

NAMES = ("j1", "j2", "j3")


def test_stage_values_are_the_disturbance_at_the_stage_times():
    d = SinusoidDisturbance([2.0, 1.0, 0.5], [1.0, 2.0, 7.0]) + SmoothRandomDisturbance(3, 2)
    h, substeps = 1e-3, 3
    times = h * np.arange(2 * BLOCK + 5)
    forcing = Forcing(d, h, substeps, NAMES, periods=len(times) - 1)
    assert forcing.state is None
    hs = h / substeps
    for k in (0, 1, BLOCK - 1, BLOCK, BLOCK + 1, 2 * BLOCK + 4, 3):  # across blocks, and back
        block = forcing.period(k)
        assert block.shape == (substeps, 3, 3)
        for i in range(substeps):
            t_i = times[k] + i * hs
            for row, t in enumerate((t_i, t_i + 0.5 * hs, t_i + hs)):
                np.testing.assert_allclose(block[i, row], d(t, None, np.zeros(3)), atol=1e-14)


def test_without_a_known_length_blocks_go_on():
    d = SinusoidDisturbance([2.0, 1.0, 0.5], [1.0, 2.0, 7.0])
    bounded = Forcing(d, 1e-3, 2, NAMES, periods=BLOCK + 3)
    unbounded = Forcing(d, 1e-3, 2, NAMES)
    for k in (0, BLOCK + 3):
        np.testing.assert_array_equal(unbounded.period(k), bounded.period(k))
    assert unbounded.period(5 * BLOCK + 7).shape == (2, 3, 3)


def test_state_terms_are_called_and_time_terms_sampled():
    d = paper_disturbance(0, 3)
    times = 1e-3 * np.arange(50)
    forcing = Forcing(d, 1e-3, 2, NAMES, periods=len(times) - 1)
    assert forcing.state is None and len(forcing.timed) == 2  # friction: compiled
    np.testing.assert_array_equal(forcing.viscous, [1.5, 1.5, 1.5])
    q, v = np.zeros(3), np.array([0.3, -1.0, 2.0])
    np.testing.assert_allclose(forcing.at_sample(7, times[7], q, v), d(times[7], q, v),
                               atol=1e-14)
    out = np.empty(3)
    tau = np.array([1.0, 2.0, 3.0])
    t_half = times[7] + 0.25e-3
    forcing.load(out, tau, forcing.period(7)[0, 1], t_half, q, v)
    np.testing.assert_allclose(out, tau + d(t_half, q, v), atol=1e-14)


class _Quadratic(ViscousFriction):
    """Not linear in q̇: a subclass is called, never folded into the compiled sum."""

    def __call__(self, t, q, v):
        return -self.coefficient * v * np.abs(v)


def test_other_state_terms_are_called_at_each_stage():
    d = _Quadratic(2.0) + ViscousFriction(1.0) + SinusoidDisturbance(1.0, 3.0)
    forcing = Forcing(d, 1e-3, 1, NAMES, periods=19)
    assert isinstance(forcing.state, _Quadratic)
    q, v = np.zeros(3), np.array([0.5, -2.0, 1.0])
    out = np.empty(3)
    forcing.load(out, np.zeros(3), forcing.period(4)[0, 2], 4e-3 + 1e-3, q, v)
    np.testing.assert_allclose(out, d(5e-3, q, v), atol=1e-14)
    np.testing.assert_allclose(forcing.at_sample(4, 4e-3, q, v), d(4e-3, q, v), atol=1e-14)


class _BlowsUp(Disturbance):
    time_only = True

    def __call__(self, t, q, v):
        return np.where(np.array([False, t > 0.5, False]), np.nan, 1.0)


def test_a_non_finite_time_only_term_names_its_time_and_joint():
    forcing = Forcing(_BlowsUp(), 1e-3, 1, NAMES, periods=1000)
    with pytest.raises(DivergenceError) as info:
        forcing.period(0)
    assert info.value.joint == "j2"
    assert info.value.time == pytest.approx(0.5005, abs=1e-3)
    assert "not finite" in str(info.value)


@pytest.mark.parametrize("make", [
    lambda: SmoothRandomDisturbance(3, 4),
    lambda: SinusoidDisturbance([2.0, 1.0, 0.5], [1.0, 2.0, 7.0], [0.1, 0.2, 0.3]),
    lambda: SinusoidDisturbance(2.0, 3.0),
])
def test_sines_on_the_grid_are_the_direct_values_whatever_the_block(make):
    d = make()
    h, substeps = 1e-3, 3
    hs = h / substeps
    offsets = ((np.arange(substeps) * hs)[:, None] + np.array([0.0, 0.5 * hs, hs])).ravel()
    grid = d.sample_grid(h, 0, 700, offsets, 3)
    times = (h * np.arange(700))[:, None] + offsets[None, :]
    direct = d.sample(times.ravel(), 3).reshape(grid.shape)
    np.testing.assert_allclose(grid, direct, rtol=0, atol=1e-13)
    assert not np.array_equal(grid, direct)  # computed another way, not copied
    # a value depends on its time alone: the same from any first index and length
    np.testing.assert_array_equal(d.sample_grid(h, 123, 77, offsets, 3), grid[123:200])


def test_a_whole_run_ahead_is_the_periods_blocks():
    d = paper_disturbance(seed=3, nv=3)
    forcing = Forcing(d, 1e-3, 2, NAMES)  # length unknown: blocks of BLOCK periods
    periods = 2 * BLOCK + 5
    at, mean = forcing.run_ahead(periods)
    assert at.shape == (periods + 1, 3) and mean.shape == (periods, 2, 3)
    for k in (0, BLOCK - 1, BLOCK, 2 * BLOCK + 4):
        block = forcing.period(k)
        np.testing.assert_array_equal(at[k], block[0, 0])
        np.testing.assert_array_equal(mean[k], forcing.substep_mean(block))
    np.testing.assert_array_equal(at[periods], forcing.period(periods)[0, 0])
    still = Forcing(ViscousFriction(1.0), 1e-3, 2, NAMES).run_ahead(4)
    assert not np.any(still[0]) and not np.any(still[1])  # no time-only term: zeros
