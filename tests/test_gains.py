"""Tests of absmc.gains: validation, the Q ≻ 0 condition, broadcasting, immutability."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from absmc.errors import AbsmcError, GainsError, ShapeError
from absmc.gains import Gains

NAMES = ("c1", "k1", "gamma", "delta", "eta", "rho", "eps")


def test_defaults_are_the_paper_gains():
    g = Gains()
    assert g == Gains.paper()
    assert g.eps == 80.0 and g.rho == 0.8  # fixed by the paper (docs/design.md §5)
    assert g.gamma * (g.c1 + g.k1) > 0.25
    assert [f.name for f in dataclasses.fields(g)] == list(NAMES)


def test_values_are_stored_as_floats_and_tuples():
    g = Gains(c1=3, k1=np.float32(5.0), gamma=[7, 8], delta=np.array([1, 2]))
    assert type(g.c1) is float and g.c1 == 3.0
    assert type(g.k1) is float and g.k1 == 5.0
    assert g.gamma == (7.0, 8.0) and all(type(x) is float for x in g.gamma)
    assert g.delta == (1.0, 2.0)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("value", [0.0, -1.0, -1e-12])
def test_non_positive_is_refused(name, value):
    with pytest.raises(GainsError, match=f"gain {name} .*must be > 0"):
        Gains(**{name: value})


def test_non_positive_entry_of_a_per_joint_gain_is_refused():
    with pytest.raises(GainsError, match="gain delta"):
        Gains(delta=(1.0, 0.0, 2.0))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_is_refused(name, value):
    with pytest.raises(GainsError, match=f"gain {name} .*not finite"):
        Gains(**{name: value})


def test_non_finite_entry_is_refused():
    with pytest.raises(GainsError, match="not finite"):
        Gains(gamma=(8.0, math.nan))


@pytest.mark.parametrize("value", ["fast", object(), {"a": 1}, [1.0, "x"], [], [[1.0, 2.0]],
                                   ((1.0,), (2.0,))])
def test_non_numeric_or_wrong_rank_is_refused(value):
    with pytest.raises(GainsError, match="gain k1 must be a number or a list of numbers"):
        Gains(k1=value)


def test_none_is_refused():
    with pytest.raises(GainsError, match="gain eta"):
        Gains(eta=None)


def test_per_joint_gains_of_different_lengths_are_refused():
    with pytest.raises(GainsError, match=r"different lengths \[2, 3\]"):
        Gains(c1=(4.0, 4.0), k1=(6.0, 6.0, 6.0))
    with pytest.raises(GainsError, match="different lengths"):
        Gains(rho=(0.8,), eta=(20.0, 20.0))


def test_per_joint_gains_of_equal_length_with_scalars_are_fine():
    g = Gains(c1=(4.0, 5.0, 6.0), rho=(0.5, 0.6, 0.7))
    assert len(g.c1) == len(g.rho) == 3 and g.k1 == 6.0


@pytest.mark.parametrize("c1, k1, gamma", [
    (0.125, 0.125, 1.0),      # γ (c1 + k1) = 1/4 exactly: Q is singular
    (0.1, 0.1, 1.0),          # 0.2
    (4.0, 6.0, 0.02),         # 0.2
    (1e-3, 1e-3, 10.0),       # 0.02
])
def test_q_condition_is_enforced(c1, k1, gamma):
    with pytest.raises(GainsError, match=r"Q ≻ 0.*γ \(c1 \+ k1\) > 1/4"):
        Gains(c1=c1, k1=k1, gamma=gamma)


def test_q_condition_just_above_the_bound_is_accepted():
    g = Gains(c1=0.125, k1=0.125, gamma=1.0 + 1e-9)
    Q = np.array([[g.c1 + g.k1, -0.5], [-0.5, g.gamma]])
    assert np.all(np.linalg.eigvalsh(Q) > 0)


def test_q_condition_is_checked_per_joint_and_names_the_joint():
    with pytest.raises(GainsError, match=r"got 0\.2 \(joint index 1\)"):
        Gains(c1=(4.0, 0.1, 4.0), k1=(6.0, 0.1, 6.0), gamma=(8.0, 1.0, 8.0))
    # a per-joint γ fails through a scalar c1 + k1 too
    with pytest.raises(GainsError, match=r"joint index 2"):
        Gains(c1=0.5, k1=0.5, gamma=(1.0, 1.0, 0.2))


def test_q_condition_equivalent_to_positive_definite_q():
    rng = np.random.default_rng(42)
    accepted = refused = 0
    for _ in range(300):
        c1, k1, gamma = rng.uniform(0.01, 1.0, 3)
        Q = np.array([[c1 + k1, -0.5], [-0.5, gamma]])
        pd = bool(np.all(np.linalg.eigvalsh(Q) > 1e-12))
        try:
            Gains(c1=c1, k1=k1, gamma=gamma)
        except GainsError:
            assert not pd
            refused += 1
        else:
            assert pd
            accepted += 1
    assert accepted > 10 and refused > 10  # both sides of the boundary were sampled


@pytest.mark.parametrize("eps", [(80.0,), [80.0, 80.0], np.array([80.0, 90.0])])
def test_eps_must_be_a_scalar(eps):
    with pytest.raises(GainsError, match="eps must be one number"):
        Gains(eps=eps)


def test_eps_zero_dimensional_array_is_a_scalar():
    assert Gains(eps=np.array(50.0)).eps == 50.0


def test_for_joints_broadcasts():
    g = Gains(c1=(1.0, 2.0, 3.0))
    out = g.for_joints(3)
    assert set(out) == set(NAMES)
    for name, value in out.items():
        assert isinstance(value, np.ndarray) and value.shape == (3,), name
    np.testing.assert_array_equal(out["c1"], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(out["k1"], [6.0, 6.0, 6.0])
    np.testing.assert_array_equal(out["eps"], [80.0, 80.0, 80.0])
    out["k1"][0] = -1.0  # the arrays are the caller's: writable copies
    assert g.k1 == 6.0
    assert Gains().for_joints(7)["gamma"].shape == (7,)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_for_joints_wrong_length(n):
    g = Gains(rho=(0.5, 0.6, 0.7))
    with pytest.raises(ShapeError, match=f"gain rho has 3 entries but the robot has nv={n}"):
        g.for_joints(n)


def test_frozen():
    g = Gains()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.c1 = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.eps = 1.0
    assert g.c1 == 4.0
    assert hash(g) == hash(Gains())  # frozen and tuple-valued: hashable


def test_to_dict_is_json_serialisable_and_round_trips():
    g = Gains(c1=(1.0, 2.0), gamma=5.0)
    d = g.to_dict()
    assert d["c1"] == [1.0, 2.0] and d["gamma"] == 5.0
    text = json.dumps(d)
    assert Gains(**json.loads(text)) == g


def test_replace_changes_and_revalidates():
    g = Gains()
    h = g.replace(gamma=20.0, eps=200.0)
    assert (h.gamma, h.eps) == (20.0, 200.0)
    assert (g.gamma, g.eps) == (8.0, 80.0)
    assert h.c1 == g.c1
    assert g.replace(rho=[0.1, 0.2]).rho == (0.1, 0.2)
    with pytest.raises(GainsError, match="Q ≻ 0"):
        g.replace(gamma=0.01)
    with pytest.raises(GainsError, match="gain eta"):
        g.replace(eta=-1.0)
    with pytest.raises(GainsError, match="eps must be one number"):
        g.replace(eps=(1.0, 2.0))


def test_lam_is_c1_plus_k1():
    assert Gains(c1=4.0, k1=6.0).lam == 10.0
    assert Gains(c1=(1.0, 2.0), k1=3.0).lam == (4.0, 5.0)


def test_gains_error_is_an_absmc_value_error():
    assert issubclass(GainsError, AbsmcError) and issubclass(GainsError, ValueError)
