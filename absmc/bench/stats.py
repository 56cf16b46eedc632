"""The statistics of a bench: cell medians with intervals, paired tests, rankings (§14.3).

From the bench's rows, one per trial (docs/design.md §14.3):

- per cell (controller, robot, plant, scenario), the median of each metric over the
  cell's completed trials with a seeded 95 % percentile-bootstrap interval, and the counts
  of diverged and faulted trials beside it (:func:`cell_stats`);
- per scenario, every pair of controllers compared by the paired Wilcoxon signed-rank
  test on cost_J over the paired units (robot, plant, seed) both ran, a failed trial
  counting as worse than any completed one, Holm's correction over the scenario's pairs;
  "A beats B" only where the corrected test rejects at α = 0.05 (:func:`scenario_ranking`);
- per (robot, plant, scenario), each controller's median cost over the best one's
  (:func:`normalised_scores`).

A trial has *failed* when it diverged, its safety layer faulted (the run ends at the
fault, §8.5, so its metrics cover part of the run) or its cost_J is not finite: the
§13.2 infeasible trials but for the torque-limit count, which is reported beside.
Nothing here is random but the bootstrap, seeded per cell and metric from the cell's
names (:func:`bootstrap_seed`): the same rows give the same numbers in any order.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

#: The per-trial metrics of a row that get a median and an interval (units in the names).
METRICS = ("cost_J", "rms_error_rad", "iae_rad_s", "ise_rad2_s", "max_abs_error_rad",
           "settling_time_s", "tau_sq_integral_N2m2s", "torque_variation_Nm_per_s",
           "peak_abs_torque_Nm", "peak_abs_torque_rate_Nm_per_s", "observer_error_rms_Nm")
#: The metrics pooled per (controller, scenario) for the leaderboard and the Pareto plot.
POOLED_METRICS = ("cost_J", "rms_error_rad", "torque_variation_Nm_per_s")
#: What names a cell, and the paired unit of a scenario (the same for every controller).
CELL_KEYS = ("controller", "robot", "plant", "scenario")
UNIT_KEYS = ("robot", "plant", "seed")
#: Level of the intervals, the test's α (after Holm's correction), the bootstrap's size.
CONFIDENCE = 0.95
ALPHA = 0.05
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
#: Fewest finite values a bootstrap interval is computed from.
MIN_BOOTSTRAP_N = 3
#: The verdicts of a pair (a, b).
A_BETTER, B_BETTER, NO_DIFFERENCE, NOT_COMPARED = (
    "a_better", "b_better", "no_difference", "not_compared")

_BOOLS = ("diverged", "faulted")
_TRUE = {"true", "1", "yes"}


@dataclass(frozen=True)
class Interval:
    """A median and its bootstrap interval over ``n`` finite values.

    Attributes:
        median: The sample median (NaN when n = 0), in the metric's unit.
        low, high: The interval's ends; NaN when none was computed (see ``note``), the
            median itself when every value is equal.
        n: Finite values it is computed from.
        note: ``"bootstrap"``, ``"all values equal"``, ``"too few values (n < 3)"`` or
            ``"no values"``.
    """

    median: float
    low: float
    high: float
    n: int
    note: str

    def to_dict(self) -> dict:
        """The fields as a dict (NaN kept)."""
        return asdict(self)


def typed_row(row: dict) -> dict:
    """A row with its types restored (a row read back from rows.csv holds strings).

    The two flags become bool ("True"/"true"/"1"), the seed an int, each metric a float
    ("" and "nan" become NaN); other keys are kept as they are.

    Raises:
        ValueError: A row without one of CELL_KEYS or the seed.
    """
    missing = [k for k in CELL_KEYS + ("seed",) if k not in row]
    if missing:
        raise ValueError(f"a bench row without {', '.join(missing)}: {row!r}")
    out = dict(row)
    for key in _BOOLS:
        value = out.get(key, False)
        out[key] = value.strip().lower() in _TRUE if isinstance(value, str) else bool(value)
    if "seed" in out:
        out["seed"] = int(float(out["seed"]))
    for key in METRICS:
        value = out.get(key, math.nan)
        out[key] = math.nan if value in ("", None) else float(value)
    return out


def failed(row: dict) -> bool:
    """Whether a trial counts as failed: diverged, faulted, or cost_J not finite (§14.3)."""
    return bool(row["diverged"] or row["faulted"] or not math.isfinite(row["cost_J"]))


def ranking_cost(row: dict) -> float:
    """A trial's cost in the ranking: its cost_J, +inf when it failed."""
    return math.inf if failed(row) else float(row["cost_J"])


