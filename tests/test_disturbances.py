"""Tests of absmc.disturbances: each term, their sums, the paper's d(t)."""

from __future__ import annotations

import numpy as np
import pytest

from absmc.disturbances import (
    ConstantDisturbance,
    Disturbance,
    SinusoidDisturbance,
    SmoothRandomDisturbance,
    StepDisturbance,
    SumOfDisturbances,
    ViscousFriction,
    paper_disturbance,
)
from absmc.errors import ConfigurationError, NonFiniteError

Q = np.zeros(2)
V = np.array([0.5, -2.0])


def test_viscous_friction_opposes_the_motion():
    d = ViscousFriction(1.5)
    np.testing.assert_allclose(d(0.0, Q, V), [-0.75, 3.0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=3)
        out = d(rng.uniform(0, 10), np.zeros(3), v)
        assert np.all(out * v <= 0)  # dissipative: the power d·q̇ is never positive
        assert out @ v == pytest.approx(-1.5 * v @ v)
    per_joint = ViscousFriction([1.0, 3.0])
    np.testing.assert_allclose(per_joint(0.0, Q, V), [-0.5, 6.0])


def test_sinusoid_disturbance():
    d = SinusoidDisturbance(2.0, 1.0)
    for t in (0.0, 0.3, 2.0):
        np.testing.assert_allclose(d(t, Q, V), [2 * np.sin(t)] * 2)
    d = SinusoidDisturbance([1.0, 2.0], [1.0, 3.0], phase=[0.0, np.pi / 2])
    np.testing.assert_allclose(d(0.5, Q, V), [np.sin(0.5), 2 * np.cos(1.5)])
    out = SinusoidDisturbance(1.0, 1.0)(1.0, Q, V)
    out[0] = 99.0  # a fresh writable array, not a read-only broadcast view
    assert out.shape == (2,) and out.dtype == float


def test_constant_disturbance():
    d = ConstantDisturbance([1.0, -2.0])
    np.testing.assert_array_equal(d(0.0, Q, V), [1.0, -2.0])
    np.testing.assert_array_equal(d(5.0, np.ones(2), np.zeros(2)), [1.0, -2.0])
    np.testing.assert_array_equal(ConstantDisturbance(3)(0.0, Q, np.zeros(4)), [3.0] * 4)


def test_step_disturbance():
    d = StepDisturbance([2.0, -1.0], t0=1.5)
    np.testing.assert_array_equal(d(0.0, Q, V), [0.0, 0.0])
    np.testing.assert_array_equal(d(1.4999, Q, V), [0.0, 0.0])
    np.testing.assert_array_equal(d(1.5, Q, V), [2.0, -1.0])
    np.testing.assert_array_equal(d(10.0, Q, V), [2.0, -1.0])
    np.testing.assert_array_equal(StepDisturbance(4.0, 0.0)(0.0, Q, V), [4.0, 4.0])


def test_sum_composes_and_flattens():
    a, b, c = ViscousFriction(1.5), SinusoidDisturbance(2.0, 1.0), ConstantDisturbance(0.5)
    total = a + b + c
    assert isinstance(total, SumOfDisturbances) and isinstance(total, Disturbance)
    assert total.terms == (a, b, c)  # ((a + b) + c) is flattened
    assert (a + (b + c)).terms == (a, b, c)
    for t in (0.0, 0.7, 3.0):
        np.testing.assert_allclose(total(t, Q, V), a(t, Q, V) + b(t, Q, V) + c(t, Q, V))
    np.testing.assert_allclose(total(0.7, Q, V), -1.5 * V + 2 * np.sin(0.7) + 0.5)


def test_empty_sum_is_zero():
    np.testing.assert_array_equal(SumOfDisturbances()(0.0, Q, V), [0.0, 0.0])


def test_smooth_random_is_reproducible_for_a_seed():
    a, b = SmoothRandomDisturbance(3, seed=7), SmoothRandomDisturbance(3, seed=7)
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)
    np.testing.assert_array_equal(a.omegas, b.omegas)
    np.testing.assert_array_equal(a.phases, b.phases)
    for t in np.linspace(0.0, 10.0, 11):
        np.testing.assert_array_equal(a(t, None, np.zeros(3)), b(t, None, np.zeros(3)))
    assert a.seed == 7


def test_smooth_random_differs_between_seeds():
    a, b = SmoothRandomDisturbance(2, seed=0), SmoothRandomDisturbance(2, seed=1)
    assert not np.allclose(a.amplitudes, b.amplitudes)
    ts = np.linspace(0.0, 10.0, 101)
    wa = np.array([a(t, Q, V) for t in ts])
    wb = np.array([b(t, Q, V) for t in ts])
    assert np.abs(wa - wb).max() > 1e-2


