"""absmc.bench.stats: intervals, the paired test with Holm's correction, rankings (§14.3)."""

import math
import random

import numpy as np
import pytest
from bench_rows import FIELDS, make_rows, row

from absmc.bench import stats
from absmc.bench.report import json_safe


def ranking_of(rows, scenario="nominal"):
    return stats.bench_stats(rows)["scenarios"][scenario]


def pair(ranking, a, b):
    return next(p for p in ranking["pairs"] if {p["a"], p["b"]} == {a, b})


def test_a_clearly_better_on_every_unit_beats_b():
    rows = make_rows({"ndo_absmc": 1.0, "smc": 2.0}, seeds=6)  # 12 units, one pair
    ranking = ranking_of(rows)
    p = pair(ranking, "ndo_absmc", "smc")
    assert p["units"] == 12 and p["nonzero"] == 12
    assert p["winner"] == "ndo_absmc"
    assert p["p"] == pytest.approx(2 / 2 ** 12)  # exact: every difference has one sign
    assert p["p_holm"] == p["p"]  # one pair: Holm changes nothing
    first, second = ranking["entries"]
    assert (first["controller"], first["rank"], first["beats"]) == ("ndo_absmc", 1, ["smc"])
    assert (second["controller"], second["rank"], second["beaten_by"]) == ("smc", 2,
                                                                           ["ndo_absmc"])
    # smc is listed first in the pair (registration order): its cost is the larger
    assert (p["a"], p["verdict"]) == ("smc", stats.B_BETTER)
    assert p["median_difference"] > 0


def test_equal_up_to_noise_shows_no_difference():
    rows = make_rows({"ndo_absmc": 1.0, "absmc": 1.0}, seeds=10, noise=0.0,
                     own_noise={"ndo_absmc": 0.05, "absmc": 0.05})
    p = pair(ranking_of(rows), "ndo_absmc", "absmc")
    assert p["p"] > stats.ALPHA
    assert p["verdict"] == stats.NO_DIFFERENCE and p["winner"] is None
    assert {e["rank"] for e in ranking_of(rows)["entries"]} == {1}


def test_holm_keeps_a_raw_p_below_alpha_from_becoming_a_claim():
    # 6 units, every one in favour of ndo_absmc: exact p = 2/64 < 0.05; three pairs
    rows = make_rows({"ndo_absmc": 1.0, "absmc": 2.0, "smc": 4.0}, robots=("paper",),
                     seeds=6)
    ranking = ranking_of(rows)
    for p in ranking["pairs"]:
        assert p["p"] == pytest.approx(2 / 64)
        assert p["p_holm"] == pytest.approx(min(1, 3 * 2 / 64))
        assert p["verdict"] == stats.NO_DIFFERENCE
    assert not ranking["reachable"]  # 2^(1-6) > 0.05 / 3
    assert all(e["rank"] == 1 and not e["beats"] for e in ranking["entries"])


def test_holm_adjusted_p_values_by_hand():
    # sorted: 0.005 (x4 = 0.02), 0.01 (x3 = 0.03), 0.03 (x2 = 0.06), 0.04 (x1, raised to 0.06)
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    adjusted = stats.holm([0.02, math.nan, 0.5])  # NaN: not a test, m = 2
    assert adjusted[0] == pytest.approx(0.04) and math.isnan(adjusted[1])
    assert adjusted[2] == pytest.approx(0.5)
    assert stats.holm([0.6, 0.7]) == [1.0, 1.0]  # clipped at 1
    assert stats.holm([]) == []


def test_holm_is_not_scipys_benjamini_hochberg():
    from scipy.stats import false_discovery_control

    p = [0.01, 0.04, 0.03, 0.005]
    assert not np.allclose(stats.holm(p), false_discovery_control(p))


def test_the_exact_p_value_is_scipys_without_ties_and_with_them():
    from scipy.stats import wilcoxon

    x = np.random.default_rng(5).normal(0.4, 1.0, size=11)  # distinct: scipy's exact
    assert stats.signed_rank_test(x)["p"] == pytest.approx(
        wilcoxon(x, method="exact").pvalue, rel=1e-12)
    tied = np.array([1.0, 1.0, -1.0, 2.0, 2.0, 2.0, -3.0, 4.0, 4.0])  # scipy permutes all 2^9
    assert stats.signed_rank_test(tied)["p"] == pytest.approx(wilcoxon(tied).pvalue, rel=1e-9)
    big = np.random.default_rng(6).normal(0.1, 1.0, size=stats.EXACT_MAX_UNITS + 50)
    assert stats.signed_rank_test(big)["p"] == pytest.approx(
        wilcoxon(big, method="asymptotic").pvalue, rel=1e-9)


def test_a_diverged_trial_ranks_worst():
    # ndo_absmc is cheaper on every unit but diverges on one: that unit counts against it
    fail = {("ndo_absmc", "paper", "pinocchio", "nominal", 0)}
    rows = make_rows({"ndo_absmc": 1.0, "smc": 1.1}, seeds=8, fail=fail)
    costs = stats.unit_costs([stats.typed_row(r) for r in rows], "nominal")
    d, units = stats.paired_differences(costs["smc"], costs["ndo_absmc"])
    assert d[units.index(("paper", "pinocchio", 0))] == -math.inf
    test = stats.signed_rank_test(d)
    # the diverged unit has the largest |d| of the 16: rank 16 on the side of smc
    assert test["r_minus"] == 16 and test["r_plus"] == sum(range(1, 16))