def bootstrap_seed(*names) -> int:
    """The bootstrap's seed for one cell and metric: :data:`BOOTSTRAP_SEED` + CRC-32 of names.

    Derived from the names, not from a position, so a cell's interval is the same whatever
    else the bench holds.
    """
    return BOOTSTRAP_SEED + zlib.crc32("\x1f".join(map(str, names)).encode("utf-8"))


def median_interval(values: Iterable[float], seed: int) -> Interval:
    """The median of the finite ``values`` and its 95 % percentile-bootstrap interval.

    scipy.stats.bootstrap, :data:`BOOTSTRAP_RESAMPLES` resamples, method "percentile",
    its generator ``numpy.random.default_rng(seed)``. With fewer than
    :data:`MIN_BOOTSTRAP_N` finite values, or all of them equal, there is no resampling:
    the note says so and the ends are NaN (or the median, when all are equal).
    """
    x = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if x.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0, "no values")
    median = float(np.median(x))
    if x.size < MIN_BOOTSTRAP_N:
        return Interval(median, math.nan, math.nan, int(x.size),
                        f"too few values (n < {MIN_BOOTSTRAP_N})")
    if np.all(x == x[0]):
        return Interval(median, median, median, int(x.size), "all values equal")
    from scipy.stats import bootstrap

    ci = bootstrap((x,), np.median, n_resamples=BOOTSTRAP_RESAMPLES, vectorized=True,
                   confidence_level=CONFIDENCE, method="percentile",
                   **{_RNG_KEYWORD: np.random.default_rng(seed)}).confidence_interval
    return Interval(median, float(ci.low), float(ci.high), int(x.size), "bootstrap")


def _rng_keyword() -> str:
    """The bootstrap's keyword for its generator: ``rng`` (scipy ≥ 1.15), else ``random_state``."""
    import inspect

    from scipy.stats import bootstrap

    return "rng" if "rng" in inspect.signature(bootstrap).parameters else "random_state"


_RNG_KEYWORD = _rng_keyword()


def ordered(values: Iterable[str], first: Sequence[str] = ()) -> list[str]:
    """The distinct ``values``: those in ``first`` in its order, then the rest in order met."""
    seen = list(dict.fromkeys(values))
    return [v for v in first if v in seen] + [v for v in seen if v not in first]


def category_orders(rows: list[dict], order: dict | None = None) -> dict[str, list[str]]:
    """The controllers, robots, plants and scenarios of ``rows``, each in its order.

    ``order`` may give a preferred order per key (``{"scenarios": [...]}``, from the
    grid); controllers otherwise follow their registration (absmc.controllers), the others
    the order the rows meet them.
    """
    from absmc.controllers import CONTROLLERS

    order = order or {}
    keys = {"controllers": "controller", "robots": "robot", "plants": "plant",
            "scenarios": "scenario"}
    default = {"controllers": list(CONTROLLERS)}
    return {plural: ordered((r[key] for r in rows), order.get(plural) or default.get(plural, ()))
            for plural, key in keys.items()}


def _check_unique(rows: list[dict]) -> None:
    """Refuse two rows of one (cell, seed): a trial is one row."""
    seen = set()
    for r in rows:
        key = tuple(r[k] for k in CELL_KEYS) + (r["seed"],)
        if key in seen:
            trial = dict(zip(CELL_KEYS + ("seed",), key, strict=True))
            raise ValueError(f"two rows for the trial {trial}")
        seen.add(key)