def test_smooth_random_parameters_are_in_their_ranges():
    for seed in range(10):
        d = SmoothRandomDisturbance(4, seed=seed)
        assert d.amplitudes.shape == d.omegas.shape == d.phases.shape == (5, 4)
        assert np.all((d.amplitudes >= 0.0) & (d.amplitudes <= 0.2))
        assert np.all((d.omegas >= 0.5) & (d.omegas <= 5.0))
        assert np.all((d.phases >= 0.0) & (d.phases < 2 * np.pi))
    # the joints draw their own sinusoids
    d = SmoothRandomDisturbance(2, seed=0)
    assert not np.allclose(d.omegas[:, 0], d.omegas[:, 1])


def test_smooth_random_is_the_sum_of_its_sinusoids_and_bounded():
    d = SmoothRandomDisturbance(2, seed=3, n_terms=4, amplitude=(0.1, 0.3), omega=(1.0, 2.0))
    assert d.amplitudes.shape == (4, 2)
    assert np.all((d.amplitudes >= 0.1) & (d.amplitudes <= 0.3))
    assert np.all((d.omegas >= 1.0) & (d.omegas <= 2.0))
    t = 1.234
    expected = [sum(d.amplitudes[i, j] * np.sin(d.omegas[i, j] * t + d.phases[i, j])
                    for i in range(4)) for j in range(2)]
    np.testing.assert_allclose(d(t, Q, V), expected)
    bound = d.amplitudes.sum(axis=0)
    for t in np.linspace(0.0, 30.0, 301):
        assert np.all(np.abs(d(t, Q, V)) <= bound + 1e-12)


@pytest.mark.parametrize("nv, n_terms", [(0, 5), (2, 0), (-1, 5)])
def test_smooth_random_sizes(nv, n_terms):
    with pytest.raises(ConfigurationError):
        SmoothRandomDisturbance(nv, n_terms=n_terms)


def test_paper_disturbance():
    d = paper_disturbance(seed=0)
    w = SmoothRandomDisturbance(2, seed=0)
    for t in (0.0, 1.0, 4.2):
        np.testing.assert_allclose(d(t, Q, V), -1.5 * V + 2 * np.sin(t) + w(t, Q, V))
    # the seed reaches w
    assert not np.allclose(paper_disturbance(seed=1)(1.0, Q, V), d(1.0, Q, V))
    np.testing.assert_allclose(paper_disturbance(seed=5)(2.0, Q, V),
                               paper_disturbance(seed=5)(2.0, Q, V))


def test_paper_disturbance_scale():
    d = paper_disturbance(seed=2, nv=3, scale=10.0)
    v = np.array([0.1, -0.2, 0.3])
    w = SmoothRandomDisturbance(3, seed=2, amplitude=(0.0, 2.0))
    np.testing.assert_allclose(d(0.5, np.zeros(3), v),
                               -15.0 * v + 20 * np.sin(0.5) + w(0.5, None, v))


@pytest.mark.parametrize("make", [
    lambda: ViscousFriction(np.nan),
    lambda: ViscousFriction([1.0, np.inf]),
    lambda: SinusoidDisturbance(np.inf, 1.0),
    lambda: SinusoidDisturbance(1.0, np.nan),
    lambda: SinusoidDisturbance(1.0, 1.0, phase=np.inf),
    lambda: ConstantDisturbance([0.0, np.nan]),
    lambda: StepDisturbance(np.inf, 1.0),
    lambda: StepDisturbance(1.0, np.nan),
    lambda: SmoothRandomDisturbance(2, amplitude=(0.0, np.inf)),
    lambda: SmoothRandomDisturbance(2, amplitude=(np.nan, 0.2)),
    lambda: SmoothRandomDisturbance(2, omega=(0.5, np.inf)),
    lambda: paper_disturbance(scale=np.inf),
])
def test_non_finite_parameters_are_refused(make):
    with pytest.raises(NonFiniteError, match="finite"):
        make()


def test_disturbance_is_abstract():
    with pytest.raises(TypeError):
        Disturbance()


@pytest.mark.parametrize("make", [
    lambda: SinusoidDisturbance([2.0, 0.5, 1.0], [1.0, 3.0, 0.2], [0.0, 0.4, -1.0]),
    lambda: SinusoidDisturbance(2.0, 1.0),
    lambda: ConstantDisturbance([0.3, -0.2, 1.0]),
    lambda: StepDisturbance(-0.7, 0.25),
    lambda: SmoothRandomDisturbance(3, seed=4),
    lambda: SinusoidDisturbance(1.0, 2.0) + SmoothRandomDisturbance(3, seed=1)
    + StepDisturbance([1.0, 2.0, 3.0], 0.5),
])
def test_time_only_sample_is_what_calls_give(make):
    d = make()
    assert d.time_only
    times = np.linspace(0.0, 1.0, 301)
    rows = d.sample(times, 3)
    assert rows.shape == (301, 3)
    want = np.array([d(t, None, np.zeros(3)) for t in times])
    np.testing.assert_allclose(rows, want, rtol=0, atol=1e-14)


def test_state_dependent_disturbances_are_not_time_only():
    friction = ViscousFriction(1.5)
    assert not friction.time_only
    assert not (friction + SinusoidDisturbance(1.0, 1.0)).time_only
    with pytest.raises(ConfigurationError, match="depends on the state"):
        friction.sample(np.zeros(2), 2)