def test_a_controller_that_always_diverges_is_beaten_even_by_a_poor_one():
    fail = {("smc", r, "pinocchio", "nominal", s) for r in ("paper", "ur5") for s in range(8)}
    rows = make_rows({"smc": 0.01, "pd_gravity": 50.0}, seeds=8, fail=fail)
    ranking = ranking_of(rows)
    assert pair(ranking, "smc", "pd_gravity")["winner"] == "pd_gravity"
    last = ranking["entries"][-1]
    assert last["controller"] == "smc" and last["ranking_median"] == math.inf
    assert last["diverged"] == 16 and last["metrics"]["cost_J"].n == 0


def test_both_diverged_is_a_tie_and_not_a_difference():
    d, _ = stats.paired_differences({("r", "p", 0): math.inf, ("r", "p", 1): 1.0},
                                    {("r", "p", 0): math.inf, ("r", "p", 1): 2.0})
    assert list(d) == [0.0, -1.0]
    assert stats.signed_rank_test(d)["nonzero"] == 1
    assert stats.signed_rank_test(np.zeros(4))["p"] == 1.0


def test_pairs_only_over_units_both_ran():
    rows = make_rows({"ndo_absmc": 1.0, "smc": 2.0}, seeds=6)
    rows = [r for r in rows if not (r["controller"] == "smc" and r["seed"] >= 3)]
    assert pair(ranking_of(rows), "ndo_absmc", "smc")["units"] == 6


def test_bootstrap_interval_holds_the_median_and_is_seeded():
    x = np.random.default_rng(3).lognormal(size=16)
    a, b = stats.median_interval(x, seed=7), stats.median_interval(list(x), seed=7)
    assert a == b and a.note == "bootstrap" and a.n == 16
    assert a.low <= a.median == float(np.median(x)) <= a.high and a.low < a.high
    # the seed is what makes it reproducible: other seeds resample otherwise
    assert len({stats.median_interval(x, seed=s) for s in range(5)}) > 1


def test_interval_says_why_there_is_none():
    few = stats.median_interval([1.0, 3.0, math.nan], seed=0)
    assert (few.median, few.n, few.note) == (2.0, 2, "too few values (n < 3)")
    assert math.isnan(few.low) and math.isnan(few.high)
    same = stats.median_interval([2.5] * 5, seed=0)
    assert (same.low, same.median, same.high, same.note) == (2.5, 2.5, 2.5, "all values equal")
    none = stats.median_interval([math.nan, math.inf], seed=0)
    assert none.n == 0 and none.note == "no values" and math.isnan(none.median)


def test_cells_count_failures_and_take_medians_over_completed_trials():
    fail = {("smc", "paper", "pinocchio", "nominal", 1)}
    rows = make_rows({"smc": 1.0}, robots=("paper",), seeds=5, fail=fail)
    (cell,) = stats.bench_stats(rows)["cells"]
    assert (cell["trials"], cell["diverged"], cell["failed"]) == (5, 1, 1)
    completed = [r["cost_J"] for r in rows if not r["diverged"]]
    assert cell["metrics"]["cost_J"].median == pytest.approx(float(np.median(completed)))
    assert cell["metrics"]["cost_J"].n == 4


def test_normalised_scores_are_one_for_the_best():
    fail = {("absmc", "ur5", "pinocchio", "nominal", s) for s in range(4)}
    rows = make_rows({"ndo_absmc": 1.0, "absmc": 3.0}, seeds=6, fail=fail, noise=0.0)
    paper, ur5 = stats.bench_stats(rows)["scores"]
    assert paper["robot"] == "paper" and paper["scores"]["ndo_absmc"] == 1.0
    assert paper["scores"]["absmc"] == pytest.approx(3.0)
    assert ur5["scores"]["absmc"] == math.inf  # 4 of 6 failed: the median trial failed


def test_the_rows_order_changes_nothing():
    rows = make_rows({"ndo_absmc": 1.0, "smc": 1.2, "absmc": 1.25}, seeds=5,
                     scenarios=("nominal", "payload"))
    shuffled = rows[:]
    random.Random(0).shuffle(shuffled)
    order = {"scenarios": ["nominal", "payload"], "robots": ["paper", "ur5"]}
    assert (json_safe(stats.bench_stats(rows, order))
            == json_safe(stats.bench_stats(shuffled, order)))


def test_rows_read_back_as_text_give_the_same_numbers():
    rows = make_rows({"ndo_absmc": 1.0, "smc": 1.5}, seeds=4,
                     fail={("smc", "ur5", "pinocchio", "nominal", 2)})
    as_text = [{k: repr(v) if isinstance(v, float) else str(v) for k, v in r.items()}
               for r in rows]
    assert json_safe(stats.bench_stats(as_text)) == json_safe(stats.bench_stats(rows))


def test_two_rows_of_one_trial_are_refused():
    rows = make_rows({"smc": 1.0}, robots=("paper",), seeds=2)
    with pytest.raises(ValueError, match="two rows"):
        stats.bench_stats(rows + rows[:1])
    with pytest.raises(ValueError, match="without seed"):
        stats.bench_stats([{k: v for k, v in rows[0].items() if k != "seed"}])


def test_the_synthetic_rows_are_the_benchs():
    bench_rows = pytest.importorskip("absmc.bench.rows")
    assert tuple(bench_rows.ROW_FIELDS) == FIELDS
    bench_rows.check_row(row("smc", "paper", "pinocchio", "nominal", 0, 1.0))
    bench_rows.check_row(row("smc", "paper", "pinocchio", "nominal", 0, 1.0, diverged=True))