def cell_stats(rows: list[dict], orders: dict[str, list[str]]) -> list[dict]:
    """Per cell: its trials, failure counts and each metric's Interval.

    A metric's median is over the cell's completed trials (not failed, :func:`failed`)
    with a finite value: ``settling_time_s`` over those that settled (``unsettled``
    counts the others), ``observer_error_rms_Nm`` over those with an observer. Values are
    taken in seed order and the cells sorted by scenario, robot, plant and controller in
    ``orders`` (:func:`category_orders`), so nothing depends on the rows' order.

    Returns:
        Dicts with the four CELL_KEYS, ``trials``, ``diverged``, ``faulted``, ``failed``,
        ``unsettled``, ``torque_limit_violations`` (trials with any), ``gains_source`` and
        ``metrics`` {name: Interval}.
    """
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault(tuple(r[k] for k in CELL_KEYS), []).append(r)
    rank = {key: {v: i for i, v in enumerate(orders[plural])} for plural, key in
            (("controllers", "controller"), ("robots", "robot"), ("plants", "plant"),
             ("scenarios", "scenario"))}
    out = []
    for key in sorted(cells, key=lambda k: (rank["scenario"][k[3]], rank["robot"][k[1]],
                                            rank["plant"][k[2]], rank["controller"][k[0]])):
        trials = sorted(cells[key], key=lambda r: r["seed"])
        done = [r for r in trials if not failed(r)]
        entry = dict(zip(CELL_KEYS, key, strict=True))
        entry.update(
            trials=len(trials), diverged=sum(bool(r["diverged"]) for r in trials),
            faulted=sum(bool(r["faulted"]) for r in trials),
            failed=len(trials) - len(done),
            unsettled=sum(not math.isfinite(r["settling_time_s"]) for r in done),
            torque_limit_violations=sum(int(float(r.get("torque_limit_violations") or 0)) > 0
                                        for r in trials),
            gains_source="/".join(sorted({str(r.get("gains_source", "")) for r in trials})),
            metrics={m: median_interval((r[m] for r in done), bootstrap_seed(*key, m))
                     for m in METRICS})
        out.append(entry)
    return out


def pooled_stats(rows: list[dict], controller: str, scenario: str) -> dict:
    """One controller's trials of one scenario pooled over robots, plants and seeds.

    Returns:
        ``trials``, ``diverged``, ``faulted``, ``failed``, the median of the ranking cost
        (:func:`ranking_cost`: +inf when half or more failed) as ``ranking_median``, and
        ``metrics`` {name: Interval over the completed trials} of
        :data:`POOLED_METRICS`, as in :func:`cell_stats`.
    """
    mine = sorted((r for r in rows if r["controller"] == controller
                   and r["scenario"] == scenario),
                  key=lambda r: tuple(str(r[k]) for k in UNIT_KEYS[:2]) + (r["seed"],))
    done = [r for r in mine if not failed(r)]
    costs = [ranking_cost(r) for r in mine]
    return {"trials": len(mine), "diverged": sum(bool(r["diverged"]) for r in mine),
            "faulted": sum(bool(r["faulted"]) for r in mine), "failed": len(mine) - len(done),
            "ranking_median": extended_median(costs),
            "metrics": {m: median_interval((r[m] for r in done),
                                           bootstrap_seed(controller, scenario, m))
                        for m in POOLED_METRICS}}


def extended_median(values: Sequence[float]) -> float:
    """The median of values that may be ±inf (NaN for none, or for a −inf/+inf middle)."""
    s = sorted(float(v) for v in values)
    if not s:
        return math.nan
    k = len(s) // 2
    if len(s) % 2:
        return s[k]
    lo, hi = s[k - 1], s[k]
    return lo if lo == hi else (lo + hi) / 2  # Python floats: -inf + inf is nan, no warning


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given (NaN stays NaN, uncounted).

    With the m finite p-values sorted, p₍₁₎ ≤ … ≤ p₍ₘ₎:
    p̃₍ᵢ₎ = max_{j ≤ i} min(1, (m − j + 1) p₍ⱼ₎). Rejecting where p̃ ≤ α keeps the
    chance of any false claim among the m at most α (scipy's false_discovery_control is
    Benjamini–Hochberg, a different error rate).
    """
    finite = sorted((p, i) for i, p in enumerate(pvalues) if not math.isnan(p))
    m = len(finite)
    adjusted = [math.nan] * len(pvalues)
    running = 0.0
    for j, (p, i) in enumerate(finite):
        running = max(running, min(1.0, (m - j) * p))
        adjusted[i] = running
    return adjusted


def paired_differences(a: dict, b: dict) -> tuple[np.ndarray, list]:
    """The differences a − b of the ranking costs over the units both have, sorted by unit.

    ``a`` and ``b`` map a unit to a ranking cost (+inf: failed). Both failed: 0; one
    failed: ±inf.
    """
    units = sorted(set(a) & set(b), key=lambda u: tuple(map(str, u[:-1])) + (u[-1],))
    d = []
    for u in units:
        x, y = a[u], b[u]
        d.append(0.0 if math.isinf(x) and math.isinf(y) else x - y)
    return np.asarray(d, dtype=float), units


def signed_rank_test(d: np.ndarray) -> dict:
    """The two-sided Wilcoxon signed-rank test of paired differences d (±inf allowed).

    An infinite difference (one of the pair failed) is replaced by ±D, D = 1 + 2 max of
    the finite |d|: every such unit ranks above every finite one, tied with the others,
    as +inf would. Zero differences are dropped (Wilcoxon's convention, scipy's
    zero_method "wilcox"); tied |d| get their mean rank. p is exact
    (:func:`signed_rank_p`) up to :data:`EXACT_MAX_UNITS` nonzero differences, ties or
    not, else from the normal approximation. No nonzero difference: p = 1.

    Returns:
        ``nonzero`` (units left), ``r_plus`` and ``r_minus`` (rank sums of a costlier and
        of b costlier) and ``p``.
    """
    from scipy.stats import rankdata

    finite = d[np.isfinite(d)]
    big = 1.0 + 2.0 * (float(np.max(np.abs(finite))) if finite.size else 0.0)
    x = np.where(np.isinf(d), np.sign(d) * big, d)
    x = x[x != 0]
    if x.size == 0:
        return {"nonzero": 0, "r_plus": 0.0, "r_minus": 0.0, "p": 1.0}
    ranks = rankdata(np.abs(x))
    r_plus, r_minus = float(ranks[x > 0].sum()), float(ranks[x < 0].sum())
    return {"nonzero": int(x.size), "r_plus": r_plus, "r_minus": r_minus,
            "p": signed_rank_p(ranks, r_plus)}


#: Most nonzero differences whose signed-rank p-value is computed exactly (beyond: normal).
EXACT_MAX_UNITS = 200


def signed_rank_p(ranks: np.ndarray, r_plus: float) -> float:
    """Two-sided p of the signed-rank statistic R⁺ = ``r_plus`` given the (mid)ranks.

    Under "neither is better" each unit's sign is + or − with probability ½, independently,
    so R⁺ = Σ bᵢ rᵢ, bᵢ ∈ {0, 1}. Its distribution is built exactly, on the doubled ranks
    (integers, midranks being multiples of ½), one unit at a time: the exact test with
    or without ties (scipy's "exact" method assumes none; with ties scipy 1.17 permutes
    up to 13 units, which is slow, and approximates beyond). p = min(1, 2 min(P(R⁺ ≤ r),
    P(R⁺ ≥ r))). Beyond :data:`EXACT_MAX_UNITS` units: the normal approximation, mean
    Σrᵢ/2, variance Σrᵢ²/4 (exact with ties), no continuity correction.
    """
    if ranks.size > EXACT_MAX_UNITS:
        from scipy.stats import norm

        z = (r_plus - ranks.sum() / 2) / math.sqrt(float(np.sum(ranks ** 2)) / 4)
        return float(min(1.0, 2 * norm.sf(abs(z))))
    doubled = np.rint(2 * ranks).astype(np.int64)
    dist = np.zeros(int(doubled.sum()) + 1)
    dist[0] = 1.0
    for r in doubled:
        shifted = np.zeros_like(dist)
        shifted[r:] = dist[:-r]
        dist = 0.5 * (dist + shifted)
    observed = int(round(2 * r_plus))
    low, high = float(dist[:observed + 1].sum()), float(dist[observed:].sum())
    return min(1.0, 2 * min(low, high))


def unit_costs(rows: list[dict], scenario: str) -> dict[str, dict]:
    """{controller: {(robot, plant, seed): ranking cost}} of one scenario."""
    out: dict[str, dict] = {}
    for r in rows:
        if r["scenario"] == scenario:
            out.setdefault(r["controller"], {})[tuple(r[k] for k in UNIT_KEYS)] = ranking_cost(r)
    return out


def compare_pairs(costs: dict[str, dict], controllers: Sequence[str]) -> list[dict]:
    """Every pair (a, b), a before b in ``controllers``: the paired test and its verdict.

    Holm's correction runs over the scenario's compared pairs (those with a common unit).

    Returns:
        Per pair: ``a``, ``b``, ``units`` (common), ``nonzero``, ``median_difference``
        (median of J_a − J_b, ±inf where failures decide it), ``r_plus``, ``r_minus``,
        ``p``, ``p_holm``, ``verdict`` (:data:`A_BETTER`, :data:`B_BETTER`,
        :data:`NO_DIFFERENCE`, :data:`NOT_COMPARED`) and ``winner`` (a name or None).
    """
    pairs = []
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            d, units = paired_differences(costs.get(a, {}), costs.get(b, {}))
            test = (signed_rank_test(d) if units else
                    {"nonzero": 0, "r_plus": 0.0, "r_minus": 0.0, "p": math.nan})
            pairs.append({"a": a, "b": b, "units": len(units),
                          "median_difference": extended_median(d), **test})
    for pair, adjusted in zip(pairs, holm([p["p"] for p in pairs]), strict=True):
        pair["p_holm"] = adjusted
        pair["verdict"] = _verdict(pair)
        pair["winner"] = {A_BETTER: pair["a"], B_BETTER: pair["b"]}.get(pair["verdict"])
    return pairs


def _verdict(pair: dict) -> str:
    """A pair's verdict: the side of the smaller costs where Holm's p̃ ≤ α, else none shown."""
    if pair["units"] == 0:
        return NOT_COMPARED
    if not pair["p_holm"] <= ALPHA or pair["r_plus"] == pair["r_minus"]:
        return NO_DIFFERENCE
    return A_BETTER if pair["r_minus"] > pair["r_plus"] else B_BETTER


def smallest_p(units: int) -> float:
    """The smallest two-sided exact signed-rank p-value of n nonzero differences: 2^(1−n)."""
    return 1.0 if units <= 0 else min(1.0, 2.0 ** (1 - units))


def scenario_ranking(rows: list[dict], scenario: str, controllers: Sequence[str]) -> dict:
    """The ranking of one scenario: pooled numbers, pairs and the order (§14.3).

    The order: by ``rank`` = 1 + the number of controllers shown to beat it (so equal
    ranks claim nothing), then by the median ranking cost, then by name. ``beats`` and
    ``beaten_by`` list the shown differences only.

    Returns:
        ``scenario``, ``units`` (paired units of the scenario), ``pairs``
        (:func:`compare_pairs`), ``reachable`` (whether n units could give p̃ ≤ α for the
        strongest pair at all; True without pairs) and ``entries``, one per controller
        in rank order.
    """
    costs = unit_costs(rows, scenario)
    present = [c for c in controllers if c in costs]
    pairs = compare_pairs(costs, present)
    beats = {c: [] for c in present}
    beaten_by = {c: [] for c in present}
    for p in pairs:
        if p["winner"] is not None:
            loser = p["b"] if p["winner"] == p["a"] else p["a"]
            beats[p["winner"]].append(loser)
            beaten_by[loser].append(p["winner"])
    entries = []
    for c in present:
        pooled = pooled_stats(rows, c, scenario)
        entries.append({"controller": c, "rank": 1 + len(beaten_by[c]), "beats": beats[c],
                        "beaten_by": beaten_by[c], **pooled})
    position = {c: i for i, c in enumerate(present)}
    entries.sort(key=lambda e: (e["rank"], _sortable(e["ranking_median"]),
                                position[e["controller"]]))
    units = len({u for unit_cost in costs.values() for u in unit_cost})
    return {"scenario": scenario, "units": units, "pairs": pairs, "entries": entries,
            "reachable": not pairs or smallest_p(units) <= ALPHA / len(pairs)}


def _sortable(x: float) -> float:
    return math.inf if math.isnan(x) else x


def normalised_scores(rows: list[dict], orders: dict[str, list[str]]) -> list[dict]:
    """Per (robot, plant, scenario): each controller's median cost over the best one's.

    The median is of the ranking cost over the seeds (+inf when half or more failed), the
    score that median divided by the smallest (1 = the best; +inf: failed; NaN: all
    failed, or not run). A best median of 0 gives 1 to those at 0 and +inf to the rest.

    Returns:
        Dicts ``robot``, ``plant``, ``scenario``, ``medians`` and ``scores``
        {controller: value}, in the orders of ``orders``.
    """
    groups: dict[tuple, dict[str, list[float]]] = {}
    for r in rows:
        key = (r["robot"], r["plant"], r["scenario"])
        groups.setdefault(key, {}).setdefault(r["controller"], []).append(ranking_cost(r))
    out = []
    for scenario in orders["scenarios"]:
        for robot in orders["robots"]:
            for plant in orders["plants"]:
                group = groups.get((robot, plant, scenario))
                if group is None:
                    continue
                medians = {c: extended_median(group[c]) for c in orders["controllers"]
                           if c in group}
                out.append({"robot": robot, "plant": plant, "scenario": scenario,
                            "medians": medians, "scores": _scores(medians)})
    return out


def _scores(medians: dict[str, float]) -> dict[str, float]:
    finite = [m for m in medians.values() if math.isfinite(m)]
    if not finite:
        return {c: math.nan for c in medians}
    best = min(finite)
    if best == 0:
        return {c: 1.0 if m == 0 else math.inf for c, m in medians.items()}
    return {c: m / best for c, m in medians.items()}


def bench_stats(rows: list[dict], order: dict | None = None) -> dict:
    """Everything the report shows, from the rows (:func:`typed_row` applied first).

    Args:
        rows: One dict per trial (the bench's rows, or rows.csv read back).
        order: Preferred orders ({"controllers": [...], "scenarios": [...], ...}).

    Returns:
        ``orders`` (:func:`category_orders`), ``trials``, ``cells``
        (:func:`cell_stats`), ``scenarios`` ({name: :func:`scenario_ranking`}) and
        ``scores`` (:func:`normalised_scores`).

    Raises:
        ValueError: Two rows of one trial, or a row without a key of the interface.
    """
    rows = [typed_row(r) for r in rows]
    _check_unique(rows)
    orders = category_orders(rows, order)
    return {"orders": orders, "trials": len(rows), "cells": cell_stats(rows, orders),
            "scenarios": {s: scenario_ranking(rows, s, orders["controllers"])
                          for s in orders["scenarios"]},
            "scores": normalised_scores(rows, orders)}
